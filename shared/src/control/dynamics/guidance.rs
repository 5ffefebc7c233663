//! The layer between the consensus law and a ship's actuators: velocity-vector tracking.
//! The law's commanded velocity over ground gives a desired heading (its direction) and
//! speed (its length, reduced by the cosine of the heading error so that a ship turns
//! before it speeds up); a heading controller asks for a yaw rate within the limit and a
//! speed controller for surge. The command is first corrected by the integral of the
//! velocity error over ground, which takes up a steady current or wind that no ship is
//! told of. For a hull both become a surge force and a yaw moment, allocated to the two
//! propellers with the turn first.

use super::hull::Hull;
use super::{wrap, Motion, Unicycle};
use crate::geometry::map::Vec2;

/// Controller gains and limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    /// Desired yaw rate per radian of heading error (1/s).
    pub heading: f64,
    /// Bandwidth of a hull's yaw-rate loop (1/s).
    pub yaw_rate: f64,
    /// Bandwidth of the speed loop (1/s).
    pub speed: f64,
    /// Integral gain on the velocity error over ground (1/s).
    pub speed_integral: f64,
    /// The yaw rate the guidance asks of a hull at most (rad/s).
    pub max_yaw_rate: f64,
    /// Below this commanded speed (m/s) the heading is held, not taken from the command.
    pub min_speed: f64,
}

impl Default for Gains {
    fn default() -> Self {
        Self {
            heading: 1.0,
            yaw_rate: 6.0,
            speed: 1.0,
            speed_integral: 0.3,
            max_yaw_rate: 0.3,
            min_speed: 0.2,
        }
    }
}

/// What the guidance remembers between steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Guidance {
    /// The heading last asked for (held while the command is too slow to have one).
    pub heading: Option<f64>,
    /// The integral of the velocity error over ground, world frame (m/s).
    pub integral: Vec2,
}

impl Default for Guidance {
    fn default() -> Self {
        Self {
            heading: None,
            integral: Vec2::zeros(),
        }
    }
}

/// Shaft speed commands, port and starboard (rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HullCommand {
    pub n: [f64; 2],
}

impl Guidance {
    /// Desired speed along the heading, and the heading error. The command is corrected
    /// by the integral of the velocity error over ground (world frame), so that a steady
    /// current, along or across, is taken up by pointing and speeding against it.
    fn aim(&mut self, g: &Gains, now: Motion, cmd: Option<Vec2>, max: f64, dt: f64) -> (f64, f64) {
        let Some(c) = cmd else {
            self.integral = Vec2::zeros();
            return (0.0, wrap(self.heading.unwrap_or(now.psi) - now.psi));
        };
        // Conditional integration (anti-windup): only while the ship points roughly where
        // it was asked to (in a turn the velocity lags the command by design), and within
        // half the top speed.
        let pointing = wrap(self.heading.unwrap_or(now.psi) - now.psi).abs() < 0.5;
        if pointing {
            let i = self.integral + (c - now.vel) * (g.speed_integral * dt);
            let cap = 0.5 * max;
            self.integral = if i.norm() > cap {
                i * (cap / i.norm())
            } else {
                i
            };
        }
        let target = c + self.integral;
        let speed = target.norm();
        if speed > g.min_speed {
            self.heading = Some(target.y.atan2(target.x));
        }
        let e = wrap(self.heading.unwrap_or(now.psi) - now.psi);
        ((speed * e.cos().max(0.0)).min(max), e)
    }

    /// A unicycle's surge speed through the water and yaw rate.
    pub fn unicycle(
        &mut self,
        m: &Unicycle,
        g: &Gains,
        now: Motion,
        cmd: Option<Vec2>,
        dt: f64,
    ) -> (f64, f64) {
        let (want, e) = self.aim(g, now, cmd, m.max_speed, dt);
        (want, (g.heading * e).clamp(-m.max_yaw_rate, m.max_yaw_rate))
    }

    /// A hull's shaft speeds: a yaw moment for the wanted yaw rate (feed-forward of the
    /// damping plus rate feedback) and a surge force for the wanted speed (feed-forward of
    /// the damping plus speed feedback on the surge `u`), allocated with the moment first
    /// when the propellers saturate.
    pub fn hull(
        &mut self,
        h: &Hull,
        g: &Gains,
        now: Motion,
        u: f64,
        cmd: Option<Vec2>,
        dt: f64,
    ) -> HullCommand {
        let max_speed = h.steady_surge(h.props.n_max);
        let (want, e) = self.aim(g, now, cmd, max_speed, dt);
        // A fast hull turning with sway meets a destabilising (Munk) moment that grows
        // with u v and can outgrow what the propellers' difference holds: as the yaw rate
        // nears the limit, the speed asked for falls to nothing at the limit.
        let near = (now.r.abs() / g.max_yaw_rate - 0.8) / 0.2;
        let want = want * (1.0 - near).clamp(0.0, 1.0);
        let r_d = (g.heading * e).clamp(-g.max_yaw_rate, g.max_yaw_rate);
        let (m, d) = (&h.m, &h.d);
        let tau_n = d[(2, 2)] * r_d
            + h.yaw_quadratic * r_d.abs() * r_d
            + m[(2, 2)] * g.yaw_rate * (r_d - now.r);
        let tau_x = d[(0, 0)] * want + m[(0, 0)] * g.speed * (want - u);
        allocate(h, tau_x, tau_n)
    }
}

/// Thrusts for surge force `tau_x` and yaw moment `tau_n`: the moment is kept whole as far
/// as the propellers allow, the force reduced to what is left.
pub fn allocate(h: &Hull, tau_x: f64, tau_n: f64) -> HullCommand {
    let p = &h.props;
    let (t_max, t_min) = p.thrust_range();
    // Half the thrust difference makes the moment: T_stbd - T_port = tau_n / y, kept
    // within the smaller of the two directions' thrust, so that a turn either way has the
    // same authority and leaves room for surge.
    let most = t_max.min(-t_min);
    let half_diff = (tau_n / (2.0 * p.y)).clamp(-most, most);
    let lo = t_min + half_diff.abs();
    let hi = t_max - half_diff.abs();
    let half_sum = (tau_x / 2.0).clamp(lo.min(hi), hi.max(lo));
    HullCommand {
        n: [
            p.speed_for(half_sum - half_diff),
            p.speed_for(half_sum + half_diff),
        ],
    }
}
