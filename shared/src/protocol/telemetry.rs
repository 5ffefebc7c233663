//! Telemetry rows (`telemetry.csv`): one line per ship per step, written by one [`Writer`]
//! wherever the file is made (a ship's logbook, `simulate`, a run's recorder, `merge`), so
//! their files compare byte for byte.
//!
//! Floats use Rust's shortest round-trip form (`{:?}`, printed fast by [`crate::protocol::decimal`]),
//! so a parsed value is the exact f64.

use crate::geometry::chart::Georef;
use crate::geometry::map::Vec2;
use crate::protocol::decimal::{push_f64, push_u64};
use serde::{Deserialize, Serialize};

use crate::control::graph::ShipId;
use crate::control::ship::{LinkStats, Mode, ShipState};

/// The point model's columns, as one literal (for the header constants and lines).
macro_rules! point_columns {
    () => {
        "step,t,ship,x,y,vx,vy,dx,dy,ddx,ddy,mode,leader_hops"
    };
}

/// The CSV header line (without newline).
/// `mode` is 0 normal, 1 degraded, 2 hold, 3 stopped; `leader_hops` the ship's hops from
/// the leader over live links (0 for the leader, 255 without a path).
pub const HEADER: &str = point_columns!();

/// The header under a kinetic model: two more columns, `psi` the heading in radians
/// counter-clockwise from +x, `r` the yaw rate in rad/s. The point model keeps [`HEADER`]
/// (it has no heading, and its files stay as they were).
pub const KINETIC_HEADER: &str = concat!(point_columns!(), ",psi,r");

/// On a map from a chart, two more columns at the end: the ship's `lat` and `lon`
/// (degrees, WGS 84) of its `x, y`. Other maps keep the header as it was.
pub const GEO_COLUMNS: &str = ",lat,lon";

/// A state's eight motion columns in the header's order: `x, y, vx, vy, dx, dy, ddx, ddy`.
pub fn motion_columns(s: &ShipState) -> [f64; 8] {
    [
        s.pos.x,
        s.pos.y,
        s.vel.x,
        s.vel.y,
        s.dev.x,
        s.dev.y,
        s.dev_rate.x,
        s.dev_rate.y,
    ]
}

/// The one writer of `telemetry.csv`'s text, used by every side that writes the file (the
/// ship's logbook, `simulate`, the run's recorder, `merge`): it knows the run's header,
/// point or kinetic, and appends rows to its buffer, which the caller writes out and
/// [clears](Writer::clear) as it likes (this crate does no I/O).
#[derive(Debug, Clone, Default)]
pub struct Writer {
    /// Rows with `psi` and `r`.
    kinetic: bool,
    /// Rows with `lat` and `lon`, on a map from a chart.
    georef: Option<Georef>,
    text: String,
}

impl Writer {
    /// A writer of a run's rows, with `psi` and `r` when `kinetic`.
    pub fn new(kinetic: bool) -> Self {
        Self::with_capacity(kinetic, 0)
    }

    /// A writer whose buffer holds `bytes` before it grows.
    pub fn with_capacity(kinetic: bool, bytes: usize) -> Self {
        Self {
            kinetic,
            georef: None,
            text: String::with_capacity(bytes),
        }
    }

    /// The same writer with `lat` and `lon` columns when `georef` is given (a map from a
    /// chart).
    pub fn with_georef(mut self, georef: Option<Georef>) -> Self {
        self.georef = georef;
        self
    }

    /// Whether the rows carry `psi` and `r`.
    pub fn kinetic(&self) -> bool {
        self.kinetic
    }

    /// The header (without newline): [`KINETIC_HEADER`] or [`HEADER`], and
    /// [`GEO_COLUMNS`] on a chart's map.
    pub fn header(&self) -> &'static str {
        let line = self.header_line();
        &line[..line.len() - 1]
    }

    /// The header as the file's first line, with its newline.
    pub fn header_line(&self) -> &'static str {
        match (self.kinetic, self.georef.is_some()) {
            (true, false) => concat!(point_columns!(), ",psi,r\n"),
            (false, false) => concat!(point_columns!(), "\n"),
            (true, true) => concat!(point_columns!(), ",psi,r,lat,lon\n"),
            (false, true) => concat!(point_columns!(), ",lat,lon\n"),
        }
    }

    /// Append one row, with its newline.
    pub fn row(&mut self, s: &ShipState) {
        let out = &mut self.text;
        push_u64(out, s.step);
        out.push(',');
        push_f64(out, s.t);
        out.push(',');
        push_u64(out, u64::from(s.ship));
        for v in motion_columns(s) {
            out.push(',');
            push_f64(out, v);
        }
        out.push(',');
        push_u64(out, u64::from(s.mode.code()));
        out.push(',');
        push_u64(out, u64::from(s.leader_hops));
        if self.kinetic {
            out.push(',');
            push_f64(out, s.psi);
            out.push(',');
            push_f64(out, s.r);
        }
        if let Some(g) = &self.georef {
            // A position the projection cannot take back (none on the map) is written
            // as NaN rather than dropping the row.
            let (lon, lat) = g.to_lonlat(s.pos).unwrap_or((f64::NAN, f64::NAN));
            out.push(',');
            push_f64(out, lat);
            out.push(',');
            push_f64(out, lon);
        }
        out.push('\n');
    }

    /// Append a row for each state, in order.
    pub fn rows<'a>(&mut self, states: impl IntoIterator<Item = &'a ShipState>) {
        for s in states {
            self.row(s);
        }
    }

    /// The rows appended since the last [`clear`](Writer::clear).
    pub fn text(&self) -> &str {
        &self.text
    }

    pub fn is_empty(&self) -> bool {
        self.text.is_empty()
    }

    /// Forget the text written out (the buffer keeps its capacity).
    pub fn clear(&mut self) {
        self.text.clear();
    }
}

