//! A ship's state as `telemetry.mcap` carries it: the ROS 2 message
//! `shoal_msgs/msg/ShipState` (`assets/schemas/ShipState.msg`) in little-endian CDR, which
//! Foxglove, Lichtblick and the ROS 2 tools decode from the schema alone. 116 bytes a
//! state, where its JSON took about 215 and most of the time of writing the log.

use shared::map::Vec2;
use shared::ship::{Mode, ShipState};

/// The schema's name and its text (`ros2msg` encoding).
pub const NAME: &str = "shoal_msgs/msg/ShipState";
pub const SCHEMA: &str = include_str!("../../assets/schemas/ShipState.msg");

/// The encapsulation header of plain CDR, little endian.
const HEADER: [u8; 4] = [0, 1, 0, 0];

/// Bytes of an encoded state.
pub const LEN: usize = 116;

/// CDR aligns each primitive to its size, counted from the end of the header.
struct Writer<'a>(&'a mut Vec<u8>);

impl Writer<'_> {
    fn align(&mut self, n: usize) {
        while !(self.0.len() - HEADER.len()).is_multiple_of(n) {
            self.0.push(0);
        }
    }
    fn f64(&mut self, v: f64) {
        self.align(8);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.align(8);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
}

/// Replace `out` with the state's message.
pub fn encode(s: &ShipState, out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&HEADER);
    let mut w = Writer(out);
    w.u64(s.step);
    w.f64(s.t);
    w.u32(s.ship);
    for v in shared::telemetry::motion_columns(s) {
        w.f64(v);
    }
    w.0.extend_from_slice(&[s.mode.code(), s.leader_hops]);
    w.f64(s.psi);
    w.f64(s.r);
}

/// Read a message back: the state [`encode`] wrote, or what is wrong with it.
pub fn decode(bytes: &[u8]) -> Result<ShipState, String> {
    if bytes.len() != LEN {
        return Err(format!(
            "{} bytes, a ShipState message has {LEN}",
            bytes.len()
        ));
    }
    if bytes[..2] != HEADER[..2] {
        return Err(format!(
            "encapsulation {:02x}{:02x}, expected little-endian CDR (0001)",
            bytes[0], bytes[1]
        ));
    }
    let body = &bytes[HEADER.len()..];
    let word = |at: usize| -> [u8; 8] { body[at..at + 8].try_into().unwrap_or_default() };
    let f = |at: usize| f64::from_le_bytes(word(at));
    let ship = u32::from_le_bytes(body[16..20].try_into().unwrap_or_default());
    let (mode, leader_hops) = (body[88], body[89]);
    Ok(ShipState {
        step: u64::from_le_bytes(word(0)),
        t: f(8),
        ship,
        pos: Vec2::new(f(24), f(32)),
        vel: Vec2::new(f(40), f(48)),
        dev: Vec2::new(f(56), f(64)),
        dev_rate: Vec2::new(f(72), f(80)),
        mode: Mode::from_code(mode).ok_or_else(|| format!("bad mode {mode}"))?,
        leader_hops,
        psi: f(96),
        r: f(104),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> ShipState {
        ShipState {
            ship: 3,
            step: 7,
            t: 0.35000000000000003,
            pos: Vec2::new(1.0 / 3.0, -1e-7),
            vel: Vec2::new(2.5, f64::MIN_POSITIVE),
            dev: Vec2::new(-25.0, 50.0),
            dev_rate: Vec2::new(0.1, 0.2),
            psi: 3.0,
            r: -0.25,
            mode: Mode::Hold,
            leader_hops: 255,
        }
    }

    #[test]
    fn a_state_survives_cdr_exactly() {
        let mut buf = Vec::new();
        encode(&state(), &mut buf);
        assert_eq!(buf.len(), LEN);
        assert_eq!(decode(&buf), Ok(state()));
    }

    #[test]
    fn the_layout_is_the_schemas_in_order_with_cdr_alignment() {
        let mut buf = Vec::new();
        encode(&state(), &mut buf);
        let body = &buf[4..];
        assert_eq!(&buf[..4], &[0, 1, 0, 0]);
        assert_eq!(&body[0..8], &7u64.to_le_bytes()); // step
        assert_eq!(&body[16..20], &3u32.to_le_bytes()); // ship, then 4 bytes of padding
        assert_eq!(&body[20..24], &[0; 4]);
        assert_eq!(&body[24..32], &(1.0f64 / 3.0).to_le_bytes()); // x
        assert_eq!(&body[88..90], &[2, 255]); // mode, leader_hops, then padding to 8
        assert_eq!(&body[96..104], &3.0f64.to_le_bytes()); // psi
                                                           // The field order is the schema's.
        let fields: Vec<&str> = (SCHEMA.lines())
            .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
            .filter_map(|l| l.split_whitespace().nth(1))
            .collect();
        assert_eq!(
            fields,
            shared::telemetry::KINETIC_HEADER
                .split(',')
                .collect::<Vec<_>>()
        );
    }

    #[test]
    fn a_damaged_message_is_refused_with_the_reason() {
        let mut buf = Vec::new();
        encode(&state(), &mut buf);
        assert!(decode(&buf[..100]).unwrap_err().contains("100 bytes"));
        let mut big_endian = buf.clone();
        big_endian[1] = 0;
        assert!(decode(&big_endian).unwrap_err().contains("encapsulation"));
        buf[4 + 88] = 9;
        assert!(decode(&buf).unwrap_err().contains("bad mode 9"));
    }
}
