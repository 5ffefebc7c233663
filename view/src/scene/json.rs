//! The scene's JSON written by hand: the bytes `serde_json` writes for a
//! [`SceneUpdate`] (the tests hold the two equal), without its per-field machinery. A
//! 50-ship frame is about 22 kB and `simulate` writes two per simulated second: through
//! `serde_json`, with each number rounded and then printed by the shortest-digits
//! algorithm, they took a fifth of the MCAP writer's time.

use shared::protocol::decimal::push_u64;

use super::{
    Color, KeyValuePair, LinePrimitive, Point3, Pose, SceneEntity, SceneUpdate, SpherePrimitive,
    TextPrimitive, Time, Vector3,
};

/// `update` as JSON, appended to `out`.
pub fn push_update(out: &mut String, update: &SceneUpdate) {
    out.push_str("{\"deletions\":[");
    for (i, ()) in update.deletions.iter().enumerate() {
        comma(out, i);
        out.push_str("null");
    }
    out.push_str("],\"entities\":");
    list(out, &update.entities, entity);
    out.push('}');
}

fn comma(out: &mut String, i: usize) {
    if i > 0 {
        out.push(',');
    }
}

fn list<T>(out: &mut String, items: &[T], f: impl Fn(&mut String, &T)) {
    out.push('[');
    for (i, item) in items.iter().enumerate() {
        comma(out, i);
        f(out, item);
    }
    out.push(']');
}

/// An empty list of a primitive this project does not draw.
fn none(out: &mut String, key: &str, items: &[()]) {
    out.push_str(key);
    list(out, items, |out, ()| out.push_str("null"));
}

fn string(out: &mut String, s: &str) {
    // Ids and labels are plain text; anything needing escapes goes through serde_json.
    if s.bytes().all(|b| b >= 0x20 && b != b'"' && b != b'\\') {
        out.push('"');
        out.push_str(s);
        out.push('"');
    } else {
        out.push_str(&serde_json::to_string(s).unwrap_or_else(|_| "\"\"".into()));
    }
}

fn boolean(out: &mut String, b: bool) {
    out.push_str(if b { "true" } else { "false" });
}

/// A plain `f64` as serde_json prints it (`null` when not finite).
fn float(out: &mut String, v: f64) {
    out.push_str(&serde_json::to_string(&v).unwrap_or_else(|_| "null".into()));
}

/// What [`super`]'s `three_places_serde` serialises: `v` to 1/1000, a whole number as
/// one. Below 10^15 thousandths the decimal digits of the thousandths are the shortest
/// that read back as the rounded value (15 significant digits always do, and no two such
/// decimals share a double), so they are printed directly; the rest goes the long way.
pub fn three_places(out: &mut String, v: f64) {
    let k = (v * 1000.0).round();
    if k.abs() < 1e15 {
        let k = k as i64;
        let (whole, part) = (k.unsigned_abs() / 1000, k.unsigned_abs() % 1000);
        if k < 0 && !(part == 0 && whole == 0) {
            out.push('-');
        }
        push_u64(out, whole);
        if part != 0 {
            out.push('.');
            let digits = [part / 100, part / 10 % 10, part % 10];
            let used = if part % 10 != 0 {
                3
            } else if part % 100 != 0 {
                2
            } else {
                1
            };
            for d in &digits[..used] {
                out.push(char::from(b'0' + *d as u8));
            }
        }
        return;
    }
    let r = k / 1000.0;
    if r.fract() == 0.0 && r.abs() < 1e15 {
        let n = r as i64;
        if n < 0 {
            out.push('-');
        }
        push_u64(out, n.unsigned_abs());
    } else {
        float(out, r);
    }
}

fn time(out: &mut String, t: &Time) {
    out.push_str("{\"sec\":");
    push_u64(out, t.sec);
    out.push_str(",\"nsec\":");
    push_u64(out, u64::from(t.nsec));
    out.push('}');
}

