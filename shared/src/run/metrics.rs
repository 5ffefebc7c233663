//! Run metrics: clearance to land, pairwise separation, formation error, leader arrival,
//! the end-of-run rule, and the summary written as `summary.json`.
//!
//! The same [`Monitor`] decides when a run ends in the simulator and in the coordinator,
//! so both stop at the same step.

use std::sync::Arc;

use serde::Serialize;

use crate::control::formation::{to_world, Frame};
use crate::control::graph::ShipId;
use crate::control::ship::{LinkStats, Mode, ShipState};
use crate::geometry::field::Fields;
use crate::geometry::map::{Corners, GridMap, Vec2};
use crate::planning::planner::TimedPath;
use crate::protocol::events::{Kind, Record};
use crate::run::scenario::Scenario;

/// What a ship is in the fleet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    Leader,
    Follower,
}

/// Why the end rule ended a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EndRule {
    /// The leader arrived and every follower settled in its place.
    Settled,
    /// Every follower present is in a safe stop (it lost its path to the leader for
    /// longer than `hold_time`).
    SafeStop,
    /// `max_steps` was reached.
    MaxSteps,
}

/// Per-ship figures of a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ShipSummary {
    pub ship: ShipId,
    pub role: Role,
    pub min_clearance_m: f64,
    pub path_length_m: f64,
    pub obstacle_collisions: u64,
    /// Against the normal shape at the end (0 for the leader).
    pub final_formation_error_m: f64,
    /// Simulated seconds spent degraded, holding or stopped.
    pub degraded_s: f64,
    /// Simulated seconds with the safety filter engaged: from each `safety_engaged` to its
    /// `safety_released` (a second after its last correction), or to the run's end.
    pub safety_s: f64,
    /// The largest correction of the filter's released episodes (m/s): what the ship's
    /// `safety_released` events say.
    pub safety_max_correction_m_s: f64,
}

/// Counters of one directed link: every message `sent` is, at the receiver, either
/// received (then delivered or `dropped_injected`), `missing` (detected as never arrived),
/// or still in flight when the run ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinkSummary {
    pub from: ShipId,
    pub to: ShipId,
    pub sent: u64,
    pub received: u64,
    pub dropped_injected: u64,
    pub missing: u64,
    /// Refused for implying a jump faster than any ship of the scenario (forgeries).
    pub implausible: u64,
}

/// One ship's network figures, as the simulator or an agent reports them.
#[derive(Debug, Clone, PartialEq)]
pub struct ShipNetwork {
    pub ship: ShipId,
    pub sent: u64,
    pub links: Vec<LinkStats>,
    pub degraded_s: f64,
}

/// The run summary (`summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub scenario: String,
    /// Last step recorded (steps 0..=steps are in the telemetry).
    pub steps: u64,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    pub reached_goal: bool,
    /// Simulated time at which the leader first came within `goal_tolerance` of the goal.
    pub arrival_time_s: Option<f64>,
    /// Whether the run ended by the end rule (arrived and settled) rather than `max_steps`.
    pub settled: bool,
    pub min_clearance_m: f64,
    /// Ship-steps on land or outside the map.
    pub obstacle_collisions: u64,
    pub min_separation_m: f64,
    /// Ship-step pairs closer than `safety.min_separation`.
    pub ship_collisions: u64,
    /// Max over the followers present at the end, against the normal shape.
    pub final_formation_error_m: f64,
    /// Whether the run ended with every follower in a safe stop (no path to the leader).
    pub all_stopped: bool,
    pub ships: Vec<ShipSummary>,
    /// Per directed link, in (to, from) order.
    pub links: Vec<LinkSummary>,
    /// How the leader's path was planned (and whether the potential field had to give way
    /// to the wavefront).
    pub planner: crate::planning::planner::PlanReport,
}

impl Summary {
    /// How the run ended, by the end rule's order ([`Monitor::end`]): every follower in a
    /// safe stop, else settled, else `max_steps`.
    pub fn end(&self) -> EndRule {
        if self.all_stopped {
            EndRule::SafeStop
        } else if self.settled {
            EndRule::Settled
        } else {
            EndRule::MaxSteps
        }
    }

