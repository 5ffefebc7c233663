//! Grid map of water and land, world/cell transforms, and rasterisation of vector obstacles.
//!
//! Conventions (the whole project uses them):
//! - World frame: metres, x to the right, y up, origin at the bottom-left corner of the map.
//! - Cells are stored row-major in *image order*: row 0 is the top row of the image
//!   (largest y), column 0 the left column.
//! - A cell covers a square of side `resolution`; its centre is at
//!   `x = (col + 0.5) * res`, `y = (rows - row - 0.5) * res`. Obstacles are rasterised by
//!   testing cell centres; bilinear sampling interpolates between cell centres.

use nalgebra::Vector2;

pub use crate::geometry::mask::LandMask;

mod raster;

/// A 2-D world vector in metres (or metres per second).
pub type Vec2 = Vector2<f64>;

/// Errors building a map.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    #[error("map resolution must be a positive finite number of metres per cell, got {0}")]
    BadResolution(f64),
    #[error("map size must be positive and finite, got {width} m x {height} m")]
    BadSize { width: f64, height: f64 },
    #[error("map of {rows} x {cols} cells is too large (at most {max} cells)")]
    TooLarge {
        rows: usize,
        cols: usize,
        max: usize,
    },
    #[error("map has no cells")]
    Empty,
    #[error("cell data has {got} entries, expected rows*cols = {expected}")]
    LengthMismatch { got: usize, expected: usize },
    #[error("not a readable PNG or BMP image: {0}")]
    Image(String),
    #[error("obstacle {index}: {reason}")]
    BadObstacle { index: usize, reason: String },
}

/// Largest map accepted, in cells (a 10k x 10k map); guards against absurd sizes in files.
pub const MAX_CELLS: usize = 100_000_000;

/// The most bytes the image decoder may allocate for a map image: an RGBA image of
/// [`MAX_CELLS`] pixels, 8 bits a channel.
pub const IMAGE_ALLOC: u64 = 4 * MAX_CELLS as u64;

/// Vector obstacle shapes, in world metres.
#[derive(Debug, Clone, PartialEq)]
pub enum Obstacle {
    /// Axis-aligned rectangle between two corners.
    Rect { min: Vec2, max: Vec2 },
    /// Disc.
    Circle { center: Vec2, radius: f64 },
    /// Simple polygon (even-odd rule), at least three vertices.
    Polygon { points: Vec<Vec2> },
}

impl Obstacle {
    /// Whether a world point is inside the obstacle.
    pub fn contains(&self, p: Vec2) -> bool {
        match self {
            Obstacle::Rect { min, max } => {
                p.x >= min.x && p.x <= max.x && p.y >= min.y && p.y <= max.y
            }
            Obstacle::Circle { center, radius } => (p - center).norm_squared() <= radius * radius,
            Obstacle::Polygon { points } => {
                let mut inside = false;
                let n = points.len();
                let mut j = n - 1;
                for i in 0..n {
                    let (a, b) = (points[i], points[j]);
                    if (a.y > p.y) != (b.y > p.y) {
                        let x_cross = a.x + (p.y - a.y) * (b.x - a.x) / (b.y - a.y);
                        if p.x < x_cross {
                            inside = !inside;
                        }
                    }
                    j = i;
                }
                inside
            }
        }
    }

    /// The lowest and highest y the obstacle reaches.
    pub(crate) fn y_span(&self) -> (f64, f64) {
        match self {
            Obstacle::Rect { min, max } => (min.y, max.y),
            Obstacle::Circle { center, radius } => (center.y - radius, center.y + radius),
            Obstacle::Polygon { points } => points
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    (lo.min(p.y), hi.max(p.y))
                }),
        }
    }

    fn validate(&self, index: usize) -> Result<(), MapError> {
        let bad = |reason: &str| MapError::BadObstacle {
            index,
            reason: reason.to_string(),
        };
        let finite = |v: &Vec2| v.x.is_finite() && v.y.is_finite();
        match self {
            Obstacle::Rect { min, max } => {
                if !finite(min) || !finite(max) {
                    return Err(bad("rect corners must be finite"));
                }
                if min.x > max.x || min.y > max.y {
                    return Err(bad("rect min must be below and left of max"));
                }
            }
            Obstacle::Circle { center, radius } => {
                if !finite(center) || !radius.is_finite() || *radius <= 0.0 {
                    return Err(bad("circle needs a finite centre and a positive radius"));
                }
            }
            Obstacle::Polygon { points } => {
                if points.len() < 3 {
                    return Err(bad("polygon needs at least three points"));
                }
                if !points.iter().all(finite) {
                    return Err(bad("polygon points must be finite"));
                }
            }
        }
        Ok(())
    }
}

