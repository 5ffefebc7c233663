//! Potential fields of the thesis (appendix E-2): attractive, repulsive, their gradients,
//! and sampling at any world position.
//!
//! - attractive: `U_att(q) = k_att * |q - goal|^2` (E-2 folds the 1/2 of eq. 3.1 into k_att),
//!   force `-grad U_att = -2 k_att (q - goal)`, analytic.
//! - repulsive: `U_rep(q) = k_rep * (1/(d/s + 1) - 1/d0)^2` where `d` is the distance to
//!   land in metres, zero once `d/s + 1 > d0`, i.e. beyond the influence distance
//!   `s * (d0 - 1)`. The `+1` keeps it finite on land (eq. 3.6 in E-2's regularised form).
//!   Its gradient is taken by central differences on the grid (MATLAB `gradient`) and
//!   sampled bilinearly.

use std::sync::{Arc, OnceLock};

use crate::geometry::edt;
use crate::geometry::map::{bilinear_cached, Corners, GridMap, Lattice, Vec2};
use crate::geometry::tiled::{Block, Cell, Tiled, TILE};

/// Potential-field parameters; `Default` gives the thesis values (appendix E-2).
///
/// Deserialised straight from its scenario section (`#[serde(default)]`: a missing key
/// takes the value of `Default`); `scenario` validates it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PotentialParams {
    /// Attractive gain k_att (E-2: `nu1 = 0.20 * 0.008`).
    pub k_att: f64,
    /// Repulsive gain k_rep (E-2: `nu = 350`).
    pub k_rep: f64,
    /// Distance scale s in metres (E-2: `d2 = d/50 + 1`).
    pub scale: f64,
    /// Influence parameter d0 (E-2: 2), dimensionless: influence distance is `s * (d0 - 1)`.
    pub d0: f64,
}

impl Default for PotentialParams {
    fn default() -> Self {
        Self {
            k_att: 0.20 * 0.008,
            k_rep: 350.0,
            scale: 50.0,
            d0: 2.0,
        }
    }
}

impl PotentialParams {
    /// Distance from land, in metres, beyond which the repulsive potential is zero.
    pub fn influence_distance(&self) -> f64 {
        self.scale * (self.d0 - 1.0)
    }

    /// Repulsive potential at a distance `d` (metres) from land.
    pub fn repulsive(&self, d: f64) -> f64 {
        let d2 = d / self.scale + 1.0;
        // Also zero for d = +inf (no land) and NaN.
        if d2.is_nan() || d2 > self.d0 {
            return 0.0;
        }
        let v = 1.0 / d2 - 1.0 / self.d0;
        self.k_rep * v * v
    }

    /// Attractive potential at `q` towards `goal`.
    pub fn attractive(&self, q: Vec2, goal: Vec2) -> f64 {
        self.k_att * (q - goal).norm_squared()
    }

    /// Attractive force `-grad U_att` at `q`.
    pub fn attractive_force(&self, q: Vec2, goal: Vec2) -> Vec2 {
        -2.0 * self.k_att * (q - goal)
    }
}

/// Maps with more cells than this compute their distance transform window by window
/// (each window holding one group of tiles and a halo as wide as the band); smaller maps
/// in one piece. Both give the same values (tested).
const WHOLE_MAP_EDT_CELLS: usize = 1 << 22;

/// Side, in tiles, of the group of tiles one distance-transform window covers.
const WINDOW_TILES: usize = 8;

/// Side, in cells, of a chunk: the fields are stored, and computed on demand, a chunk at a
/// time.
const SPAN: usize = WINDOW_TILES * TILE;

/// Squared distance stored for a cell at least the band away from land.
const FAR: u32 = u32::MAX;

/// Fields precomputed for one map: distance to land and the repulsive force, stored in
/// tiles (`tiled`) that are uniform away from the shore, a chunk of `SPAN x SPAN` cells at
/// a time: all at once ([`Fields::new`]), or each the first time it is read
/// ([`Fields::lazy`], for a ship that feels only the water it sails through).
///
/// Only what a ship can feel is kept exactly: distances below `band` (twice the influence
/// distance plus two cells), bit for bit the exact transform's; at or beyond it the
/// distance reads as `band`. The repulsive potential is zero from the influence distance
/// on, so the potential and its force are those of the exact transform everywhere.
#[derive(Debug, Clone)]
pub struct Fields {
    pub params: PotentialParams,
    rows: usize,
    cols: usize,
    resolution: f64,
    band: f64,
    /// The largest squared distance (in cells) kept; larger ones are `FAR`.
    limit: f64,
    /// Chunks row-major, `across` to a row of chunks.
    across: usize,
    chunks: Vec<OnceLock<Chunk>>,
    /// The map the chunks not yet computed are computed from (lazy fields only).
    source: Option<Arc<GridMap>>,
    /// The grid's shape for sampling.
    lattice: Lattice,
}