    /// Fill in the network figures: per-link counters and time degraded.
    pub fn add_network(&mut self, ships: &[ShipNetwork]) {
        let sent = |id: ShipId| ships.iter().find(|s| s.ship == id).map_or(0, |s| s.sent);
        self.links.clear();
        for s in ships {
            if let Some(sum) = self.ships.iter_mut().find(|x| x.ship == s.ship) {
                sum.degraded_s = s.degraded_s;
            }
            for l in &s.links {
                self.links.push(LinkSummary {
                    from: l.from,
                    to: s.ship,
                    sent: sent(l.from),
                    received: l.received,
                    dropped_injected: l.dropped,
                    missing: l.missing,
                    implausible: l.implausible,
                });
            }
        }
        self.links.sort_by_key(|l| (l.to, l.from));
    }
}

impl Summary {
    /// Fill in the safety filter's figures from the run's events (`simulate`'s, the
    /// coordinator's or the ships' records: the same lines give the same figures).
    pub fn add_safety(&mut self, events: &[Record]) {
        let end = self.sim_time_s;
        for sum in &mut self.ships {
            let (mut since, mut total, mut max) = (None, 0.0, 0.0f64);
            for r in events.iter().filter(|r| r.ship == Some(sum.ship)) {
                match r.kind {
                    Kind::SafetyEngaged => since = since.or(Some(r.t)),
                    Kind::SafetyReleased { max_correction } => {
                        if let Some(t0) = since.take() {
                            total += r.t - t0;
                        }
                        max = max.max(max_correction);
                    }
                    _ => {}
                }
            }
            if let Some(t0) = since {
                total += (end - t0).max(0.0);
            }
            sum.safety_s = total;
            sum.safety_max_correction_m_s = max;
        }
    }
}

/// The smallest squared distance between two of `states` and the number of pairs closer
/// than `min_separation`: what the loop over all pairs finds, bit for bit, from a sweep
/// along x that compares a ship only with those within the distance that can still
/// matter (the nearest so far, or the separation). `order` is the last call's order by x,
/// which a ship rarely leaves from one step to the next: sorting it again is nearly free.
/// Squared distances, the root taken only where it can matter: the square root is
/// monotonic, so the nearest pair's root is the smallest distance, and a square well above
/// the separation's cannot have a root below it.
fn nearest_pairs(states: &[ShipState], order: &mut Vec<usize>, min_separation: f64) -> (f64, u64) {
    let near = min_separation * min_separation * (1.0 + 1e-9);
    if order.len() != states.len() {
        *order = (0..states.len()).collect();
    }
    let x = |i: usize| states[i].pos.x;
    for k in 1..order.len() {
        let mut j = k;
        while j > 0 && x(order[j - 1]).total_cmp(&x(order[j])).is_gt() {
            order.swap(j - 1, j);
            j -= 1;
        }
    }
    let (mut nearest, mut collisions) = (f64::INFINITY, 0);
    // `nearest` is never NaN and a sum of squares never -0: plain comparisons give what
    // `f64::min` and `max` give, without their NaN handling on the loop's critical path.
    let mut reach = f64::INFINITY;
    for (k, &i) in order.iter().enumerate() {
        let a = states[i].pos;
        for &j in &order[k + 1..] {
            let b = states[j].pos;
            // x only grows along the order, so neither does the gap (NaN never stops it):
            // every pair beyond is at least this far apart.
            let dx = b.x - a.x;
            if dx * dx > reach {
                break;
            }
            // (a - b) and (b - a) square to the same bits.
            let d2 = (a - b).norm_squared();
            if d2 < nearest {
                nearest = d2;
                reach = if nearest > near { nearest } else { near };
            }
            if d2 <= near && d2.sqrt() < min_separation {
                collisions += 1;
            }
        }
    }
    (nearest, collisions)
}

