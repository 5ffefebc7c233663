//! `/fleet/scene` of `telemetry.mcap`: the fleet as a `foxglove.SceneUpdate` in JSON (the
//! schema is `view/assets/schemas/foxglove.SceneUpdate.json`, from `@foxglove/schemas`).
//! The shoreline and the planned path are sent once and kept; every frame replaces the
//! ships (a sphere and an id each, a ring in the sphere's colour while the ship's safety
//! filter acts, "trailing" after the id while it trails behind the leader) and the
//! formation links (coloured live, lossy, cut).

use serde::Serialize;
use shared::geometry::map::GridMap;

pub mod json;

use crate::board::{Frame, LinkState, Status};
use crate::overview::Overview;

/// The frame every entity is drawn in (the map's metres, x east, y north).
pub const FRAME_ID: &str = "map";

#[derive(Debug, Clone, Copy, Serialize)]
pub struct Time {
    pub sec: u64,
    pub nsec: u32,
}

impl Time {
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
    const ZERO: Time = Time { sec: 0, nsec: 0 };
}

/// A scene is drawn, not measured: its lengths go to the millimetre and its colour
/// channels to 1/1000 (a byte is 1/255; the exact states are on the state channels), and
/// a whole number is written as one (`0`, `1`): a frame's JSON is about 40 % shorter and
/// much quicker to write. The scenes are written by [`json`]; this is the
/// reference it is tested against.
pub(crate) fn three_places_serde<S: serde::Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    let r = (v * 1000.0).round() / 1000.0;
    if r.fract() == 0.0 && r.abs() < 1e15 {
        s.serialize_i64(r as i64)
    } else {
        s.serialize_f64(r)
    }
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct Vector3 {
    #[serde(serialize_with = "three_places_serde")]
    pub x: f64,
    #[serde(serialize_with = "three_places_serde")]
    pub y: f64,
    #[serde(serialize_with = "three_places_serde")]
    pub z: f64,
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct Quaternion {
    #[serde(serialize_with = "three_places_serde")]
    pub x: f64,
    #[serde(serialize_with = "three_places_serde")]
    pub y: f64,
    #[serde(serialize_with = "three_places_serde")]
    pub z: f64,
    #[serde(serialize_with = "three_places_serde")]
    pub w: f64,
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

impl Pose {
    fn at(x: f64, y: f64, z: f64) -> Self {
        Self {
            position: Vector3 { x, y, z },
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
        }
    }
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct Color {
    #[serde(serialize_with = "three_places_serde")]
    pub r: f64,
    #[serde(serialize_with = "three_places_serde")]
    pub g: f64,
    #[serde(serialize_with = "three_places_serde")]
    pub b: f64,
    #[serde(serialize_with = "three_places_serde")]
    pub a: f64,
}

const fn rgb(r: u8, g: u8, b: u8) -> Color {
    Color {
        r: r as f64 / 255.0,
        g: g as f64 / 255.0,
        b: b as f64 / 255.0,
        a: 1.0,
    }
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct Point3 {
    #[serde(serialize_with = "three_places_serde")]
    pub x: f64,
    #[serde(serialize_with = "three_places_serde")]
    pub y: f64,
    #[serde(serialize_with = "three_places_serde")]
    pub z: f64,
}

pub fn p(x: f64, y: f64) -> Point3 {
    Point3 { x, y, z: 0.0 }
}

#[derive(Debug, Clone, Serialize)]
pub struct SpherePrimitive {
    pub pose: Pose,
    pub size: Vector3,
    pub color: Color,
}

#[derive(Debug, Clone, Serialize)]
pub struct LinePrimitive {
    /// 0 line strip, 1 line loop, 2 line list.
    #[serde(rename = "type")]
    pub kind: u8,
    pub pose: Pose,
    pub thickness: f64,
    pub scale_invariant: bool,
    pub points: Vec<Point3>,
    pub color: Color,
    /// Per point (then `color` is unused), or empty.
    pub colors: Vec<Color>,
    pub indices: Vec<u32>,
}

#[derive(Debug, Clone, Serialize)]
pub struct TextPrimitive {
    pub pose: Pose,
    pub billboard: bool,
    #[serde(serialize_with = "three_places_serde")]
    pub font_size: f64,
    pub scale_invariant: bool,
    pub color: Color,
    pub text: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct KeyValuePair {
    pub key: String,
    pub value: String,
}

/// A `foxglove.SceneEntity`; the primitive lists this project does not use stay empty.
#[derive(Debug, Clone, Serialize)]
pub struct SceneEntity {
    pub timestamp: Time,
    pub frame_id: &'static str,
    pub id: String,
    /// Zero: until replaced by an entity of the same id.
    pub lifetime: Time,
    pub frame_locked: bool,
    pub metadata: Vec<KeyValuePair>,
    pub arrows: Vec<()>,
    pub cubes: Vec<()>,
    pub spheres: Vec<SpherePrimitive>,
    pub cylinders: Vec<()>,
    pub lines: Vec<LinePrimitive>,
    pub triangles: Vec<()>,
    pub texts: Vec<TextPrimitive>,
    pub models: Vec<()>,
}

impl SceneEntity {
    fn new(id: &str, at: Time) -> Self {
        Self {
            timestamp: at,
            frame_id: FRAME_ID,
            id: id.into(),
            lifetime: Time::ZERO,
            frame_locked: false,
            metadata: Vec::new(),
            arrows: Vec::new(),
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines: Vec::new(),
            triangles: Vec::new(),
            texts: Vec::new(),
            models: Vec::new(),
        }
    }
}

/// A `foxglove.SceneUpdate`.
#[derive(Debug, Clone, Serialize)]
pub struct SceneUpdate {
    pub deletions: Vec<()>,
    pub entities: Vec<SceneEntity>,
}

fn line(kind: u8, points: Vec<Point3>, thickness: f64, color: Color) -> LinePrimitive {
    LinePrimitive {
        kind,
        pose: Pose::at(0.0, 0.0, 0.0),
        thickness,
        scale_invariant: true,
        points,
        color,
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

const SHORE: Color = rgb(120, 95, 60);
const PATH: Color = rgb(220, 0, 200);
const LEADER: Color = rgb(20, 20, 20);
const LIVE: Color = rgb(0, 150, 60);
const LOSSY: Color = rgb(240, 150, 0);
const CUT: Color = rgb(220, 20, 20);
const GREY: Color = rgb(150, 150, 150);

/// The scene's fixed part, at the start: the shoreline and the planned path.
pub fn background(map: &GridMap, overview: &Overview) -> SceneUpdate {
    let mut shore = SceneEntity::new("shoreline", Time::ZERO);
    shore.lines.push(line(2, shoreline(map, 600), 2.0, SHORE));
    let mut path = SceneEntity::new("planned_path", Time::ZERO);
    let points = overview.path.iter().map(|q| p(q[0], q[1])).collect();
    path.lines.push(line(0, points, 2.0, PATH));
    let goal = overview.goal;
    path.texts.push(TextPrimitive {
        pose: Pose::at(goal[0], goal[1], 1.0),
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color: PATH,
        text: "goal".into(),
    });
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![shore, path],
    }
}

fn mode_colour(mode: &str, leader: bool) -> Color {
    match mode {
        _ if leader => LEADER,
        "normal" => rgb(31, 119, 180),
        "degraded" => rgb(255, 127, 14),
        "hold" => rgb(214, 39, 40),
        _ => GREY,
    }
}

/// Segments of the ring drawn around a ship whose filter acts.
const RING_SEGMENTS: usize = 24;

/// A circle of `radius` around (`x`, `y`), as a line loop's points.
fn ring(x: f64, y: f64, radius: f64) -> Vec<Point3> {
    (0..RING_SEGMENTS)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / RING_SEGMENTS as f64;
            p(x + radius * a.cos(), y + radius * a.sin())
        })
        .collect()
}

/// The moving part at one frame: ships and links.
pub fn frame(
    f: &Frame,
    at_ns: u64,
    leader: shared::control::graph::ShipId,
    ship_size: f64,
) -> SceneUpdate {
    let at = Time::from_ns(at_ns);
    let mut ships = SceneEntity::new("ships", at);
    for s in &f.ships {
        let colour = match s.status {
            Status::Alive => mode_colour(s.mode, s.ship == leader),
            Status::Silent | Status::Dead => GREY,
        };
        ships.spheres.push(SpherePrimitive {
            pose: Pose::at(s.x, s.y, 0.0),
            size: Vector3 {
                x: ship_size,
                y: ship_size,
                z: ship_size,
            },
            color: colour,
        });
        let alive = s.status == Status::Alive;
        if alive && s.safety_engaged {
            ships
                .lines
                .push(line(1, ring(s.x, s.y, ship_size), 2.0, colour));
        }
        let mut notes = Vec::new();
        match s.status {
            Status::Alive if s.mode != "normal" => notes.push(s.mode),
            Status::Alive => {}
            Status::Silent => notes.push("silent"),
            Status::Dead => notes.push("dead"),
        }
        if alive && s.trailing {
            notes.push("trailing");
        }
        let text = if notes.is_empty() {
            s.ship.to_string()
        } else {
            format!("{} ({})", s.ship, notes.join(", "))
        };
        ships.texts.push(TextPrimitive {
            pose: Pose::at(s.x, s.y + ship_size, 1.0),
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: rgb(0, 0, 0),
            text,
        });
    }
    ships.metadata.push(KeyValuePair {
        key: "step".into(),
        value: f.step.to_string(),
    });
    // One line list per link state, in its colour.
    let mut links = SceneEntity::new("links", at);
    let pos = |id| f.ships.iter().find(|s| s.ship == id).map(|s| p(s.x, s.y));
    for (state, colour) in [
        (LinkState::Live, LIVE),
        (LinkState::Lossy, LOSSY),
        (LinkState::Cut, CUT),
    ] {
        let points: Vec<Point3> = (f.links.iter())
            .filter(|l| l.state == state)
            .filter_map(|l| Some([pos(l.from)?, pos(l.to)?]))
            .flatten()
            .collect();
        if !points.is_empty() {
            links.lines.push(line(2, points, 1.5, colour));
        }
    }
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![ships, links],
    }
}

/// The edges between land and water as segments (pairs of points, a line list), on the
/// map downsampled to at most `max_cols` blocks a side; runs along a row or a column
/// are merged into one segment.
pub fn shoreline(map: &GridMap, max_cols: usize) -> Vec<Point3> {
    let (rows, cols) = (map.rows(), map.cols());
    let block = rows.max(cols).div_ceil(max_cols).max(1);
    let (br, bc) = (rows.div_ceil(block), cols.div_ceil(block));
    let land = map.land();
    let cell = block as f64 * map.resolution();
    let height = rows as f64 * map.resolution();
    let mut blocks = vec![false; br * bc];
    for (i, b) in blocks.iter_mut().enumerate() {
        let (r0, c0) = ((i / bc) * block, (i % bc) * block);
        let (mut n, mut l) = (0usize, 0usize);
        for r in r0..(r0 + block).min(rows) {
            for c in c0..(c0 + block).min(cols) {
                n += 1;
                l += land[r * cols + c] as usize;
            }
        }
        *b = 2 * l > n;
    }
    let at = |r: isize, c: isize| {
        r >= 0
            && c >= 0
            && (r as usize) < br
            && (c as usize) < bc
            && blocks[r as usize * bc + c as usize]
    };
    // A corner (r, c) of the block grid in metres (row 0 is north).
    let corner = |r: usize, c: usize| {
        p(
            (c as f64 * cell).min(cols as f64 * map.resolution()),
            (height - r as f64 * cell).max(0.0),
        )
    };
    let mut out = Vec::new();
    // Horizontal edges: between block rows r-1 and r.
    for r in 0..=br {
        let mut start: Option<usize> = None;
        for c in 0..=bc {
            let edge = c < bc && at(r as isize - 1, c as isize) != at(r as isize, c as isize);
            match (edge, start) {
                (true, None) => start = Some(c),
                (false, Some(a)) => {
                    out.extend([corner(r, a), corner(r, c)]);
                    start = None;
                }
                _ => {}
            }
        }
    }
    // Vertical edges: between block columns c-1 and c.
    for c in 0..=bc {
        let mut start: Option<usize> = None;
        for r in 0..=br {
            let edge = r < br && at(r as isize, c as isize - 1) != at(r as isize, c as isize);
            match (edge, start) {
                (true, None) => start = Some(r),
                (false, Some(a)) => {
                    out.extend([corner(a, c), corner(r, c)]);
                    start = None;
                }
                _ => {}
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shoreline_of_one_land_cell_is_its_four_sides() {
        // 3 x 3 cells of 2 m, land in the middle.
        let mut land = vec![false; 9];
        land[4] = true;
        let map = GridMap::from_cells(3, 3, 2.0, land).unwrap();
        let pts = shoreline(&map, 600);
        assert_eq!(pts.len(), 8, "four segments");
        let xs: Vec<f64> = pts.iter().map(|q| q.x).collect();
        let ys: Vec<f64> = pts.iter().map(|q| q.y).collect();
        assert!(xs.iter().all(|x| *x == 2.0 || *x == 4.0));
        assert!(ys.iter().all(|y| *y == 2.0 || *y == 4.0));
    }

    #[test]
    fn a_ship_whose_filter_acts_has_a_ring_in_its_colour_and_a_trailing_one_says_so() {
        use crate::board::ShipView;
        let ship = |ship, safety_engaged, trailing, status| ShipView {
            ship,
            x: 10.0 * f64::from(ship),
            y: 5.0,
            vx: 0.0,
            vy: 0.0,
            mode: "normal",
            leader_hops: 1,
            status,
            safety_engaged,
            trailing,
        };
        let f = Frame {
            step: 3,
            t: 0.15,
            ships: vec![
                ship(1, true, false, Status::Alive),
                ship(2, false, true, Status::Alive),
                ship(3, false, false, Status::Alive),
                // A dead ship's last flags are not drawn.
                ship(4, true, true, Status::Dead),
            ],
            links: Vec::new(),
            link_msgs_per_s: 0.0,
            lost: 0,
            ended: None,
        };
        let update = frame(&f, 150_000_000, 5, 4.0);
        let ships = &update.entities[0];
        assert_eq!(ships.lines.len(), 1, "one ring");
        let (ring, sphere) = (&ships.lines[0], &ships.spheres[0]);
        assert_eq!(ring.kind, 1, "a line loop");
        let rgb = |c: &Color| (c.r, c.g, c.b);
        assert_eq!(rgb(&ring.color), rgb(&sphere.color));
        assert_eq!(ring.points.len(), RING_SEGMENTS);
        for q in &ring.points {
            assert!(((q.x - 10.0).hypot(q.y - 5.0) - 4.0).abs() < 1e-9, "{q:?}");
        }
        let texts: Vec<&str> = ships.texts.iter().map(|t| t.text.as_str()).collect();
        assert_eq!(texts, ["1", "2 (trailing)", "3", "4 (dead)"]);
    }

    #[test]
    fn scene_json_names_every_field_of_the_schema() {
        let e = SceneEntity::new("x", Time::from_ns(1_500_000_000));
        let v = serde_json::to_value(&e).unwrap();
        for key in [
            "timestamp",
            "frame_id",
            "id",
            "lifetime",
            "frame_locked",
            "metadata",
            "arrows",
            "cubes",
            "spheres",
            "cylinders",
            "lines",
            "triangles",
            "texts",
            "models",
        ] {
            assert!(v.get(key).is_some(), "{key}");
        }
        assert_eq!(v["timestamp"]["sec"], 1);
        assert_eq!(v["timestamp"]["nsec"], 500_000_000);
    }
}
