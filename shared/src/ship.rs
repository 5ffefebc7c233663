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
//!
//! Under faults (see [`crate::faults`]) a neighbour's step-k message is judged when it is
//! used. A lost message is replaced by the neighbour's last delivered state extrapolated by
//! its velocity; a neighbour not heard for longer than `max_age` leaves the law (η over the
//! live links). A follower whose live neighbours no longer reach the leader holds its
//! place on the planned reference for `hold_time`, then stops. Each change is an event.

use std::collections::VecDeque;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::consensus::{saturate, tracking_input, NeighbourState};
use crate::faults::{BurstChain, FaultCommand, FaultPlan, LiveFaults};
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
    let t = step as f64 * dt;
    let pos = path.position(t);
    let vel = if step == 0 {
        Vec2::zeros()
    } else {
        (pos - path.position((step - 1) as f64 * dt)) / dt
    };
    ShipState {
        vel,
        t,
        step,
        ..ShipState::at_rest(ship, pos, Vec2::zeros())
    }
}

/// Communication behaviour of a ship.
#[derive(Debug, Clone)]
pub struct Comms {
    /// A neighbour state older than this (simulated s) leaves the law.
    pub max_age: f64,
    /// How long a follower without a path to the leader holds before a safe stop (s).
    pub hold_time: f64,
    pub faults: Arc<FaultPlan>,
}

impl Comms {
    /// Defaults: max_age 0.5 s, hold_time 10 s, no faults.
    pub fn reliable() -> Self {
        Self {
            max_age: 0.5,
            hold_time: 10.0,
            faults: Arc::new(FaultPlan::none(0)),
        }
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
        /// The leader's planned reference, tracked while holding.
        reference: Arc<TimedPath>,
        /// The leader's id, n + 1, which is also the fleet size.
        leader: ShipId,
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

/// Per in-link counters at the receiver. Every message of the sender is counted at most
/// once: delivered, dropped by injection, or missing (never arrived).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LinkStats {
    pub from: ShipId,
    /// Messages that arrived.
    pub received: u64,
    /// Arrived, then dropped by fault injection.
    pub dropped: u64,
    /// Detected as never arrived (a gap in the sequence, or given up on in lockstep).
    pub missing: u64,
}

#[derive(Debug, Clone)]
struct Link {
    from: ShipId,
    weight: f64,
    /// Received states not yet used, in step order.
    inbox: VecDeque<ShipState>,
    /// Newest step of this neighbour already judged.
    used: Option<u64>,
    /// Last delivered state.
    last: Option<ShipState>,
    /// The neighbour's liveliness is gone: do not wait for it.
    down: bool,
    /// Went down since `used`: the next gap is not a loss.
    down_gap: bool,
    /// Lockstep: the step given up on.
    given_up: Option<u64>,
    /// Step of the newest message that arrived at all.
    heard: Option<u64>,
    chain: BurstChain,
    stats: LinkStats,
    live: bool,
}

/// The sans-IO ship.
#[derive(Debug, Clone)]
pub struct Ship {
    role: Role,
    dt: f64,
    state: ShipState,
    links: Vec<Link>,
    comms: Comms,
    live_faults: LiveFaults,
    hold_since: Option<f64>,
    degraded_steps: u64,
    events: Vec<EventAt>,
    /// Reused every step: the neighbour states the law uses (no allocation per step).
    scratch: Vec<(f64, ShipState)>,
}

impl Ship {
    fn new(role: Role, dt: f64, state: ShipState, links: Vec<Link>, comms: Comms) -> Self {
        Self {
            role,
            dt,
            state,
            links,
            comms,
            live_faults: LiveFaults::default(),
            hold_since: None,
            degraded_steps: 0,
            events: Vec::new(),
            scratch: Vec::new(),
        }
    }

    /// The leader at the start of its path.
    pub fn leader(id: ShipId, path: Arc<TimedPath>, dt: f64, comms: Comms) -> Self {
        let state = leader_state(id, &path, dt, 0);
        Self::new(Role::Leader { path }, dt, state, Vec::new(), comms)
    }

