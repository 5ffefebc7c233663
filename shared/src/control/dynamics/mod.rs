//! Ship motion models under the consensus law: the thesis's fully actuated point
//! (ẋ = u), a unicycle with speed, acceleration and turn-rate limits, and Fossen's 3-DOF
//! hull with propellers (the Otter, or any hull given in the file). The law's commanded
//! velocity goes through a guidance layer ([`guidance`]) that turns it into what the
//! model accepts; the model then moves the ship through the current and the wind, which
//! neither the law nor the guidance is told.

pub mod current;
pub mod guidance;
pub mod hull;

use std::sync::Arc;

use nalgebra::Vector3;

use crate::geometry::map::Vec2;
use guidance::{Gains, Guidance, HullCommand};
use hull::Hull;

/// The ships' motion model and the guidance that drives it.
#[derive(Debug, Clone, PartialEq)]
pub struct DynamicsSpec {
    pub model: Model,
    pub gains: Gains,
    /// A kinetic leader's command is its timed path's velocity plus this gain (1/s) times
    /// its distance from the path's point of the moment.
    pub path_gain: f64,
}

impl Default for DynamicsSpec {
    fn default() -> Self {
        Self {
            model: Model::Point,
            gains: Gains::default(),
            path_gain: 0.5,
        }
    }
}

/// A unicycle's limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unicycle {
    /// Surge speed through the water, `0..=max_speed` (m/s).
    pub max_speed: f64,
    /// Surge acceleration limit (m/s²).
    pub max_accel: f64,
    /// Yaw-rate limit (rad/s).
    pub max_yaw_rate: f64,
}

/// How a ship moves.
#[derive(Debug, Clone, PartialEq)]
pub enum Model {
    /// ẋ = u: the thesis's model, every output as before.
    Point,
    Unicycle(Unicycle),
    /// A 3-DOF hull with two propellers (`otter` or `fossen3dof`).
    Hull(Box<Hull>),
}

/// Wind as a force on the hull: `0.5 ρ_air C A |w_r| w_r` on the relative wind, applied
/// in the body frame to surge and sway with the given areas.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wind {
    /// The wind's velocity over ground (m/s), world frame.
    pub velocity: Vec2,
    /// Frontal and lateral projected areas above water (m²).
    pub frontal_area: f64,
    pub lateral_area: f64,
    /// Drag coefficient of the superstructure.
    pub cd: f64,
}

/// Air density (kg/m³).
pub const RHO_AIR: f64 = 1.225;

impl Wind {
    /// The wind's force on the hull in the body frame (surge, sway) at heading `psi` and
    /// body velocity `(u, v)` over ground.
    pub fn force(&self, psi: f64, u: f64, v: f64) -> (f64, f64) {
        let (c, s) = (psi.cos(), psi.sin());
        let (wx, wy) = (self.velocity.x, self.velocity.y);
        // The wind relative to the moving hull, in the body frame.
        let (wu, wv) = (c * wx + s * wy - u, -s * wx + c * wy - v);
        let k = 0.5 * RHO_AIR * self.cd;
        (
            k * self.frontal_area * wu.abs() * wu,
            k * self.lateral_area * wv.abs() * wv,
        )
    }
}

/// What disturbs every ship alike, unknown to their controllers.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Environment {
    /// Uniform current over ground (m/s), world frame (zero when `grid` is given).
    pub current: Vec2,
    /// A current that varies over the map, in place of the uniform one.
    pub grid: Option<Arc<current::CurrentGrid>>,
    pub wind: Option<Wind>,
}

impl Environment {
    /// The current at `p` (m/s, world frame).
    pub fn current_at(&self, p: Vec2) -> Vec2 {
        match &self.grid {
            Some(g) => g.at(p),
            None => self.current,
        }
    }

    /// The fastest current anywhere (m/s).
    pub fn max_current(&self) -> f64 {
        match &self.grid {
            Some(g) => g.max_speed(),
            None => self.current.norm(),
        }
    }
}

/// The part of a ship's motion the wire does not need: body velocities, shaft speeds
/// and the guidance's memory.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Body {
    /// Surge and sway over ground (m/s), body frame.
    pub u: f64,
    pub v: f64,
    /// Shaft speeds, port and starboard (rad/s).
    pub n: [f64; 2],
    pub guidance: Guidance,
}

/// A ship's pose and velocities after one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    pub pos: Vec2,
    /// Velocity over ground, world frame.
    pub vel: Vec2,
    pub psi: f64,
    pub r: f64,
}

impl Motion {
    /// At rest at the origin, heading east.
    pub fn at_rest() -> Self {
        Self {
            pos: Vec2::zeros(),
            vel: Vec2::zeros(),
            psi: 0.0,
            r: 0.0,
        }
    }
}

/// Longest integration step inside one control step (s): the Otter's propellers have a
/// 0.1 s time constant and its yaw damping grows with the rate.
pub const MAX_SUBSTEP: f64 = 0.01;

impl Model {
    /// Whether this is the thesis's point model (whose outputs keep their old form).
    pub fn is_point(&self) -> bool {
        matches!(self, Model::Point)
    }

    /// The fastest the ship moves through the water (m/s), `None` for the point model
    /// (whose limit is the per-axis saturation of the law).
    pub fn max_speed(&self) -> Option<f64> {
        match self {
            Model::Point => None,
            Model::Unicycle(u) => Some(u.max_speed),
            Model::Hull(h) => Some(h.steady_surge(h.props.n_max)),
        }
    }