/// One chunk's fields, in chunk coordinates.
#[derive(Debug, Clone)]
struct Chunk {
    /// Squared distance to land in cells, `FAR` from the band on.
    squared: Tiled<u32>,
    /// Repulsive potential `U_rep` per cell (its force is taken from it where sampled).
    repulsive: Tiled<f64>,
}

impl Fields {
    /// Distance transform of the map, then the repulsive potential, all computed now.
    pub fn new(map: &GridMap, params: PotentialParams) -> Self {
        let windowed = map.rows() * map.cols() > WHOLE_MAP_EDT_CELLS;
        Self::build(map, params, windowed.then_some(WINDOW_TILES))
    }

    /// The same fields, each chunk computed the first time a value of it is read (from a
    /// distance-transform window around it): a ship pays for the water it sails through,
    /// not for the map.
    pub fn lazy(map: Arc<GridMap>, params: PotentialParams) -> Self {
        let mut f = Self::empty(&map, params);
        f.source = Some(map);
        f
    }

    /// As `new`, with the distance transform in windows of `window` x `window` tiles
    /// (1, 2, 4 or 8) when given, in one piece otherwise.
    pub fn build(map: &GridMap, params: PotentialParams, window: Option<usize>) -> Self {
        let f = Self::empty(map, params);
        let (rows, cols) = (map.rows(), map.cols());
        let whole = match window {
            None => Some(edt::squared_edt(&map.land().to_bools(), rows, cols)),
            Some(_) => None,
        };
        let mut w = Window::default();
        for (i, cell) in f.chunks.iter().enumerate() {
            let chunk = match &whole {
                Some(sq) => f.chunk_from(i, |b, out| copy_block(sq, cols, b, out, |v| f.keep(v))),
                None => {
                    let group = window.unwrap_or(WINDOW_TILES).clamp(1, WINDOW_TILES);
                    let halo = f.halo();
                    f.chunk_from(i, |b, out| w.fill(map, group, halo, b, out, |v| f.keep(v)))
                }
            };
            let _ = cell.set(chunk);
        }
        f
    }

    /// No chunk computed yet.
    fn empty(map: &GridMap, params: PotentialParams) -> Self {
        let (rows, cols, res) = (map.rows(), map.cols(), map.resolution());
        let band = 2.0 * params.influence_distance().max(0.0) + 2.0 * res;
        // A squared distance is kept when its distance is inside the band. The transform's
        // squares are whole numbers (or infinite), and the test is monotonic in them, so
        // it is one comparison with the largest square that passes.
        let inside = |sq: f64| sq.sqrt() * res < band;
        let mut limit = ((band / res) * (band / res)).floor();
        while limit >= 0.0 && !inside(limit) {
            limit -= 1.0;
        }
        while inside(limit + 1.0) {
            limit += 1.0;
        }
        let (across, down) = (cols.div_ceil(SPAN), rows.div_ceil(SPAN));
        Self {
            params,
            rows,
            cols,
            resolution: res,
            band,
            limit,
            across,
            chunks: (0..across * down).map(|_| OnceLock::new()).collect(),
            source: None,
            lattice: Lattice::new(rows, cols, res),
        }
    }

    fn keep(&self, sq: f64) -> u32 {
        if sq <= self.limit {
            sq as u32
        } else {
            FAR
        }
    }

    /// Cells of halo a window needs around its group for every distance below the band.
    fn halo(&self) -> usize {
        (self.band / self.resolution).ceil() as usize + 1
    }

    /// Chunk `i` from `fill(block, out)`, which writes a block's squared distances (in map
    /// coordinates) as `Tiled::build` asks.
    fn chunk_from(&self, i: usize, mut fill: impl FnMut(Block, &mut [u32])) -> Chunk {
        let (r0, c0) = ((i / self.across) * SPAN, (i % self.across) * SPAN);
        let (rows, cols) = ((self.rows - r0).min(SPAN), (self.cols - c0).min(SPAN));
        let shifted = |b: Block| Block {
            r0: b.r0 + r0,
            r1: b.r1 + r0,
            c0: b.c0 + c0,
            c1: b.c1 + c0,
        };
        let squared = Tiled::build(rows, cols, WINDOW_TILES, |b, out| fill(shifted(b), out), 0);
        let (p, res, band) = (self.params, self.resolution, self.band);
        let repulsive = squared.map(0.0, |sq| p.repulsive(metres(sq, res, band)));
        Chunk { squared, repulsive }
    }