/// A water/land grid with its resolution.
#[derive(Debug, Clone, PartialEq)]
pub struct GridMap {
    rows: usize,
    cols: usize,
    resolution: f64,
    /// Division by `resolution`.
    per_cell: Divisor,
    land: LandMask,
}

impl GridMap {
    /// Build from a row-major land mask in image order.
    pub fn from_cells(
        rows: usize,
        cols: usize,
        resolution: f64,
        land: Vec<bool>,
    ) -> Result<Self, MapError> {
        Self::from_mask(rows, cols, resolution, LandMask::from_bools(&land))
    }

    /// Build from a row-major land mask in image order.
    pub fn from_mask(
        rows: usize,
        cols: usize,
        resolution: f64,
        land: LandMask,
    ) -> Result<Self, MapError> {
        check_grid(rows, cols, resolution)?;
        if land.len() != rows * cols {
            return Err(MapError::LengthMismatch {
                got: land.len(),
                expected: rows * cols,
            });
        }
        Ok(Self {
            rows,
            cols,
            resolution,
            per_cell: Divisor::new(resolution),
            land,
        })
    }

    /// Build from greyscale pixels (row-major, image order): value >= 128 is water.
    pub fn from_luma(
        rows: usize,
        cols: usize,
        resolution: f64,
        luma: &[u8],
    ) -> Result<Self, MapError> {
        let mut land = LandMask::water(luma.len());
        for (i, _) in luma.iter().enumerate().filter(|(_, &v)| v < 128) {
            land.set(i);
        }
        Self::from_mask(rows, cols, resolution, land)
    }

    /// Decode a PNG or BMP (any colour type; converted to greyscale) and threshold it:
    /// luma >= 128 is water.
    ///
    /// Memory is bounded before anything is decoded: an image whose header declares more
    /// than [`MAX_CELLS`] pixels is refused from its header alone, and the decoder's
    /// allocations are capped at [`IMAGE_ALLOC`] bytes.
    pub fn from_image_bytes(bytes: &[u8], resolution: f64) -> Result<Self, MapError> {
        let bad = |e: image::ImageError| MapError::Image(e.to_string());
        let reader = || {
            let mut r = image::ImageReader::new(std::io::Cursor::new(bytes))
                .with_guessed_format()
                .map_err(|e| MapError::Image(e.to_string()))?;
            let mut limits = image::Limits::default();
            limits.max_alloc = Some(IMAGE_ALLOC);
            r.limits(limits);
            Ok::<_, MapError>(r)
        };
        let (w, h) = reader()?.into_dimensions().map_err(bad)?;
        let (cols, rows) = (w as usize, h as usize);
        if rows.saturating_mul(cols) > MAX_CELLS {
            return Err(MapError::TooLarge {
                rows,
                cols,
                max: MAX_CELLS,
            });
        }
        let img = reader()?.decode().map_err(bad)?;
        let luma = img.to_luma8();
        let (cols, rows) = (luma.width() as usize, luma.height() as usize);
        Self::from_luma(rows, cols, resolution, luma.as_raw())
    }

    /// The map as a one-bit greyscale PNG (water white, land black), which
    /// [`GridMap::from_image_bytes`] reads back as the same map. Encoded row by row, so
    /// it costs the compressed image and one row, not a byte per cell.
    pub fn to_png(&self) -> Vec<u8> {
        let mut out = Vec::new();
        // Encoding into memory cannot fail for a well-formed size (rows and cols are
        // positive and within MAX_CELLS); a failure would leave the bytes short, and
        // `from_image_bytes` would refuse them.
        let _ = self.write_png(&mut out);
        out
    }