    /// The fastest the ship turns (rad/s), `None` for the point model: a unicycle's
    /// limit; a hull's fastest turn, spinning from rest with its propellers on full
    /// opposite thrust (port astern, starboard ahead) for 60 s — no pair of constant shaft
    /// speeds turns the Otter faster (tested).
    pub fn max_yaw_rate(&self) -> Option<f64> {
        match self {
            Model::Point => None,
            Model::Unicycle(u) => Some(u.max_yaw_rate),
            Model::Hull(h) => {
                let mut now = Motion::at_rest();
                let mut body = Body::default();
                let spin = HullCommand {
                    n: [h.props.n_min, h.props.n_max],
                };
                let env = Environment::default();
                let mut fastest: f64 = 0.0;
                for _ in 0..1200 {
                    now = hull_step(h, now, &mut body, spin, &env, 0.05);
                    fastest = fastest.max(now.r.abs());
                }
                Some(fastest)
            }
        }
    }

    /// Move a ship that is at `now` for `dt` seconds towards the commanded velocity over
    /// ground `cmd` (the law's output; `None` to stop), in `env`.
    pub fn step(
        &self,
        g: &guidance::Gains,
        now: Motion,
        body: &mut Body,
        cmd: Option<Vec2>,
        env: &Environment,
        dt: f64,
    ) -> Motion {
        match self {
            Model::Point => {
                let vel = cmd.unwrap_or_else(Vec2::zeros);
                Motion {
                    pos: now.pos + vel * dt,
                    vel,
                    psi: now.psi,
                    r: 0.0,
                }
            }
            Model::Unicycle(u) => unicycle_step(u, g, now, body, cmd, env, dt),
            Model::Hull(h) => {
                let c = body.guidance.hull(h, g, now, body.u, cmd, dt);
                hull_step(h, now, body, c, env, dt)
            }
        }
    }
}

fn unicycle_step(
    m: &Unicycle,
    g: &guidance::Gains,
    now: Motion,
    body: &mut Body,
    cmd: Option<Vec2>,
    env: &Environment,
    dt: f64,
) -> Motion {
    let (speed, yaw_rate) = body.guidance.unicycle(m, g, now, cmd, dt);
    // Speed through the water, limited in acceleration.
    let du = (speed - body.u).clamp(-m.max_accel * dt, m.max_accel * dt);
    body.u = (body.u + du).clamp(0.0, m.max_speed);
    body.v = 0.0;
    let r = yaw_rate.clamp(-m.max_yaw_rate, m.max_yaw_rate);
    let psi = wrap(now.psi + r * dt);
    let heading = Vec2::new(psi.cos(), psi.sin());
    let vel = heading * body.u + env.current_at(now.pos);
    Motion {
        pos: now.pos + vel * dt,
        vel,
        psi,
        r,
    }
}

/// Integrate the hull over `dt` with the guidance's shaft speed commands held, in RK4
/// substeps of at most [`MAX_SUBSTEP`].
fn hull_step(
    h: &Hull,
    now: Motion,
    body: &mut Body,
    c: HullCommand,
    env: &Environment,
    dt: f64,
) -> Motion {
    let steps = (dt / MAX_SUBSTEP).ceil().max(1.0) as usize;
    let hs = dt / steps as f64;
    // State: x, y, ψ, u, v, r, n_port, n_stbd.
    let mut x = [
        now.pos.x, now.pos.y, now.psi, body.u, body.v, now.r, body.n[0], body.n[1],
    ];
    // The current where the step starts, held over it (the relative-velocity model
    // takes it as constant and irrotational).
    let cur = env.current_at(now.pos);
    let rate = |x: &[f64; 8]| -> [f64; 8] {
        let (psi, u, v, r) = (x[2], x[3], x[4], x[5]);
        let (c_, s_) = (psi.cos(), psi.sin());
        let current_body = (c_ * cur.x + s_ * cur.y, -s_ * cur.x + c_ * cur.y);
        let wind = env.wind.map_or(Vector3::zeros(), |w| {
            let (fx, fy) = w.force(psi, u, v);
            Vector3::new(fx, fy, 0.0)
        });
        let a = h.acceleration(Vector3::new(u, v, r), current_body, [x[6], x[7]], wind);
        let tn = h.props.time_constant;
        [
            c_ * u - s_ * v,
            s_ * u + c_ * v,
            r,
            a.x,
            a.y,
            a.z,
            (c.n[0] - x[6]) / tn,
            (c.n[1] - x[7]) / tn,
        ]
    };
    for _ in 0..steps {
        let k1 = rate(&x);
        let k2 = rate(&add(&x, &k1, hs / 2.0));
        let k3 = rate(&add(&x, &k2, hs / 2.0));
        let k4 = rate(&add(&x, &k3, hs));
        for i in 0..8 {
            x[i] += hs / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
    (body.u, body.v, body.n) = (x[3], x[4], [x[6], x[7]]);
    let psi = wrap(x[2]);
    let (c_, s_) = (psi.cos(), psi.sin());
    Motion {
        pos: Vec2::new(x[0], x[1]),
        vel: Vec2::new(c_ * x[3] - s_ * x[4], s_ * x[3] + c_ * x[4]),
        psi,
        r: x[5],
    }
}

fn add(x: &[f64; 8], k: &[f64; 8], h: f64) -> [f64; 8] {
    std::array::from_fn(|i| x[i] + h * k[i])
}

/// An angle in (-π, π].
pub fn wrap(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let w = a - two_pi * (a / two_pi).round();
    if w <= -std::f64::consts::PI {
        w + two_pi
    } else {
        w
    }
}

#[cfg(test)]
mod tests;
