//! Who senses whom: every ship within `safety.sensing_range` of another, found through
//! square sea-area tiles as wide as the range, so that the work grows with the ships
//! nearby and not with the fleet. The simulator senses with it, and the coordinator's
//! sea-area messages (`shoal/<run>/sea/<tile>`) are cut along the same tiles.

use std::collections::HashMap;

use crate::control::ship::ShipState;
use crate::geometry::map::Vec2;

/// A sea-area tile: column and row of a `width`-metre square, from the world's origin.
pub type Tile = (i32, i32);

/// The tile holding `pos` for tiles `width` metres wide (positions beyond `i32` tiles
/// saturate, which only joins far-off areas).
pub fn tile_of(pos: Vec2, width: f64) -> Tile {
    (
        (pos.x / width).floor() as i32,
        (pos.y / width).floor() as i32,
    )
}

/// The tile and its eight neighbours: every point within `width` of a point of the tile
/// lies in one of them.
pub fn block(t: Tile) -> impl Iterator<Item = Tile> {
    (-1..=1).flat_map(move |dy| {
        (-1..=1).map(move |dx| (t.0.saturating_add(dx), t.1.saturating_add(dy)))
    })
}

/// The tiles a ship at `pos` listens to: its own, and each neighbour whose square is
/// nearer than a quarter of the width (up to four in all, at a corner). A ship enters a
/// tile only after sailing that quarter towards it, so the tile is heard by then.
pub fn heard_tiles(pos: Vec2, width: f64) -> Vec<Tile> {
    let (c, r) = tile_of(pos, width);
    let margin = width / 4.0;
    let side = |at: f64, lo: i32| {
        let (x0, x1) = (lo as f64 * width, (lo as f64 + 1.0) * width);
        let mut v = vec![0];
        if at - x0 < margin {
            v.push(-1);
        }
        if x1 - at < margin {
            v.push(1);
        }
        v
    };
    let (xs, ys) = (side(pos.x, c), side(pos.y, r));
    let mut out: Vec<Tile> = ys
        .iter()
        .flat_map(|&dy| {
            xs.iter()
                .map(move |&dx| (c.saturating_add(dx), r.saturating_add(dy)))
        })
        .collect();
    out.sort_unstable();
    out
}

/// The ships by tile, rebuilt every step with its allocations kept.
#[derive(Debug, Default)]
pub struct Tiles {
    width: f64,
    by_tile: HashMap<Tile, Vec<usize>>,
    positions: Vec<Vec2>,
}

impl Tiles {
    pub fn new(width: f64) -> Self {
        Self {
            width,
            ..Self::default()
        }
    }

    /// Sort the ships at `positions` (indexed as given) into tiles.
    pub fn fill(&mut self, positions: impl IntoIterator<Item = Vec2>) {
        self.by_tile.values_mut().for_each(Vec::clear);
        self.positions.clear();
        self.positions.extend(positions);
        for (i, &p) in self.positions.iter().enumerate() {
            self.by_tile
                .entry(tile_of(p, self.width))
                .or_default()
                .push(i);
        }
    }

    /// The indices of the ships within `range` (at most the tiles' width) of ship `i`,
    /// itself excluded, in increasing order of index.
    pub fn near(&self, i: usize, range: f64, out: &mut Vec<usize>) {
        out.clear();
        let p = self.positions[i];
        for t in block(tile_of(p, self.width)) {
            if let Some(v) = self.by_tile.get(&t) {
                out.extend(
                    v.iter()
                        .copied()
                        .filter(|&j| j != i && (self.positions[j] - p).norm() <= range),
                );
            }
        }
        out.sort_unstable();
    }

    /// The occupied tiles, in no particular order.
    pub fn occupied(&self) -> impl Iterator<Item = (Tile, &[usize])> {
        self.by_tile
            .iter()
            .filter(|(_, v)| !v.is_empty())
            .map(|(&t, v)| (t, v.as_slice()))
    }
}

/// One tile's picture of a step.
#[derive(Debug, Clone, PartialEq)]
pub struct Picture {
    pub tile: Tile,
    /// The states of the ships in the tile and its eight neighbours, in the order given.
    pub states: Vec<ShipState>,
    /// For this many steps after this one, no follower in the tile can come within
    /// `window` of another follower: its filter needs no picture until then.
    pub quiet: u32,
}

/// How quiet steps are judged ([`pictures`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quiet {
    /// The farthest (m) from a ship at which another gives its filter a plane, for every
    /// follower of the fleet.
    pub window: f64,
    /// The farthest (m) any ship moves in a step.
    pub reach: f64,
    /// The leader, known to every follower by its plan and not sensed.
    pub leader: u32,
}

