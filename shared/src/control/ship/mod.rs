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
//! Under faults (see [`crate::control::faults`]) a neighbour's step-k message is judged when it is
//! used. A lost message is replaced by the neighbour's last delivered state extrapolated by
//! its velocity; a neighbour not heard for longer than `max_age` leaves the law (η over the
//! live links). A follower whose live neighbours no longer reach the leader holds its
//! place on the planned reference for `hold_time`, then stops. Each change is an event.

mod kinetic;
mod link;
mod state;
mod trail;

use std::sync::Arc;

pub use link::{plausible_move, plausible_time, LinkStats, Receipt};
pub use state::{
    follower_command, follower_step, leader_state, leader_state_after, Command, EventAt,
    FollowerParams, Mode, ShipEvent, ShipState, NO_PATH,
};

use crate::control::corridor::Corridor;
use crate::control::dynamics::DynamicsSpec;
use crate::control::dynamics::Environment;
use crate::control::faults::{FaultCommand, FaultPlan, LiveFaults};
use crate::control::formation::{to_world, Frame};
use crate::control::graph::ShipId;
use crate::control::safety::backstop::{at_most, Backstop};
use crate::control::safety::{Change, Guard, Other, Share};
use crate::geometry::field::Fields;
use crate::geometry::map::{Corners, GridMap, Vec2};
use crate::planning::planner::TimedPath;

use kinetic::Kinetic;
use link::{Judge, Link};
use trail::Trail;

/// How a ship treats its in-links (from the scenario's `[comms]`).
#[derive(Debug, Clone)]
pub struct LinkPolicy {
    /// A neighbour state older than this (simulated s) leaves the law.
    pub max_age: f64,
    /// How long a follower without a path to the leader holds before a safe stop (s).
    pub hold_time: f64,
    pub faults: Arc<FaultPlan>,
    /// The fastest any ship of the scenario can move (m/s): a neighbour's state implying
    /// a faster move from its previous one is refused and counted (`implausible`).
    pub max_speed: f64,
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

/// Everything a follower is set up with.
#[derive(Debug, Clone)]
pub struct FollowerSetup {
    pub id: ShipId,
    /// Where it starts, at rest in its normal shape.
    pub start: Vec2,
    pub params: FollowerParams,
    /// Its in-neighbours with their weights a_ij (its adjacency row).
    pub links: Vec<(ShipId, f64)>,
    pub fields: Arc<Fields>,
    /// The leader's planned path, tracked while holding.
    pub reference: Arc<TimedPath>,
    /// The leader's id, n + 1.
    pub leader: ShipId,
}

/// The sans-IO ship.
#[derive(Debug, Clone)]
pub struct Ship {
    role: Role,
    dt: f64,
    state: ShipState,
    links: Vec<Link>,
    policy: LinkPolicy,
    /// `policy.max_age` in whole steps.
    max_age_steps: u64,
    /// The fault plan drops nothing (judged once: the plan never changes).
    plan_quiet: bool,
    live_faults: LiveFaults,
    hold_since: Option<f64>,
    degraded_steps: u64,
    events: Vec<EventAt>,
    /// Reused every step: the neighbour states the law uses (no allocation per step).
    scratch: Vec<(f64, ShipState)>,
    /// The corner forces of the last repulsive-force sample.
    force_cache: Corners<Vec2>,
    /// The leader's last step computed from its path, and the path's position there.
    path_at: Option<(u64, Vec2)>,
    /// The leader's cursor along its path (where its last position was found).
    path_cursor: usize,
    /// A kinetic model in place of the point model, when the scenario has one.
    kinetic: Option<Box<Kinetic>>,
    /// Realtime: simulated seconds a neighbour's state may be older than `max_age` for
    /// this step, while the ship's own clock catches up ([`Ship::step_latest_catching_up`]).
    catch_up: f64,
    /// The safety filter between a follower's law and its model, when enabled.
    safety: Option<Box<Safety>>,
}

/// A follower's safety filter and what it needs.
#[derive(Debug, Clone)]
struct Safety {
    guard: Guard,
    map: Arc<GridMap>,
    /// The in-neighbours that also hear this ship (they share its barrier).
    mutual: Vec<ShipId>,
    /// Reused every step: the ships known now.
    others: Vec<Other>,
    /// Where the leader's plan was last looked up.
    plan_cursor: usize,
    /// The leader's position at the step's time, by its plan.
    lead_now: Vec2,
    /// Falling in behind the leader when the formation's place cannot be reached.
    trail: Trail,
    /// The last state of each ship sensed within `sensing_range`, heard or not.
    sensed: Vec<ShipState>,
    /// A hull's check that it can still come to rest clear of land.
    backstop: Option<Backstop>,
}

impl Ship {
    fn new(role: Role, dt: f64, state: ShipState, links: Vec<Link>, policy: LinkPolicy) -> Self {
        Self {
            role,
            dt,
            state,
            links,
            max_age_steps: (policy.max_age / dt).floor() as u64,
            plan_quiet: policy.faults.drops_nothing(),
            policy,
            live_faults: LiveFaults::default(),
            hold_since: None,
            degraded_steps: 0,
            events: Vec::new(),
            scratch: Vec::new(),
            force_cache: Corners::default(),
            path_at: None,
            path_cursor: 0,
            kinetic: None,
            catch_up: 0.0,
            safety: None,
        }
    }