/// Read a row back (without its newline): the exact state [`Writer::row`] wrote.
pub fn parse_row(line: &str) -> Result<ShipState, String> {
    parse_row_with(line, false)
}

/// [`parse_row`] of a file whose header ends in [`GEO_COLUMNS`] when `geo`: its last two
/// fields (`lat`, `lon`, derived from `x, y`) are checked to be numbers and left out.
pub fn parse_row_with(line: &str, geo: bool) -> Result<ShipState, String> {
    let mut f: Vec<&str> = line.split(',').collect();
    if geo {
        if f.len() < 2 {
            return Err(format!(
                "expected lat and lon at the end, got {} fields",
                f.len()
            ));
        }
        for v in f.split_off(f.len() - 2) {
            v.parse::<f64>()
                .map_err(|_| format!("lat or lon ({v:?}) is not a number"))?;
        }
    }
    if f.len() != 13 && f.len() != 15 {
        return Err(format!(
            "expected 13 fields (15 with psi and r){}, got {}",
            if geo { " before lat and lon" } else { "" },
            f.len()
        ));
    }
    let num = |i: usize| {
        f[i].parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("field {} ({:?}) is not a finite number", i + 1, f[i]))
    };
    let int = |i: usize| {
        (f[i].parse::<u64>()).map_err(|_| format!("field {} ({:?}) is not an integer", i + 1, f[i]))
    };
    let small = |i: usize| {
        int(i).and_then(|v| u8::try_from(v).map_err(|_| format!("field {} is out of range", i + 1)))
    };
    let mode = Mode::from_code(small(11)?).ok_or_else(|| format!("bad mode {:?}", f[11]))?;
    Ok(ShipState {
        step: int(0)?,
        t: num(1)?,
        ship: u32::try_from(int(2)?).map_err(|_| "ship id out of range".to_string())?,
        pos: Vec2::new(num(3)?, num(4)?),
        vel: Vec2::new(num(5)?, num(6)?),
        dev: Vec2::new(num(7)?, num(8)?),
        dev_rate: Vec2::new(num(9)?, num(10)?),
        mode,
        leader_hops: small(12)?,
        psi: if f.len() == 15 { num(13)? } else { 0.0 },
        r: if f.len() == 15 { num(14)? } else { 0.0 },
    })
}

/// A ship's in-link counters at one step (they only grow).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinkSample {
    pub step: u64,
    pub t: f64,
    pub links: Vec<LinkStats>,
}

/// The header of `links.csv` (a ship's record, a run's directory): a line per in-link
/// and sample, with the counters so far.
pub const LINKS_HEADER: &str = "step,t,from,to,received,dropped,missing,implausible";

/// Append the lines of `links.csv` for the sample of receiving ship `to`.
pub fn push_link_rows(out: &mut String, to: ShipId, s: &LinkSample) {
    use std::fmt::Write;
    for l in &s.links {
        // Writing into a String cannot fail.
        let _ = writeln!(
            out,
            "{},{:?},{},{to},{},{},{},{}",
            s.step, s.t, l.from, l.received, l.dropped, l.missing, l.implausible
        );
    }
}

