//! Vector obstacles to a land mask, row by row: each obstacle's runs of cells on a row
//! come from its crossings of the row's centre line, exactly as the per-cell test.

use super::{cell_centre, Obstacle, Vec2};
use crate::geometry::mask::LandMask;

/// The land mask of `obstacles`, row by row: each obstacle's runs of cells on a row are
/// found from its crossings of the row's centre line, so a cell is land exactly when
/// [`Obstacle::contains`] says so of its centre (the same float comparisons), at the cost
/// of the obstacles' edges per row instead of per cell.
pub(crate) fn rasterise(rows: usize, cols: usize, res: f64, obstacles: &[Obstacle]) -> LandMask {
    let mut land = LandMask::water(rows * cols);
    let x_of = |c: usize| (c as f64 + 0.5) * res;
    let spans: Vec<(f64, f64)> = obstacles.iter().map(Obstacle::y_span).collect();
    let mut crossings = Vec::new();
    for r in 0..rows {
        let y = cell_centre(rows, res, r, 0).y;
        let base = r * cols;
        for (o, &(y0, y1)) in obstacles.iter().zip(&spans) {
            if y < y0 || y > y1 {
                continue;
            }
            crossings.clear();
            match o {
                Obstacle::Rect { min, max } => {
                    if let Some((a, b)) = column_run(cols, x_of, |x| x >= min.x, |x| x <= max.x) {
                        land.set_range(base + a, base + b);
                    }
                }
                Obstacle::Circle { center, radius } => {
                    let dy = y - center.y;
                    let inside = |x: f64| {
                        let dx = x - center.x;
                        dx * dx + dy * dy <= radius * radius
                    };
                    let run = column_run(
                        cols,
                        x_of,
                        |x| x >= center.x || inside(x),
                        |x| x <= center.x || inside(x),
                    );
                    // When the row misses the disc only a column at the centre's x passes
                    // both; when it crosses, every column of the run is inside.
                    if let Some((a, b)) = run.filter(|&(a, _)| inside(x_of(a))) {
                        land.set_range(base + a, base + b);
                    }
                }
                Obstacle::Polygon { points } => {
                    let n = points.len();
                    let mut j = n - 1;
                    for i in 0..n {
                        let (a, b) = (points[i], points[j]);
                        if (a.y > y) != (b.y > y) {
                            crossings.push(a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y));
                        }
                        j = i;
                    }
                    crossings.sort_by(f64::total_cmp);
                    fill_polygon_row(&mut land, base, cols, x_of, &crossings);
                }
            }
        }
    }
    land
}

/// The land mask of `polygons`, each a list of rings (an outer ring and its holes, in any
/// order and winding): a cell is land when its centre is inside an odd number of one
/// polygon's rings (the even-odd rule over the rings, with [`Obstacle::contains`]'s
/// comparisons), for any polygon. The crossings are bucketed edge by edge into the rows
/// they cross, so a long coastline costs its crossings, not its edges times the rows.
pub(crate) fn rasterise_rings(
    rows: usize,
    cols: usize,
    res: f64,
    polygons: &[Vec<Vec<Vec2>>],
) -> LandMask {
    let mut land = LandMask::water(rows * cols);
    let x_of = |c: usize| (c as f64 + 0.5) * res;
    let y_of = |r: usize| cell_centre(rows, res, r, 0).y;
    let mut crossings: Vec<(usize, f64)> = Vec::new();
    let mut row: Vec<f64> = Vec::new();
    for polygon in polygons {
        crossings.clear();
        for ring in polygon {
            let n = ring.len();
            if n < 2 {
                continue;
            }
            let mut j = n - 1;
            for i in 0..n {
                let (a, b) = (ring[i], ring[j]);
                j = i;
                let (lo, hi) = (a.y.min(b.y), a.y.max(b.y));
                // A level edge (or one with a NaN end) crosses no row centre.
                if lo.partial_cmp(&hi) != Some(std::cmp::Ordering::Less) {
                    continue;
                }
                // Rows whose centre may lie in [lo, hi), widened by one each way; the exact
                // test decides.
                let top = rows as f64 - 0.5 - hi / res - 1.0;
                let bottom = rows as f64 - 0.5 - lo / res + 1.0;
                if bottom < 0.0 || top > rows as f64 {
                    continue;
                }
                let first = top.max(0.0) as usize;
                let last = (bottom.min(rows as f64 - 1.0)).max(0.0) as usize;
                for r in first..=last {
                    let y = y_of(r);
                    if (a.y > y) != (b.y > y) {
                        crossings.push((r, a.x + (y - a.y) * (b.x - a.x) / (b.y - a.y)));
                    }
                }
            }
        }
        crossings.sort_by(|p, q| p.0.cmp(&q.0).then(p.1.total_cmp(&q.1)));
        let mut k = 0;
        while k < crossings.len() {
            let r = crossings[k].0;
            row.clear();
            while k < crossings.len() && crossings[k].0 == r {
                row.push(crossings[k].1);
                k += 1;
            }
            fill_polygon_row(&mut land, r * cols, cols, x_of, &row);
        }
    }
    land
}