/// Accumulates metrics step by step.
#[derive(Debug, Clone)]
pub struct Monitor {
    name: String,
    dt: f64,
    max_steps: u64,
    goal: Vec2,
    goal_tolerance: f64,
    settle_tolerance: f64,
    min_separation: f64,
    normal: Vec<Vec2>,
    leader: ShipId,
    last: Vec<Option<ShipState>>,
    ships: Vec<ShipSummary>,
    step: Option<u64>,
    arrival: Option<f64>,
    min_sep: f64,
    ship_collisions: u64,
    settled: bool,
    all_stopped: bool,
    /// Ships present in the last recorded step.
    present: Vec<bool>,
    /// Each ship's last clearance sample's corners.
    clearance: Vec<Corners<f64>>,
    /// Each ship's last clearance sample: where, and its value.
    sampled: Vec<Option<(Vec2, f64)>>,
    /// The last step's states in order of x (indices), where the next sort starts.
    by_x: Vec<usize>,
    /// The leader's plan, when the shapes are in its path frame (the end's S1 turns with
    /// it).
    path_frame: Option<Arc<TimedPath>>,
}

impl Monitor {
    /// A monitor of scenario `s` whose leader plans `path`.
    pub fn new(s: &Scenario, path: &Arc<TimedPath>) -> Self {
        let n = s.ships();
        let normal = (1..=n as ShipId)
            .map(|id| {
                if id == s.leader_id() {
                    Vec2::zeros()
                } else {
                    s.follower_params(id).normal
                }
            })
            .collect();
        Self {
            name: s.name.clone(),
            dt: s.dt,
            max_steps: s.max_steps,
            goal: s.leader.goal,
            goal_tolerance: s.leader.goal_tolerance,
            settle_tolerance: s.formation.settle_tolerance,
            min_separation: s.safety.min_separation,
            normal,
            leader: s.leader_id(),
            last: vec![None; n],
            ships: (1..=n as ShipId)
                .map(|id| ShipSummary {
                    ship: id,
                    role: if id == s.leader_id() {
                        Role::Leader
                    } else {
                        Role::Follower
                    },
                    min_clearance_m: f64::INFINITY,
                    path_length_m: 0.0,
                    obstacle_collisions: 0,
                    final_formation_error_m: 0.0,
                    safety_s: 0.0,
                    safety_max_correction_m_s: 0.0,
                    degraded_s: 0.0,
                })
                .collect(),
            step: None,
            arrival: None,
            min_sep: f64::INFINITY,
            ship_collisions: 0,
            settled: false,
            all_stopped: false,
            present: vec![false; n],
            clearance: vec![Corners::default(); n],
            sampled: vec![None; n],
            by_x: Vec::new(),
            path_frame: (s.formation.frame == Frame::Path).then(|| path.clone()),
        }
    }

    /// Record one step: the states of that step of the ships present (in any order; a
    /// dead or silent ship is simply absent).
    pub fn record(&mut self, map: &GridMap, fields: &Fields, states: &[ShipState]) {
        let leader = states.iter().find(|s| s.ship == self.leader).copied();
        self.present.iter_mut().for_each(|p| *p = false);
        for s in states {
            let i = s.ship as usize - 1;
            let Some(sum) = self.ships.get_mut(i) else {
                continue;
            };
            let on_water = map.is_water(s.pos);
            if !on_water {
                sum.min_clearance_m = sum.min_clearance_m.min(0.0);
                sum.obstacle_collisions += 1;
            } else if !(self.sampled[i])
                .is_some_and(|(at, c)| stays_above(at, c, s.pos, sum.min_clearance_m))
            {
                let c = fields.clearance_near(s.pos, &mut self.clearance[i]);
                self.sampled[i] = Some((s.pos, c));
                sum.min_clearance_m = sum.min_clearance_m.min(c);
            }
            if let Some(prev) = self.last[i] {
                sum.path_length_m += (s.pos - prev.pos).norm();
            }
            self.last[i] = Some(*s);
            self.present[i] = true;
        }
        let (nearest, collisions) = nearest_pairs(states, &mut self.by_x, self.min_separation);
        self.ship_collisions += collisions;
        self.min_sep = self.min_sep.min(nearest.sqrt());
        if let Some(l) = leader {
            if self.arrival.is_none() && (l.pos - self.goal).norm() <= self.goal_tolerance {
                self.arrival = Some(l.t);
            }
        }
        let tol = self.settle_tolerance;
        let followers = || states.iter().filter(|s| s.ship != self.leader);
        self.settled = match leader {
            Some(l) => {
                self.arrival.is_some()
                    && followers().count() > 0
                    && followers()
                        .all(|s| (s.pos - l.pos - s.dev).norm() <= tol && s.vel.norm() <= tol)
            }
            None => false,
        };
        self.all_stopped = followers().count() > 0 && followers().all(|s| s.mode == Mode::Stopped);
        if let Some(k) = states.first().map(|s| s.step) {
            self.step = Some(k);
        }
    }

