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
//! anchor 1.5 × [`hold_radius`] more (the field falls by at most 1.5 m a metre).
//! Otherwise half and a quarter of the command are tried, and then the backup itself is
//! taken. The hull's filter keeps land farther than the
//! point model's, where an anchor clears ([`Backstop::shore`]), so that the command it
//! hands on slides along a shore outside the reach of failing checks.
//!
//! Why the backup is safe when it is taken: the step before verified it. The backup from
//! the state a verified command led to is exactly the rollout that verified it (the same
//! model, the same deterministic guidance and backup, started from the same state, the
//! anchor kept between steps as the rollout keeps it), and staying on it keeps following
//! that rollout. By induction a hull is never where a check did not clear it, from a start
//! whose backup is clear (the start, and a ship resumed from a received state, are not
//! checked: they are where they are). The assumptions, stated: the model and the water of
//! the rollout are the plant's, which holds in `simulate` and in every agent (a ship moves
//! its own hull with this model; on a real hull the prediction's error must be added to
//! the margin); a hull holding station stays within [`hold_radius`] of its anchor after
//! the [`HOLD_TIME`] checked (measured for the Otter and the unicycle, not proved, and not
//! measured for a `fossen3dof` hull from a file); and where the check is skipped (below),
//! no backup carries the hull farther than the longest one measured at set-up.
//!
//! A rollout is skipped where land and the map's edge lie so far that the longest backup
//! measured at set-up (from its top speed, turning either way or not, across the drift
//! each way, with the guidance's integral empty or wound up to its limit any way) could
//! not bring the hull within reach: half as far again, the hold, two metres and a step,
//! all times the field's 1.5.
//!
//! A filtered hull is never told to stop (`None`, power off, drifting): with no neighbour
//! or in the stopped mode it holds station under the filter's zero velocity.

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
/// How far (m) a hull holding station may wander from its anchor ([`hold_radius`]): an
/// anchor keeps 1.5 times this more from land. Measured over 500 s in a 0.3 m/s current,
/// from top speed any way, turning or not, with the guidance's integral empty or wound up
/// any way: at most 1.97 m for the Otter (its heading loop now and then turns it round
/// while it holds: mostly it stays within 0.5 m) and 0.05 m for the unicycle
/// (`a_hull_holding_station_stays_near_its_anchor`). A `fossen3dof` hull from a file takes
/// the Otter's figure, unmeasured.
pub const HOLD_RADIUS: f64 = 2.5;
/// The unicycle's [`HOLD_RADIUS`].
pub const UNICYCLE_HOLD_RADIUS: f64 = 0.5;

/// How far (m) a hull of `model` holding station may wander from its anchor.
pub fn hold_radius(model: &Model) -> f64 {
    match model {
        Model::Unicycle(_) => UNICYCLE_HOLD_RADIUS,
        _ => HOLD_RADIUS,
    }
}

/// The backup's command at `m` on a map `size` wide and high (`None`: open sea): brake
/// (zero over ground) until under [`ANCHOR_SPEED`], then hold station at the anchor set
/// there, or the nearest point `hold` inside the map's edges (the thesis starts its
/// followers on them).
fn backup(
    anchor: &mut Option<Vec2>,
    m: &Motion,
    body: &mut Body,
    size: Option<(f64, f64)>,
    hold: f64,
) -> Vec2 {
    if anchor.is_none() && m.vel.norm() < ANCHOR_SPEED {
        // The hold starts its guidance's integral afresh, not wound up by a command the
        // hull could not make (measured: at most 2.07 m off the anchor after the check
        // without this, 1.97 m with it).
        body.guidance.integral = Vec2::zeros();
        let inside = |v: f64, hi: f64| v.max(hold).min((hi - hold).max(hold));
        *anchor = Some(match size {
            Some((w, h)) => Vec2::new(inside(m.pos.x, w), inside(m.pos.y, h)),
            None => m.pos,
        });
    }
    match *anchor {
        None => Vec2::zeros(),
        Some(a) => at_most((a - m.pos) * HOLD_GAIN, HOLD_MAX),
    }
}

/// `v` shortened to at most `top` (m/s).
pub fn at_most(v: Vec2, top: f64) -> Vec2 {
    let n = v.norm();
    if n > top {
        v * (top / n)
    } else {
        v
    }
}