    fn write_png(&self, out: &mut Vec<u8>) -> Result<(), png::EncodingError> {
        use std::io::Write;
        let mut enc = png::Encoder::new(out, self.cols as u32, self.rows as u32);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::One);
        // Every agent writes its map into its record before it is ready: fdeflate's fast
        // mode takes a fraction of the default's time on these long runs of one value.
        enc.set_compression(png::Compression::Fast);
        let mut writer = enc.write_header()?;
        let mut stream = writer.stream_writer()?;
        let mut row = vec![0u8; self.cols.div_ceil(8)];
        for r in 0..self.rows {
            row.iter_mut().for_each(|b| *b = 0);
            for c in 0..self.cols {
                if !self.land.get(r * self.cols + c) {
                    row[c / 8] |= 0x80 >> (c % 8);
                }
            }
            stream.write_all(&row)?;
        }
        stream.finish()
    }

    /// Rasterise vector obstacles on a map of `width` x `height` metres: a cell is land
    /// when its centre lies inside any obstacle.
    pub fn from_obstacles(
        width: f64,
        height: f64,
        resolution: f64,
        obstacles: &[Obstacle],
    ) -> Result<Self, MapError> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(MapError::BadResolution(resolution));
        }
        if !(width.is_finite() && height.is_finite() && width > 0.0 && height > 0.0) {
            return Err(MapError::BadSize { width, height });
        }
        for (i, o) in obstacles.iter().enumerate() {
            o.validate(i)?;
        }
        let cols = (width / resolution).round().max(1.0);
        let rows = (height / resolution).round().max(1.0);
        if rows * cols > MAX_CELLS as f64 {
            return Err(MapError::TooLarge {
                rows: rows as usize,
                cols: cols as usize,
                max: MAX_CELLS,
            });
        }
        let (rows, cols) = (rows as usize, cols as usize);
        let land = raster::rasterise(rows, cols, resolution, obstacles);
        Self::from_mask(rows, cols, resolution, land)
    }

    /// This map with `obstacles` (world metres) as land too, rasterised on its grid as
    /// [`GridMap::from_obstacles`] does.
    pub fn with_obstacles(mut self, obstacles: &[Obstacle]) -> Result<Self, MapError> {
        for (i, o) in obstacles.iter().enumerate() {
            o.validate(i)?;
        }
        if obstacles.is_empty() {
            return Ok(self);
        }
        let extra = raster::rasterise(self.rows, self.cols, self.resolution, obstacles);
        for i in (0..extra.len()).filter(|&i| extra.get(i)) {
            self.land.set(i);
        }
        Ok(self)
    }

    /// Build a `rows` x `cols` map whose land is the union of `polygons`, each a list of
    /// rings in world metres (an outer ring and its holes, any order and winding: even-odd
    /// over one polygon's rings), a cell being land when its centre is inside.
    pub fn from_rings(
        rows: usize,
        cols: usize,
        resolution: f64,
        polygons: &[Vec<Vec<Vec2>>],
    ) -> Result<Self, MapError> {
        // Checked before the rasteriser allocates the mask.
        check_grid(rows, cols, resolution)?;
        let land = raster::rasterise_rings(rows, cols, resolution, polygons);
        Self::from_mask(rows, cols, resolution, land)
    }

    pub fn rows(&self) -> usize {
        self.rows
    }
    pub fn cols(&self) -> usize {
        self.cols
    }
    pub fn resolution(&self) -> f64 {
        self.resolution
    }
    /// Row-major land mask in image order.
    pub fn land(&self) -> &LandMask {
        &self.land
    }
    /// Width and height in metres.
    pub fn size(&self) -> (f64, f64) {
        (
            self.cols as f64 * self.resolution,
            self.rows as f64 * self.resolution,
        )
    }

    /// Whether a world point lies inside the map rectangle.
    pub fn contains(&self, p: Vec2) -> bool {
        let (w, h) = self.size();
        p.x >= 0.0 && p.y >= 0.0 && p.x < w && p.y < h
    }

    /// The cell holding a world point, or `None` outside the map.
    pub fn cell_of(&self, p: Vec2) -> Option<(usize, usize)> {
        if !self.contains(p) {
            return None;
        }
        let c = (self.per_cell.quotient(p.x) as usize).min(self.cols - 1);
        let from_bottom = (self.per_cell.quotient(p.y) as usize).min(self.rows - 1);
        Some((self.rows - 1 - from_bottom, c))
    }

    /// Whether a world point is on land; points outside the map count as not water
    /// (`None`), which callers treat as unsafe.
    pub fn is_land(&self, p: Vec2) -> Option<bool> {
        self.cell_of(p)
            .map(|(r, c)| self.land.get(r * self.cols + c))
    }

    /// Whether a world point is inside the map and on water.
    pub fn is_water(&self, p: Vec2) -> bool {
        self.is_land(p) == Some(false)
    }

    /// World position of a cell centre.
    pub fn centre(&self, row: usize, col: usize) -> Vec2 {
        cell_centre(self.rows, self.resolution, row, col)
    }

    /// Number of land cells.
    pub fn land_cells(&self) -> usize {
        self.land.count()
    }
}

