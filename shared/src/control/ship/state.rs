//! What a ship is at one step, and the two pure steps of the law: a follower's step k -> k+1
//! (eqs. 3.10, 3.12-3.17) and the leader's state on its timed path.

use serde::{Deserialize, Serialize};

use crate::control::consensus::{saturate, tracking_input, NeighbourState};
use crate::control::formation::{
    from_world, rate_limited, target_deviation_by, to_world, AdaptParams, Frame, Shift,
};
use crate::control::graph::ShipId;
#[cfg(doc)]
use crate::geometry::field::Fields;
use crate::geometry::map::Vec2;
use crate::planning::planner::TimedPath;

/// How well a ship is connected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Mode {
    /// Every in-link live.
    Normal,
    /// Some in-links dead, but the live ones reach the leader.
    Degraded,
    /// No live path to the leader: tracking the planned reference for at most `hold_time`.
    Hold,
    /// Safe stop after `hold_time` without a path to the leader.
    Stopped,
}

impl Mode {
    pub fn code(self) -> u8 {
        self as u8
    }
    pub fn from_code(c: u8) -> Option<Self> {
        [Mode::Normal, Mode::Degraded, Mode::Hold, Mode::Stopped]
            .get(c as usize)
            .copied()
    }
}

/// What a ship publishes every step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShipState {
    pub ship: ShipId,
    pub step: u64,
    /// Simulated time of this step, `step * dt`.
    pub t: f64,
    pub pos: Vec2,
    pub vel: Vec2,
    pub dev: Vec2,
    pub dev_rate: Vec2,
    /// Heading (rad, counter-clockwise from +x) and yaw rate (rad/s) of a kinetic model;
    /// both stay 0 under the point model, which has no heading.
    pub psi: f64,
    pub r: f64,
    pub mode: Mode,
    /// Hops from the leader over live links as this ship knows them: 0 for the leader,
    /// 1 + the smallest of its live in-neighbours' hops otherwise, [`NO_PATH`] when that
    /// exceeds the fleet size (which also ends the counting-up of stale beliefs in a cycle).
    pub leader_hops: u8,
}

/// `leader_hops` of a ship without a live path to the leader.
pub const NO_PATH: u8 = u8::MAX;

impl ShipState {
    /// A ship at rest at `pos` with deviation `dev`, step 0, connected.
    pub fn at_rest(ship: ShipId, pos: Vec2, dev: Vec2) -> Self {
        Self {
            ship,
            step: 0,
            t: 0.0,
            pos,
            vel: Vec2::zeros(),
            dev,
            dev_rate: Vec2::zeros(),
            psi: 0.0,
            r: 0.0,
            mode: Mode::Normal,
            leader_hops: 0,
        }
    }

    fn as_neighbour(&self, weight: f64) -> NeighbourState {
        NeighbourState {
            weight,
            pos: self.pos,
            vel: self.vel,
            dev: self.dev,
            dev_rate: self.dev_rate,
        }
    }

    /// This state carried forward to time `t` at its velocity and deviation rate.
    pub fn extrapolated(&self, t: f64) -> Self {
        let dt = t - self.t;
        if dt == 0.0 {
            return *self;
        }
        Self {
            pos: self.pos + self.vel * dt,
            dev: self.dev + self.dev_rate * dt,
            psi: if self.r == 0.0 {
                self.psi
            } else {
                crate::control::dynamics::wrap(self.psi + self.r * dt)
            },
            t,
            ..*self
        }
    }
}

/// Control parameters of a follower.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowerParams {
    /// Deviation in the normal shape S1.
    pub normal: Vec2,
    /// Deviation in the safe shape S2.
    pub safe: Vec2,
    pub adapt: AdaptParams,
    /// Consensus gain γ of eq. 3.10.
    pub gamma: f64,
    /// Per-axis input saturation in m/s.
    pub max_speed: f64,
    /// The frame `normal` and `safe` are written in.
    pub frame: Frame,
    /// From `normal` to `safe`, computed with them.
    shift: Option<Shift>,
}

impl FollowerParams {
    pub fn new(
        normal: Vec2,
        safe: Vec2,
        adapt: AdaptParams,
        gamma: f64,
        max_speed: f64,
        frame: Frame,
    ) -> Self {
        Self {
            normal,
            safe,
            adapt,
            gamma,
            max_speed,
            frame,
            shift: Shift::between(normal, safe),
        }
    }
}

/// What the law asks of a follower for step k -> k+1: its velocity over ground (eq. 3.10
/// saturated per axis; `None` with no neighbour at all, to stop) and its new deviation
/// and deviation rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    pub u: Option<Vec2>,
    pub dev: Vec2,
    pub dev_rate: Vec2,
}

