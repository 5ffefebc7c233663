//! Where each ship has been, thinned for drawing: a point when the ship has moved far
//! enough since the last one, and at most [`MAX_POINTS`] a ship (beyond, every other point
//! goes: the older part of a long trail is coarser), so that a long run with many ships
//! stays light.

use std::collections::BTreeMap;

use serde::Serialize;
use shared::control::graph::ShipId;
use shared::control::ship::ShipState;

pub const MAX_POINTS: usize = 4000;

#[derive(Debug, Clone, Serialize)]
pub struct Trails {
    /// Bumped when the trails are started over (a replay seeking back).
    pub epoch: u64,
    /// Minimum distance between two points of a trail, in metres.
    pub spacing: f64,
    pub ships: BTreeMap<ShipId, Vec<[f64; 2]>>,
}

impl Trails {
    /// Trails on a map of `width` x `height` metres.
    pub fn new(width: f64, height: f64) -> Self {
        Self {
            epoch: 0,
            spacing: (width.hypot(height) / 1500.0).max(0.05),
            ships: BTreeMap::new(),
        }
    }

    pub fn push(&mut self, st: &ShipState) {
        let p = [st.pos.x, st.pos.y];
        let trail = self.ships.entry(st.ship).or_default();
        let far = trail
            .last()
            .is_none_or(|q| (p[0] - q[0]).hypot(p[1] - q[1]) >= self.spacing);
        if far {
            trail.push(p);
        }
        if trail.len() > MAX_POINTS {
            let kept: Vec<[f64; 2]> = trail.iter().step_by(2).copied().collect();
            *trail = kept;
        }
    }

    /// Start over (a replay that seeks back).
    pub fn clear(&mut self) {
        self.ships.clear();
        self.epoch += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::geometry::map::Vec2;

    #[test]
    fn a_trail_keeps_points_far_enough_apart_and_stays_bounded() {
        let mut t = Trails::new(1500.0, 0.0);
        assert!((t.spacing - 1.0).abs() < 1e-12);
        for k in 0..100_000 {
            let st = ShipState::at_rest(1, Vec2::new(k as f64 * 0.25, 0.0), Vec2::zeros());
            t.push(&st);
        }
        let trail = &t.ships[&1];
        assert!(trail.len() <= MAX_POINTS, "{}", trail.len());
        assert!(trail.len() > MAX_POINTS / 4);
        assert!(trail.windows(2).all(|w| w[1][0] - w[0][0] >= 1.0));
        assert_eq!(trail[0], [0.0, 0.0]);
    }
}
