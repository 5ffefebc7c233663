//! Telemetry rows (`telemetry.csv`): one line per ship per step, formatted the same way by
//! the simulator and the coordinator so their files compare byte for byte.
//!
//! Floats use Rust's shortest round-trip form (`{:?}`, printed fast by [`crate::protocol::decimal`]),
//! so a parsed value is the exact f64.

use crate::geometry::map::Vec2;
use crate::protocol::decimal::{push_f64, push_u64};
use serde::{Deserialize, Serialize};

use crate::control::graph::ShipId;
use crate::control::ship::{LinkStats, Mode, ShipState};

/// The CSV header line (without newline).
/// `mode` is 0 normal, 1 degraded, 2 hold, 3 stopped; `leader_hops` the ship's hops from
/// the leader over live links (0 for the leader, 255 without a path).
pub const HEADER: &str = "step,t,ship,x,y,vx,vy,dx,dy,ddx,ddy,mode,leader_hops";

/// The header under a kinetic model: two more columns, `psi` the heading in radians
/// counter-clockwise from +x, `r` the yaw rate in rad/s. The point model keeps [`HEADER`]
/// (it has no heading, and its files stay as they were).
pub const KINETIC_HEADER: &str = "step,t,ship,x,y,vx,vy,dx,dy,ddx,ddy,mode,leader_hops,psi,r";

/// The header of a run's telemetry: kinetic or not.
pub fn header(kinetic: bool) -> &'static str {
    if kinetic {
        KINETIC_HEADER
    } else {
        HEADER
    }
}

/// Append one row (with newline) for a state, with `psi` and `r` when `kinetic`.
pub fn push_row_as(out: &mut String, s: &ShipState, kinetic: bool) {
    push_row(out, s);
    if kinetic {
        out.pop();
        for v in [s.psi, s.r] {
            out.push(',');
            push_f64(out, v);
        }
        out.push('\n');
    }
}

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

/// Append one row (with newline) for a state, point-model columns.
pub fn push_row(out: &mut String, s: &ShipState) {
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
    out.push('\n');
}

/// Read a row back (without its newline): the exact state [`push_row`] wrote.
pub fn parse_row(line: &str) -> Result<ShipState, String> {
    let f: Vec<&str> = line.split(',').collect();
    if f.len() != 13 && f.len() != 15 {
        return Err(format!(
            "expected 13 fields (15 with psi and r), got {}",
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

    #[test]
    fn rows_round_trip_exactly() {
        let s = ShipState {
            ship: 3,
            step: 7,
            t: 0.35000000000000003,
            pos: Vec2::new(1.0 / 3.0, 1e-7),
            vel: Vec2::new(-2.5, 0.0),
            dev: Vec2::new(-50.0, 100.0),
            dev_rate: Vec2::zeros(),
            psi: 0.0,
            r: 0.0,
            mode: crate::control::ship::Mode::Hold,
            leader_hops: crate::control::ship::NO_PATH,
        };
        let mut out = String::new();
        push_row(&mut out, &s);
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
        let mut kinetic = String::new();
        push_row_as(&mut kinetic, &turning, true);
        assert!(kinetic.ends_with(",2,255,-2.5,0.125\n"), "{kinetic}");
        assert_eq!(
            kinetic.trim_end().split(',').count(),
            KINETIC_HEADER.split(',').count()
        );
        assert_eq!(parse_row(kinetic.trim_end()), Ok(turning));
        let mut point = String::new();
        push_row_as(&mut point, &turning, false);
        assert_eq!(point, out);
    }
}
