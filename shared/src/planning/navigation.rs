//! A navigation function without local minima: a wavefront (Dijkstra on the 8-connected
//! grid) from the goal over a speed map made from the distance field, in the spirit of
//! fast marching square (FM², the family behind Liu 2015, which the thesis cites). The
//! speed grows with the distance to land up to the potential's influence distance
//! `s (d0 - 1)`, so the path keeps the clearance the potential asks for wherever the water
//! allows, and runs down the middle of channels narrower than that. Every water cell
//! reached has a strictly decreasing chain of neighbours to the goal, so following it
//! cannot be trapped: there is no local minimum by construction.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::geometry::field::Fields;
use crate::geometry::map::{GridMap, LandMask, Vec2};

/// Why the wavefront found no path.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NavError {
    #[error("no water path joins the start ({x:.2}, {y:.2}) to the goal")]
    Unreachable { x: f64, y: f64 },
}

/// The slowest speed, relative, right next to land (never zero: a cell between two
/// shores still conducts the wave).
const MIN_SPEED: f64 = 0.02;

/// How much slower the wave crosses water nearer land than the clearance asked for.
const NEAR_LAND_PENALTY: f64 = 1e4;

#[derive(Clone, Copy, PartialEq)]
struct Item {
    time: f64,
    cell: usize,
}

impl Eq for Item {}

impl Ord for Item {
    fn cmp(&self, other: &Self) -> Ordering {
        // A min-heap on time; ties by cell for a deterministic order.
        other
            .time
            .total_cmp(&self.time)
            .then_with(|| other.cell.cmp(&self.cell))
    }
}