/// The most quiet steps a picture promises.
pub const MAX_QUIET: u32 = 64;

/// The coordinator's sea-area pictures of one step: for every tile holding a ship, the
/// states of the ships in it and its eight neighbours (in the order given), and how many
/// steps stay quiet. A ship in the tile finds in it every ship within the tiles' width of
/// itself; one outside the block is farther than the width.
pub fn pictures(states: &[ShipState], width: f64, q: Quiet) -> Vec<Picture> {
    let mut tiles = Tiles::new(width);
    tiles.fill(states.iter().map(|s| s.pos));
    let mut out: Vec<Picture> = tiles
        .occupied()
        .map(|(t, own)| {
            let mut idx: Vec<usize> = block(t)
                .filter_map(|b| tiles.by_tile.get(&b))
                .flatten()
                .copied()
                .collect();
            idx.sort_unstable();
            // The nearest two followers, one of them in the tile (beyond the block: the
            // width at least).
            let mut nearest = width;
            for &i in own.iter().filter(|&&i| states[i].ship != q.leader) {
                for &j in idx
                    .iter()
                    .filter(|&&j| j != i && states[j].ship != q.leader)
                {
                    nearest = nearest.min((states[i].pos - states[j].pos).norm());
                }
            }
            // Each step two ships close by at most twice the reach; a step's margin.
            let steps = ((nearest - q.window) / (2.0 * q.reach)).floor() - 1.0;
            let quiet = steps.clamp(0.0, MAX_QUIET as f64) as u32;
            Picture {
                tile: t,
                states: idx.into_iter().map(|i| states[i]).collect(),
                quiet,
            }
        })
        .collect();
    out.sort_by_key(|p| p.tile);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn near_finds_exactly_the_ships_within_range_across_tile_borders() {
        let pts: Vec<Vec2> = (0..60)
            .map(|i| {
                let a = i as f64 * 0.7;
                Vec2::new(
                    100.0 + 37.0 * a.cos() * (i % 7) as f64,
                    -20.0 + 29.0 * a.sin() * (i % 5) as f64,
                )
            })
            .collect();
        let mut tiles = Tiles::new(25.0);
        tiles.fill(pts.iter().copied());
        let mut out = Vec::new();
        for i in 0..pts.len() {
            tiles.near(i, 25.0, &mut out);
            let brute: Vec<usize> = (0..pts.len())
                .filter(|&j| j != i && (pts[j] - pts[i]).norm() <= 25.0)
                .collect();
            assert_eq!(out, brute, "ship {i}");
        }
    }

    #[test]
    fn a_ship_hears_its_own_tile_and_the_ones_it_is_near() {
        assert_eq!(heard_tiles(Vec2::new(50.0, 50.0), 100.0), vec![(0, 0)]);
        assert_eq!(
            heard_tiles(Vec2::new(80.0, 50.0), 100.0),
            vec![(0, 0), (1, 0)]
        );
        assert_eq!(
            heard_tiles(Vec2::new(10.0, 90.0), 100.0),
            vec![(-1, 0), (-1, 1), (0, 0), (0, 1)]
        );
        // Sailing from one tile into the next, a ship hears the next one first.
        let mut heard = heard_tiles(Vec2::new(0.5, 0.5), 10.0);
        for i in 1..400 {
            let p = Vec2::new(0.5 + i as f64 * 0.07, 0.5 + i as f64 * 0.05);
            assert!(heard.contains(&tile_of(p, 10.0)), "at {p:?}");
            heard = heard_tiles(p, 10.0);
        }
    }

    #[test]
    fn a_ships_picture_holds_every_ship_within_the_width() {
        let states: Vec<ShipState> = (0..40)
            .map(|i| {
                let p = Vec2::new((i * 13 % 97) as f64 * 1.3 - 20.0, (i * 7 % 31) as f64 * 2.9);
                ShipState::at_rest(i + 1, p, Vec2::zeros())
            })
            .collect();
        let q = Quiet {
            window: 4.0,
            reach: 0.2,
            leader: 40,
        };
        let pics = pictures(&states, 25.0, q);
        for a in &states {
            let p = (pics.iter())
                .find(|p| p.tile == tile_of(a.pos, 25.0))
                .expect("a picture of its own tile");
            let pic = &p.states;
            for b in &states {
                if (a.pos - b.pos).norm() <= 25.0 {
                    assert!(
                        pic.iter().any(|s| s.ship == b.ship),
                        "{} misses {}",
                        a.ship,
                        b.ship
                    );
                }
            }
        }
    }
}