    /// The chunk holding cell (`row`, `col`), computed now if it was not yet.
    #[inline]
    fn chunk(&self, row: usize, col: usize) -> &Chunk {
        let i = (row / SPAN) * self.across + col / SPAN;
        let cell = &self.chunks[i];
        if let Some(c) = cell.get() {
            return c;
        }
        self.compute(i)
    }

    /// Chunk `i` of lazy fields, computed now (once, whichever thread asks first).
    #[cold]
    fn compute(&self, i: usize) -> &Chunk {
        self.chunks[i].get_or_init(|| {
            let map = (self.source.as_deref())
                .expect("fields built up front have every chunk; lazy ones keep their map");
            let mut w = Window::default();
            let halo = self.halo();
            self.chunk_from(i, |b, out| {
                w.fill(map, WINDOW_TILES, halo, b, out, |v| self.keep(v))
            })
        })
    }

    #[inline]
    fn squared_at(&self, row: usize, col: usize) -> u32 {
        self.chunk(row, col).squared.get(row % SPAN, col % SPAN)
    }

    #[inline]
    fn repulsive_at(&self, row: usize, col: usize) -> f64 {
        self.chunk(row, col).repulsive.get(row % SPAN, col % SPAN)
    }

    /// The chunks with a cell within `reach` metres of one of `points` (world metres),
    /// the one nearest `from` first: what a ship sailing near those points may read.
    pub fn chunks_near(&self, points: &[Vec2], reach: f64, from: Vec2) -> Vec<usize> {
        let res = self.resolution;
        let height = self.rows as f64 * res;
        // Chunk i's rectangle in world metres, and a point's distance to it.
        let rect = |i: usize| {
            let (r0, c0) = ((i / self.across) * SPAN, (i % self.across) * SPAN);
            let (r1, c1) = ((r0 + SPAN).min(self.rows), (c0 + SPAN).min(self.cols));
            (
                c0 as f64 * res,
                c1 as f64 * res,
                height - r1 as f64 * res,
                height - r0 as f64 * res,
            )
        };
        let distance = |i: usize, q: Vec2| {
            let (x0, x1, y0, y1) = rect(i);
            let dx = (x0 - q.x).max(q.x - x1).max(0.0);
            let dy = (y0 - q.y).max(q.y - y1).max(0.0);
            dx.hypot(dy)
        };
        let mut near: Vec<(f64, usize)> = (0..self.chunks.len())
            .filter(|&i| points.iter().any(|&q| distance(i, q) <= reach))
            .map(|i| (distance(i, from), i))
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        near.into_iter().map(|(_, i)| i).collect()
    }

    /// Compute chunk `i` now unless it is already (lazy fields; a prefetch: the values are
    /// the same whoever computes them first).
    pub fn ensure(&self, i: usize) {
        if self.chunks.get(i).is_some_and(|c| c.get().is_none()) {
            self.compute(i);
        }
    }

    /// How many chunks have been computed, of how many.
    pub fn chunks_computed(&self) -> (usize, usize) {
        let done = self.chunks.iter().filter(|c| c.get().is_some()).count();
        (done, self.chunks.len())
    }

    /// How many tiles of the squared distances are dense, of how many (computed chunks).
    pub fn dense_tiles(&self) -> (usize, usize) {
        (self.chunks.iter().filter_map(|c| c.get()))
            .map(|c| c.squared.dense_tiles())
            .fold((0, 0), |(d, n), (a, b)| (d + a, n + b))
    }

