//! The water around the leader's plan: its clearance `c(s)` sampled along the path once at
//! set-up, and the test that a point is water by it. Any point within `c(s) - m` of the
//! path's point `p(s)` is water at least `m` from land (the triangle inequality), and the
//! path itself keeps `min_clearance`, so a follower that falls in behind the leader along
//! its wake ([`crate::control::ship`]'s trail) sails where the leader sailed.

use crate::geometry::field::Fields;
use crate::geometry::map::Vec2;
use crate::planning::planner::TimedPath;

/// Metres between two samples of the clearance.
pub const STATION: f64 = 1.0;

/// The plan's clearance, one sample per [`STATION`] of arc length.
#[derive(Debug, Clone, PartialEq)]
pub struct Corridor {
    clear: Vec<f64>,
    /// The distance field's cap: a clearance this large may be larger.
    band: f64,
    length: f64,
    speed: f64,
}

impl Corridor {
    /// Sample `fields`' clearance along `path` (the distances between cell centres, less a
    /// cell's half diagonal, so that it is a lower bound on the distance to the land's
    /// squares).
    pub fn new(path: &TimedPath, fields: &Fields, resolution: f64) -> Self {
        let length = path.length();
        let speed = path.speed();
        let n = (length / STATION).ceil() as usize + 1;
        let mut cursor = 0;
        let slack = resolution * std::f64::consts::SQRT_2;
        let clear = (0..n)
            .map(|i| {
                let s = (i as f64 * STATION).min(length);
                let p = path.position_from(s / speed, &mut cursor);
                (fields.clearance(p) - slack).max(0.0)
            })
            .collect();
        Self {
            clear,
            band: fields.band() - slack,
            length,
            speed,
        }
    }

    pub fn length(&self) -> f64 {
        self.length
    }

    /// The arc length the leader has sailed at time `t`.
    pub fn station_at(&self, t: f64) -> f64 {
        (t * self.speed).clamp(0.0, self.length)
    }

    /// The time at which the plan is at arc length `s`.
    pub fn time_of(&self, s: f64) -> f64 {
        s.clamp(0.0, self.length) / self.speed
    }

    /// A lower bound on the clearance at arc length `s`: the nearest sample less the
    /// distance to it (the clearance is 1-Lipschitz along a path parameterised by arc
    /// length).
    pub fn clearance(&self, s: f64) -> f64 {
        let s = s.clamp(0.0, self.length);
        let i = ((s / STATION).round() as usize).min(self.clear.len() - 1);
        self.clear[i] - (s - i as f64 * STATION).abs()
    }

    /// Whether `q` is within the clear disc of the plan's point `at` = p(s), keeping
    /// `margin`; a disc as large as the distance field's cap holds anything within it.
    pub fn holds(&self, s: f64, at: Vec2, q: Vec2, margin: f64) -> bool {
        let c = self.clearance(s);
        (q - at).norm() <= c - margin || (c >= self.band && (q - at).norm() <= c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::field::PotentialParams;
    use crate::geometry::map::GridMap;

    #[test]
    fn the_clearance_along_a_path_down_a_channel_is_its_distance_to_the_banks() {
        // 100 m x 40 m, land below y = 10 and above y = 30; the path along y = 20.
        let (rows, cols) = (40, 100);
        let cells = (0..rows * cols)
            .map(|i| {
                let row = i / cols;
                !(10..30).contains(&row)
            })
            .collect();
        let map = GridMap::from_cells(rows, cols, 1.0, cells).unwrap();
        let fields = Fields::new(&map, PotentialParams::default());
        let path = TimedPath::from_polyline(vec![Vec2::new(5.0, 20.0), Vec2::new(95.0, 20.0)], 2.0);
        let c = Corridor::new(&path, &fields, 1.0);
        // The field reads 10 m there (between the centres of the water cells beside the
        // path and the banks' at y = 9.5 and 30.5), less a cell's diagonal: below the
        // 10 m to the banks' squares.
        let want = 10.0 - 2f64.sqrt();
        assert!(
            (c.clearance(45.0) - want).abs() < 1e-9,
            "{}",
            c.clearance(45.0)
        );
        let at = path.position(45.0 / 2.0);
        assert!(c.holds(45.0, at, at + Vec2::new(0.0, 7.5), 1.0));
        assert!(!c.holds(45.0, at, at + Vec2::new(0.0, 7.7), 1.0));
        assert_eq!(c.station_at(10.0), 20.0);
        assert_eq!(c.time_of(20.0), 10.0);
    }
}
