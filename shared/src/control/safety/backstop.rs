//! A hull's backstop against land: a command goes to a hull only if the hull can still
//! come to rest clear of land from where that command takes it.
//!
//! The point model's barriers bound a command, not where a hull that answers it over
//! several steps goes (a hull's velocity lags its command by seconds). So for `unicycle`,
//! `otter` and `fossen3dof` the filtered command passes one more check. The **backup** is
//! to brake (a commanded velocity of zero over ground) until the hull is slower than
//! [`ANCHOR_SPEED`], then hold station at the anchor set there (a command back towards it,
//! which the guidance's integral turns against the drift; zero over ground alone lets an
//! Otter creep 2 m a minute in a 0.3 m/s current). Each step the backstop predicts the hull
//! one step under the candidate command with the ship's own model, and rolls the backup
//! out from there with the same model until it has held station for [`HOLD_TIME`]: the
//! candidate passes only if every position of that rollout lies on the map and keeps
//! `min_clearance` from land, with a margin for the way between two samples, and the
//! anchor [`HOLD_RADIUS`] more. Otherwise half and a quarter of the command are tried,
//! and then the backup itself is taken. The hull's filter keeps land farther than the
//! point model's, where an anchor clears ([`Backstop::shore`]), so that the command it
//! hands on slides along a shore outside the reach of failing checks.
//!
//! Why the backup is safe when it is taken: the step before verified it. The backup from
//! the state a verified command led to is exactly the rollout that verified it (the same
//! model, the same deterministic guidance and backup, started from the same state, the
//! anchor kept between steps as the rollout keeps it), and staying on it keeps following
//! that rollout. By induction a hull is never where a check did not clear it, from a start
//! whose backup is clear. The assumptions, stated: the model and the water of the rollout
//! are the plant's, which holds in `simulate` and in every agent (a ship moves its own
//! hull with this model; on a real hull the prediction's error must be added to the
//! margin); and a hull holding station stays within [`HOLD_RADIUS`] of its anchor after
//! the [`HOLD_TIME`] checked (measured, not proved).
//!
//! A rollout is skipped where land lies farther than the longest backup measured at
//! set-up could carry the hull (from its top speed, turning either way or not, across the
//! drift each way), with half again and a metre to spare.

use crate::control::dynamics::{guidance::Gains, Body, DynamicsSpec, Environment, Model, Motion};
use crate::geometry::field::Fields;
use crate::geometry::map::{Corners, GridMap, Vec2};

use super::SafetyParams;

/// Braking ends, and the hull anchors where it is, once its speed over ground is under
/// this (m/s).
pub const ANCHOR_SPEED: f64 = 0.1;
/// Holding station: the command is this gain (1/s) times the way back to the anchor, at
/// most [`HOLD_MAX`].
pub const HOLD_GAIN: f64 = 0.3;
/// See [`HOLD_GAIN`] (m/s).
pub const HOLD_MAX: f64 = 0.5;
/// Seconds of holding station a rollout checks after the anchor.
pub const HOLD_TIME: f64 = 20.0;
/// How far (m) a hull holding station may wander from its anchor: an anchor keeps this
/// much more from land. Measured: within 0.5 m over 400 s for the Otter and the
/// unicycle in a 0.3 m/s current (`a_hull_holding_station_stays_near_its_anchor`).
pub const HOLD_RADIUS: f64 = 1.0;

/// The backup's command at `m` on a map `size` wide and high (`None`: open sea): brake (zero over ground)
/// until under [`ANCHOR_SPEED`], then hold station at the anchor set there, or the nearest
/// point [`HOLD_RADIUS`] inside the map's edges (the thesis starts its followers on them).
fn backup(anchor: &mut Option<Vec2>, m: &Motion, size: Option<(f64, f64)>) -> Vec2 {
    if anchor.is_none() && m.vel.norm() < ANCHOR_SPEED {
        let inside = |v: f64, hi: f64| v.max(HOLD_RADIUS).min((hi - HOLD_RADIUS).max(HOLD_RADIUS));
        *anchor = Some(match size {
            Some((w, h)) => Vec2::new(inside(m.pos.x, w), inside(m.pos.y, h)),
            None => m.pos,
        });
    }
    match *anchor {
        None => Vec2::zeros(),
        Some(a) => {
            let back = (a - m.pos) * HOLD_GAIN;
            let n = back.norm();
            if n > HOLD_MAX {
                back * (HOLD_MAX / n)
            } else {
                back
            }
        }
    }
}

/// What the backstop did with a command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Gate {
    /// The command as it came (at most the hull's top speed).
    Passed,
    /// Half or a quarter of it.
    Slowed,
    /// The backup: brake, then hold station.
    Backup,
}