    /// `-grad U_rep` at cell (`row`, `col`), by central differences as MATLAB's
    /// `gradient` divided by the resolution, one-sided at the map's borders.
    pub fn force_at(&self, row: usize, col: usize) -> Vec2 {
        let (rows, cols, res) = (self.rows, self.cols, self.resolution);
        let rep = |r: usize, c: usize| self.repulsive_at(r, c);
        let (cl, ch) = (col.saturating_sub(1), (col + 1).min(cols - 1));
        let gx = if ch > cl {
            (rep(row, ch) - rep(row, cl)) / ((ch - cl) as f64 * res)
        } else {
            0.0
        };
        let (rl, rh) = (row.saturating_sub(1), (row + 1).min(rows - 1));
        // Row index grows downwards, y grows upwards.
        let gy = if rh > rl {
            (rep(rl, col) - rep(rh, col)) / ((rh - rl) as f64 * res)
        } else {
            0.0
        };
        Vec2::new(-gx, -gy)
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Metres per cell.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// Distances at or beyond this (metres) all read as this.
    pub fn band(&self) -> f64 {
        self.band
    }

    /// Distance in metres from cell (`row`, `col`) to the nearest land cell (0 on land),
    /// exact below `band`, `band` from there on.
    pub fn distance_at(&self, row: usize, col: usize) -> f64 {
        metres(self.squared_at(row, col), self.resolution, self.band)
    }

    /// Repulsive force vector at a world position (bilinear).
    pub fn repulsive_force(&self, q: Vec2) -> Vec2 {
        let (rows, cols, res) = (self.rows, self.cols, self.resolution);
        // Every cell the interpolation's differences read lies within two cells of q's;
        // where they share one uniform tile every difference, hence the force, is zero.
        let (fc, fr) = (q.x / res, rows as f64 - q.y / res);
        let (c, r) = (
            fc.clamp(0.0, (cols - 1) as f64),
            fr.clamp(0.0, (rows - 1) as f64),
        );
        let (c, r) = (c as usize, r as usize);
        let (r0, c0) = (r.saturating_sub(2), c.saturating_sub(2));
        let (r1, c1) = ((r + 2).min(rows - 1), (c + 2).min(cols - 1));
        if self
            .uniform_over(|c| &c.repulsive, (r0, r1), (c0, c1))
            .is_some()
        {
            return Vec2::zeros();
        }
        self.repulsive_force_near(q, &mut Corners::default())
    }

    /// [`Fields::repulsive_force`], keeping the corner forces of the last sample in
    /// `cache` for the next one. The same value, bit for bit: over a uniform tile the
    /// corner forces are all `-0.0`, and their weighted sum `+0.0` as the quick answer.
    pub fn repulsive_force_near(&self, q: Vec2, cache: &mut Corners<Vec2>) -> Vec2 {
        let uniform = |cells: [(usize, usize); 4]| {
            // The corners' differences read one cell around the four.
            let [(r0, c0), .., (r1, c1)] = cells;
            let (rows, cols) = (self.rows, self.cols);
            let (ra, rb) = (r0.saturating_sub(1), (r1 + 1).min(rows - 1));
            let (ca, cb) = (c0.saturating_sub(1), (c1 + 1).min(cols - 1));
            // A uniform (finite) potential has differences +0.0, so forces -0.0.
            (self.uniform_over(|c| &c.repulsive, (ra, rb), (ca, cb)))
                .filter(|v| v.is_finite())
                .map(|_| Vec2::new(-0.0, -0.0))
        };
        bilinear_cached(&self.lattice, q, cache, uniform, |r, c| self.force_at(r, c))
    }

    /// The one value of every cell of rows `r0..=r1`, columns `c0..=c1` of a chunk's
    /// grid, when they lie in one uniform tile.
    fn uniform_over<T: Cell>(
        &self,
        grid: fn(&Chunk) -> &Tiled<T>,
        (r0, r1): (usize, usize),
        (c0, c1): (usize, usize),
    ) -> Option<T> {
        // A tile never crosses a chunk's edge: a block across one is no one tile.
        if r0 / SPAN != r1 / SPAN || c0 / SPAN != c1 / SPAN {
            return None;
        }
        let (rr, cc) = ((r0 / SPAN) * SPAN, (c0 / SPAN) * SPAN);
        grid(self.chunk(r0, c0)).uniform_over(r0 - rr, r1 - rr, c0 - cc, c1 - cc)
    }

    /// Total force (attractive + repulsive) at a world position.
    pub fn total_force(&self, q: Vec2, goal: Vec2) -> Vec2 {
        self.params.attractive_force(q, goal) + self.repulsive_force(q)
    }

    /// Distance to land at a world position (bilinear between cell centres), exact where
    /// the four cells around it are nearer than `band`.
    pub fn clearance(&self, q: Vec2) -> f64 {
        self.clearance_near(q, &mut Corners::default())
    }

    /// [`Fields::clearance`], keeping the corner distances of the last sample in `cache`
    /// for the next one (the same value, bit for bit).
    pub fn clearance_near(&self, q: Vec2, cache: &mut Corners<f64>) -> f64 {
        let uniform = |[(r0, c0), .., (r1, c1)]: [(usize, usize); 4]| {
            (self.uniform_over(|c| &c.squared, (r0, r1), (c0, c1)))
                .map(|sq| metres(sq, self.resolution, self.band))
        };
        bilinear_cached(&self.lattice, q, cache, uniform, |r, c| {
            self.distance_at(r, c)
        })
    }

    /// Total potential (attractive + repulsive) of cell (`row`, `col`) towards `goal`.
    pub fn potential_at(&self, map: &GridMap, goal: Vec2, row: usize, col: usize) -> f64 {
        self.repulsive_at(row, col) + self.params.attractive(map.centre(row, col), goal)
    }

    /// Bytes the fields hold on the heap (the chunks computed).
    pub fn heap_bytes(&self) -> usize {
        (self.chunks.iter().filter_map(|c| c.get()))
            .map(|c| c.squared.heap_bytes() + c.repulsive.heap_bytes())
            .sum::<usize>()
            + self.chunks.len() * std::mem::size_of::<OnceLock<Chunk>>()
    }
}

/// A stored squared distance in cells as metres: `band` for `FAR`.
fn metres(squared: u32, res: f64, band: f64) -> f64 {
    match squared {
        FAR => band,
        sq => (sq as f64).sqrt() * res,
    }
}

/// Copy `b` out of a whole-map row-major grid, converted by `keep`.
fn copy_block(sq: &[f64], cols: usize, b: Block, out: &mut [u32], keep: impl Fn(f64) -> u32) {
    let w = b.c1 - b.c0;
    for r in b.r0..b.r1 {
        for (o, v) in out[(r - b.r0) * w..][..w]
            .iter_mut()
            .zip(&sq[r * cols + b.c0..])
        {
            *o = keep(*v);
        }
    }
}

/// The distance transform of one group of tiles and a halo around it: exact for every
/// cell of the group nearer to land than the halo, since such land lies inside it.
#[derive(Default)]
struct Window {
    /// The window's first row and column, its width, and its squared distances.
    origin: Option<(usize, usize)>,
    r0: usize,
    c0: usize,
    width: usize,
    squared: Vec<f64>,
    /// The one value of every cell when the window is all water or all land.
    uniform: Option<f64>,
}

impl Window {
    fn fill(
        &mut self,
        map: &GridMap,
        group: usize,
        halo: usize,
        b: Block,
        out: &mut [u32],
        keep: impl Fn(f64) -> u32,
    ) {
        let span = group * TILE;
        let key = (b.r0 / span, b.c0 / span);
        if self.origin != Some(key) {
            self.compute(map, key, span, halo);
        }
        if let Some(v) = self.uniform {
            out.fill(keep(v));
            return;
        }
        let w = b.c1 - b.c0;
        for r in b.r0..b.r1 {
            let from = (r - self.r0) * self.width + (b.c0 - self.c0);
            for (o, v) in out[(r - b.r0) * w..][..w]
                .iter_mut()
                .zip(&self.squared[from..])
            {
                *o = keep(*v);
            }
        }
    }

