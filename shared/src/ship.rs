//! One ship's control step as a sans-IO state machine: feed it the neighbour states it
//! received, ask it for the next step. The in-process simulator and the networked agent
//! both drive this type; only the transport differs.
//!
//! Discrete time (Jacobi): the state of step k is `(ξ(k), u(k), δ(k), δ̇(k))` where u(k)
//! and δ̇(k) are the rates that took the ship from k-1 to k. Follower i computes step k+1
//! from its own step-k state and its in-neighbours' step-k states only:
//! 1. R = repulsive force at ξ_i(k);
//! 2. δ_i(k+1), δ̇_i(k+1) from the adaptive law (eqs. 3.12-3.17);
//! 3. u_i(k+1) from eq. 3.10 with the feed-forward δ̇_i(k+1) and the step-k deviations, then
//!    per-axis saturation;
//! 4. ξ_i(k+1) = ξ_i(k) + u_i(k+1) dt.
//!
//! The leader's state is its reference ξ^r(k) on the timed path with the backward
//! difference (ξ^r(k) - ξ^r(k-1))/dt as velocity and zero deviation.

use std::collections::VecDeque;
use std::sync::Arc;

use crate::consensus::{saturate, tracking_input, NeighbourState};
use crate::field::Fields;
use crate::formation::{rate_limited, target_deviation, AdaptParams};
use crate::graph::ShipId;
use crate::map::Vec2;
use crate::planner::TimedPath;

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
}

impl ShipState {
    /// A ship at rest at `pos` with deviation `dev`, step 0.
    pub fn at_rest(ship: ShipId, pos: Vec2, dev: Vec2) -> Self {
        Self {
            ship,
            step: 0,
            t: 0.0,
            pos,
            vel: Vec2::zeros(),
            dev,
            dev_rate: Vec2::zeros(),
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
/// links, so η is the sum of their weights). With no neighbour at all the follower keeps
/// its deviation and stops (u = 0).
pub fn follower_step<'a>(
    fields: &Fields,
    p: &FollowerParams,
    dt: f64,
    own: &ShipState,
    neighbours: impl IntoIterator<Item = (f64, &'a ShipState)>,
) -> ShipState {
    let force = fields.repulsive_force(own.pos);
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
        ship: own.ship,
        step: own.step + 1,
        t: (own.step + 1) as f64 * dt,
        pos: own.pos + vel * dt,
        vel,
        dev,
        dev_rate,
    }
}

/// Leader state at step k on its timed path.
pub fn leader_state(ship: ShipId, path: &TimedPath, dt: f64, step: u64) -> ShipState {
    let t = step as f64 * dt;
    let pos = path.position(t);
    let vel = if step == 0 {
        Vec2::zeros()
    } else {
        (pos - path.position((step - 1) as f64 * dt)) / dt
    };
    ShipState {
        ship,
        step,
        t,
        pos,
        vel,
        dev: Vec2::zeros(),
        dev_rate: Vec2::zeros(),
    }
}

/// A ship's role and the data it needs.
#[derive(Debug, Clone)]
pub enum Role {
    Leader {
        path: Arc<TimedPath>,
    },
    Follower {
        fields: Arc<Fields>,
        params: FollowerParams,
        /// In-neighbours (its adjacency row) with weights a_ij.
        links: Vec<(ShipId, f64)>,
    },
}

/// What happened to a state handed to [`Ship::receive`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Receipt {
    /// Stored for a current or future step.
    Accepted,
    /// From a ship that is not an in-neighbour: ignored (a ship never uses it).
    NotNeighbour,
    /// Not newer than a state of that neighbour already used: ignored.
    Stale,
    /// A second copy of a step already held: ignored.
    Duplicate,
}

/// The sans-IO ship: holds its own state and an inbox per in-neighbour.
#[derive(Debug, Clone)]
pub struct Ship {
    role: Role,
    dt: f64,
    state: ShipState,
    /// Per in-link (same order as `links`), received states not yet superseded, in step
    /// order.
    inbox: Vec<VecDeque<ShipState>>,
    /// Per in-link, the newest step already used by a control step.
    used: Vec<Option<u64>>,
}

impl Ship {
    /// The leader at the start of its path.
    pub fn leader(id: ShipId, path: Arc<TimedPath>, dt: f64) -> Self {
        let state = leader_state(id, &path, dt, 0);
        Self {
            role: Role::Leader { path },
            dt,
            state,
            inbox: Vec::new(),
            used: Vec::new(),
        }
    }