/// One hull's backstop.
#[derive(Debug, Clone)]
pub struct Backstop {
    /// The distance field's value (m) every rolled-out position keeps.
    keep: f64,
    /// The hull's top speed through the water (m/s).
    top: f64,
    /// Where the field is at least this (m), and the map's edge at least this less
    /// `keep`, no rollout is needed.
    far: f64,
    /// The most steps a rollout takes before it counts as not holding station.
    horizon: usize,
    /// Steps of holding station a rollout checks.
    hold_steps: usize,
    /// The longest way (m) a backup carried the hull at set-up, and in how many steps it
    /// anchored.
    longest: (f64, usize),
    /// The backup's anchor while the hull is on it (`None` while braking, and whenever a
    /// command passes: the backup from the next state starts afresh).
    anchor: Option<Vec2>,
    cache: Corners<f64>,
}

impl Backstop {
    /// A backstop for hulls of `spec` in `env`, stepped every `dt` s on cells of
    /// `resolution` m, keeping `params.min_clearance` from land.
    pub fn new(
        params: &SafetyParams,
        resolution: f64,
        spec: &DynamicsSpec,
        env: &Environment,
        dt: f64,
    ) -> Self {
        let top = spec.model.max_speed().unwrap_or(0.0);
        let drift = env.max_current() + env.wind.map_or(0.0, |w| 0.05 * w.velocity.norm());
        // Between two samples the hull moves at most this far; the field changes by at
        // most 1.5 times the distance (bilinear between cell centres).
        let step = (1.25 * top + drift) * dt;
        // The point filter's distance from land cell centres (`min_clearance` from the
        // land squares themselves), and the way between two samples.
        let keep =
            params.min_clearance + resolution * std::f64::consts::FRAC_1_SQRT_2 + 0.75 * step;
        let hold_steps = (HOLD_TIME / dt).ceil() as usize;
        let longest = longest_backup(spec, env, top, dt);
        Self {
            keep,
            top,
            far: keep + 1.5 * (1.5 * longest.0 + HOLD_RADIUS + 1.0 + step),
            horizon: 2 * longest.1 + (30.0 / dt) as usize + hold_steps,
            hold_steps,
            longest,
            anchor: None,
            cache: Corners::default(),
        }
    }

    /// The distance (m) from land cell centres the hull's filter keeps: where an anchor
    /// clears, and half a metre.
    pub fn shore(&self) -> f64 {
        self.keep + HOLD_RADIUS + 0.5
    }

    /// The longest way (m) a backup took at set-up to anchor, and how long (s).
    pub fn longest_backup(&self, dt: f64) -> (f64, f64) {
        (self.longest.0, self.longest.1 as f64 * dt)
    }

    /// Step the hull at `now` (with `body`, which is updated) under `cmd` if its backup
    /// from where that leads clears land, else under half of it, else under the backup;
    /// the command given is returned with the motion.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        spec: &DynamicsSpec,
        env: &Environment,
        now: Motion,
        body: &mut Body,
        cmd: Vec2,
        map: &GridMap,
        fields: &Fields,
        dt: f64,
    ) -> (Motion, Gate, Vec2) {
        let (model, gains) = (&spec.model, &spec.gains);
        // The hull cannot go faster than its top speed: slower means less of that.
        let n = cmd.norm();
        let top = if n > self.top {
            cmd * (self.top / n)
        } else {
            cmd
        };
        for (c, gate) in [
            (cmd, Gate::Passed),
            (top * 0.5, Gate::Slowed),
            (top * 0.25, Gate::Slowed),
        ] {
            let mut b = *body;
            let next = model.step(gains, now, &mut b, Some(c), env, dt);
            if self.clears(model, gains, env, next, b, map, fields, dt) {
                *body = b;
                self.anchor = None;
                return (next, gate, c);
            }
        }
        let c = backup(&mut self.anchor, &now, Some(map.size()));
        let next = model.step(gains, now, body, Some(c), env, dt);
        (next, Gate::Backup, c)
    }

    /// Whether the hull at `m` (with `body`), on its backup from there, stays on the map
    /// and `keep` from land until it has held station for [`HOLD_TIME`] at an anchor that
    /// keeps [`HOLD_RADIUS`] more.
    #[allow(clippy::too_many_arguments)]
    fn clears(
        &mut self,
        model: &Model,
        gains: &Gains,
        env: &Environment,
        mut m: Motion,
        mut body: Body,
        map: &GridMap,
        fields: &Fields,
        dt: f64,
    ) -> bool {
        if !on_map(m.pos, map) {
            return false;
        }
        let (w, h) = map.size();
        let edge = m.pos.x.min(m.pos.y).min(w - m.pos.x).min(h - m.pos.y);
        if edge >= self.far - self.keep && fields.clearance_near(m.pos, &mut self.cache) >= self.far
        {
            return true;
        }
        let mut anchor = None;
        let mut held = 0;
        for _ in 0..self.horizon {
            if !on_map(m.pos, map) || fields.clearance_near(m.pos, &mut self.cache) < self.keep {
                return false;
            }
            let c = backup(&mut anchor, &m, Some((w, h)));
            if let Some(a) = anchor {
                if held == 0 && fields.clearance_near(a, &mut self.cache) < self.keep + HOLD_RADIUS
                {
                    return false;
                }
                held += 1;
                if held >= self.hold_steps {
                    return true;
                }
            }
            m = model.step(gains, m, &mut body, Some(c), env, dt);
        }
        false
    }
}