impl PartialOrd for Item {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Relative speed at a distance `d` from land, saturating at `full` metres.
fn speed(d: f64, full: f64) -> f64 {
    (d / full).clamp(MIN_SPEED, 1.0)
}

/// The raw path from `start` to `goal` (cell centres, then the goal itself), following
/// the wavefront's arrival times down from the start.
pub fn wavefront_path(
    map: &GridMap,
    fields: &Fields,
    start: Vec2,
    goal: Vec2,
    clearance: f64,
) -> Result<Vec<Vec2>, NavError> {
    let (rows, cols, res) = (map.rows(), map.cols(), map.resolution());
    let unreachable = NavError::Unreachable {
        x: start.x,
        y: start.y,
    };
    let (Some(s), Some(g)) = (map.cell_of(start), map.cell_of(goal)) else {
        return Err(unreachable);
    };
    let land = map.land();
    let full = fields.params.influence_distance().max(res);
    // Water nearer land than `clearance` is crossed only where there is no other way.
    let slowness = |i: usize| {
        let d = fields.distance_at(i / cols, i % cols);
        let s = 1.0 / speed(d, full);
        if d < clearance {
            s * NEAR_LAND_PENALTY
        } else {
            s
        }
    };
    let n = rows * cols;
    let mut time = vec![f64::INFINITY; n];
    let mut next = vec![usize::MAX; n];
    let (start_cell, goal_cell) = (s.0 * cols + s.1, g.0 * cols + g.1);
    time[goal_cell] = 0.0;
    let mut heap = BinaryHeap::new();
    heap.push(Item {
        time: 0.0,
        cell: goal_cell,
    });
    while let Some(Item { time: t, cell }) = heap.pop() {
        if t > time[cell] {
            continue;
        }
        if cell == start_cell {
            break;
        }
        for (j, len) in water_steps(land, rows, cols, cell) {
            let tj = t + len * res * 0.5 * (slowness(cell) + slowness(j));
            if tj < time[j] {
                time[j] = tj;
                next[j] = cell;
                heap.push(Item { time: tj, cell: j });
            }
        }
    }
    if !time[start_cell].is_finite() {
        return Err(unreachable);
    }
    let mut path = vec![start];
    let mut cell = start_cell;
    while cell != goal_cell {
        cell = next[cell];
        path.push(map.centre(cell / cols, cell % cols));
    }
    path.pop();
    path.push(goal);
    Ok(path)
}

/// The water cells one step from `cell` (8-connected, a diagonal not cutting a corner of
/// land), with the step's length in cells.
fn water_steps(
    land: &LandMask,
    rows: usize,
    cols: usize,
    cell: usize,
) -> impl Iterator<Item = (usize, f64)> + '_ {
    const STEPS: [(isize, isize, f64); 8] = [
        (-1, 0, 1.0),
        (1, 0, 1.0),
        (0, -1, 1.0),
        (0, 1, 1.0),
        (-1, -1, std::f64::consts::SQRT_2),
        (-1, 1, std::f64::consts::SQRT_2),
        (1, -1, std::f64::consts::SQRT_2),
        (1, 1, std::f64::consts::SQRT_2),
    ];
    let (r, c) = ((cell / cols) as isize, (cell % cols) as isize);
    STEPS.into_iter().filter_map(move |(dr, dc, len)| {
        let (nr, nc) = (r + dr, c + dc);
        if nr < 0 || nc < 0 || nr >= rows as isize || nc >= cols as isize {
            return None;
        }
        let j = nr as usize * cols + nc as usize;
        let corner = |a: usize, b: usize| land[a] || land[b];
        let cut = dr != 0
            && dc != 0
            && corner(
                r as usize * cols + nc as usize,
                nr as usize * cols + c as usize,
            );
        (!land[j] && !cut).then_some((j, len))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::field::PotentialParams;
    use crate::geometry::map::Obstacle;

    #[test]
    fn the_wavefront_leaves_a_bay_that_traps_the_gradient_descent() {
        // A U-shaped bay open towards the start (west), the goal behind it (east).
        let bay = [
            Obstacle::Rect {
                min: Vec2::new(250.0, 120.0),
                max: Vec2::new(270.0, 330.0),
            },
            Obstacle::Rect {
                min: Vec2::new(150.0, 120.0),
                max: Vec2::new(270.0, 140.0),
            },
            Obstacle::Rect {
                min: Vec2::new(150.0, 310.0),
                max: Vec2::new(270.0, 330.0),
            },
        ];
        let map = GridMap::from_obstacles(400.0, 450.0, 1.0, &bay).unwrap();
        let fields = Fields::new(&map, PotentialParams::default());
        let (start, goal) = (Vec2::new(30.0, 225.0), Vec2::new(370.0, 225.0));
        let path = wavefront_path(&map, &fields, start, goal, 0.0).unwrap();
        assert_eq!((path[0], *path.last().unwrap()), (start, goal));
        assert!(path.iter().all(|p| map.is_water(*p)));
        // It goes round the bay, never into it.
        assert!(!path
            .iter()
            .any(|p| p.x > 160.0 && p.x < 250.0 && p.y > 150.0 && p.y < 300.0));
        // Each step is one cell (but the hops from the exact start and to the exact goal).
        for w in path.windows(2).skip(1).take(path.len() - 3) {
            assert!((w[1] - w[0]).norm() <= 1.5, "{w:?}");
        }
    }

    #[test]
    fn the_wavefront_keeps_the_clearance_asked_for_where_there_is_another_way() {
        // A wall across the map with a 6 m gap on the straight line, and a wide way round
        // it to the north; then the same wall without the way round.
        let clear = |fields: &Fields, path: &[Vec2]| {
            (path.iter())
                .map(|p| fields.clearance(*p))
                .fold(f64::INFINITY, f64::min)
        };
        let (start, goal) = (Vec2::new(20.0, 40.0), Vec2::new(180.0, 40.0));
        let wall = |top: f64| {
            [
                Obstacle::Rect {
                    min: Vec2::new(95.0, 0.0),
                    max: Vec2::new(105.0, 37.0),
                },
                Obstacle::Rect {
                    min: Vec2::new(95.0, 43.0),
                    max: Vec2::new(105.0, top),
                },
            ]
        };
        // A short influence (5 m): the wave runs at full speed almost everywhere.
        let params = PotentialParams {
            scale: 5.0,
            ..PotentialParams::default()
        };
        let map = GridMap::from_obstacles(200.0, 140.0, 1.0, &wall(100.0)).unwrap();
        let fields = Fields::new(&map, params);
        let near = wavefront_path(&map, &fields, start, goal, 0.0).unwrap();
        assert!(
            clear(&fields, &near) < 5.0,
            "the short way is through the gap"
        );
        let wide = wavefront_path(&map, &fields, start, goal, 8.0).unwrap();
        assert!(clear(&fields, &wide[1..wide.len() - 1]) >= 8.0 - 1e-9);
        // Without the way round, the gap is crossed all the same.
        let map = GridMap::from_obstacles(200.0, 140.0, 1.0, &wall(140.0)).unwrap();
        let fields = Fields::new(&map, params);
        let only = wavefront_path(&map, &fields, start, goal, 8.0).unwrap();
        assert!(only
            .iter()
            .any(|p| (p.x - 100.0).abs() < 1.0 && (p.y - 40.0).abs() < 3.0));
    }

    #[test]
    fn a_goal_walled_off_is_unreachable() {
        let wall = [Obstacle::Rect {
            min: Vec2::new(190.0, 0.0),
            max: Vec2::new(210.0, 100.0),
        }];
        let map = GridMap::from_obstacles(400.0, 100.0, 1.0, &wall).unwrap();
        let fields = Fields::new(&map, PotentialParams::default());
        let e = wavefront_path(
            &map,
            &fields,
            Vec2::new(20.0, 50.0),
            Vec2::new(380.0, 50.0),
            0.0,
        );
        assert!(matches!(e, Err(NavError::Unreachable { .. })));
    }
}