/// One hull's backstop.
#[derive(Debug, Clone)]
pub struct Backstop {
    /// The distance field's value (m) every rolled-out position keeps.
    keep: f64,
    /// The hull's top speed through the water (m/s).
    top: f64,
    /// How far it may wander from its anchor ([`hold_radius`]).
    hold: f64,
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
        // (A hull always has a top speed; the point model gets no backstop.)
        let top = spec.model.max_speed().unwrap_or(0.0);
        // Between two samples the hull moves at most this far (the fastest it moves over
        // ground, as every receiver judges its states); the field changes by at most 1.5
        // times the distance (bilinear between cell centres).
        let step = spec.fastest(env).unwrap_or(0.0) * dt;
        // The point filter's distance from land cell centres (`min_clearance` from the
        // land squares themselves), and the way between two samples.
        let keep =
            params.min_clearance + resolution * std::f64::consts::FRAC_1_SQRT_2 + 0.75 * step;
        let hold_steps = (HOLD_TIME / dt).ceil() as usize;
        let hold = hold_radius(&spec.model);
        let longest = longest_backup(spec, env, top, dt);
        Self {
            keep,
            top,
            hold,
            far: keep + 1.5 * (1.5 * longest.0 + hold + 2.0 + step),
            // Twice the longest braking measured, half a minute for a rollout that starts
            // in a turn, and the hold.
            horizon: 2 * longest.1 + (30.0 / dt) as usize + hold_steps,
            hold_steps,
            longest,
            anchor: None,
            cache: Corners::default(),
        }
    }

    /// Drop the backup under way (a ship resumed from another state starts afresh).
    pub fn forget_backup(&mut self) {
        self.anchor = None;
    }

    /// The distance (m) from land cell centres the hull's filter keeps: where an anchor
    /// clears, and half a metre.
    pub fn shore(&self) -> f64 {
        self.keep + 1.5 * self.hold + 0.5
    }

    /// The longest way (m) a backup took at set-up to anchor, and how long (s).
    pub fn longest_backup(&self, dt: f64) -> (f64, f64) {
        (self.longest.0, self.longest.1 as f64 * dt)
    }

    /// Step the hull at `now` (with `body`, which is updated) under `cmd` if its backup
    /// from where that leads clears land, else under half or a quarter of it (of at most
    /// the top speed), else under the backup; the command given is returned with the
    /// motion.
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
    ) -> (Motion, Vec2) {
        let (model, gains) = (&spec.model, &spec.gains);
        // The hull cannot go faster than its top speed: slower means less of that.
        let possible = at_most(cmd, self.top);
        let mut tried = None;
        for c in [cmd, possible * 0.5, possible * 0.25] {
            if tried == Some(c) {
                continue;
            }
            tried = Some(c);
            let mut b = *body;
            let next = model.step(gains, now, &mut b, Some(c), env, dt);
            if self.clears(model, gains, env, next, b, map, fields, dt) {
                *body = b;
                self.anchor = None;
                return (next, c);
            }
        }
        let c = backup(&mut self.anchor, &now, body, Some(map.size()), self.hold);
        let next = model.step(gains, now, body, Some(c), env, dt);
        (next, c)
    }

    /// Whether the hull at `m` (with `body`), on its backup from there, stays on the map
    /// and `keep` from land until it has held station for [`HOLD_TIME`] at an anchor that
    /// keeps 1.5 × its hold radius more.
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
            let c = backup(&mut anchor, &m, &mut body, Some((w, h)), self.hold);
            if let Some(a) = anchor {
                let room = self.keep + 1.5 * self.hold;
                if held == 0 && fields.clearance_near(a, &mut self.cache) < room {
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
/// from ahead, astern and either side, and the guidance's integral empty or wound up to
/// its limit (half the top speed) in any of eight directions.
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
            for k in 0..8 {
                let a = k as f64 * std::f64::consts::FRAC_PI_4;
                let mut wound = body;
                wound.guidance.integral = Vec2::new(a.cos(), a.sin()) * (0.5 * top);
                out.push((m, wound, water.clone()));
            }
        }
    }
    out
}