    fn compute(&mut self, map: &GridMap, key: (usize, usize), span: usize, halo: usize) {
        let (rows, cols) = (map.rows(), map.cols());
        let (gr0, gc0) = (key.0 * span, key.1 * span);
        let (r0, c0) = (gr0.saturating_sub(halo), gc0.saturating_sub(halo));
        let (r1, c1) = ((gr0 + span + halo).min(rows), (gc0 + span + halo).min(cols));
        let width = c1 - c0;
        let land = map.land();
        (self.origin, self.r0, self.c0, self.width) = (Some(key), r0, c0, width);
        let count: usize = (r0..r1)
            .map(|r| land.count_range(r * cols + c0, r * cols + c1))
            .sum();
        // A window of open water or of land only needs no transform: what it would give
        // is no land in reach (infinite) or zero everywhere.
        self.uniform = match count {
            0 => Some(f64::INFINITY),
            n if n == (r1 - r0) * width => Some(0.0),
            _ => None,
        };
        if self.uniform.is_some() {
            return;
        }
        let mut window = Vec::with_capacity((r1 - r0) * width);
        for r in r0..r1 {
            land.extend_into(r * cols + c0, r * cols + c1, &mut window);
        }
        self.squared = edt::squared_edt(&window, r1 - r0, width);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::map::{Grid, Obstacle};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn thesis_defaults_give_a_fifty_metre_influence_and_finite_value_on_land() {
        let p = PotentialParams::default();
        assert!((p.influence_distance() - 50.0).abs() < 1e-12);
        assert!((p.repulsive(0.0) - 350.0 * 0.25).abs() < 1e-12);
        assert_eq!(p.repulsive(50.0), 0.0);
        assert_eq!(p.repulsive(60.0), 0.0);
        assert_eq!(p.repulsive(f64::INFINITY), 0.0);
        assert!(p.repulsive(10.0) > p.repulsive(20.0));
    }

    #[test]
    fn repulsive_force_points_away_from_land_and_vanishes_far_away() {
        // Land in the bottom 20 m of a 100 m x 200 m map.
        let map = GridMap::from_obstacles(
            100.0,
            200.0,
            1.0,
            &[Obstacle::Rect {
                min: Vec2::new(0.0, 0.0),
                max: Vec2::new(100.0, 20.0),
            }],
        )
        .unwrap();
        let f = Fields::new(&map, PotentialParams::default());
        let near = f.repulsive_force(Vec2::new(50.0, 30.0));
        assert!(near.y > 0.0 && near.x.abs() < 1e-9, "{near:?}");
        let far = f.repulsive_force(Vec2::new(50.0, 150.0));
        assert_eq!(far, Vec2::zeros());
        // Analytic check of the magnitude at d = 10 m: dU/dd = -2 k (1/d2 - 1/d0) / d2^2 / s.
        let q = Vec2::new(50.0, 30.5); // cell centre 10 m above the land edge's centre
        let d = f.clearance(q);
        let p = f.params;
        let d2 = d / p.scale + 1.0;
        let expected = 2.0 * p.k_rep * (1.0 / d2 - 1.0 / p.d0) / (d2 * d2) / p.scale;
        let got = f.repulsive_force(q).y;
        assert!(
            (got - expected).abs() / expected < 0.01,
            "{got} vs {expected}"
        );
    }

    /// A random coast: discs and rectangles of land, some touching the borders.
    /// Windows of open water or solid land skip the transform; their cells must read as
    /// the whole-map transform's.
    #[test]
    fn windows_of_only_water_or_only_land_give_the_whole_map_values() {
        let (rows, cols) = (450, 420);
        let land: Vec<bool> = (0..rows * cols)
            .map(|i| {
                let (r, c) = (i / cols, i % cols);
                r < 190 || (300..310).contains(&r) && (200..215).contains(&c)
            })
            .collect();
        let map = GridMap::from_cells(rows, cols, 1.0, land).unwrap();
        let p = PotentialParams::default();
        let whole = Fields::build(&map, p, None);
        let windowed = Fields::build(&map, p, Some(1));
        for r in 0..rows {
            for c in 0..cols {
                let (a, b) = (whole.distance_at(r, c), windowed.distance_at(r, c));
                assert_eq!(a.to_bits(), b.to_bits(), "({r}, {c})");
                assert_eq!(whole.force_at(r, c), windowed.force_at(r, c), "({r}, {c})");
            }
        }
        assert!(whole.distance_at(0, 0) == 0.0 && whole.distance_at(449, 0) == whole.band());
    }

    /// A ship's cached samples, along a walk that crosses open water, the shore and land,
    /// read what plain bilinear sampling of every cell reads, bit for bit (whether
    /// answered by a uniform tile, by corners kept from the last cells, or read afresh),
    /// at resolutions that divide exactly (1, 0.5 m) and that do not (0.3 m).
    #[test]
    fn cached_samples_along_a_walk_equal_fresh_samples() {
        use crate::geometry::map::bilinear;
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for res in [1.0, 0.5, 0.3] {
            let map = random_map(&mut rng, 230, 250, res);
            let f = Fields::new(&map, PotentialParams::default());
            let (rows, cols) = (f.rows(), f.cols());
            let (mut force, mut clear) = (Corners::default(), Corners::default());
            let mut q = Vec2::new(-3.0, 120.0) * res;
            for i in 0..20_000 {
                let step = Vec2::new(rng.gen_range(-0.2..0.45), rng.gen_range(-0.3..0.3));
                q += if i % 997 == 0 { step * 40.0 } else { step } * res;
                // Back in from beyond the right border, and bounced off the others.
                if q.x > 255.0 * res {
                    q.x = -3.0 * res;
                }
                q.y = q.y.clamp(-4.0 * res, 234.0 * res);
                let a = bilinear(rows, cols, res, q, |r, c| f.force_at(r, c));
                for b in [f.repulsive_force_near(q, &mut force), f.repulsive_force(q)] {
                    assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "{q:?}");
                }
                let a = bilinear(rows, cols, res, q, |r, c| f.distance_at(r, c));
                for b in [f.clearance_near(q, &mut clear), f.clearance(q)] {
                    assert_eq!(a.to_bits(), b.to_bits(), "{q:?}");
                }
            }
        }
    }