    /// A follower at rest at `start` in its normal shape. It starts believing it reaches
    /// the leader (the graph has a spanning tree rooted there).
    #[allow(clippy::too_many_arguments)]
    pub fn follower(
        id: ShipId,
        fields: Arc<Fields>,
        params: FollowerParams,
        links: &[(ShipId, f64)],
        start: Vec2,
        dt: f64,
        reference: Arc<TimedPath>,
        leader: ShipId,
        comms: Comms,
    ) -> Self {
        let links = links
            .iter()
            .map(|&(from, weight)| Link {
                from,
                weight,
                inbox: VecDeque::new(),
                used: None,
                last: None,
                down: false,
                down_gap: false,
                given_up: None,
                heard: None,
                chain: BurstChain::default(),
                stats: LinkStats {
                    from,
                    ..Default::default()
                },
                live: true,
            })
            .collect();
        let state = ShipState {
            leader_hops: 1,
            ..ShipState::at_rest(id, start, params.normal)
        };
        let role = Role::Follower {
            fields,
            params,
            reference,
            leader,
        };
        Self::new(role, dt, state, links, comms)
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

    /// In-neighbour ids, in adjacency order (empty for the leader).
    pub fn in_neighbours(&self) -> impl Iterator<Item = ShipId> + '_ {
        self.links.iter().map(|l| l.from)
    }

    /// Number of in-neighbours.
    pub fn in_degree(&self) -> usize {
        self.links.len()
    }

    /// The `k`-th in-neighbour's id (adjacency order).
    pub fn in_neighbour(&self, k: usize) -> ShipId {
        self.links[k].from
    }

    /// Per in-link counters.
    pub fn link_stats(&self) -> Vec<LinkStats> {
        self.links.iter().map(|l| l.stats).collect()
    }

    /// Simulated seconds spent in any mode other than normal.
    pub fn degraded_time(&self) -> f64 {
        self.degraded_steps as f64 * self.dt
    }

    /// Events since the last call.
    pub fn take_events(&mut self) -> Vec<EventAt> {
        std::mem::take(&mut self.events)
    }

    /// Apply a live fault command (injection happens here, at the receiver).
    pub fn apply_fault(&mut self, cmd: FaultCommand) {
        self.live_faults.apply(cmd);
    }

    /// Continue from a known state (a restarted ship rejoining a realtime run).
    pub fn resume(&mut self, state: ShipState) {
        self.state = ShipState {
            ship: self.id(),
            ..state
        };
        for l in &mut self.links {
            l.inbox.clear();
            l.used = None;
            l.given_up = None;
        }
    }

    /// Hand the ship a state received from the network or bus.
    pub fn receive(&mut self, s: ShipState) -> Receipt {
        let Some(l) = self.links.iter_mut().find(|l| l.from == s.ship) else {
            return Receipt::NotNeighbour;
        };
        if l.used.is_some_and(|u| s.step <= u) {
            return Receipt::Stale;
        }
        match l.inbox.iter().position(|held| held.step >= s.step) {
            Some(i) if l.inbox[i].step == s.step => return Receipt::Duplicate,
            Some(i) => l.inbox.insert(i, s),
            None => l.inbox.push_back(s),
        }
        l.stats.received += 1;
        l.heard = l.heard.max(Some(s.step));
        l.down = false;
        Receipt::Accepted
    }

    /// A neighbour's liveliness changed: a dead neighbour is not waited for.
    pub fn set_neighbour_alive(&mut self, from: ShipId, alive: bool) {
        if let Some(l) = self.links.iter_mut().find(|l| l.from == from) {
            l.down = !alive;
            if !alive {
                l.down_gap = true;
            }
        }
    }

    fn max_age_steps(&self) -> u64 {
        (self.comms.max_age / self.dt).floor() as u64
    }

    /// Whether lockstep still waits for this link's message of step k.
    fn awaits(&self, l: &Link, k: u64) -> bool {
        if l.down || l.given_up == Some(k) {
            return false;
        }
        // A neighbour silent for longer than max_age is not waited for until it speaks (one
        // never heard counts as heard at step 0).
        l.heard.unwrap_or(0).saturating_add(self.max_age_steps()) >= k
    }

    /// Lockstep: whether every awaited in-neighbour's state for the current step is held.
    pub fn ready(&self) -> bool {
        let k = self.state.step;
        self.links
            .iter()
            .all(|l| l.inbox.iter().any(|s| s.step == k) || !self.awaits(l, k))
    }

    /// Lockstep: stop waiting for the in-neighbours whose current-step state has not come
    /// (the caller's timeout); the next [`Ship::step`] counts them missing.
    pub fn give_up_waiting(&mut self) {
        let k = self.state.step;
        for l in &mut self.links {
            if !l.inbox.iter().any(|s| s.step == k) {
                l.given_up = Some(k);
            }
        }
    }