    /// Whether the end rule has ended the run, and why: every follower present is in a
    /// safe stop; or the leader has arrived and every follower is within
    /// `settle_tolerance` of its place (current deviation) and nearly at rest; or the last
    /// recorded step is `max_steps`.
    pub fn end(&self) -> Option<EndRule> {
        if self.all_stopped {
            Some(EndRule::SafeStop)
        } else if self.settled {
            Some(EndRule::Settled)
        } else if self.step.is_some_and(|k| k >= self.max_steps) {
            Some(EndRule::MaxSteps)
        } else {
            None
        }
    }

    /// Whether the end rule has ended the run.
    pub fn finished(&self) -> bool {
        self.end().is_some()
    }

    /// The summary so far; `wall_time_s` is filled in by the caller.
    pub fn summary(&self, wall_time_s: f64) -> Summary {
        let leader = self.last[self.leader as usize - 1];
        let mut ships = self.ships.clone();
        for (i, sum) in ships.iter_mut().enumerate() {
            // Only ships still present at the end: a dead ship's last state says nothing
            // about the formation the others ended in.
            if sum.ship == self.leader || !self.present[i] {
                continue;
            }
            if let (Some(s), Some(l)) = (self.last[i], leader) {
                let normal = match &self.path_frame {
                    None => self.normal[i],
                    Some(path) => to_world(self.normal[i], path.heading(l.t)),
                };
                sum.final_formation_error_m = (s.pos - l.pos - normal).norm();
            }
        }
        let steps = self.step.unwrap_or(0);
        Summary {
            scenario: self.name.clone(),
            steps,
            sim_time_s: steps as f64 * self.dt,
            wall_time_s,
            reached_goal: self.arrival.is_some(),
            arrival_time_s: self.arrival,
            settled: self.settled,
            min_clearance_m: ships
                .iter()
                .map(|s| s.min_clearance_m)
                .fold(f64::INFINITY, f64::min),
            obstacle_collisions: ships.iter().map(|s| s.obstacle_collisions).sum(),
            min_separation_m: self.min_sep,
            ship_collisions: self.ship_collisions,
            final_formation_error_m: ships
                .iter()
                .filter(|s| s.ship != self.leader)
                .map(|s| s.final_formation_error_m)
                .fold(0.0, f64::max),
            all_stopped: self.all_stopped,
            ships,
            links: Vec::new(),
            planner: Default::default(),
        }
    }
}