pub(crate) fn cell_centre(rows: usize, res: f64, row: usize, col: usize) -> Vec2 {
    Vec2::new(
        (col as f64 + 0.5) * res,
        (rows as f64 - row as f64 - 0.5) * res,
    )
}

/// A value that grids interpolate: a scalar, or a vector per component.
pub trait Sampled: Copy + std::ops::Mul<f64, Output = Self> + std::ops::AddAssign {
    fn zero() -> Self;
}

impl Sampled for f64 {
    fn zero() -> Self {
        0.0
    }
}

impl Sampled for Vec2 {
    fn zero() -> Self {
        Vec2::zeros()
    }
}

/// Bilinear interpolation between the centres of a `rows x cols` grid of cells of side
/// `res`, whose values `at(row, col)` gives; positions outside are clamped to the border
/// cells. Every sampled grid goes through here, so they interpolate alike, bit for bit.
pub fn bilinear<T>(rows: usize, cols: usize, res: f64, p: Vec2, at: impl Fn(usize, usize) -> T) -> T
where
    T: Sampled,
{
    let (key, weights) = Lattice::new(rows, cols, res).corners(p);
    let cells = corner_cells(rows, cols, key);
    // Terms with zero weight are skipped so that infinite cells (no land) never turn
    // into NaN through `inf * 0`.
    let mut acc = T::zero();
    for (w, (r, c)) in weights.into_iter().zip(cells) {
        if w > 0.0 {
            acc += at(r, c) * w;
        }
    }
    acc
}

/// The four cell values around the last point a caller sampled, kept between samples: a
/// ship moves a fraction of a cell per step, so most samples read the same four cells.
#[derive(Debug, Clone, Copy)]
pub struct Corners<T> {
    key: Option<(usize, usize)>,
    values: [T; 4],
}

impl<T: Sampled> Default for Corners<T> {
    fn default() -> Self {
        Self {
            key: None,
            values: [T::zero(); 4],
        }
    }
}

/// Division by a fixed `d`, as a multiplication by `1 / d` when that gives the same
/// value, bit for bit: when `d` is a power of two, whose reciprocal is exact, so both are
/// the correctly rounded `x * 2^-k` (a division takes several times a multiplication's
/// latency, and grid resolutions of 1, 0.5 or 2 m are the usual ones).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Divisor {
    d: f64,
    /// `1 / d` when exact.
    inverse: Option<f64>,
}

impl Divisor {
    pub fn new(d: f64) -> Self {
        const EXPONENT: u64 = 0x7ff << 52;
        let bits = d.to_bits();
        let exponent = bits & EXPONENT;
        // A normal positive number with an empty mantissa: 2^k.
        let power_of_two =
            d > 0.0 && exponent != 0 && exponent != EXPONENT && bits & ((1 << 52) - 1) == 0;
        Self {
            d,
            inverse: power_of_two.then(|| 1.0 / d),
        }
    }

    #[inline]
    pub fn quotient(self, x: f64) -> f64 {
        match self.inverse {
            Some(inv) => x * inv,
            None => x / self.d,
        }
    }
}

/// A grid's shape as [`bilinear`] uses it, the conversions to floats done once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lattice {
    rows: usize,
    cols: usize,
    per_cell: Divisor,
    rows_f: f64,
    last_col: f64,
    last_row: f64,
}

impl Lattice {
    pub fn new(rows: usize, cols: usize, res: f64) -> Self {
        Self {
            rows,
            cols,
            per_cell: Divisor::new(res),
            rows_f: rows as f64,
            last_col: (cols - 1) as f64,
            last_row: (rows - 1) as f64,
        }
    }

