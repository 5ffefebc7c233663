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
    let slowness = |i: usize| 1.0 / speed(fields.distance_at(i / cols, i % cols), full);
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
        let path = wavefront_path(&map, &fields, start, goal).unwrap();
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
    fn a_goal_walled_off_is_unreachable() {
        let wall = [Obstacle::Rect {
            min: Vec2::new(190.0, 0.0),
            max: Vec2::new(210.0, 100.0),
        }];
        let map = GridMap::from_obstacles(400.0, 100.0, 1.0, &wall).unwrap();
        let fields = Fields::new(&map, PotentialParams::default());
        let e = wavefront_path(&map, &fields, Vec2::new(20.0, 50.0), Vec2::new(380.0, 50.0));
        assert!(matches!(e, Err(NavError::Unreachable { .. })));
    }
}