    fn random_map(rng: &mut ChaCha8Rng, rows: usize, cols: usize, res: f64) -> GridMap {
        let mut land = vec![false; rows * cols];
        for _ in 0..rng.gen_range(0..12) {
            let (r0, c0) = (rng.gen_range(0..rows), rng.gen_range(0..cols));
            let (h, w) = (
                rng.gen_range(1..rows / 3 + 2),
                rng.gen_range(1..cols / 3 + 2),
            );
            let disc = rng.gen_bool(0.5);
            for r in r0..(r0 + h).min(rows) {
                for c in c0..(c0 + w).min(cols) {
                    let (dr, dc) = (r as f64 - r0 as f64, c as f64 - c0 as f64);
                    if !disc || dr * dr + dc * dc <= (h.min(w) * h.min(w)) as f64 {
                        land[r * cols + c] = true;
                    }
                }
            }
        }
        GridMap::from_cells(rows, cols, res, land).unwrap()
    }

    /// Today's reference, the whole-grid computation: the exact transform, the potential
    /// of every cell and MATLAB's `gradient` of it.
    fn exact(map: &GridMap, p: PotentialParams) -> (Grid, Grid, Grid) {
        let (rows, cols, res) = (map.rows(), map.cols(), map.resolution());
        let d = edt::distance_transform(&map.land().to_bools(), rows, cols, res);
        let rep = Grid {
            rows,
            cols,
            resolution: res,
            data: d.iter().map(|&d| p.repulsive(d)).collect(),
        };
        let (gx, gy) = rep.gradient();
        let neg = |g: Grid| Grid {
            data: g.data.iter().map(|v| -v).collect(),
            ..g
        };
        let d = Grid {
            data: d,
            ..rep.clone()
        };
        (d, neg(gx), neg(gy))
    }