/// An object of three-places numbers under `keys`.
fn numbers(out: &mut String, keys: &[&str], values: &[f64]) {
    out.push('{');
    for (i, (k, v)) in keys.iter().zip(values).enumerate() {
        comma(out, i);
        out.push('"');
        out.push_str(k);
        out.push_str("\":");
        three_places(out, *v);
    }
    out.push('}');
}

fn vector(out: &mut String, v: &Vector3) {
    numbers(out, &["x", "y", "z"], &[v.x, v.y, v.z]);
}

fn point(out: &mut String, p: &Point3) {
    numbers(out, &["x", "y", "z"], &[p.x, p.y, p.z]);
}

fn color(out: &mut String, c: &Color) {
    numbers(out, &["r", "g", "b", "a"], &[c.r, c.g, c.b, c.a]);
}

fn pose(out: &mut String, p: &Pose) {
    out.push_str("{\"position\":");
    vector(out, &p.position);
    out.push_str(",\"orientation\":");
    let q = &p.orientation;
    numbers(out, &["x", "y", "z", "w"], &[q.x, q.y, q.z, q.w]);
    out.push('}');
}

fn sphere(out: &mut String, s: &SpherePrimitive) {
    out.push_str("{\"pose\":");
    pose(out, &s.pose);
    out.push_str(",\"size\":");
    vector(out, &s.size);
    out.push_str(",\"color\":");
    color(out, &s.color);
    out.push('}');
}

fn line(out: &mut String, l: &LinePrimitive) {
    out.push_str("{\"type\":");
    push_u64(out, u64::from(l.kind));
    out.push_str(",\"pose\":");
    pose(out, &l.pose);
    out.push_str(",\"thickness\":");
    float(out, l.thickness);
    out.push_str(",\"scale_invariant\":");
    boolean(out, l.scale_invariant);
    out.push_str(",\"points\":");
    list(out, &l.points, point);
    out.push_str(",\"color\":");
    color(out, &l.color);
    out.push_str(",\"colors\":");
    list(out, &l.colors, color);
    out.push_str(",\"indices\":");
    list(out, &l.indices, |out, i| push_u64(out, u64::from(*i)));
    out.push('}');
}

fn text(out: &mut String, t: &TextPrimitive) {
    out.push_str("{\"pose\":");
    pose(out, &t.pose);
    out.push_str(",\"billboard\":");
    boolean(out, t.billboard);
    out.push_str(",\"font_size\":");
    three_places(out, t.font_size);
    out.push_str(",\"scale_invariant\":");
    boolean(out, t.scale_invariant);
    out.push_str(",\"color\":");
    color(out, &t.color);
    out.push_str(",\"text\":");
    string(out, &t.text);
    out.push('}');
}

fn pair(out: &mut String, kv: &KeyValuePair) {
    out.push_str("{\"key\":");
    string(out, &kv.key);
    out.push_str(",\"value\":");
    string(out, &kv.value);
    out.push('}');
}

