//! Formation shapes and the adaptive deviation of eqs. 3.12-3.17: a follower moves its
//! deviation from the normal shape S1 towards the safe shape S2 in proportion to the
//! repulsive force it feels along the S1 -> S2 direction, bounded between the two shapes
//! and rate-limited.

use crate::geometry::map::Vec2;

/// The frame the deviations are written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Frame {
    /// World axes (the thesis): a V stays pointed east whatever the channel does.
    #[default]
    World,
    /// The leader's path frame: x along the planned path's tangent, y to port.
    Path,
}

/// `v` in world axes when written in a frame at heading `theta` (counter-clockwise).
pub fn to_world(v: Vec2, theta: f64) -> Vec2 {
    let (c, s) = (theta.cos(), theta.sin());
    Vec2::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

/// `v` (world axes) written in a frame at heading `theta`.
pub fn from_world(v: Vec2, theta: f64) -> Vec2 {
    to_world(v, -theta)
}

/// Adaptation parameters; `Default` gives the thesis values (appendix E-3, E-1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptParams {
    /// Gain k_x = k_y of eqs. 3.12-3.13 (E-3: 100).
    pub gain: f64,
    /// Maximum deviation rate per axis in m/s (eqs. 3.16-3.17, E-1: 2.5).
    pub max_rate: f64,
    /// `false` keeps the deviations fixed at the normal shape (thesis section 3.2.2).
    pub adaptive: bool,
}

impl Default for AdaptParams {
    fn default() -> Self {
        Self {
            gain: 100.0,
            max_rate: 2.5,
            adaptive: true,
        }
    }
}

/// Target deviation for a follower feeling repulsive force `force` (eqs. 3.12-3.15).
///
/// With `F = safe - normal` and θ the angle between the force R and F, the deviation moves
/// from the normal shape by `gain * |R| cos θ` along F/|F| (this is `gain * (R . F/|F|)`,
/// eqs. 3.12-3.13 with φ the angle of F), bounded between the two shapes (3.14-3.15).
/// A force pointing away from S2 leaves the follower in S1.
pub fn target_deviation(normal: Vec2, safe: Vec2, force: Vec2, p: &AdaptParams) -> Vec2 {
    target_deviation_by(normal, Shift::between(normal, safe), force, p)
}

/// The way from S1 to S2 of one follower: the unit direction and the length of
/// `safe - normal`, the same at every step (a square root and a division the law need
/// not repeat). `None` when the two shapes coincide.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shift {
    dir: Vec2,
    len: f64,
}

impl Shift {
    pub fn between(normal: Vec2, safe: Vec2) -> Option<Self> {
        let f = safe - normal;
        let len = f.norm();
        if len < 1e-12 {
            return None;
        }
        Some(Self { dir: f / len, len })
    }
}

/// [`target_deviation`] with the shapes' [`Shift`] computed once.
#[inline]
pub fn target_deviation_by(
    normal: Vec2,
    shift: Option<Shift>,
    force: Vec2,
    p: &AdaptParams,
) -> Vec2 {
    let Some(Shift { dir, len }) = shift.filter(|_| p.adaptive) else {
        return normal;
    };
    let along = (p.gain * force.dot(&dir)).clamp(0.0, len);
    normal + dir * along
}

/// Rate-limited update (eqs. 3.16-3.17): returns the new deviation and the rate used.
pub fn rate_limited(current: Vec2, target: Vec2, max_rate: f64, dt: f64) -> (Vec2, Vec2) {
    let rate = ((target - current) / dt).map(|v| v.clamp(-max_rate, max_rate));
    (current + rate * dt, rate)
}

#[cfg(test)]
mod tests {
    use super::*;

    const S1: Vec2 = Vec2::new(-50.0, 100.0);
    const S2: Vec2 = Vec2::new(-50.0, 0.0);

    #[test]
    fn no_force_keeps_the_normal_shape() {
        let p = AdaptParams::default();
        assert_eq!(target_deviation(S1, S2, Vec2::zeros(), &p), S1);
    }

    #[test]
    fn force_towards_the_safe_shape_moves_proportionally_and_saturates_at_s2() {
        let p = AdaptParams::default();
        // Obstacle above follower 1: force points down, as does S2 - S1.
        let t = target_deviation(S1, S2, Vec2::new(3.0, -0.3), &p);
        assert!((t - Vec2::new(-50.0, 70.0)).norm() < 1e-9, "{t:?}");
        let t = target_deviation(S1, S2, Vec2::new(0.0, -5.0), &p);
        assert_eq!(t, S2);
    }

    #[test]
    fn force_away_from_the_safe_shape_stays_at_s1() {
        let p = AdaptParams::default();
        assert_eq!(target_deviation(S1, S2, Vec2::new(0.0, 2.0), &p), S1);
    }

    #[test]
    fn fixed_mode_ignores_the_force() {
        let p = AdaptParams {
            adaptive: false,
            ..Default::default()
        };
        assert_eq!(target_deviation(S1, S2, Vec2::new(0.0, -5.0), &p), S1);
    }

    #[test]
    fn diagonal_shapes_move_along_the_line_between_them() {
        let p = AdaptParams::default();
        let (s1, s2) = (Vec2::new(-25.0, -50.0), Vec2::new(-12.5, 0.0));
        let t = target_deviation(s1, s2, Vec2::new(0.0, 0.1), &p);
        let f = (s2 - s1).normalize();
        let expected = s1 + f * (100.0 * 0.1 * f.y);
        assert!((t - expected).norm() < 1e-9);
        // Stays on the segment between the shapes.
        let cross = (t - s1).perp(&(s2 - s1));
        assert!(cross.abs() < 1e-9);
    }

    #[test]
    fn rate_limit_caps_each_axis() {
        let (d, r) = rate_limited(S1, S2, 2.5, 0.1);
        assert_eq!(r, Vec2::new(0.0, -2.5));
        assert!((d - Vec2::new(-50.0, 99.75)).norm() < 1e-12);
        let (d, r) = rate_limited(S1, S1 + Vec2::new(0.1, 0.0), 2.5, 0.1);
        assert!((d - (S1 + Vec2::new(0.1, 0.0))).norm() < 1e-12);
        assert!((r.x - 1.0).abs() < 1e-9);
    }
}