fn on_map(p: Vec2, map: &GridMap) -> bool {
    let (w, h) = map.size();
    p.x >= 0.0 && p.y >= 0.0 && p.x <= w && p.y <= h
}

/// A hull of `spec` at its top speed `top`, turning either way or not, with the drift
/// from ahead, astern and either side.
fn flat_out(spec: &DynamicsSpec, env: &Environment, top: f64) -> Vec<(Motion, Body, Environment)> {
    let yaw = spec
        .model
        .max_yaw_rate()
        .unwrap_or(0.0)
        .min(spec.gains.max_yaw_rate);
    let water = Environment {
        current: Vec2::new(env.max_current(), 0.0),
        grid: None,
        wind: env.wind,
    };
    let mut out = Vec::new();
    for quarter in 0..4 {
        for r in [-yaw, 0.0, yaw] {
            let psi = quarter as f64 * std::f64::consts::FRAC_PI_2;
            let heading = Vec2::new(psi.cos(), psi.sin());
            let m = Motion {
                pos: Vec2::zeros(),
                vel: heading * top + water.current,
                psi,
                r,
            };
            let mut body = Body {
                u: top,
                n: match &spec.model {
                    Model::Hull(h) => [h.props.n_max; 2],
                    _ => [0.0; 2],
                },
                ..Body::default()
            };
            body.guidance.heading = Some(psi);
            out.push((m, body, water.clone()));
        }
    }
    out
}

/// The longest way (m) a hull of `spec` travels on its backup from its top speed `top`
/// ([`flat_out`]) until it anchors, and the most steps it needs to.
fn longest_backup(spec: &DynamicsSpec, env: &Environment, top: f64, dt: f64) -> (f64, usize) {
    let mut worst = (0.0_f64, 0_usize);
    for (mut m, mut body, water) in flat_out(spec, env, top) {
        let mut anchor = None;
        for k in 0..(600.0 / dt) as usize {
            worst.0 = worst.0.max(m.pos.norm());
            let c = backup(&mut anchor, &m, None);
            if anchor.is_some() {
                worst.1 = worst.1.max(k);
                break;
            }
            m = spec
                .model
                .step(&spec.gains, m, &mut body, Some(c), &water, dt);
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::dynamics::Unicycle;

    fn models() -> [(&'static str, DynamicsSpec); 2] {
        let otter = crate::run::scenario::Scenario::parse(
            "name = \"o\"\ndt = 0.05\nmax_steps = 10\n[map]\nsize = [100, 100]\n\
             resolution = 1.0\n[leader]\nstart = [10, 50]\ngoal = [90, 50]\nspeed = 1.0\n\
             [formation]\nadjacency = [[0, 1], [0, 0]]\nnormal = \"S1\"\nsafe = \"S1\"\n\
             [[follower]]\nstart = [5, 50]\nS1 = [-5, 0]\n[dynamics]\nmodel = \"otter\"\n",
        )
        .unwrap()
        .dynamics;
        let unicycle = DynamicsSpec {
            model: Model::Unicycle(Unicycle {
                max_speed: 3.0,
                max_accel: 0.5,
                max_yaw_rate: 0.5,
            }),
            ..DynamicsSpec::default()
        };
        [("otter", otter), ("unicycle", unicycle)]
    }

    fn water(current: f64) -> Environment {
        Environment {
            current: Vec2::new(0.0, current),
            ..Environment::default()
        }
    }

    #[test]
    fn every_backup_anchors_within_its_horizon() {
        for (name, spec) in models() {
            for current in [0.0, 0.3] {
                let b = Backstop::new(&SafetyParams::default(), 1.0, &spec, &water(current), 0.05);
                let (way, time) = b.longest_backup(0.05);
                eprintln!("{name}, current {current} m/s: anchors after {way:.2} m, {time:.1} s");
                assert!(way > 0.0 && time > 0.0 && b.longest.1 < b.horizon);
            }
        }
    }

    /// The assumption the backstop's argument rests on, measured: from top speed any
    /// way, turning or not, across a 0.3 m/s current, a hull on its backup anchors, and
    /// then holds station within `HOLD_RADIUS` of the anchor for 400 s.
    #[test]
    fn a_hull_holding_station_stays_near_its_anchor() {
        let dt = 0.05;
        for (name, spec) in models() {
            let env = water(0.3);
            let top = spec.model.max_speed().unwrap();
            let mut worst: f64 = 0.0;
            for (mut m, mut body, water) in flat_out(&spec, &env, top) {
                let mut anchor = None;
                for _ in 0..(500.0 / dt) as usize {
                    let c = backup(&mut anchor, &m, None);
                    if let Some(a) = anchor {
                        worst = worst.max((m.pos - a).norm());
                    }
                    m = spec
                        .model
                        .step(&spec.gains, m, &mut body, Some(c), &water, dt);
                }
                assert!(anchor.is_some(), "{name} never anchored");
            }
            eprintln!("{name}: wandered at most {worst:.2} m from its anchor");
            assert!(worst < HOLD_RADIUS, "{name}: {worst:.2} m from its anchor");
        }
    }
}