/// The longest way (m) a hull of `spec` travels on its backup from its top speed `top`
/// ([`flat_out`]) until it anchors, and the most steps it needs to (all of the 600 s
/// tried, for one that never anchors: its rollouts then never pass).
fn longest_backup(spec: &DynamicsSpec, env: &Environment, top: f64, dt: f64) -> (f64, usize) {
    let mut worst = (0.0_f64, 0_usize);
    let most = (600.0 / dt) as usize;
    for (mut m, mut body, water) in flat_out(spec, env, top) {
        let mut anchor = None;
        let mut steps = most;
        for k in 0..most {
            worst.0 = worst.0.max(m.pos.norm());
            let c = backup(&mut anchor, &m, &mut body, None, 0.0);
            if anchor.is_some() {
                steps = k;
                break;
            }
            m = spec
                .model
                .step(&spec.gains, m, &mut body, Some(c), &water, dt);
        }
        worst.1 = worst.1.max(steps);
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::dynamics::Unicycle;
    use crate::geometry::map::GridMap;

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

    /// A 120 m x 40 m map at 1 m with land for x >= 80.
    fn shore() -> (GridMap, Fields) {
        let (rows, cols) = (40, 120);
        let cells = (0..rows * cols).map(|i| i % cols >= 80).collect();
        let map = GridMap::from_cells(rows, cols, 1.0, cells).unwrap();
        let fields = Fields::new(&map, crate::geometry::field::PotentialParams::default());
        (map, fields)
    }

    /// Told to sail at the shore flat out, every step, with the current setting on to it
    /// too: the hull comes to a stop clear of it, and stays there.
    #[test]
    fn a_hull_driven_at_a_shore_stops_clear_of_it() {
        let (map, fields) = shore();
        let params = SafetyParams::default();
        let dt = 0.05;
        for (name, spec) in models() {
            for current in [0.0, 0.3] {
                let env = Environment {
                    current: Vec2::new(current, 0.0),
                    ..Environment::default()
                };
                let mut b = Backstop::new(&params, 1.0, &spec, &env, dt);
                let mut m = Motion {
                    pos: Vec2::new(10.0, 20.0),
                    ..Motion::at_rest()
                };
                let mut body = Body::default();
                let (mut closest, mut backups) = (f64::INFINITY, 0);
                for _ in 0..(200.0 / dt) as usize {
                    let (next, given) = b.step(
                        &spec,
                        &env,
                        m,
                        &mut body,
                        Vec2::new(8.0, 0.0),
                        &map,
                        &fields,
                        dt,
                    );
                    backups += (given != Vec2::new(8.0, 0.0)) as usize;
                    m = next;
                    closest = closest.min(fields.clearance(m.pos));
                }
                eprintln!(
                    "{name}, current {current}: closest {closest:.2} m, at x = {:.2} m, \
                     {backups} steps held back",
                    m.pos.x
                );
                assert!(
                    closest >= b.keep,
                    "{name}, current {current}: {closest:.2} m"
                );
                assert!(
                    backups > 0 && m.pos.x > 60.0,
                    "{name}: it sailed towards the shore"
                );
            }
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
    /// way, turning or not, the guidance's integral empty or wound up any way, across a
    /// 0.3 m/s current, a hull on its backup anchors, and once past the `HOLD_TIME` a
    /// rollout checks, holds station within `HOLD_RADIUS` of the anchor for 500 s.
    #[test]
    fn a_hull_holding_station_stays_near_its_anchor() {
        let dt = 0.05;
        let checked = (HOLD_TIME / dt).ceil() as usize;
        for (name, spec) in models() {
            let env = water(0.3);
            let top = spec.model.max_speed().unwrap();
            let (mut worst, mut within_check): (f64, f64) = (0.0, 0.0);
            for (mut m, mut body, water) in flat_out(&spec, &env, top) {
                let mut anchor = None;
                let mut held = 0;
                for _ in 0..(500.0 / dt) as usize {
                    let c = backup(&mut anchor, &m, &mut body, None, 0.0);
                    if let Some(a) = anchor {
                        let off = (m.pos - a).norm();
                        held += 1;
                        if held > checked {
                            worst = worst.max(off);
                        } else {
                            within_check = within_check.max(off);
                        }
                    }
                    m = spec
                        .model
                        .step(&spec.gains, m, &mut body, Some(c), &water, dt);
                }
                assert!(anchor.is_some(), "{name} never anchored");
            }
            eprintln!(
                "{name}: at most {within_check:.2} m from its anchor in the {HOLD_TIME} s \
                 checked, {worst:.2} m after"
            );
            let hold = hold_radius(&spec.model);
            assert!(
                worst < hold,
                "{name}: {worst:.2} m from its anchor, {hold} m allowed"
            );
        }
    }
}
