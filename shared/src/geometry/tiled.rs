//! Grids stored as square tiles, each either one value for all its cells or dense: the
//! fields are constant over open water and inside land, so they cost memory along the
//! shore only, not over the map's whole area.

/// Side of a tile in cells.
pub const TILE: usize = 64;

/// A value a tiled grid can hold; `same` decides whether a tile is uniform, bit for bit
/// (so that `-0.0` and `0.0` stay what they were).
pub trait Cell: Copy + std::fmt::Debug {
    fn same(self, other: Self) -> bool;
}

impl Cell for f64 {
    fn same(self, other: Self) -> bool {
        self.to_bits() == other.to_bits()
    }
}

impl Cell for u32 {
    fn same(self, other: Self) -> bool {
        self == other
    }
}

/// A rectangle of cells, rows `r0..r1` and columns `c0..c1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Block {
    pub r0: usize,
    pub r1: usize,
    pub c0: usize,
    pub c1: usize,
}

#[derive(Debug, Clone)]
enum Tile<T> {
    Uniform(T),
    /// `TILE * TILE` values, row-major; cells past the map's edge are padding.
    Dense(Box<[T]>),
}

/// A `rows x cols` grid of `T` in image order, stored tile by tile.
#[derive(Debug, Clone)]
pub struct Tiled<T> {
    rows: usize,
    cols: usize,
    across: usize,
    tiles: Vec<Tile<T>>,
}

impl<T: Cell> Tiled<T> {
    /// Build tile by tile. The tiles are visited in groups of `group x group` tiles (row
    /// by row inside a group), so that `fill` can compute something once per group.
    /// `fill(block, out)` writes the block's values row-major into `out`, which has room
    /// for exactly `(r1 - r0) * (c1 - c0)` values.
    pub fn build(
        rows: usize,
        cols: usize,
        group: usize,
        mut fill: impl FnMut(Block, &mut [T]),
        zero: T,
    ) -> Self {
        let (across, down) = (cols.div_ceil(TILE), rows.div_ceil(TILE));
        let mut tiles: Vec<Option<Tile<T>>> = (0..across * down).map(|_| None).collect();
        let group = group.max(1);
        let mut buf = [zero; TILE * TILE];
        for gr in (0..down).step_by(group) {
            for gc in (0..across).step_by(group) {
                for tr in gr..(gr + group).min(down) {
                    for tc in gc..(gc + group).min(across) {
                        let b = Block {
                            r0: tr * TILE,
                            r1: ((tr + 1) * TILE).min(rows),
                            c0: tc * TILE,
                            c1: ((tc + 1) * TILE).min(cols),
                        };
                        let n = (b.r1 - b.r0) * (b.c1 - b.c0);
                        fill(b, &mut buf[..n]);
                        tiles[tr * across + tc] = Some(Self::tile(&buf[..n], b, zero));
                    }
                }
            }
        }
        Self {
            rows,
            cols,
            across,
            tiles: tiles
                .into_iter()
                .map(|t| t.expect("every tile built"))
                .collect(),
        }
    }

    /// Build from the value of each cell, `f(row, col)`, grouped as `build` says.
    pub fn from_fn(
        rows: usize,
        cols: usize,
        group: usize,
        zero: T,
        f: impl Fn(usize, usize) -> T,
    ) -> Self {
        let fill = |b: Block, out: &mut [T]| {
            let w = b.c1 - b.c0;
            for r in b.r0..b.r1 {
                for c in b.c0..b.c1 {
                    out[(r - b.r0) * w + c - b.c0] = f(r, c);
                }
            }
        };
        Self::build(rows, cols, group, fill, zero)
    }

    /// The grid of `f` of every cell, as `from_fn` would build it (uniform tiles map to
    /// one value without visiting their cells).
    pub fn map<U: Cell>(&self, zero: U, f: impl Fn(T) -> U) -> Tiled<U> {
        let mut buf = [zero; TILE * TILE];
        let tiles = (self.tiles.iter().enumerate())
            .map(|(i, tile)| match tile {
                Tile::Uniform(v) => Tile::Uniform(f(*v)),
                Tile::Dense(d) => {
                    let (tr, tc) = (i / self.across, i % self.across);
                    let b = Block {
                        r0: tr * TILE,
                        r1: ((tr + 1) * TILE).min(self.rows),
                        c0: tc * TILE,
                        c1: ((tc + 1) * TILE).min(self.cols),
                    };
                    let w = b.c1 - b.c0;
                    for r in 0..b.r1 - b.r0 {
                        for c in 0..w {
                            buf[r * w + c] = f(d[r * TILE + c]);
                        }
                    }
                    Tiled::tile(&buf[..(b.r1 - b.r0) * w], b, zero)
                }
            })
            .collect();
        Tiled {
            rows: self.rows,
            cols: self.cols,
            across: self.across,
            tiles,
        }
    }