    /// A follower at rest at `start` in its normal shape.
    pub fn follower(
        id: ShipId,
        fields: Arc<Fields>,
        params: FollowerParams,
        links: Vec<(ShipId, f64)>,
        start: Vec2,
        dt: f64,
    ) -> Self {
        let inbox = vec![VecDeque::new(); links.len()];
        let used = vec![None; links.len()];
        Self {
            used,
            state: ShipState::at_rest(id, start, params.normal),
            role: Role::Follower {
                fields,
                params,
                links,
            },
            dt,
            inbox,
        }
    }

    pub fn id(&self) -> ShipId {
        self.state.ship
    }
    pub fn state(&self) -> &ShipState {
        &self.state
    }
    pub fn role(&self) -> &Role {
        &self.role
    }
    pub fn is_leader(&self) -> bool {
        matches!(self.role, Role::Leader { .. })
    }
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// In-neighbours with weights (empty for the leader).
    pub fn links(&self) -> &[(ShipId, f64)] {
        match &self.role {
            Role::Leader { .. } => &[],
            Role::Follower { links, .. } => links,
        }
    }

    /// Hand the ship a state received from the network or bus.
    pub fn receive(&mut self, s: ShipState) -> Receipt {
        let Some(idx) = self.links().iter().position(|(j, _)| *j == s.ship) else {
            return Receipt::NotNeighbour;
        };
        if self.used[idx].is_some_and(|u| s.step <= u) {
            return Receipt::Stale;
        }
        let q = &mut self.inbox[idx];
        match q.iter().position(|held| held.step >= s.step) {
            Some(i) if q[i].step == s.step => Receipt::Duplicate,
            Some(i) => {
                q.insert(i, s);
                Receipt::Accepted
            }
            None => {
                q.push_back(s);
                Receipt::Accepted
            }
        }
    }

    /// Whether every in-neighbour's state for the current step is held (lockstep).
    pub fn ready(&self) -> bool {
        let k = self.state.step;
        self.inbox
            .iter()
            .all(|q| q.front().is_some_and(|s| s.step == k))
    }

    /// Lockstep: compute step k+1 if every in-neighbour's step-k state is held.
    pub fn step(&mut self) -> Option<ShipState> {
        if !self.ready() {
            return None;
        }
        let next = match &self.role {
            Role::Leader { path } => leader_state(self.id(), path, self.dt, self.state.step + 1),
            Role::Follower {
                fields,
                params,
                links,
            } => follower_step(
                fields,
                params,
                self.dt,
                &self.state,
                links.iter().zip(&self.inbox).map(|((_, w), q)| (*w, &q[0])),
            ),
        };
        for (q, used) in self.inbox.iter_mut().zip(&mut self.used) {
            *used = q.pop_front().map(|s| s.step);
        }
        self.state = next;
        Some(next)
    }

    /// Realtime: compute step k+1 from the latest state held of each in-neighbour whose
    /// time is at most `max_age` seconds behind this ship's; η is taken over those live
    /// links only. Older states are dropped. Returns the new state and the number of live
    /// links used.
    pub fn step_latest(&mut self, max_age: f64) -> (ShipState, usize) {
        let now = self.state.t;
        for (q, used) in self.inbox.iter_mut().zip(&mut self.used) {
            while q.len() > 1 {
                q.pop_front();
            }
            if q.front().is_some_and(|s| now - s.t > max_age) {
                q.clear();
            }
            if let Some(s) = q.front() {
                *used = Some(s.step);
            }
        }
        let live = self.inbox.iter().filter(|q| !q.is_empty()).count();
        let next = match &self.role {
            Role::Leader { path } => leader_state(self.id(), path, self.dt, self.state.step + 1),
            Role::Follower {
                fields,
                params,
                links,
            } => follower_step(
                fields,
                params,
                self.dt,
                &self.state,
                links
                    .iter()
                    .zip(&self.inbox)
                    .filter_map(|((_, w), q)| q.front().map(|s| (*w, s))),
            ),
        };
        self.state = next;
        (next, live)
    }