    /// The leader at the start of its path.
    pub fn leader(id: ShipId, path: Arc<TimedPath>, dt: f64, policy: LinkPolicy) -> Self {
        let state = leader_state(id, &path, dt, 0);
        Self::new(Role::Leader { path }, dt, state, Vec::new(), policy)
    }

    /// A follower at rest at its start in its normal shape. It starts believing it reaches
    /// the leader (the graph has a spanning tree rooted there).
    pub fn follower(f: FollowerSetup, dt: f64, policy: LinkPolicy) -> Self {
        let links = f.links.iter().map(|&(j, w)| Link::new(j, w)).collect();
        // Shapes in the path frame start turned by the plan's heading at step 0.
        let dev = match f.params.frame {
            Frame::World => f.params.normal,
            Frame::Path => {
                crate::control::formation::to_world(f.params.normal, f.reference.heading(0.0))
            }
        };
        let state = ShipState {
            leader_hops: 1,
            ..ShipState::at_rest(f.id, f.start, dev)
        };
        let role = Role::Follower {
            fields: f.fields,
            params: f.params,
            reference: f.reference,
            leader: f.leader,
        };
        Self::new(role, dt, state, links, policy)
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

    /// Move under a kinetic model instead of the point model, starting at rest with
    /// heading `psi` (rad, counter-clockwise from +x).
    pub fn with_dynamics(mut self, spec: Arc<DynamicsSpec>, env: Environment, psi: f64) -> Self {
        self.kinetic = Some(Box::new(Kinetic::new(spec, env)));
        self.state.psi = psi;
        self.arm_backstop();
        self
    }

    /// A filtered hull gets its backstop ([`crate::control::safety::backstop`]).
    fn arm_backstop(&mut self) {
        if let (Some(safety), Some(kin)) = (&mut self.safety, &self.kinetic) {
            let backstop = kin.backstop(safety.guard.params(), safety.map.resolution(), self.dt);
            safety.guard.keep_land(backstop.shore());
            safety.backstop = Some(backstop);
        }
    }

    /// Filter a follower's command for safety ([`crate::control::safety`]) on `map`, with
    /// `mutual` the in-neighbours that hear this ship too, and let it fall in `behind`
    /// metres of the plan behind the leader (`corridor`, the plan's clearance) when its
    /// place cannot be reached. The leader is not filtered: its plan keeps
    /// `min_clearance` from land. Under a kinetic model the filtered command also passes
    /// the hull's backstop ([`crate::control::safety::backstop`]).
    pub fn with_safety(
        mut self,
        guard: Guard,
        map: Arc<GridMap>,
        mutual: Vec<ShipId>,
        corridor: Arc<Corridor>,
        behind: f64,
    ) -> Self {
        if !self.is_leader() && guard.params().enabled {
            self.safety = Some(Box::new(Safety {
                guard,
                map,
                mutual,
                others: Vec::new(),
                plan_cursor: 0,
                lead_now: Vec2::zeros(),
                trail: Trail::new(corridor, behind),
                sensed: Vec::new(),
                backstop: None,
            }));
            self.arm_backstop();
        }
        self
    }

    /// Continue from a known state (a restarted ship rejoining a realtime run).
    pub fn resume(&mut self, state: ShipState) {
        self.state = ShipState {
            ship: self.id(),
            ..state
        };
        if let Some(k) = &mut self.kinetic {
            k.resume(&self.state);
        }
        // A backup under way belonged to the state before.
        if let Some(b) = self.safety.as_mut().and_then(|s| s.backstop.as_mut()) {
            b.forget_backup();
        }
        self.links.iter_mut().for_each(Link::reset);
    }

    /// Hand the ship a state received from the network or bus.
    pub fn receive(&mut self, s: ShipState) -> Receipt {
        let (max_speed, dt) = (self.policy.max_speed, self.dt);
        match self.links.iter_mut().find(|l| l.from == s.ship) {
            Some(l) => l.receive(s, max_speed, dt),
            None => Receipt::NotNeighbour,
        }
    }

    /// How far (m) this ship senses other ships for its safety filter, or `None` when it
    /// has no filter (the leader, `[safety] enabled = false`).
    pub fn sensing_range(&self) -> Option<f64> {
        (self.safety.as_ref()).map(|s| s.guard.params().sensing_range)
    }

    /// Hand the safety filter a sensed ship's state (any ship but this one, heard over the
    /// graph or not; the leader is known by its plan and ignored). A newer state of the
    /// same ship replaces the older; one beyond `sensing_range` is forgotten. Sensing is
    /// not a link: no fault of the plan applies to it.
    pub fn sense(&mut self, s: ShipState) {
        let me = self.id();
        let Some(safety) = self.safety.as_mut() else {
            return;
        };
        let Role::Follower { leader, .. } = self.role else {
            return;
        };
        if s.ship == me || s.ship == leader {
            return;
        }
        let range = safety.guard.params().sensing_range;
        let near = (s.pos - self.state.pos).norm() <= range;
        match safety.sensed.iter().position(|o| o.ship == s.ship) {
            Some(i) if safety.sensed[i].step > s.step => {}
            Some(i) if near => safety.sensed[i] = s,
            Some(i) => {
                safety.sensed.swap_remove(i);
            }
            None if near => safety.sensed.push(s),
            None => {}
        }
    }

    /// Forget every sensed ship: the transport is about to hand over a complete picture
    /// (the simulator and lockstep deliver every ship in range each step).
    pub fn clear_sensed(&mut self) {
        if let Some(s) = self.safety.as_mut() {
            s.sensed.clear();
        }
    }

    /// A neighbour's liveliness changed: a dead neighbour is not waited for.
    pub fn set_neighbour_alive(&mut self, from: ShipId, alive: bool) {
        if let Some(l) = self.links.iter_mut().find(|l| l.from == from) {
            l.set_alive(alive);
        }
    }

    /// Lockstep: whether every awaited in-neighbour's state for the current step is held.
    pub fn ready(&self) -> bool {
        let (k, max_age) = (self.state.step, self.max_age_steps);
        self.links
            .iter()
            .all(|l| l.holds(k) || !l.awaits(k, max_age))
    }

    /// Lockstep: stop waiting for the in-neighbours whose current-step state has not come
    /// (the caller's timeout); the next [`Ship::step`] counts them missing.
    pub fn give_up_waiting(&mut self) {
        let k = self.state.step;
        self.links.iter_mut().for_each(|l| l.give_up(k));
    }

    /// Lockstep: compute step k+1 if every awaited in-neighbour's step-k state is held.
    pub fn step(&mut self) -> Option<ShipState> {
        self.try_step().then_some(self.state)
    }

    /// [`Ship::step`] in place: whether it stepped; the new state is [`Ship::state`].
    /// (Its fields are written one by one; a caller that reads it whole a little later,
    /// after stepping other ships, does not wait for those writes to land.)
    pub fn try_step(&mut self) -> bool {
        if !self.ready() {
            return false;
        }
        let k = self.state.step;
        let judge = Judge::new(
            &self.policy,
            &self.live_faults,
            &self.state,
            self.dt,
            self.plan_quiet,
        );
        self.links.iter_mut().for_each(|l| l.use_step(k, &judge));
        self.advance();
        true
    }

    /// Realtime: compute step k+1 from the latest delivered state of each in-neighbour
    /// (those whose delay has passed, judged as they become usable), extrapolated to now;
    /// states older than `max_age` leave the law. Returns the new state.
    pub fn step_latest(&mut self) -> ShipState {
        self.step_latest_catching_up(0.0)
    }

    /// [`Ship::step_latest`] on a tick that came late: `behind` simulated seconds are
    /// added to every neighbour's allowed age for this step. A ship whose own clock
    /// stalled has not heard its neighbours while it stood still, and after a stall of
    /// the whole machine (a laptop's lid, a paused VM) they have sent nothing either: what
    /// it still holds is as old as the stall, through nobody's fault. Its neighbours, on
    /// time, still judge it by `max_age` alone.
    pub fn step_latest_catching_up(&mut self, behind: f64) -> ShipState {
        // (NaN or negative: none.)
        self.catch_up = if behind > 0.0 { behind } else { 0.0 };
        let judge = Judge::new(
            &self.policy,
            &self.live_faults,
            &self.state,
            self.dt,
            self.plan_quiet,
        );
        let now = self.state.t;
        self.links
            .iter_mut()
            .for_each(|l| l.use_arrived(now, &judge));
        self.advance();
        self.catch_up = 0.0;
        self.state
    }

    /// Build the neighbour view at the current step, update the mode, and step.
    fn advance(&mut self) {
        let k = self.state.step;
        let (fields, params, reference, leader) = match &self.role {
            Role::Leader { path } => {
                // The path's position of step k is known when step k came from the path.
                let before = self.path_at.filter(|&(at, _)| at == k).map(|(_, p)| p);
                let target = leader_state_after(
                    self.state.ship,
                    path,
                    self.dt,
                    k + 1,
                    before,
                    &mut self.path_cursor,
                );
                self.path_at = Some((k + 1, target.pos));
                self.state = match &mut self.kinetic {
                    None => target,
                    Some(kin) => {
                        let at_k = before.unwrap_or_else(|| path.position(k as f64 * self.dt));
                        kin.lead(&self.state, &target, at_k, self.dt)
                    }
                };
                return;
            }
            Role::Follower {
                fields,
                params,
                reference,
                leader,
            } => (fields, params, reference, *leader),
        };
        let mut log = EventLog {
            at: &self.state,
            events: &mut self.events,
        };
        let mut views = std::mem::take(&mut self.scratch);
        let (leader_hops, all_live) = view_links(
            &mut self.links,
            &mut views,
            &mut log,
            self.policy.max_age + self.catch_up,
            leader,
        );
        let mode = mode(
            &mut self.hold_since,
            &mut log,
            self.policy.hold_time,
            leader_hops != NO_PATH,
            all_live,
        );
        match mode {
            Mode::Normal | Mode::Degraded => {}
            Mode::Hold => {
                views.clear();
                views.push((1.0, leader_state(leader, reference, self.dt, k)));
            }
            Mode::Stopped => views.clear(),
        }
        let neighbours = views.iter().map(|(w, s)| (*w, s));
        let force = fields.repulsive_force_near(self.state.pos, &mut self.force_cache);
        // The path frame comes from the leader's plan, which every ship holds: no message
        // is needed for it, so it survives any lost link.
        let heading = match params.frame {
            Frame::World => 0.0,
            Frame::Path => reference.heading((k + 1) as f64 * self.dt),
        };
        let (dt, own) = (self.dt, &self.state);
        let c = follower_command(force, heading, params, dt, own, neighbours);
        let next = match (&mut self.safety, &mut self.kinetic) {
            (None, None) => {
                point_state(own, c.u.unwrap_or_else(Vec2::zeros), c.dev, c.dev_rate, dt)
            }
            (None, Some(kin)) => kin.follow(own, c, dt),
            (Some(safety), kinetic) => {
                let tracking = matches!(mode, Mode::Normal | Mode::Degraded);
                // The places the law may take it to: S1 and, adaptive, S2.
                let places = || {
                    let normal = to_world(params.normal, heading);
                    if params.adapt.adaptive {
                        [normal, to_world(params.safe, heading)]
                    } else {
                        [normal; 2]
                    }
                };
                let mut left = false;
                let carrot = if tracking && safety.trail.on() {
                    safety.trail.command(
                        own.pos,
                        own.t,
                        dt,
                        reference,
                        places,
                        (params.max_speed, fields, safety.guard.way_clearance()),
                        &mut left,
                    )
                } else {
                    None
                };
                if left {
                    log.push(ShipEvent::FormationTrail { trailing: false });
                }
                let want = carrot
                    .as_ref()
                    .map_or(c.u.unwrap_or_else(Vec2::zeros), |k| k.want);
                let v = safety.filter(
                    own,
                    want,
                    params.max_speed,
                    fields,
                    &self.links,
                    (leader, reference),
                    (self.policy.max_age, self.policy.max_speed),
                    dt,
                    &mut log,
                );
                let (dev, dev_rate) = carrot
                    .as_ref()
                    .map_or((c.dev, c.dev_rate), |k| (k.dev, (k.dev - own.dev) / dt));
                // A hull goes where its backstop lets it (docs/safety.md); the point
                // model where the filter's velocity takes it.
                let kinetic_top = kinetic.as_ref().map(|k| k.top_speed());
                let (next, got) = match (kinetic, &mut safety.backstop) {
                    (Some(kin), Some(backstop)) => kin.follow_guarded(
                        own,
                        v,
                        (dev, dev_rate),
                        backstop,
                        &safety.map,
                        fields,
                        dt,
                    ),
                    // (Not taken: every filtered hull is armed with a backstop.)
                    (Some(kin), None) => (
                        kin.follow(
                            own,
                            Command {
                                u: Some(v),
                                dev,
                                dev_rate,
                            },
                            dt,
                        ),
                        v,
                    ),
                    (None, _) => (point_state(own, v, dev, dev_rate, dt), v),
                };
                // What a hull cannot make anyway (more than its top speed) is no correction.
                let (want, got) = match kinetic_top {
                    Some(top) => (at_most(want, top), at_most(got, top)),
                    None => (want, got),
                };
                safety
                    .guard
                    .record(want, got, own.t, &mut |c| log.push(change_event(c)));
                if carrot.is_none() && tracking {
                    let off = (own.pos - (safety.lead_now + own.dev)).norm();
                    let clear = safety.guard.way_clearance();
                    let held = safety.trail.held(
                        own.pos,
                        own.t,
                        reference,
                        fields,
                        clear,
                        got != want,
                        off,
                    );
                    if held {
                        log.push(ShipEvent::FormationTrail { trailing: true });
                    }
                }
                next
            }
        };
        self.scratch = views;
        if mode != Mode::Normal {
            self.degraded_steps += 1;
        }
        self.state = ShipState {
            mode,
            leader_hops,
            ..next
        };
    }
}

impl Safety {
    /// The law's velocity `want` through the filter, against land, the leader (where its
    /// plan puts it: a point leader follows its plan exactly, heard or not) and the
    /// other in-neighbours heard within `max_age`.
    #[allow(clippy::too_many_arguments)]
    fn filter(
        &mut self,
        own: &ShipState,
        want: Vec2,
        max_axis: f64,
        fields: &Fields,
        links: &[Link],
        (leader, plan): (ShipId, &TimedPath),
        (max_age, fastest): (f64, f64),
        dt: f64,
        log: &mut EventLog,
    ) -> Vec2 {
        let t = own.t;
        self.others.clear();
        let at = plan.position_from(t, &mut self.plan_cursor);
        self.lead_now = at;
        if (at - own.pos).norm() < self.guard.ships_window() {
            // The leader's next step as it computes it (`leader_state_after`).
            let next = plan.position_from(t + dt, &mut self.plan_cursor);
            self.others.push(Other {
                pos: at,
                vel: (next - at) / dt,
                share: Share::Full,
                grow: 0.0,
            });
        }
        let range = self.guard.params().sensing_range;
        self.sensed
            .retain(|s| (s.pos - own.pos).norm() <= range + fastest * (t - s.t).min(max_age));
        // Sensed now (the simulator, lockstep): the other filters against this ship from
        // the same positions and takes half of the barrier.
        let fresh = |id: ShipId| self.sensed.iter().any(|s| s.ship == id && s.t >= t - 1e-9);
        for l in links.iter().filter(|l| l.from != leader && !fresh(l.from)) {
            let Some(s) = l.last.filter(|s| t - s.t <= max_age + 1e-9) else {
                continue;
            };
            let s = s.extrapolated(t);
            let share = if self.mutual.contains(&l.from) {
                Share::Half
            } else {
                Share::Blind {
                    speed: max_axis * std::f64::consts::SQRT_2,
                }
            };
            self.others.push(Other {
                pos: s.pos,
                vel: s.vel,
                share,
                grow: 0.0,
            });
        }
        for s in &self.sensed {
            let age = t - s.t;
            if age <= 1e-9 {
                self.others.push(Other {
                    pos: s.pos,
                    vel: s.vel,
                    share: Share::Half,
                    grow: 0.0,
                });
                continue;
            }
            // Heard over the graph within max_age: its link's view is used above.
            let heard = links
                .iter()
                .any(|l| l.from == s.ship && l.last.is_some_and(|h| t - h.t <= max_age + 1e-9));
            if heard {
                continue;
            }
            // Not seen since `age`: anywhere within the fastest ship's reach of where it
            // was, and coming straight at this one (up to `max_age`: a ship whose process
            // has gone silent that long is taken to lie where it was last seen).
            self.others.push(Other {
                pos: s.pos,
                vel: Vec2::zeros(),
                share: Share::Blind { speed: fastest },
                grow: fastest * age.min(max_age),
            });
        }
        self.guard.propose(
            own.pos,
            want,
            max_axis,
            &self.map,
            fields,
            &self.others,
            dt,
            &mut |c| log.push(change_event(c)),
        )
    }
}

/// The event of a change of the safety filter's state.
fn change_event(c: Change) -> ShipEvent {
    match c {
        Change::Engaged => ShipEvent::SafetyEngaged,
        Change::Released { max_correction } => ShipEvent::SafetyReleased { max_correction },
        Change::Infeasible => ShipEvent::SafetyInfeasible,
    }
}

/// The point model's step k -> k+1 at velocity `vel` (eq. 3.10's ξ(k+1) = ξ(k) + u dt).
fn point_state(own: &ShipState, vel: Vec2, dev: Vec2, dev_rate: Vec2, dt: f64) -> ShipState {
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

/// Where a ship's events of the current step go.
struct EventLog<'a> {
    at: &'a ShipState,
    events: &'a mut Vec<EventAt>,
}

impl EventLog<'_> {
    fn push(&mut self, event: ShipEvent) {
        self.events.push(EventAt {
            step: self.at.step,
            t: self.at.t,
            ship: self.at.ship,
            event,
        });
    }
}

/// The live neighbour states at the current time into `views` (extrapolated), link
/// events, and the ship's hops to the leader and whether every link is live.
fn view_links(
    links: &mut [Link],
    views: &mut Vec<(f64, ShipState)>,
    log: &mut EventLog,
    max_age: f64,
    leader: ShipId,
) -> (u8, bool) {
    views.clear();
    let (t, own_hops) = (log.at.t, log.at.leader_hops);
    let mut nearest = NO_PATH;
    let mut all_live = true;
    for l in links {
        let view = l
            .last
            .filter(|s| t - s.t <= max_age + 1e-9)
            .map(|s| s.extrapolated(t));
        // Until max_age has passed, a neighbour not heard from yet is not lost: its first
        // message may simply still be on its way (realtime start).
        let awaiting_first = l.last.is_none() && t <= max_age + 1e-9;
        if awaiting_first {
            nearest = nearest.min(own_hops.saturating_sub(1));
        }
        let live = view.is_some() || awaiting_first;
        if live != l.live {
            l.live = live;
            log.push(if live {
                ShipEvent::LinkRestored { from: l.from }
            } else {
                ShipEvent::LinkLost { from: l.from }
            });
        }
        all_live &= live;
        if let Some(v) = view {
            nearest = nearest.min(v.leader_hops);
            views.push((l.weight, v));
        }
    }
    // A path longer than the fleet has ships is a stale belief going round a cycle.
    let hops = match nearest.checked_add(1) {
        Some(h) if (h as usize) < leader as usize => h,
        _ => NO_PATH,
    };
    (hops, all_live)
}

/// The mode for this step, with the events of entering it.
fn mode(
    hold_since: &mut Option<f64>,
    log: &mut EventLog,
    hold_time: f64,
    leader_path: bool,
    all_live: bool,
) -> Mode {
    let t = log.at.t;
    if leader_path {
        if hold_since.take().is_some() {
            log.push(ShipEvent::LeaderPathRegained);
        }
        return if all_live {
            Mode::Normal
        } else {
            Mode::Degraded
        };
    }
    let since = *hold_since.get_or_insert_with(|| {
        log.push(ShipEvent::LeaderPathLost);
        t
    });
    if t - since < hold_time - 1e-9 {
        return Mode::Hold;
    }
    if log.at.mode != Mode::Stopped {
        log.push(ShipEvent::SafeStop);
    }
    Mode::Stopped
}

#[cfg(test)]
mod tests;