    /// Lockstep: compute step k+1 if every awaited in-neighbour's step-k state is held.
    pub fn step(&mut self) -> Option<ShipState> {
        if !self.ready() {
            return None;
        }
        let k = self.state.step;
        let (me, own_pos) = (self.id(), self.state.pos);
        let (faults, live) = (&self.comms.faults, &self.live_faults);
        for l in &mut self.links {
            while l.inbox.front().is_some_and(|s| s.step < k) {
                l.inbox.pop_front();
            }
            if l.inbox.front().is_some_and(|s| s.step == k) {
                let s = l.inbox.pop_front().unwrap_or(self.state);
                l.used = Some(k);
                match faults.judge(live, &mut l.chain, l.from, me, k, s.t, s.pos, own_pos) {
                    None => l.last = Some(s),
                    Some(_) => l.stats.dropped += 1,
                }
            } else if !l.down {
                l.stats.missing += 1;
                l.used = Some(k);
            }
        }
        let next = self.advance();
        Some(next)
    }

    /// Realtime: compute step k+1 from the latest delivered state of each in-neighbour
    /// (those whose delay has passed, judged as they become usable), extrapolated to now;
    /// states older than `max_age` leave the law. Returns the new state.
    pub fn step_latest(&mut self) -> ShipState {
        let now = self.state.t;
        let (me, own_pos) = (self.id(), self.state.pos);
        let (faults, live) = (&self.comms.faults, &self.live_faults);
        for l in &mut self.links {
            while let Some(s) = l.inbox.front().copied() {
                if s.t + faults.delay(l.from, me, s.step) > now + 1e-9 {
                    break; // still in flight
                }
                l.inbox.pop_front();
                if let Some(u) = l.used {
                    if s.step > u.saturating_add(1) && !l.down_gap {
                        l.stats.missing += s.step - u - 1;
                    }
                }
                l.down_gap = false;
                l.used = Some(s.step);
                match faults.judge(live, &mut l.chain, l.from, me, s.step, s.t, s.pos, own_pos) {
                    None => l.last = Some(s),
                    Some(_) => l.stats.dropped += 1,
                }
            }
        }
        self.advance()
    }

