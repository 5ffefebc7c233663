//! What a ship is at one step, and the two pure steps of the law: a follower's step k -> k+1
//! (eqs. 3.10, 3.12-3.17) and the leader's state on its timed path.

use serde::{Deserialize, Serialize};

use crate::consensus::{saturate, tracking_input, NeighbourState};
#[cfg(doc)]
use crate::field::Fields;
use crate::formation::{rate_limited, target_deviation, AdaptParams};
use crate::graph::ShipId;
use crate::map::Vec2;
use crate::planner::TimedPath;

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
}

/// Follower step k -> k+1 from the given in-neighbour states (eq. 3.10 over exactly these
/// links, so η is the sum of their weights) and `force`, the repulsive force at its own
/// position ([`Fields::repulsive_force`]). With no neighbour at all the follower keeps
/// its deviation and stops (u = 0).
pub fn follower_step<'a>(
    force: Vec2,
    p: &FollowerParams,
    dt: f64,
    own: &ShipState,
    neighbours: impl IntoIterator<Item = (f64, &'a ShipState)>,
) -> ShipState {
    let target = target_deviation(p.normal, p.safe, force, &p.adapt);
    let (dev, dev_rate) = rate_limited(own.dev, target, p.adapt.max_rate, dt);
    let u = tracking_input(
        own.pos,
        own.dev,
        dev_rate,
        p.gamma,
        neighbours.into_iter().map(|(w, s)| s.as_neighbour(w)),
    );
    let (vel, dev, dev_rate) = match u {
        Some(u) => (saturate(u, p.max_speed), dev, dev_rate),
        None => (Vec2::zeros(), own.dev, Vec2::zeros()),
    };
    ShipState {
        step: own.step + 1,
        t: (own.step + 1) as f64 * dt,
        pos: own.pos + vel * dt,
        vel,
        dev,
        dev_rate,
        ..*own
    }
}

/// Leader state at step k on its timed path.
pub fn leader_state(ship: ShipId, path: &TimedPath, dt: f64, step: u64) -> ShipState {
    leader_state_after(ship, path, dt, step, None)
}

/// [`leader_state`], given the path's position at step k - 1 when the caller has it
/// (`path.position((k - 1) dt)`, so the result is the same).
pub fn leader_state_after(
    ship: ShipId,
    path: &TimedPath,
    dt: f64,
    step: u64,
    before: Option<Vec2>,
) -> ShipState {
    let t = step as f64 * dt;
    let pos = path.position(t);
    let vel = if step == 0 {
        Vec2::zeros()
    } else {
        let before = before.unwrap_or_else(|| path.position((step - 1) as f64 * dt));
        (pos - before) / dt
    };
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
    LinkLost { from: ShipId },
    LinkRestored { from: ShipId },
    LeaderPathLost,
    LeaderPathRegained,
    SafeStop,
}

/// An event with when and where it happened.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EventAt {
    pub step: u64,
    pub t: f64,
    pub ship: ShipId,
    pub event: ShipEvent,
}
