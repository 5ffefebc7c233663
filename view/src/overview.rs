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
    /// On a map from a chart: lon/lat of a world point, to the page's cursor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geo: Option<GeoAffine>,
}

/// lon/lat as affine functions of world metres, one per tile of a grid over the map
/// (tiles of at most [`GEO_TILE_M`]): in tile `(i, j)` (column, row from the south-west),
/// `lon = f[0] + f[1] x + f[2] y` and `lat = f[3] + f[4] x + f[5] y` with `f =
/// fits[j * tiles[0] + i]`. Each is the least-squares fit of the chart's projection on a
/// 9 × 9 grid over its tile, so that the page needs no projection of its own;
/// `max_error_m` is the farthest any is from the projection on a 17 × 17 grid over its
/// tile (m on the ground). One affine over a whole 20 km map would be 33 m off.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeoAffine {
    pub tiles: [usize; 2],
    pub tile_m: [f64; 2],
    pub fits: Vec<[f64; 6]>,
    pub max_error_m: f64,
}

/// The largest tile side (m) of [`GeoAffine`].
pub const GEO_TILE_M: f64 = 1000.0;

/// The least-squares affine fit of lon/lat over `[x0, x0 + w] x [y0, y0 + h]`, and its
/// largest error (m).
fn fit_tile(
    g: &shared::geometry::chart::Georef,
    (x0, y0, w, h): (f64, f64, f64, f64),
) -> Option<([f64; 6], f64)> {
    use shared::geometry::map::Vec2;
    let grid = |n: usize| {
        (0..n).flat_map(move |i| {
            (0..n).map(move |j| {
                let f = |k: usize| k as f64 / (n - 1) as f64;
                (x0 + w * f(i), y0 + h * f(j))
            })
        })
    };
    // x, y, lon, lat.
    type Sample = (f64, f64, f64, f64);
    let pts: Vec<Sample> = grid(9)
        .map(|(x, y)| {
            let (lon, lat) = g.to_lonlat(Vec2::new(x, y)).ok()?;
            Some((x, y, lon, lat))
        })
        .collect::<Option<_>>()?;
    // On a full product grid x and y are uncorrelated: each slope is its own regression,
    // and the intercept follows from the means.
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let coef = |v: fn(&Sample) -> f64| {
        let mv = pts.iter().map(v).sum::<f64>() / n;
        let slope = |d: &dyn Fn(&Sample) -> f64| {
            let den: f64 = pts.iter().map(|p| d(p) * d(p)).sum();
            pts.iter().map(|p| d(p) * (v(p) - mv)).sum::<f64>() / den
        };
        let (a, b) = (slope(&|p| p.0 - mx), slope(&|p| p.1 - my));
        [mv - a * mx - b * my, a, b]
    };
    let (lon, lat) = (coef(|p| p.2), coef(|p| p.3));
    let mut worst: f64 = 0.0;
    for (x, y) in grid(17) {
        let (lo, la) = g.to_lonlat(Vec2::new(x, y)).ok()?;
        let fl = lon[0] + lon[1] * x + lon[2] * y;
        let fa = lat[0] + lat[1] * x + lat[2] * y;
        let m = 111_320.0;
        worst = worst.max(((fl - lo) * m * la.to_radians().cos()).hypot((fa - la) * m));
    }
    Some(([lon[0], lon[1], lon[2], lat[0], lat[1], lat[2]], worst))
}

impl GeoAffine {
    /// The fits over a `width` x `height` m map projected by `g`.
    pub fn fit(g: &shared::geometry::chart::Georef, width: f64, height: f64) -> Option<Self> {
        let count = |len: f64| ((len / GEO_TILE_M).ceil() as usize).clamp(1, 64);
        let tiles = [count(width), count(height)];
        let tile_m = [width / tiles[0] as f64, height / tiles[1] as f64];
        let mut fits = Vec::with_capacity(tiles[0] * tiles[1]);
        let mut max_error_m: f64 = 0.0;
        for j in 0..tiles[1] {
            for i in 0..tiles[0] {
                let (f, e) = fit_tile(
                    g,
                    (
                        i as f64 * tile_m[0],
                        j as f64 * tile_m[1],
                        tile_m[0],
                        tile_m[1],
                    ),
                )?;
                fits.push(f);
                max_error_m = max_error_m.max(e);
            }
        }
        Some(Self {
            tiles,
            tile_m,
            fits,
            max_error_m,
        })
    }

    /// (lon, lat) of world metres `(x, y)` by the fit of their tile.
    pub fn lon_lat(&self, x: f64, y: f64) -> (f64, f64) {
        let at = |v: f64, len: f64, n: usize| ((v / len).floor().max(0.0) as usize).min(n - 1);
        let (i, j) = (
            at(x, self.tile_m[0], self.tiles[0]),
            at(y, self.tile_m[1], self.tiles[1]),
        );
        let f = &self.fits[j * self.tiles[0] + i];
        (f[0] + f[1] * x + f[2] * y, f[3] + f[4] * x + f[5] * y)
    }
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
                geo: s
                    .map
                    .georef()
                    .and_then(|g| GeoAffine::fit(&g, width_m, height_m)),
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

#[cfg(test)]
mod geo_tests {
    use super::GeoAffine;
    use shared::geometry::chart::{Bbox, Georef};
    use shared::geometry::map::Vec2;

    /// The page's lon/lat fits against the projection they stand for, on the chart
    /// fixture's 1.5 km box and on a 20 km one: within the stated error everywhere, and
    /// that error small against a ship.
    #[test]
    fn the_pages_affine_lon_lat_is_within_its_stated_error_of_the_projection() {
        for b in [[10.30, 63.43, 10.33, 63.44], [10.30, 63.38, 10.70, 63.56]] {
            let g = Georef::new(Bbox::new(b).unwrap()).unwrap();
            let (w, h) = g.size();
            let fit = GeoAffine::fit(&g, w, h).unwrap();
            let mut worst: f64 = 0.0;
            for i in 0..=157 {
                for j in 0..=143 {
                    let p = Vec2::new(w * i as f64 / 157.0, h * j as f64 / 143.0);
                    let (lon, lat) = fit.lon_lat(p.x, p.y);
                    // On the ground, from the projection's own lon/lat of the point.
                    let (lo, la) = g.to_lonlat(p).unwrap();
                    let m = 111_320.0;
                    let d = ((lon - lo) * m * la.to_radians().cos()).hypot((lat - la) * m);
                    worst = worst.max(d);
                }
            }
            eprintln!(
                "{b:?}: {:?} tiles, stated {:.4} m, measured {worst:.4} m",
                fit.tiles, fit.max_error_m
            );
            assert!(
                worst <= fit.max_error_m * 1.2 + 1e-3,
                "{worst} > {}",
                fit.max_error_m
            );
            assert!(fit.max_error_m < 0.2, "{}", fit.max_error_m);
        }
    }
}
