//! A follower that falls in behind the leader along its wake when the safety filter keeps
//! holding it off its place in the formation (a mole, a bay, the far side of an island),
//! and rejoins the formation once its place is clear water again. The wake is water by
//! construction: the plan keeps `min_clearance` from land.
//!
//! Falling in: after [`HELD`] seconds in which the filter acted every step and the ship
//! stayed more than [`OFF_PLACE`] metres from its reference, it picks the farthest station
//! of the plan, behind the leader, that it can sail to in a straight line with the
//! distance field at the filter's distance from land cells and a margin all the way
//! (`Guard::way_clearance`, sampled once, at that moment), or the nearest station if it
//! sees none. A carrot starts there and runs along the path while the ship keeps up, to
//! `behind` metres of path behind the leader. A ship held away from its carrot for
//! [`HELD`] seconds picks it again from where it is.
//!
//! Rejoining: once the carrot has arrived, the ship is on it, [`HELD`] seconds have passed,
//! and the ship's normal (or else safe) place beside the leader lies in the clear disc of
//! its own station with the filter's way clearance to spare, the law takes over again; the deviation it starts from is the one it
//! published while trailing, so its reference moves back at the law's deviation rate.

use std::sync::Arc;

use crate::control::consensus::saturate;
use crate::control::corridor::{Corridor, STATION};
use crate::geometry::field::Fields;
use crate::geometry::map::Vec2;
use crate::planning::planner::TimedPath;

/// Seconds held off the reference before falling in, and the least time in trail.
pub const HELD: f64 = 2.0;
/// Metres from the reference that count as held off it.
pub const OFF_PLACE: f64 = 5.0;
/// The carrot runs on only while the ship is this close to it (m).
const KEEP_UP: f64 = 3.0;
/// A trailing ship that moves less than this (m) in [`HELD`] seconds away from its
/// carrot is held there, and picks its carrot again from where it is.
const STUCK_MOVE: f64 = 0.5;

/// A follower's trail state.
#[derive(Debug, Clone)]
pub(super) struct Trail {
    corridor: Arc<Corridor>,
    /// Metres of path behind the leader it keeps while trailing.
    behind: f64,
    on: bool,
    since: f64,
    /// The carrot's arc length.
    sigma: f64,
    held_since: Option<f64>,
    /// The last time the ship made headway while trailing, and where.
    headway: (f64, Vec2),
}

/// What the trail wants this step.
pub(super) struct Carrot {
    /// The velocity towards the carrot, bounded per axis.
    pub want: Vec2,
    /// The deviation to publish: the carrot less the leader's next position, so that a
    /// neighbour's estimate of the leader (ξ_j - δ_j) stays right.
    pub dev: Vec2,
}

impl Trail {
    pub fn new(corridor: Arc<Corridor>, behind: f64) -> Self {
        Self {
            corridor,
            behind,
            on: false,
            since: 0.0,
            sigma: 0.0,
            held_since: None,
            headway: (0.0, Vec2::zeros()),
        }
    }

    pub fn on(&self) -> bool {
        self.on
    }