/// Whether the clearance at `p` is certainly above `min`, from its value `c` at `at`: the
/// clearance is the bilinear of cell distances (capped at the band) that differ by at most
/// one cell between neighbours, so each partial derivative is at most 1 and it changes
/// by at most `sqrt 2` times the distance moved (1.5 here, and a micrometre, for the
/// rounding). A sample that cannot lower the minimum is not taken: the minimum is the
/// same, bit for bit, and a ship away from its closest approach samples far less often.
fn stays_above(at: Vec2, c: f64, p: Vec2, min: f64) -> bool {
    const SLOPE: f64 = 1.5;
    const ROOM: f64 = 1e-6;
    let slack = c - min - ROOM;
    slack > 0.0 && SLOPE * SLOPE * (p - at).norm_squared() < slack * slack
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Every ship's minimum clearance is the minimum of a sample at every step, bit for
    /// bit: ships on straight runs over open water that pass land at every distance
    /// (turning back before they would touch it), that stop, jump, go missing for a step
    /// or run aground, on maps at 1 and 0.5 m.
    #[test]
    fn the_minimum_clearance_is_the_minimum_of_every_sample() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../configs/thesis-4-case1.toml"
        );
        let text = std::fs::read_to_string(path).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut positive = 0;
        for resolution in ["1.0", "0.5"] {
            let text = text.replace("resolution = 1.0", &format!("resolution = {resolution}"));
            let s = Scenario::parse(&text).unwrap();
            let world = crate::run::world::World::prepare(&s, s.build_map(None).unwrap()).unwrap();
            let (map, fields) = (&world.map, &world.fields);
            let (w, h) = map.size();
            let n = s.ships();
            let water = |rng: &mut rand_chacha::ChaCha8Rng| loop {
                let p = Vec2::new(rng.gen_range(0.0..w), rng.gen_range(0.0..h));
                if map.is_water(p) {
                    return p;
                }
            };
            for _ in 0..150 {
                let mut monitor = Monitor::new(&s, &world.path.timed);
                let mut pos: Vec<Vec2> = (0..n).map(|_| water(&mut rng)).collect();
                let mut vel: Vec<Vec2> = (0..n)
                    .map(|_| Vec2::new(rng.gen_range(-3.0..3.0), rng.gen_range(-3.0..3.0)))
                    .collect();
                let aground = rng.gen_range(0..10) == 0;
                let mut expected = vec![f64::INFINITY; n];
                for step in 0..400u64 {
                    let mut states = Vec::new();
                    for i in 0..n {
                        let next = match rng.gen_range(0..500) {
                            0 => water(&mut rng),
                            1..=20 => pos[i],
                            _ => pos[i] + vel[i],
                        };
                        if map.is_water(next) || aground {
                            pos[i] = next;
                        } else {
                            vel[i] = -vel[i];
                        }
                        if rng.gen_range(0..50) == 0 {
                            continue; // missing this step
                        }
                        let p = pos[i];
                        let c = if map.is_water(p) {
                            fields.clearance(p)
                        } else {
                            0.0
                        };
                        expected[i] = expected[i].min(c);
                        states.push(ShipState {
                            step,
                            ..ShipState::at_rest(i as ShipId + 1, p, Vec2::zeros())
                        });
                    }
                    monitor.record(map, fields, &states);
                }
                let got: Vec<u64> = (monitor.ships.iter())
                    .map(|s| s.min_clearance_m.to_bits())
                    .collect();
                let want: Vec<u64> = expected.iter().map(|c| c.to_bits()).collect();
                assert_eq!(got, want, "resolution {resolution}: {expected:?}");
                positive += expected.iter().filter(|c| **c > 0.0).count();
            }
        }
        // Most runs end above zero: the minimum is one the skipping could have missed.
        assert!(positive > 1000, "{positive}");
    }

    /// The sweep finds the all-pairs minimum and collision count, bit for bit, step after
    /// step of a fleet that moves, crosses, piles up on one spot, and has ships at
    /// infinity or NaN, with the fleet's size changing.
    #[test]
    fn the_sweep_finds_what_all_pairs_find() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let mut order = Vec::new();
        let mut states: Vec<ShipState> = Vec::new();
        for step in 0..3000 {
            if step % 300 == 0 {
                let n = rng.gen_range(0..40);
                states = (0..n)
                    .map(|i| {
                        let p = Vec2::new(rng.gen_range(0.0..300.0), rng.gen_range(0.0..60.0));
                        ShipState::at_rest(i + 1, p, Vec2::zeros())
                    })
                    .collect();
            }
            for s in &mut states {
                s.pos += Vec2::new(rng.gen_range(-3.0..3.0), rng.gen_range(-1.0..1.0));
                match rng.gen_range(0..400) {
                    0 => s.pos = Vec2::new(100.0, 30.0),
                    1 => s.pos.x = f64::NAN,
                    2 => s.pos.x = -f64::NAN,
                    3 => s.pos.x = f64::INFINITY,
                    4 => s.pos.y = f64::NAN,
                    _ => {}
                }
            }
            let min_separation = 5.0;
            let near = min_separation * min_separation * (1.0 + 1e-9);
            let (mut nearest, mut collisions) = (f64::INFINITY, 0);
            for (i, a) in states.iter().enumerate() {
                for b in &states[i + 1..] {
                    let d2 = (a.pos - b.pos).norm_squared();
                    nearest = nearest.min(d2);
                    if d2 <= near && d2.sqrt() < min_separation {
                        collisions += 1;
                    }
                }
            }
            let (got, count) = nearest_pairs(&states, &mut order, min_separation);
            assert_eq!(
                (got.to_bits(), count),
                (nearest.to_bits(), collisions),
                "step {step}"
            );
        }
    }
}