fn entity(out: &mut String, e: &SceneEntity) {
    out.push_str("{\"timestamp\":");
    time(out, &e.timestamp);
    out.push_str(",\"frame_id\":");
    string(out, e.frame_id);
    out.push_str(",\"id\":");
    string(out, &e.id);
    out.push_str(",\"lifetime\":");
    time(out, &e.lifetime);
    out.push_str(",\"frame_locked\":");
    boolean(out, e.frame_locked);
    out.push_str(",\"metadata\":");
    list(out, &e.metadata, pair);
    none(out, ",\"arrows\":", &e.arrows);
    none(out, ",\"cubes\":", &e.cubes);
    out.push_str(",\"spheres\":");
    list(out, &e.spheres, sphere);
    none(out, ",\"cylinders\":", &e.cylinders);
    out.push_str(",\"lines\":");
    list(out, &e.lines, line);
    none(out, ",\"triangles\":", &e.triangles);
    out.push_str(",\"texts\":");
    list(out, &e.texts, text);
    none(out, ",\"models\":", &e.models);
    out.push('}');
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Through serde_json, the reference.
    fn by_serde(v: f64) -> String {
        #[derive(serde::Serialize)]
        struct One {
            #[serde(serialize_with = "crate::scene::three_places_serde")]
            v: f64,
        }
        let s = serde_json::to_string(&One { v }).unwrap();
        s["{\"v\":".len()..s.len() - 1].to_string()
    }

    fn by_hand(v: f64) -> String {
        let mut s = String::new();
        three_places(&mut s, v);
        s
    }

    #[test]
    fn three_places_prints_what_serde_json_prints() {
        let mut values = vec![
            0.0,
            -0.0,
            0.0004,
            -0.0004,
            0.0005,
            -0.0005,
            0.0015,
            1.0,
            -1.0,
            0.1,
            0.7,
            123.4565,
            -123.4565,
            1.0 / 3.0,
            2.0 / 255.0,
            999_999_999_999.999,
            999_999_999_999.999_6,
            1e12,
            1e15,
            -1e15,
            1e300,
            f64::MAX,
            f64::MIN_POSITIVE,
            f64::EPSILON,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        // Every thousandth around zero and a few magnitudes, and a seeded spread of
        // values, ties (x.yyy5) included.
        for k in -3000..3000 {
            values.push(f64::from(k) / 1000.0);
            values.push(f64::from(k) / 1000.0 + 0.0005);
            values.push(f64::from(k) * 1234.5678);
        }
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        for _ in 0..200_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let mag = 10f64.powi((x % 34) as i32 - 8);
            values.push(((x >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * mag);
            values.push(f64::from_bits(x));
        }
        for v in values {
            assert_eq!(by_hand(v), by_serde(v), "{v:?} ({:#x})", v.to_bits());
        }
    }

    fn json(update: &SceneUpdate) -> String {
        let mut s = String::new();
        push_update(&mut s, update);
        s
    }

    #[test]
    fn a_frame_and_the_background_are_the_json_serde_writes() {
        use crate::board::{Frame, LinkState, LinkView, ShipView, Status};
        use crate::overview::Overview;
        use crate::scene::{background, frame};
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../configs/thesis-4-case1.toml"
        );
        let s = shared::run::scenario::Scenario::parse(&std::fs::read_to_string(path).unwrap())
            .unwrap();
        let world = shared::run::world::World::prepare(&s, s.build_map(None).unwrap()).unwrap();
        let bg = background(&world.map, &Overview::new(&s, &world));
        assert!(bg.entities[0].lines[0].points.len() > 10);
        assert_eq!(json(&bg), serde_json::to_string(&bg).unwrap());
        // Every status, every mode, every link state; odd positions and a negative one.
        let modes = ["normal", "degraded", "hold", "stopped"];
        let statuses = [Status::Alive, Status::Silent, Status::Dead];
        let ships: Vec<ShipView> = (1..=12u32)
            .map(|id| ShipView {
                ship: id,
                x: f64::from(id) * 101.123_456_7 - 300.0,
                y: 1.0 / f64::from(id),
                vx: 0.0,
                vy: -1.5,
                mode: modes[id as usize % 4],
                leader_hops: id as u8,
                status: statuses[id as usize % 3],
                safety_engaged: id % 2 == 0,
                trailing: id == 6,
            })
            .collect();
        let states = [LinkState::Live, LinkState::Lossy, LinkState::Cut];
        let links: Vec<LinkView> = (1..12u32)
            .map(|id| LinkView {
                from: id + 1,
                to: id,
                state: states[id as usize % 3],
            })
            .collect();
        let f = Frame {
            step: 1234,
            t: 61.7,
            ships,
            links,
            link_msgs_per_s: 20.0,
            lost: 3,
            ended: None,
        };
        let update = frame(&f, 61_700_000_001, 12, 7.0);
        let text = json(&update);
        assert_eq!(text, serde_json::to_string(&update).unwrap());
        for expected in [
            "(silent)",
            "(dead)",
            "(hold, trailing)",
            "\"lines\":[{\"type\":1",
            "\"lines\":[{\"type\":2",
        ] {
            assert!(text.contains(expected), "{expected}");
        }
    }
}