    #[test]
    fn tiled_fields_equal_the_exact_transform_below_the_band_and_its_force_everywhere() {
        let mut rng = ChaCha8Rng::seed_from_u64(0xba4d);
        for trial in 0..24 {
            let (rows, cols) = (rng.gen_range(1..260), rng.gen_range(1..260));
            let res = [0.5, 1.0, 2.5][trial % 3];
            let p = PotentialParams {
                scale: [5.0, 20.0, 50.0][(trial / 3) % 3] * res,
                ..PotentialParams::default()
            };
            let map = random_map(&mut rng, rows, cols, res);
            let (d, fx, fy) = exact(&map, p);
            for window in [None, Some(1), Some(2)] {
                let f = Fields::build(&map, p, window);
                let band = f.band();
                assert!(band > p.influence_distance());
                for r in 0..rows {
                    for c in 0..cols {
                        let (want, got) = (d.at(r, c), f.distance_at(r, c));
                        let at = format!("trial {trial} {rows}x{cols} {window:?} ({r}, {c})");
                        if want < band {
                            assert_eq!(got.to_bits(), want.to_bits(), "{at}: distance");
                        } else {
                            assert_eq!(got, band, "{at}: {want} beyond the band");
                        }
                        let force = f.force_at(r, c);
                        assert_eq!(force.x.to_bits(), fx.at(r, c).to_bits(), "{at}");
                        assert_eq!(force.y.to_bits(), fy.at(r, c).to_bits(), "{at}");
                    }
                }
                let (w, h) = map.size();
                // Inside, beyond every border, on the borders, and NaN.
                let mut points: Vec<Vec2> = (0..200)
                    .map(|_| {
                        Vec2::new(
                            rng.gen_range(-20.0..w + 20.0),
                            rng.gen_range(-20.0..h + 20.0),
                        )
                    })
                    .collect();
                points.extend([
                    Vec2::new(0.0, 0.0),
                    Vec2::new(w, h),
                    Vec2::new(w, 0.0),
                    Vec2::new(0.0, h),
                    Vec2::new(f64::NAN, h / 2.0),
                ]);
                for q in points {
                    let (want, got) = (Vec2::new(fx.sample(q), fy.sample(q)), f.repulsive_force(q));
                    let bits = |v: Vec2| (v.x.to_bits(), v.y.to_bits());
                    assert_eq!(
                        bits(got),
                        bits(want),
                        "trial {trial} at {q:?}: {got:?} {want:?}"
                    );
                }
            }
        }
    }

