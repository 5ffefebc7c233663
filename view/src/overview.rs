//! What a view needs before the first frame: the map (size, resolution, land as a PNG),
//! the ships and their roles, the shapes, the formation links and the planned path. The
//! live page gets it from `/api/scenario` and `/api/map.png`; `telemetry.mcap` carries
//! both as attachments, so that a replay needs nothing else.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use shared::control::graph::ShipId;
use shared::geometry::map::GridMap;
use shared::run::scenario::Scenario;
use shared::run::world::World;

use crate::plots::thin;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Overview {
    pub name: String,
    pub dt: f64,
    pub map: MapInfo,
    pub leader: ShipId,
    pub ships: Vec<ShipInfo>,
    /// Name of the normal shape (S1) and of the safe one (S2).
    pub normal: String,
    pub safe: String,
    /// Deviation of each follower from the leader, per shape name, indexed like `ships`
    /// (none for the leader).
    pub shapes: BTreeMap<String, Vec<Option<[f64; 2]>>>,
    /// The directed formation links with their weights (the adjacency matrix).
    pub adjacency: Vec<AdjacencyLink>,
    /// The leader's planned path, at most 2000 points.
    pub path: Vec<[f64; 2]>,
    pub goal: [f64; 2],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapInfo {
    pub width_m: f64,
    pub height_m: f64,
    pub cols: usize,
    pub rows: usize,
    /// Metres per cell.
    pub resolution: f64,
    /// Where the land is drawn: `/api/map.png` (north up, covering the whole map).
    pub png: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShipInfo {
    pub ship: ShipId,
    pub role: String,
    pub start: [f64; 2],
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdjacencyLink {
    pub from: ShipId,
    pub to: ShipId,
    pub weight: f64,
}

impl Overview {
    pub fn new(s: &Scenario, world: &World) -> Self {
        let map = &world.map;
        let (width_m, height_m) = map.size();
        let leader = s.leader_id();
        let mut ships: Vec<ShipInfo> = (s.followers.iter().enumerate())
            .map(|(i, f)| ShipInfo {
                ship: i as ShipId + 1,
                role: "follower".into(),
                start: [f.start.x, f.start.y],
            })
            .collect();
        ships.push(ShipInfo {
            ship: leader,
            role: "leader".into(),
            start: [s.leader.start.x, s.leader.start.y],
        });
        let shapes = (s.formation.shapes.iter())
            .map(|name| {
                let mut devs: Vec<Option<[f64; 2]>> = (s.followers.iter())
                    .map(|f| f.shapes.get(name).map(|d| [d.x, d.y]))
                    .collect();
                devs.push(None);
                (name.clone(), devs)
            })
            .collect();
        let g = &s.formation.graph;
        let adjacency = (1..=s.ships() as ShipId)
            .flat_map(|to| {
                g.in_links(to)
                    .iter()
                    .map(move |&(from, weight)| AdjacencyLink { from, to, weight })
            })
            .collect();
        let path = thin(&world.path.timed.samples, 2000)
            .iter()
            .map(|p| [p.x, p.y])
            .collect();
        Self {
            name: s.name.clone(),
            dt: s.dt,
            map: MapInfo {
                width_m,
                height_m,
                cols: map.cols(),
                rows: map.rows(),
                resolution: map.resolution(),
                png: "/api/map.png".into(),
            },
            leader,
            ships,
            normal: s.formation.normal.clone(),
            safe: s.formation.safe.clone(),
            shapes,
            adjacency,
            path,
            goal: [s.leader.goal.x, s.leader.goal.y],
        }
    }
}

/// The largest side of the map picture, in pixels (a harbour map is shown downsampled).
const MAX_SIDE: usize = 2048;

/// The map as the views draw it: land and water in colour, north up, one pixel per cell
/// (or per block of cells on large maps, land where most of the block is).
pub fn map_png(map: &GridMap) -> Vec<u8> {
    let (rows, cols) = (map.rows(), map.cols());
    let block = rows.max(cols).div_ceil(MAX_SIDE).max(1);
    let (h, w) = (rows.div_ceil(block), cols.div_ceil(block));
    let land = map.land();
    let mut img = image::RgbaImage::new(w as u32, h as u32);
    for (bx, by, px) in img.enumerate_pixels_mut() {
        let (r0, c0) = (by as usize * block, bx as usize * block);
        let (mut n, mut l) = (0usize, 0usize);
        for r in r0..(r0 + block).min(rows) {
            for c in c0..(c0 + block).min(cols) {
                n += 1;
                l += land[r * cols + c] as usize;
            }
        }
        *px = if 2 * l > n {
            image::Rgba([205, 190, 160, 255])
        } else {
            image::Rgba([232, 242, 250, 255])
        };
    }
    let mut out = std::io::Cursor::new(Vec::new());
    // Encoding an in-memory RGBA image cannot fail.
    let _ = img.write_to(&mut out, image::ImageFormat::Png);
    out.into_inner()
}