    /// One tile from its block's values: uniform when they are all the same.
    fn tile(values: &[T], b: Block, zero: T) -> Tile<T> {
        let first = values[0];
        if values.iter().all(|v| v.same(first)) {
            return Tile::Uniform(first);
        }
        let width = b.c1 - b.c0;
        let mut dense = vec![zero; TILE * TILE].into_boxed_slice();
        for (r, row) in values.chunks(width).enumerate() {
            dense[r * TILE..r * TILE + width].copy_from_slice(row);
        }
        Tile::Dense(dense)
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    /// The value of cell (`row`, `col`); both must be inside the grid.
    pub fn get(&self, row: usize, col: usize) -> T {
        match &self.tiles[(row / TILE) * self.across + col / TILE] {
            Tile::Uniform(v) => *v,
            Tile::Dense(d) => d[(row % TILE) * TILE + col % TILE],
        }
    }

    /// The one value of every cell in rows `r0..=r1`, columns `c0..=c1` when they all lie
    /// in one uniform tile (a quick answer for open water and inland).
    pub fn uniform_over(&self, r0: usize, r1: usize, c0: usize, c1: usize) -> Option<T> {
        let (tr, tc) = (r0 / TILE, c0 / TILE);
        if r1 / TILE != tr || c1 / TILE != tc {
            return None;
        }
        match self.tiles.get(tr * self.across + tc)? {
            Tile::Uniform(v) => Some(*v),
            Tile::Dense(_) => None,
        }
    }

    /// Bytes held on the heap (the tile table and the dense tiles).
    pub fn heap_bytes(&self) -> usize {
        let dense = self
            .tiles
            .iter()
            .filter(|t| matches!(t, Tile::Dense(_)))
            .count();
        self.tiles.len() * std::mem::size_of::<Tile<T>>()
            + dense * TILE * TILE * std::mem::size_of::<T>()
    }

    /// How many tiles are dense, of how many.
    pub fn dense_tiles(&self) -> (usize, usize) {
        let dense = (self.tiles.iter())
            .filter(|t| matches!(t, Tile::Dense(_)))
            .count();
        (dense, self.tiles.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn from_fn(
        rows: usize,
        cols: usize,
        group: usize,
        f: impl Fn(usize, usize) -> f64,
    ) -> Tiled<f64> {
        Tiled::from_fn(rows, cols, group, 0.0, f)
    }

    #[test]
    fn every_cell_reads_back_what_was_built_whatever_the_grouping_and_edge_tiles() {
        let f = |r: usize, c: usize| if r > 100 { (r * 1000 + c) as f64 } else { 1.5 };
        for group in [1, 3, 8] {
            let t = from_fn(150, 203, group, f);
            for r in 0..150 {
                for c in 0..203 {
                    assert_eq!(t.get(r, c).to_bits(), f(r, c).to_bits(), "({r}, {c})");
                }
            }
        }
    }

    #[test]
    fn uniform_tiles_hold_no_cells_and_negative_zero_stays_negative() {
        let t = from_fn(128, 128, 1, |r, _| if r < 64 { -0.0 } else { 0.0 });
        assert_eq!(t.dense_tiles(), (0, 4));
        assert!(t.get(0, 0).is_sign_negative() && t.get(100, 0).is_sign_positive());
        let mixed = from_fn(128, 128, 1, |r, c| if r == 1 && c == 1 { 2.0 } else { 0.0 });
        let halved = mixed.map(0.0, |v| v / 2.0);
        assert_eq!(halved.dense_tiles(), (1, 4));
        assert_eq!(
            (halved.get(1, 1), halved.get(1, 2), halved.get(100, 100)),
            (1.0, 0.0, 0.0)
        );
        // A dense tile whose mapped values are all the same becomes uniform.
        assert_eq!(mixed.map(0.0, |_| 3.0).dense_tiles(), (0, 4));
        assert_eq!(mixed.dense_tiles(), (1, 4));
        assert!(mixed.heap_bytes() >= TILE * TILE * 8);
    }
}
