//! A ship's state as `telemetry.mcap` carries it: the ROS 2 message
//! `shoal_msgs/msg/ShipState` (`assets/schemas/ShipState.msg`) in little-endian CDR, which
//! Foxglove, Lichtblick and the ROS 2 tools decode from the schema alone. 116 bytes a
//! state, where its JSON took about 215 and most of the time of writing the log.

use shared::control::ship::{Mode, ShipState};
use shared::geometry::map::Vec2;

/// The schema's name and its text (`ros2msg` encoding).
pub const NAME: &str = "shoal_msgs/msg/ShipState";
pub const SCHEMA: &str = include_str!("../assets/schemas/ShipState.msg");

/// The encapsulation header of plain CDR, little endian.
const HEADER: [u8; 4] = [0, 1, 0, 0];

/// Bytes of an encoded state.
pub const LEN: usize = 116;

/// Replace `out` with the state's message. CDR aligns each primitive to its size,
/// counted from the end of the header; with the schema's fields in order that puts them
/// at these fixed offsets (the tests check the layout against the schema).
pub fn encode(s: &ShipState, out: &mut Vec<u8>) {
    let mut m = [0u8; LEN];
    m[..4].copy_from_slice(&HEADER);
    let body = &mut m[HEADER.len()..];
    body[0..8].copy_from_slice(&s.step.to_le_bytes());
    body[8..16].copy_from_slice(&s.t.to_le_bytes());
    body[16..20].copy_from_slice(&s.ship.to_le_bytes());
    // 4 bytes of padding, then the eight motion columns.
    for (i, v) in shared::protocol::telemetry::motion_columns(s)
        .into_iter()
        .enumerate()
    {
        body[24 + 8 * i..32 + 8 * i].copy_from_slice(&v.to_le_bytes());
    }
    body[88] = s.mode.code();
    body[89] = s.leader_hops;
    // 6 bytes of padding to the next f64.
    body[96..104].copy_from_slice(&s.psi.to_le_bytes());
    body[104..112].copy_from_slice(&s.r.to_le_bytes());
    out.clear();
    out.extend_from_slice(&m);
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
        // Each field of the schema, placed by the CDR rule (aligned to its size from the
        // end of the header), holds the state's value there; the rest is zero padding.
        let st = state();
        let mut buf = Vec::new();
        encode(&st, &mut buf);
        assert_eq!(&buf[..4], &[0, 1, 0, 0]);
        let body = &buf[4..];
        let value = |name: &str| -> Vec<u8> {
            let f = |v: f64| v.to_le_bytes().to_vec();
            match name {
                "step" => st.step.to_le_bytes().to_vec(),
                "t" => f(st.t),
                "ship" => st.ship.to_le_bytes().to_vec(),
                "x" => f(st.pos.x),
                "y" => f(st.pos.y),
                "vx" => f(st.vel.x),
                "vy" => f(st.vel.y),
                "dx" => f(st.dev.x),
                "dy" => f(st.dev.y),
                "ddx" => f(st.dev_rate.x),
                "ddy" => f(st.dev_rate.y),
                "mode" => vec![st.mode.code()],
                "leader_hops" => vec![st.leader_hops],
                "psi" => f(st.psi),
                "r" => f(st.r),
                other => panic!("field {other} not in the test"),
            }
        };
        let (mut at, mut fields, mut used) = (0usize, Vec::new(), vec![false; body.len()]);
        for line in SCHEMA
            .lines()
            .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        {
            let mut words = line.split_whitespace();
            let (kind, name) = (words.next().unwrap(), words.next().unwrap());
            let size = match kind {
                "uint64" | "float64" => 8,
                "uint32" => 4,
                "uint8" => 1,
                other => panic!("type {other} not in the test"),
            };
            at = at.next_multiple_of(size);
            assert_eq!(
                &body[at..at + size],
                value(name).as_slice(),
                "{name} at {at}"
            );
            used[at..at + size].iter_mut().for_each(|u| *u = true);
            fields.push(name);
            at += size;
        }
        assert_eq!(
            at.next_multiple_of(8),
            body.len(),
            "no bytes after the last field"
        );
        for (i, b) in body.iter().enumerate().filter(|(i, _)| !used[*i]) {
            assert_eq!(*b, 0, "padding at {i}");
        }
        assert_eq!(
            fields,
            shared::protocol::telemetry::KINETIC_HEADER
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