    /// Lazy fields over a map of several chunks: each chunk is computed only once read,
    /// and every value is the one computed up front.
    #[test]
    fn lazy_fields_compute_only_the_chunks_read_and_equal_the_fields_built_up_front() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x1a27);
        let map = Arc::new(random_map(&mut rng, 1100, 1300, 1.0));
        let p = PotentialParams::default();
        let lazy = Fields::lazy(map.clone(), p);
        assert_eq!(lazy.chunks_computed(), (0, 9));
        // A ship in the middle of the top-left chunk reads that chunk only.
        let q = Vec2::new(250.0, 1100.0 - 250.0);
        let f = Fields::build(&map, p, None);
        assert_eq!(lazy.repulsive_force(q), f.repulsive_force(q));
        assert_eq!(lazy.clearance(q), f.clearance(q));
        assert_eq!(lazy.chunks_computed(), (1, 9));
        let bits = |v: Vec2| (v.x.to_bits(), v.y.to_bits());
        let mut felt = 0;
        for r in (0..map.rows()).step_by(3) {
            for c in 0..map.cols() {
                felt += usize::from(f.force_at(r, c) != Vec2::zeros());
                let at = format!("({r}, {c})");
                assert_eq!(
                    lazy.distance_at(r, c).to_bits(),
                    f.distance_at(r, c).to_bits(),
                    "{at}"
                );
                assert_eq!(bits(lazy.force_at(r, c)), bits(f.force_at(r, c)), "{at}");
            }
        }
        assert_eq!(lazy.chunks_computed(), (9, 9));
        // The map has a shore to feel, in several chunks.
        assert!(felt > 10_000, "{felt}");
        for _ in 0..2000 {
            let q = Vec2::new(rng.gen_range(-5.0..1305.0), rng.gen_range(-5.0..1105.0));
            assert_eq!(
                bits(lazy.repulsive_force(q)),
                bits(f.repulsive_force(q)),
                "{q:?}"
            );
        }
        assert_eq!(lazy.heap_bytes(), f.heap_bytes());
    }

    #[test]
    fn the_chunks_near_a_path_come_nearest_the_start_first() {
        // 1300 x 1100 m at 1 m: chunks of 512 m, three across and three down.
        let map = GridMap::from_cells(1100, 1300, 1.0, vec![false; 1100 * 1300]).unwrap();
        let f = Fields::lazy(Arc::new(map), PotentialParams::default());
        // y grows upwards: the top row of chunks is y from 588 to 1100.
        let top_left = Vec2::new(10.0, 1090.0);
        assert_eq!(f.chunks_near(&[top_left], 5.0, top_left), vec![0]);
        // Along the top edge, from the east: the east chunk first.
        let east = Vec2::new(1290.0, 1090.0);
        assert_eq!(f.chunks_near(&[top_left, east], 5.0, east), vec![2, 0]);
        // A reach across a chunk's edge takes its neighbour.
        let edge = Vec2::new(500.0, 1090.0);
        assert_eq!(f.chunks_near(&[edge], 20.0, edge), vec![0, 1]);
        assert_eq!(f.chunks_computed().0, 0, "finding chunks computes none");
        f.ensure(4);
        f.ensure(99);
        assert_eq!(f.chunks_computed(), (1, 9));
    }

    #[test]
    fn open_water_and_inland_cost_no_cells_only_the_shore_does() {
        // 1280 x 640 m at 1 m: land on the left quarter, open water elsewhere.
        let map = GridMap::from_obstacles(
            1280.0,
            640.0,
            1.0,
            &[Obstacle::Rect {
                min: Vec2::new(0.0, 0.0),
                max: Vec2::new(320.0, 640.0),
            }],
        )
        .unwrap();
        let f = Fields::new(&map, PotentialParams::default());
        // The shore's band (102 m for the distance, 51 m for the force) touches at most
        // three of the 20 columns of tiles.
        let (dense, all) = f.dense_tiles();
        assert_eq!(all, 200);
        assert!(dense <= 30, "{dense} dense distance tiles");
        let full = 3 * 8 * map.rows() * map.cols();
        assert!(
            f.heap_bytes() * 4 < full,
            "{} of {full} bytes",
            f.heap_bytes()
        );
        assert_eq!(f.clearance(Vec2::new(1200.0, 300.0)), f.band());
        assert_eq!(f.repulsive_force(Vec2::new(1200.0, 300.0)), Vec2::zeros());
    }

    #[test]
    fn attractive_force_pulls_towards_the_goal() {
        let p = PotentialParams::default();
        let f = p.attractive_force(Vec2::new(0.0, 0.0), Vec2::new(10.0, 0.0));
        assert!((f.x - 2.0 * p.k_att * 10.0).abs() < 1e-12 && f.y == 0.0);
    }
}