    /// The top-left cell (row, column) of the four around `p` and their weights, in the
    /// order top-left, top-right, bottom-left, bottom-right.
    fn corners(&self, p: Vec2) -> ((usize, usize), [f64; 4]) {
        // As f64::clamp (NaN stays NaN), without its check that the bounds are ordered.
        let clamp = |v: f64, hi: f64| {
            if v < 0.0 {
                0.0
            } else if v > hi {
                hi
            } else {
                v
            }
        };
        let fc = clamp(self.per_cell.quotient(p.x) - 0.5, self.last_col);
        let fr = clamp(
            self.rows_f - self.per_cell.quotient(p.y) - 0.5,
            self.last_row,
        );
        // Both are clamped to 0..=cols-1 and 0..=rows-1 (or NaN, which casts to 0 as its
        // floor does), so the cast truncates to the floor without a libm call; through
        // u32, which holds any index of a map of at most MAX_CELLS cells, as it takes
        // fewer instructions than a saturating cast to usize.
        let (c0, r0) = (fc as u32 as usize, fr as u32 as usize);
        let (tx, ty) = (fc - c0 as f64, fr - r0 as f64);
        let weights = [
            (1.0 - tx) * (1.0 - ty),
            tx * (1.0 - ty),
            (1.0 - tx) * ty,
            tx * ty,
        ];
        ((r0, c0), weights)
    }
}

/// [`bilinear`], reading the four cells through `cache` (the same value, bit for bit, when
/// `at` gives a cell's value; the cells are the same whatever the weights). On a new set
/// of cells, `uniform` may answer for all four at once (`Some(v)`: every one is `v`);
/// otherwise the cells shared with the previous set (a ship moving on by one cell keeps
/// two of them) are taken from the cache and only the others read.
pub fn bilinear_cached<T>(
    lattice: &Lattice,
    p: Vec2,
    cache: &mut Corners<T>,
    uniform: impl FnOnce([(usize, usize); 4]) -> Option<T>,
    at: impl Fn(usize, usize) -> T,
) -> T
where
    T: Sampled,
{
    let (key, weights) = lattice.corners(p);
    if cache.key != Some(key) {
        let cells = corner_cells(lattice.rows, lattice.cols, key);
        cache.values = match uniform(cells) {
            Some(v) => [v; 4],
            None => {
                let before = cache
                    .key
                    .map(|k| corner_cells(lattice.rows, lattice.cols, k));
                let kept = |cell| before.and_then(|b| b.iter().position(|&c| c == cell));
                cells.map(|cell| match kept(cell) {
                    Some(i) => cache.values[i],
                    None => at(cell.0, cell.1),
                })
            }
        };
        cache.key = Some(key);
    }
    let [v0, v1, v2, v3] = cache.values;
    let term = |w: f64, v: T| if w > 0.0 { v * w } else { T::zero() };
    let mut acc = T::zero();
    acc += term(weights[0], v0);
    acc += term(weights[1], v1);
    acc += term(weights[2], v2);
    acc += term(weights[3], v3);
    acc
}

/// A grid of `rows` x `cols` cells of `resolution` m: a positive finite cell size, some
/// cells, at most [`MAX_CELLS`].
fn check_grid(rows: usize, cols: usize, resolution: f64) -> Result<(), MapError> {
    if !(resolution.is_finite() && resolution > 0.0) {
        return Err(MapError::BadResolution(resolution));
    }
    if rows == 0 || cols == 0 {
        return Err(MapError::Empty);
    }
    if rows.saturating_mul(cols) > MAX_CELLS {
        return Err(MapError::TooLarge {
            rows,
            cols,
            max: MAX_CELLS,
        });
    }
    Ok(())
}

/// The four cells from the top-left one, clamped to the grid, in [`corners`]' order.
fn corner_cells(rows: usize, cols: usize, (r0, c0): (usize, usize)) -> [(usize, usize); 4] {
    let (c1, r1) = ((c0 + 1).min(cols - 1), (r0 + 1).min(rows - 1));
    [(r0, c0), (r0, c1), (r1, c0), (r1, c1)]
}

/// A scalar grid in image order with bilinear sampling between cell centres.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    pub rows: usize,
    pub cols: usize,
    pub resolution: f64,
    pub data: Vec<f64>,
}

impl Grid {
    pub fn at(&self, row: usize, col: usize) -> f64 {
        self.data[row * self.cols + col]
    }

    /// Bilinear interpolation at a world point; positions outside the grid are clamped
    /// to the border cells.
    pub fn sample(&self, p: Vec2) -> f64 {
        bilinear(self.rows, self.cols, self.resolution, p, |r, c| {
            self.at(r, c)
        })
    }