/// The law for step k -> k+1 from the given in-neighbour states (eq. 3.10 over exactly
/// these links, so η is the sum of their weights) and `force`, the repulsive force at its
/// own position ([`Fields::repulsive_force`]). With no neighbour at all the follower keeps
/// its deviation and stops. Under [`Frame::Path`] the shapes and the adaptation are in
/// the frame of the leader's path at heading `path_heading` (its planned heading at step
/// k+1), and the deviation (always in world axes on the wire) is rate-limited towards the
/// target turned into world axes, so a turning frame turns the deviation at most at
/// `max_deviation_rate`.
#[inline]
pub fn follower_command<'a>(
    force: Vec2,
    path_heading: f64,
    p: &FollowerParams,
    dt: f64,
    own: &ShipState,
    neighbours: impl IntoIterator<Item = (f64, &'a ShipState)>,
) -> Command {
    let target = match p.frame {
        Frame::World => target_deviation_by(p.normal, p.shift, force, &p.adapt),
        Frame::Path => {
            let along = from_world(force, path_heading);
            to_world(
                target_deviation_by(p.normal, p.shift, along, &p.adapt),
                path_heading,
            )
        }
    };
    let (dev, dev_rate) = rate_limited(own.dev, target, p.adapt.max_rate, dt);
    let u = tracking_input(
        own.pos,
        own.dev,
        dev_rate,
        p.gamma,
        neighbours.into_iter().map(|(w, s)| s.as_neighbour(w)),
    );
    match u {
        Some(u) => Command {
            u: Some(saturate(u, p.max_speed)),
            dev,
            dev_rate,
        },
        None => Command {
            u: None,
            dev: own.dev,
            dev_rate: Vec2::zeros(),
        },
    }
}

/// Follower step k -> k+1 of the thesis's point model (u = ẋ): [`follower_command`], then
/// one Euler step at the commanded velocity (u = 0 without neighbours).
#[inline]
pub fn follower_step<'a>(
    force: Vec2,
    path_heading: f64,
    p: &FollowerParams,
    dt: f64,
    own: &ShipState,
    neighbours: impl IntoIterator<Item = (f64, &'a ShipState)>,
) -> ShipState {
    let c = follower_command(force, path_heading, p, dt, own, neighbours);
    let vel = c.u.unwrap_or_else(Vec2::zeros);
    ShipState {
        step: own.step + 1,
        t: (own.step + 1) as f64 * dt,
        pos: own.pos + vel * dt,
        vel,
        dev: c.dev,
        dev_rate: c.dev_rate,
        ..*own
    }
}

/// Leader state at step k on its timed path.
pub fn leader_state(ship: ShipId, path: &TimedPath, dt: f64, step: u64) -> ShipState {
    leader_state_after(ship, path, dt, step, None, &mut 0)
}

/// [`leader_state`], given the path's position at step k - 1 when the caller has it
/// (`path.position((k - 1) dt)`, so the result is the same), and the caller's cursor
/// along the path ([`TimedPath::position_from`]).
pub fn leader_state_after(
    ship: ShipId,
    path: &TimedPath,
    dt: f64,
    step: u64,
    before: Option<Vec2>,
    cursor: &mut usize,
) -> ShipState {
    let t = step as f64 * dt;
    // The step before first, so the cursor only moves forward.
    let before = (step > 0)
        .then(|| before.unwrap_or_else(|| path.position_from((step - 1) as f64 * dt, cursor)));
    let pos = path.position_from(t, cursor);
    let vel = before.map_or_else(Vec2::zeros, |b| (pos - b) / dt);
    ShipState {
        vel,
        t,
        step,
        ..ShipState::at_rest(ship, pos, Vec2::zeros())
    }
}

/// Changes in a ship's connectivity, in the order they happen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum ShipEvent {
    LinkLost {
        from: ShipId,
    },
    LinkRestored {
        from: ShipId,
    },
    LeaderPathLost,
    LeaderPathRegained,
    SafeStop,
    /// The safety filter changed the law's command, after a second or more without.
    SafetyEngaged,
    /// The safety filter left the commands untouched for a second; the largest
    /// correction of the episode (m/s).
    SafetyReleased {
        max_correction: f64,
    },
    /// No velocity kept every barrier: the ship kept clear of land and broke the ships'
    /// barriers least, or stood still.
    SafetyInfeasible,
    /// The follower fell in behind the leader along its wake (`true`), or rejoined the
    /// formation (`false`).
    FormationTrail {
        trailing: bool,
    },
}

/// An event with when and where it happened.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EventAt {
    pub step: u64,
    pub t: f64,
    pub ship: ShipId,
    pub event: ShipEvent,
}