/// Link counters are sampled once per simulated second (at least every step).
pub fn link_sample_every(dt: f64) -> u64 {
    (1.0 / dt).round().max(1.0) as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::ship::NO_PATH;
    use rand::{Rng, SeedableRng};

    fn held() -> ShipState {
        ShipState {
            ship: 3,
            step: 7,
            t: 0.35000000000000003,
            pos: Vec2::new(1.0 / 3.0, 1e-7),
            vel: Vec2::new(-2.5, 0.0),
            dev: Vec2::new(-50.0, 100.0),
            dev_rate: Vec2::zeros(),
            psi: 0.0,
            r: 0.0,
            mode: Mode::Hold,
            leader_hops: NO_PATH,
        }
    }

    fn row_of(w: &mut Writer, s: &ShipState) -> String {
        w.clear();
        w.row(s);
        w.text().to_string()
    }

    #[test]
    fn rows_round_trip_exactly() {
        let s = held();
        let mut point = Writer::new(false);
        let out = row_of(&mut point, &s);
        let fields: Vec<&str> = out.trim_end().split(',').collect();
        assert_eq!(fields.len(), HEADER.split(',').count());
        assert_eq!(fields[1].parse::<f64>().unwrap(), s.t);
        assert_eq!(fields[3].parse::<f64>().unwrap(), 1.0 / 3.0);
        assert_eq!(fields[4].parse::<f64>().unwrap(), 1e-7);
        assert_eq!(&fields[11..], &["2", "255"]);
        assert_eq!(parse_row(out.trim_end()), Ok(s));
        assert!(parse_row("1,2,3").is_err());
        assert!(parse_row(&out.trim_end().replace(",2,255", ",7,255")).is_err());
        let turning = ShipState {
            psi: -2.5,
            r: 0.125,
            ..s
        };
        let kinetic = row_of(&mut Writer::new(true), &turning);
        assert!(kinetic.ends_with(",2,255,-2.5,0.125\n"), "{kinetic}");
        assert_eq!(
            kinetic.trim_end().split(',').count(),
            KINETIC_HEADER.split(',').count()
        );
        assert_eq!(parse_row(kinetic.trim_end()), Ok(turning));
        assert_eq!(
            row_of(&mut point, &turning),
            out,
            "a point row has no heading"
        );
    }

    /// The row format as the four writers wrote it before there was one: `{}` for the
    /// integers, `{:?}` (Rust's shortest round trip) for the floats, `psi,r` last.
    fn old_row(s: &ShipState, kinetic: bool) -> String {
        let mut row = format!(
            "{},{:?},{},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{},{}",
            s.step,
            s.t,
            s.ship,
            s.pos.x,
            s.pos.y,
            s.vel.x,
            s.vel.y,
            s.dev.x,
            s.dev.y,
            s.dev_rate.x,
            s.dev_rate.y,
            s.mode.code(),
            s.leader_hops
        );
        if kinetic {
            row += &format!(",{:?},{:?}", s.psi, s.r);
        }
        row + "\n"
    }

    #[test]
    fn the_writer_writes_the_old_header_and_rows_byte_for_byte() {
        assert_eq!(
            Writer::new(false).header_line(),
            "step,t,ship,x,y,vx,vy,dx,dy,ddx,ddy,mode,leader_hops\n"
        );
        assert_eq!(
            Writer::new(true).header_line(),
            "step,t,ship,x,y,vx,vy,dx,dy,ddx,ddy,mode,leader_hops,psi,r\n"
        );
        for kinetic in [false, true] {
            let w = Writer::new(kinetic);
            assert_eq!(format!("{}\n", w.header()), w.header_line());
            assert_eq!(w.header(), if kinetic { KINETIC_HEADER } else { HEADER });
        }
        // Known rows, as the files of a run hold them.
        let s = ShipState {
            psi: std::f64::consts::FRAC_PI_2,
            r: -1e-5,
            ..held()
        };
        let point =
            "7,0.35000000000000003,3,0.3333333333333333,1e-7,-2.5,0.0,-50.0,100.0,0.0,0.0,2,255\n";
        assert_eq!(row_of(&mut Writer::new(false), &s), point);
        let kinetic = point.replace("\n", ",1.5707963267948966,-1e-5\n");
        assert_eq!(row_of(&mut Writer::new(true), &s), kinetic);
        // Many rows in one buffer, of every size of number the formatting treats apart
        // (exponent forms, ties, huge and tiny values, negative zero).
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20);
        let specials = [
            0.0, -0.0, 1e-5, 9.99e-5, 1e-4, 1e15, 1e16, 1.5e300, 5e-324, 0.3,
        ];
        let value = |rng: &mut rand_chacha::ChaCha8Rng| match rng.gen_range(0..4) {
            0 => specials[rng.gen_range(0..specials.len())],
            1 => rng.gen_range(-2000.0..2000.0),
            2 => {
                f64::from_bits(rng.gen::<u64>() & !(0x7ff << 52) | (rng.gen_range(900..1150) << 52))
            }
            _ => (rng.gen_range(-40_000..40_000) as f64) * 0.025,
        };
        for kinetic in [false, true] {
            let mut w = Writer::with_capacity(kinetic, 1 << 10);
            let mut expected = String::new();
            for step in 0..5000u64 {
                let mut v = || value(&mut rng);
                let s = ShipState {
                    ship: (step % 51) as ShipId + 1,
                    step: step * 997,
                    t: v(),
                    pos: Vec2::new(v(), v()),
                    vel: Vec2::new(v(), v()),
                    dev: Vec2::new(v(), v()),
                    dev_rate: Vec2::new(v(), v()),
                    psi: v(),
                    r: v(),
                    mode: Mode::from_code((step % 4) as u8).unwrap(),
                    leader_hops: [0, 1, 7, NO_PATH][(step % 4) as usize],
                };
                expected.push_str(&old_row(&s, kinetic));
                w.row(&s);
            }
            assert!(w.text() == expected, "kinetic {kinetic}: the rows differ");
            w.clear();
            assert!(w.is_empty());
        }
    }
}