    /// Central-difference gradient in world units (d/dx, d/dy with y up), one-sided at the
    /// borders, as MATLAB's `gradient` divided by the resolution.
    pub fn gradient(&self) -> (Grid, Grid) {
        let (rows, cols, res) = (self.rows, self.cols, self.resolution);
        let mut gx = vec![0.0; rows * cols];
        let mut gy = vec![0.0; rows * cols];
        for r in 0..rows {
            for c in 0..cols {
                let (cl, ch) = (c.saturating_sub(1), (c + 1).min(cols - 1));
                let (rl, rh) = (r.saturating_sub(1), (r + 1).min(rows - 1));
                if ch > cl {
                    gx[r * cols + c] = (self.at(r, ch) - self.at(r, cl)) / ((ch - cl) as f64 * res);
                }
                if rh > rl {
                    // Row index grows downwards, y grows upwards.
                    gy[r * cols + c] = (self.at(rl, c) - self.at(rh, c)) / ((rh - rl) as f64 * res);
                }
            }
        }
        let mk = |data| Grid {
            rows,
            cols,
            resolution: res,
            data,
        };
        (mk(gx), mk(gy))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A PNG whose header declares 20,000 x 20,000 pixels (4 × MAX_CELLS) and holds
    /// none: refused from the header, before a byte of its pixels is allocated.
    #[test]
    fn a_map_image_whose_header_declares_too_many_cells_is_refused_before_decoding() {
        let mut bytes = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut bytes, 20_000, 20_000);
            enc.set_color(png::ColorType::Grayscale);
            // The header and one row: the writer is dropped before the rest.
            use std::io::Write;
            let mut w = enc.write_header().unwrap();
            let mut stream = w.stream_writer().unwrap();
            stream.write_all(&[0u8; 20_000]).unwrap();
            stream.flush().unwrap();
            std::mem::forget(stream);
        }
        assert!(bytes.starts_with(b"\x89PNG"));
        match GridMap::from_image_bytes(&bytes, 1.0) {
            Err(MapError::TooLarge {
                rows: 20_000,
                cols: 20_000,
                ..
            }) => {}
            other => panic!("{other:?}"),
        }
    }

    /// Division by a power of two taken as a multiplication gives the division's bits
    /// (a spread of magnitudes, signs, zeros, subnormals and infinities), and other
    /// divisors are divided.
    #[test]
    fn a_divisor_gives_the_quotient_bit_for_bit() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let powers = [
            1.0,
            0.5,
            2.0,
            0.25,
            1024.0,
            2f64.powi(-1000),
            2f64.powi(1000),
        ];
        let others = [0.3, 0.1, 3.0, 0.05, f64::MIN_POSITIVE / 2.0];
        for d in powers {
            assert!(Divisor::new(d).inverse.is_some(), "{d}");
        }
        for d in others {
            assert!(Divisor::new(d).inverse.is_none(), "{d}");
        }
        let special = [
            0.0,
            -0.0,
            1e-310,
            -1e-310,
            f64::INFINITY,
            f64::MAX,
            1.0,
            -7.5,
        ];
        for d in powers.into_iter().chain(others) {
            let div = Divisor::new(d);
            let random = (0..20_000).map(|_| {
                let x: f64 = rng.gen_range(-1.0..1.0);
                x * 10f64.powi(rng.gen_range(-300..300))
            });
            for x in special.into_iter().chain(random) {
                assert_eq!(div.quotient(x).to_bits(), (x / d).to_bits(), "{x} / {d}");
            }
        }
    }

    #[test]
    fn png_round_trips_the_map() {
        let map = GridMap::from_obstacles(
            40.0,
            20.0,
            0.5,
            &[Obstacle::Circle {
                center: Vec2::new(10.0, 10.0),
                radius: 4.0,
            }],
        )
        .unwrap();
        let back = GridMap::from_image_bytes(&map.to_png(), 0.5).unwrap();
        assert_eq!(back, map);
        // Rows of one bit per cell that do not fill their last byte, and a lone cell.
        for (rows, cols) in [(13, 37), (1, 1), (3, 9)] {
            let land = (0..rows * cols).map(|i| (i * 7 + i / 5) % 3 == 0).collect();
            let map = GridMap::from_cells(rows, cols, 2.0, land).unwrap();
            assert_eq!(GridMap::from_image_bytes(&map.to_png(), 2.0).unwrap(), map);
        }
    }

    #[test]
    fn cell_centres_follow_the_documented_convention() {
        let map = GridMap::from_cells(2, 3, 2.0, vec![false; 6]).unwrap();
        assert_eq!(map.centre(0, 0), Vec2::new(1.0, 3.0));
        assert_eq!(map.centre(1, 2), Vec2::new(5.0, 1.0));
        assert_eq!(map.cell_of(Vec2::new(1.0, 3.0)), Some((0, 0)));
        assert_eq!(map.cell_of(Vec2::new(5.9, 0.1)), Some((1, 2)));
        assert_eq!(map.cell_of(Vec2::new(6.0, 0.1)), None);
        assert_eq!(map.cell_of(Vec2::new(-0.1, 0.1)), None);
    }

    #[test]
    fn obstacles_rasterise_by_cell_centre() {
        let obstacles = [
            Obstacle::Rect {
                min: Vec2::new(0.0, 0.0),
                max: Vec2::new(2.0, 2.0),
            },
            Obstacle::Circle {
                center: Vec2::new(8.5, 8.5),
                radius: 0.6,
            },
            Obstacle::Polygon {
                points: vec![
                    Vec2::new(5.0, 0.0),
                    Vec2::new(7.0, 0.0),
                    Vec2::new(6.0, 2.0),
                ],
            },
        ];
        let map = GridMap::from_obstacles(10.0, 10.0, 1.0, &obstacles).unwrap();
        assert_eq!((map.rows(), map.cols()), (10, 10));
        assert_eq!(map.is_land(Vec2::new(0.5, 0.5)), Some(true));
        assert_eq!(map.is_land(Vec2::new(1.5, 1.5)), Some(true));
        assert_eq!(map.is_land(Vec2::new(2.5, 1.5)), Some(false));
        assert_eq!(map.is_land(Vec2::new(8.5, 8.5)), Some(true));
        assert_eq!(map.is_land(Vec2::new(9.5, 8.5)), Some(false));
        assert_eq!(map.is_land(Vec2::new(6.5, 0.5)), Some(true));
        assert_eq!(map.is_land(Vec2::new(5.5, 1.5)), Some(false));
        assert_eq!(map.land_cells(), 4 + 1 + 2);
    }

    #[test]
    fn bad_maps_are_rejected_with_a_reason() {
        assert_eq!(
            GridMap::from_cells(2, 2, 0.0, vec![false; 4]),
            Err(MapError::BadResolution(0.0))
        );
        assert_eq!(
            GridMap::from_cells(2, 2, 1.0, vec![false; 3]),
            Err(MapError::LengthMismatch {
                got: 3,
                expected: 4
            })
        );
        let err = GridMap::from_obstacles(
            10.0,
            10.0,
            1.0,
            &[Obstacle::Polygon {
                points: vec![Vec2::zeros(), Vec2::new(1.0, 1.0)],
            }],
        )
        .unwrap_err();
        assert!(err.to_string().contains("obstacle 0"), "{err}");
        assert!(matches!(
            GridMap::from_obstacles(-1.0, 10.0, 1.0, &[]),
            Err(MapError::BadSize { .. })
        ));
    }

    #[test]
    fn bilinear_sampling_interpolates_between_centres_and_clamps_outside() {
        let g = Grid {
            rows: 2,
            cols: 2,
            resolution: 1.0,
            // top row (y = 1.5): 0, 1; bottom row (y = 0.5): 2, 3
            data: vec![0.0, 1.0, 2.0, 3.0],
        };
        assert_eq!(g.sample(Vec2::new(0.5, 1.5)), 0.0);
        assert_eq!(g.sample(Vec2::new(1.5, 0.5)), 3.0);
        assert!((g.sample(Vec2::new(1.0, 1.0)) - 1.5).abs() < 1e-12);
        assert_eq!(g.sample(Vec2::new(-5.0, 10.0)), 0.0);
        let (gx, gy) = g.gradient();
        assert!(gx.data.iter().all(|&v| (v - 1.0).abs() < 1e-12));
        // y up: value decreases as y increases (2 -> 0), so d/dy = -2.
        assert!(gy.data.iter().all(|&v| (v + 2.0).abs() < 1e-12));
    }
}