    /// While trailing: the carrot's command for the step from `pos` at `t` to `t + dt`,
    /// or `None` (and the trail left: `left` is set) once the ship may rejoin, its places
    /// beside the leader being `places` (normal first, in world axes).
    #[allow(clippy::too_many_arguments)]
    pub fn command(
        &mut self,
        pos: Vec2,
        t: f64,
        dt: f64,
        plan: &TimedPath,
        places: impl FnOnce() -> [Vec2; 2],
        (max_axis, fields, keep): (f64, &Fields, f64),
        left: &mut bool,
    ) -> Option<Carrot> {
        if !self.on {
            return None;
        }
        let lead_next = plan.position(t + dt);
        let goal = (self.corridor.station_at(t + dt) - self.behind).max(0.0);
        // Held away from its carrot (the filter lets it no nearer): it picks its carrot
        // again from where it is.
        let carrot = plan.position(self.corridor.time_of(self.sigma));
        if (pos - self.headway.1).norm() > STUCK_MOVE || (pos - carrot).norm() < KEEP_UP {
            self.headway = (t, pos);
        } else if t - self.headway.0 >= HELD {
            self.headway = (t, pos);
            self.sigma = self.entry(pos, t, plan, fields, keep).min(goal);
        }
        let c = &self.corridor;
        let here = plan.position(c.time_of(self.sigma));
        let arrived = self.sigma >= goal - 0.5;
        if arrived && t - self.since >= HELD && (pos - here).norm() < 2.0 {
            let heading = plan.heading(t + dt);
            let tangent = Vec2::new(heading.cos(), heading.sin());
            let lead_s = c.station_at(t + dt);
            let fits = places().iter().any(|&d| {
                let s = lead_s + d.dot(&tangent);
                let at = plan.position(c.time_of(s));
                c.holds(s, at, lead_next + d, keep)
            });
            if fits {
                self.on = false;
                *left = true;
                return None;
            }
        }
        let from = self.sigma;
        if (pos - here).norm() < KEEP_UP && self.sigma < goal {
            self.sigma = (self.sigma + max_axis * 0.7 * dt).min(goal);
        }
        let target = plan.position(c.time_of(self.sigma));
        let carrot_vel = (target - plan.position(c.time_of(from))) / dt;
        Some(Carrot {
            want: saturate(carrot_vel + (target - pos), max_axis),
            dev: target - lead_next,
        })
    }

    /// After the filter, under the law: whether the ship now falls in (`true` once), given
    /// whether the filter acted and how far the ship is from its reference.
    #[allow(clippy::too_many_arguments)]
    pub fn held(
        &mut self,
        pos: Vec2,
        t: f64,
        plan: &TimedPath,
        fields: &Fields,
        clear: f64,
        acted: bool,
        off: f64,
    ) -> bool {
        if self.on || !acted || off <= OFF_PLACE {
            self.held_since = None;
            return false;
        }
        let since = *self.held_since.get_or_insert(t);
        if t - since < HELD - 1e-9 {
            return false;
        }
        self.held_since = None;
        self.on = true;
        self.since = t;
        self.headway = (t, pos);
        self.sigma = self.entry(pos, t, plan, fields, clear);
        true
    }

    /// Where the carrot starts: the farthest station behind the leader in a straight,
    /// clear line from `pos`, or the nearest station.
    fn entry(&self, pos: Vec2, t: f64, plan: &TimedPath, fields: &Fields, keep: f64) -> f64 {
        let c = &self.corridor;
        let stations = (c.station_at(t) / STATION).floor() as usize;
        let at = |i: usize| {
            let s = i as f64 * STATION;
            (s, plan.position(c.time_of(s)))
        };
        // A way the filter will let it sail: the field (between cell centres) at least
        // `keep`, the filter's own distance from land cells and a margin, all along. (The
        // filter, not this choice, keeps the ship clear.)
        let nearest = || {
            (0..=stations)
                .map(at)
                .min_by(|a, b| (pos - a.1).norm().total_cmp(&(pos - b.1).norm()))
                .map_or(0.0, |(s, _)| s)
        };
        self.seen(pos, t, plan, fields, keep)
            .unwrap_or_else(nearest)
    }

    /// The farthest station behind the leader in a straight way from `pos` that keeps
    /// `keep` of the distance field, if any.
    fn seen(&self, pos: Vec2, t: f64, plan: &TimedPath, fields: &Fields, keep: f64) -> Option<f64> {
        let c = &self.corridor;
        let stations = (c.station_at(t) / STATION).floor() as usize;
        // The farthest first: the first clear one is the answer.
        (0..=stations).rev().find_map(|i| {
            let s = i as f64 * STATION;
            let p = plan.position(c.time_of(s));
            (c.holds(s, p, pos, keep) || clear_way(fields, pos, p, keep)).then_some(s)
        })
    }
}

/// Whether the straight way from `a` to `b` keeps `keep` metres of the distance field,
/// sampled every half metre.
fn clear_way(fields: &Fields, a: Vec2, b: Vec2, keep: f64) -> bool {
    let n = ((b - a).norm() / 0.5).ceil().max(1.0) as usize;
    (0..=n).all(|i| fields.clearance(a + (b - a) * (i as f64 / n as f64)) >= keep)
}