    /// Build the neighbour view at the current step, update the mode, and step.
    fn advance(&mut self) -> ShipState {
        let (k, t, me) = (self.state.step, self.state.t, self.id());
        let max_age = self.comms.max_age;
        let Role::Follower {
            fields,
            params,
            reference,
            leader,
        } = &self.role
        else {
            let Role::Leader { path } = &self.role else {
                unreachable!()
            };
            self.state = leader_state(me, path, self.dt, k + 1);
            return self.state;
        };
        let mut views = std::mem::take(&mut self.scratch);
        views.clear();
        let mut nearest = NO_PATH;
        let mut all_live = true;
        // Until max_age has passed, a neighbour not heard from yet is not lost: its first
        // message may simply still be on its way (realtime start).
        let own_hops = self.state.leader_hops;
        for l in &mut self.links {
            let view = l
                .last
                .filter(|s| t - s.t <= max_age + 1e-9)
                .map(|s| s.extrapolated(t));
            let awaiting_first = l.last.is_none() && t <= max_age + 1e-9;
            if awaiting_first {
                nearest = nearest.min(own_hops.saturating_sub(1));
            }
            let live = view.is_some() || awaiting_first;
            if live != l.live {
                l.live = live;
                let event = if live {
                    ShipEvent::LinkRestored { from: l.from }
                } else {
                    ShipEvent::LinkLost { from: l.from }
                };
                self.events.push(EventAt {
                    step: k,
                    t,
                    ship: me,
                    event,
                });
            }
            all_live &= live;
            if let Some(v) = view {
                nearest = nearest.min(v.leader_hops);
                views.push((l.weight, v));
            }
        }
        // A path longer than the fleet has ships is a stale belief going round a cycle.
        let leader_hops = match nearest.checked_add(1) {
            Some(h) if (h as usize) < *leader as usize => h,
            _ => NO_PATH,
        };
        let leader_path = leader_hops != NO_PATH;
        let mode = if leader_path {
            if self.hold_since.take().is_some() {
                self.events.push(EventAt {
                    step: k,
                    t,
                    ship: me,
                    event: ShipEvent::LeaderPathRegained,
                });
            }
            if all_live {
                Mode::Normal
            } else {
                Mode::Degraded
            }
        } else {
            let since = *self.hold_since.get_or_insert_with(|| {
                self.events.push(EventAt {
                    step: k,
                    t,
                    ship: me,
                    event: ShipEvent::LeaderPathLost,
                });
                t
            });
            if t - since < self.comms.hold_time - 1e-9 {
                Mode::Hold
            } else {
                if self.state.mode != Mode::Stopped {
                    self.events.push(EventAt {
                        step: k,
                        t,
                        ship: me,
                        event: ShipEvent::SafeStop,
                    });
                }
                Mode::Stopped
            }
        };
        match mode {
            Mode::Normal | Mode::Degraded => {}
            Mode::Hold => {
                views.clear();
                views.push((1.0, leader_state(*leader, reference, self.dt, k)));
            }
            Mode::Stopped => views.clear(),
        }
        let neighbours = views.iter().map(|(w, s)| (*w, s));
        let mut next = follower_step(fields, params, self.dt, &self.state, neighbours);
        self.scratch = views;
        next.mode = mode;
        next.leader_hops = leader_hops;
        if mode != Mode::Normal {
            self.degraded_steps += 1;
        }
        self.state = next;
        next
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

    fn straight() -> Arc<TimedPath> {
        Arc::new(TimedPath::from_polyline(
            vec![Vec2::new(50.0, 50.0), Vec2::new(90.0, 50.0)],
            1.0,
        ))
    }

    /// Follower 1 hearing ships 2 and 3 (3 is the leader).
    fn follower(links: &[(ShipId, f64)], comms: Comms) -> Ship {
        Ship::follower(
            1,
            open_fields(),
            params(Vec2::new(-1.0, 0.0)),
            links,
            Vec2::zeros(),
            0.1,
            straight(),
            3,
            comms,
        )
    }

    fn at(ship: ShipId, step: u64, x: f64) -> ShipState {
        ShipState {
            step,
            t: step as f64 * 0.1,
            ..ShipState::at_rest(ship, Vec2::new(x, 0.0), Vec2::zeros())
        }
    }

    #[test]
    fn follower_waits_for_every_in_neighbour_of_the_current_step() {
        let mut f = follower(&[(2, 1.0), (3, 1.0)], Comms::reliable());
        assert!(f.step().is_none());
        let (s2, s3) = (at(2, 0, 5.0), at(3, 0, 5.0));
        assert_eq!(f.receive(s2), Receipt::Accepted);
        assert_eq!(f.receive(s2), Receipt::Duplicate);
        assert!(f.step().is_none());
        assert_eq!(f.receive(at(4, 0, 0.0)), Receipt::NotNeighbour);
        // A future step is held but does not make the current step ready.
        assert_eq!(f.receive(at(3, 1, 5.0)), Receipt::Accepted);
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

    #[test]
    fn realtime_step_uses_only_fresh_neighbours_and_recomputes_eta() {
        let mut f = follower(&[(2, 1.0), (3, 1.0)], Comms::reliable());
        // Ship 2 sits at x = 11, ship 3 at x = -9: with the follower's deviation of -1
        // the two pulls cancel.
        f.receive(at(2, 0, 11.0));
        f.receive(at(3, 0, -9.0));
        let next = f.step_latest();
        assert!(next.vel.norm() < 1e-12);
        // Ship 2 keeps talking, ship 3 falls silent: at t = 0.6 s its state is too old.
        for k in 1..6 {
            f.receive(at(2, k, 11.0));
            assert_eq!(
                f.step_latest().mode,
                Mode::Normal,
                "step {k}: 3 is still fresh enough"
            );
        }
        f.receive(at(2, 6, 11.0));
        let before = *f.state();
        let next = f.step_latest();
        let Role::Follower { fields, params, .. } = f.role().clone() else {
            unreachable!()
        };
        let only_2 = follower_step(&fields, &params, 0.1, &before, [(1.0, &at(2, 6, 11.0))]);
        assert_eq!(next.pos, only_2.pos, "η over the live link only");
        assert_eq!(next.mode, Mode::Degraded, "ship 2 still reaches the leader");
        let ev: Vec<ShipEvent> = f.take_events().into_iter().map(|e| e.event).collect();
        assert_eq!(ev, vec![ShipEvent::LinkLost { from: 3 }]);
    }

    #[test]
    fn lost_message_is_replaced_by_the_extrapolated_last_state() {
        let mut plan = FaultPlan::none(0);
        plan.outages.push(crate::faults::Outage {
            scope: crate::faults::Scope::Link { from: 3, to: 1 },
            from: 0.05,
            to: 0.25,
        });
        let comms = Comms {
            faults: Arc::new(plan),
            ..Comms::reliable()
        };
        let mut f = follower(&[(3, 1.0)], comms);
        let moving = |k: u64| ShipState {
            vel: Vec2::new(2.0, 0.0),
            ..at(3, k, 10.0 + 0.2 * k as f64)
        };
        f.receive(moving(0));
        let s1 = f.step().unwrap();
        // Steps 1 and 2 of the leader are cut by the outage: the follower still steps, on the
        // leader's step-0 state carried forward, exactly as if it had been delivered.
        let mut reference = follower(&[(3, 1.0)], Comms::reliable());
        reference.receive(moving(0));
        reference.step();
        for k in 1..3 {
            f.receive(moving(k));
            reference.receive(moving(k));
            let a = f.step().unwrap();
            let b = reference.step().unwrap();
            assert!((a.pos - b.pos).norm() < 1e-9, "step {k}: {a:?} vs {b:?}");
        }
        assert!(s1.step == 1);
        assert_eq!(f.link_stats()[0].dropped, 2);
        assert_eq!(f.link_stats()[0].received, 3);
        assert!(
            f.take_events().is_empty(),
            "0.2 s of loss is within max_age"
        );
    }

    #[test]
    fn silent_neighbour_leaves_the_law_then_hold_then_safe_stop_then_recovery() {
        let comms = Comms {
            max_age: 0.3,
            hold_time: 1.0,
            faults: Arc::new(FaultPlan::none(0)),
        };
        let mut f = follower(&[(3, 1.0)], comms);
        f.receive(at(3, 0, 50.0));
        f.step().unwrap();
        // The leader goes silent: lockstep gives up on each step, then stops waiting.
        let mut modes = Vec::new();
        for _ in 0..30 {
            if !f.ready() {
                f.give_up_waiting();
            }
            modes.push(f.step().unwrap().mode);
        }
        assert_eq!(f.link_stats()[0].missing, 30);
        let ev: Vec<ShipEvent> = f.take_events().into_iter().map(|e| e.event).collect();
        assert_eq!(
            ev,
            vec![
                ShipEvent::LinkLost { from: 3 },
                ShipEvent::LeaderPathLost,
                ShipEvent::SafeStop
            ]
        );
        assert!(modes.contains(&Mode::Hold));
        assert_eq!(*modes.last().unwrap(), Mode::Stopped);
        assert_eq!(f.state().vel, Vec2::zeros());
        // The leader speaks again: the link and the path come back.
        let k = f.state().step;
        f.receive(at(3, k, 60.0));
        let s = f.step().unwrap();
        assert_eq!(s.mode, Mode::Normal);
        let ev: Vec<ShipEvent> = f.take_events().into_iter().map(|e| e.event).collect();
        assert_eq!(
            ev,
            vec![
                ShipEvent::LinkRestored { from: 3 },
                ShipEvent::LeaderPathRegained
            ]
        );
        assert!(f.degraded_time() > 2.0);
    }

    #[test]
    fn dead_neighbour_is_not_waited_for_and_not_counted_missing() {
        let mut f = follower(&[(2, 1.0), (3, 1.0)], Comms::reliable());
        f.receive(at(2, 0, 0.0));
        assert!(!f.ready());
        f.set_neighbour_alive(3, false);
        assert!(f.ready());
        f.step().unwrap();
        assert_eq!(f.link_stats()[1].missing, 0);
    }

    #[test]
    fn realtime_latency_holds_a_message_back_until_its_delay_has_passed() {
        let mut plan = FaultPlan::none(0);
        plan.default.latency = 0.25;
        let comms = Comms {
            faults: Arc::new(plan),
            ..Comms::reliable()
        };
        let mut f = follower(&[(3, 1.0)], comms);
        f.receive(at(3, 0, 30.0));
        // At t = 0, 0.1, 0.2 the leader's state is still in flight: nothing to track yet.
        for _ in 0..3 {
            assert_eq!(f.step_latest().vel, Vec2::zeros());
        }
        // At t = 0.3 it has arrived (0 + 0.25 <= 0.3): the follower moves towards it.
        assert!(f.step_latest().vel.x > 0.0);
        assert_eq!(f.link_stats()[0].received, 1);
    }

    #[test]
    fn mode_codes_round_trip() {
        for m in [Mode::Normal, Mode::Degraded, Mode::Hold, Mode::Stopped] {
            assert_eq!(Mode::from_code(m.code()), Some(m));
        }
        assert_eq!(Mode::from_code(9), None);
    }
}