    /// Largest number of states held for any one neighbour (for flow-control checks).
    pub fn backlog(&self) -> usize {
        self.inbox.iter().map(VecDeque::len).max().unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::PotentialParams;
    use crate::map::GridMap;

    fn open_fields() -> Arc<Fields> {
        let map = GridMap::from_obstacles(100.0, 100.0, 1.0, &[]).unwrap();
        Arc::new(Fields::new(&map, PotentialParams::default()))
    }

    fn params(normal: Vec2) -> FollowerParams {
        FollowerParams {
            normal,
            safe: normal,
            adapt: AdaptParams::default(),
            gamma: 1.0,
            max_speed: 8.0,
        }
    }

    #[test]
    fn follower_waits_for_every_in_neighbour_of_the_current_step() {
        let mut f = Ship::follower(
            1,
            open_fields(),
            params(Vec2::new(-1.0, 0.0)),
            vec![(2, 1.0), (3, 1.0)],
            Vec2::new(0.0, 0.0),
            0.1,
        );
        assert!(f.step().is_none());
        let s2 = ShipState::at_rest(2, Vec2::new(5.0, 0.0), Vec2::zeros());
        let s3 = ShipState::at_rest(3, Vec2::new(5.0, 0.0), Vec2::zeros());
        assert_eq!(f.receive(s2), Receipt::Accepted);
        assert_eq!(f.receive(s2), Receipt::Duplicate);
        assert!(f.step().is_none());
        assert_eq!(
            f.receive(ShipState::at_rest(4, Vec2::zeros(), Vec2::zeros())),
            Receipt::NotNeighbour
        );
        // A future step is held but does not make the current step ready.
        let mut s3_next = s3;
        s3_next.step = 1;
        assert_eq!(f.receive(s3_next), Receipt::Accepted);
        assert!(!f.ready());
        assert_eq!(f.receive(s3), Receipt::Accepted);
        let next = f.step().expect("ready");
        assert_eq!(next.step, 1);
        assert!(
            next.pos.x > 0.0,
            "moves towards its place behind the others"
        );
        assert_eq!(f.receive(s2), Receipt::Stale);
    }

    #[test]
    fn realtime_step_uses_only_fresh_neighbours_and_recomputes_eta() {
        let fields = open_fields();
        let mut f = Ship::follower(
            1,
            fields,
            params(Vec2::zeros()),
            vec![(2, 1.0), (3, 1.0)],
            Vec2::zeros(),
            0.1,
        );
        // Ship 2 sits at x = 10, ship 3 at x = -10: with both, the pulls cancel.
        let s2 = ShipState::at_rest(2, Vec2::new(10.0, 0.0), Vec2::zeros());
        let s3 = ShipState::at_rest(3, Vec2::new(-10.0, 0.0), Vec2::zeros());
        f.receive(s2);
        f.receive(s3);
        let (next, live) = f.step_latest(0.5);
        assert_eq!(live, 2);
        assert!(next.vel.norm() < 1e-12);
        // Ten steps later (t = 1.0 s) only ship 2 has sent again: ship 3's state is 1 s old.
        for _ in 0..9 {
            f.step_latest(10.0);
        }
        let mut fresh2 = s2;
        fresh2.step = 10;
        fresh2.t = 1.0;
        f.receive(fresh2);
        let (next, live) = f.step_latest(0.5);
        assert_eq!(live, 1);
        // η = 1 over the live link: u = γ (ξ_2 - ξ_1) = +10 saturated to 8.
        assert_eq!(next.vel, Vec2::new(8.0, 0.0));
    }

    #[test]
    fn follower_in_place_behind_a_steady_leader_stays_in_formation() {
        let fields = open_fields();
        let p = params(Vec2::new(-10.0, 5.0));
        let leader = ShipState {
            vel: Vec2::new(2.0, 0.0),
            ..ShipState::at_rest(2, Vec2::new(50.0, 50.0), Vec2::zeros())
        };
        let own = ShipState {
            vel: Vec2::new(2.0, 0.0),
            ..ShipState::at_rest(1, Vec2::new(40.0, 55.0), p.normal)
        };
        let next = follower_step(&fields, &p, 0.1, &own, [(1.0, &leader)]);
        assert!((next.vel - Vec2::new(2.0, 0.0)).norm() < 1e-12);
        assert!((next.pos - Vec2::new(40.2, 55.0)).norm() < 1e-12);
        assert_eq!(next.dev, p.normal);
    }

    #[test]
    fn leader_velocity_is_the_backward_difference_of_its_path() {
        let path = TimedPath::from_polyline(vec![Vec2::zeros(), Vec2::new(100.0, 0.0)], 3.0);
        assert_eq!(leader_state(9, &path, 0.5, 0).vel, Vec2::zeros());
        let s = leader_state(9, &path, 0.5, 4);
        assert!((s.pos - Vec2::new(6.0, 0.0)).norm() < 1e-12);
        assert!((s.vel - Vec2::new(3.0, 0.0)).norm() < 1e-12);
        assert_eq!(s.t, 2.0);
    }
}