/// Columns `a..b` whose centre passes both `from` (true from some column on) and `to`
/// (true up to some column), or `None` when no column does.
fn column_run(
    cols: usize,
    x_of: impl Fn(usize) -> f64,
    from: impl Fn(f64) -> bool,
    to: impl Fn(f64) -> bool,
) -> Option<(usize, usize)> {
    let a = partition(cols, |c| !from(x_of(c)));
    let b = partition(cols, |c| to(x_of(c)));
    (a < b).then_some((a, b))
}

/// The first column in `0..cols` for which `pred` is false, `pred` being true then
/// false along the row.
fn partition(cols: usize, pred: impl Fn(usize) -> bool) -> usize {
    let (mut lo, mut hi) = (0, cols);
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if pred(mid) {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    lo
}

/// Set the cells of one row that a polygon with these sorted crossings covers: a centre x
/// is inside when an odd number of crossings are greater than x, as in
/// [`Obstacle::contains`].
fn fill_polygon_row(
    land: &mut LandMask,
    base: usize,
    cols: usize,
    x_of: impl Fn(usize) -> f64,
    crossings: &[f64],
) {
    let m = crossings.len();
    // Walking from the right: beyond the last crossing none are greater (outside); between
    // crossing m-1 and m-2 one is (inside) and so on. Inside runs are the x with
    // crossings[m-2k-2] <= x < crossings[m-2k-1].
    let mut hi = m;
    while hi >= 1 {
        let upper = crossings[hi - 1];
        let lower = if hi >= 2 {
            Some(crossings[hi - 2])
        } else {
            None
        };
        let b = partition(cols, |c| x_of(c) < upper);
        let a = lower.map_or(0, |l| partition(cols, |c| x_of(c) < l));
        if a < b {
            land.set_range(base + a, base + b);
        }
        if hi < 2 {
            break;
        }
        hi -= 2;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::map::Vec2;

    /// The scanline rasteriser against the per-cell test it replaces, on random rects,
    /// discs and polygons (self-intersecting ones too), with edges on cell centres.
    #[test]
    fn rasterised_obstacles_match_the_per_cell_containment_test() {
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = move |scale: f64| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            // Quarter-cell steps so that many edges fall exactly on cell centres.
            ((seed >> 11) % (scale as u64 * 4 + 1)) as f64 * 0.25
        };
        let (rows, cols, res) = (37, 53, 1.0);
        for _ in 0..200 {
            let mut obstacles = Vec::new();
            for kind in 0..3 {
                let o = match kind {
                    0 => {
                        let (x, y) = (next(60.0) - 5.0, next(45.0) - 5.0);
                        Obstacle::Rect {
                            min: Vec2::new(x, y),
                            max: Vec2::new(x + next(20.0), y + next(20.0)),
                        }
                    }
                    1 => Obstacle::Circle {
                        center: Vec2::new(next(60.0) - 5.0, next(45.0) - 5.0),
                        radius: next(15.0) + 0.25,
                    },
                    _ => Obstacle::Polygon {
                        points: (0..3 + next(1.5) as usize * 2)
                            .map(|_| Vec2::new(next(60.0) - 5.0, next(45.0) - 5.0))
                            .collect(),
                    },
                };
                obstacles.push(o);
            }
            let fast = rasterise(rows, cols, res, &obstacles);
            for r in 0..rows {
                for c in 0..cols {
                    let p = cell_centre(rows, res, r, c);
                    let slow = obstacles.iter().any(|o| o.contains(p));
                    assert_eq!(fast.get(r * cols + c), slow, "{obstacles:?} at {r},{c}");
                }
            }
        }
    }

    /// The ring rasteriser against the even-odd rule over each polygon's rings, cell by
    /// cell, on random polygons of one to three rings (crossing each other, leaving the
    /// grid, edges on cell centres) and rings of two points or one.
    #[test]
    fn rasterised_rings_match_the_even_odd_rule_over_each_polygons_rings() {
        let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = move |scale: f64| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            ((seed >> 11) % (scale as u64 * 4 + 1)) as f64 * 0.25
        };
        let (rows, cols, res) = (29, 41, 1.0);
        let (mut rings, mut land) = (0, 0);
        for _ in 0..300 {
            // next(2.0) as usize is 0, 1 or 2.
            let polygons: Vec<Vec<Vec<Vec2>>> = (0..1 + next(2.0) as usize)
                .map(|_| {
                    (0..1 + next(2.0) as usize)
                        .map(|_| {
                            (0..1 + next(2.0) as usize * 3)
                                .map(|_| Vec2::new(next(50.0) - 5.0, next(36.0) - 4.0))
                                .collect()
                        })
                        .collect()
                })
                .collect();
            let fast = rasterise_rings(rows, cols, res, &polygons);
            for r in 0..rows {
                for c in 0..cols {
                    let p = cell_centre(rows, res, r, c);
                    let slow = polygons.iter().any(|rings| {
                        rings
                            .iter()
                            .filter(|ring| ring.len() >= 3)
                            .filter(|ring| {
                                Obstacle::Polygon {
                                    points: ring.to_vec(),
                                }
                                .contains(p)
                            })
                            .count()
                            % 2
                            == 1
                    });
                    assert_eq!(fast.get(r * cols + c), slow, "{polygons:?} at {r},{c}");
                    land += usize::from(slow);
                }
            }
            rings += polygons.iter().map(Vec::len).sum::<usize>();
        }
        assert!(
            rings > 600 && land > 10_000,
            "{rings} rings, {land} land cells"
        );
    }
}
