//! One in-link as its receiver sees it: the states received and not yet used, the last one
//! delivered, liveliness, and the per-link counters. Every message of the sender is
//! counted at most once: delivered, dropped by injection, or missing (never arrived).

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::control::faults::{BurstChain, FaultPlan, LiveFaults};
use crate::control::graph::ShipId;
use crate::geometry::map::Vec2;

use super::state::ShipState;
use super::LinkPolicy;

/// What happened to a state handed to [`super::Ship::receive`].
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
    /// Implies a move from the neighbour's last state faster than any ship of the
    /// scenario can go: refused and counted (a forgery, or a ship that lies).
    Implausible,
}

/// Whether a ship can be at `to` (step, position) given it was at `from`: within
/// `max_speed` m/s over the steps between them (`dt` s each), in either order (states can
/// arrive out of order; any two states of a real ship are that close). A little slack for
/// rounding; a NaN position never passes; an infinite `max_speed` checks nothing.
pub fn plausible_move(from: (u64, Vec2), to: (u64, Vec2), max_speed: f64, dt: f64) -> bool {
    if !max_speed.is_finite() {
        return true;
    }
    let steps = to.0.abs_diff(from.0) as f64;
    let reach = max_speed * steps * dt * (1.0 + 1e-6) + 1e-6;
    let squared = (to.1 - from.1).norm_squared();
    // Well inside the reach (every state of a ship that keeps to its speed), the square
    // root cannot change the answer: 1e-9 is far above the roundings of the comparison.
    if reach > 0.0 && squared <= reach * reach * (1.0 - 1e-9) {
        return true;
    }
    squared.sqrt() <= reach
}

/// Whether a state's time is its step's: every ship of a run computes `t = step * dt`, so
/// a state whose time is off was not made by one (it would stall a realtime inbox).
pub fn plausible_time(step: u64, t: f64, dt: f64) -> bool {
    let expected = step as f64 * dt;
    (t - expected).abs() <= 1e-9 * (1.0 + expected.abs())
}

/// Per in-link counters at the receiver.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LinkStats {
    pub from: ShipId,
    /// Messages that arrived.
    pub received: u64,
    /// Arrived, then dropped by fault injection.
    pub dropped: u64,
    /// Detected as never arrived (a gap in the sequence, or given up on in lockstep).
    pub missing: u64,
    /// Refused, never used: its time was not its step's, or it implied a jump faster
    /// than the scenario allows (when it came, or when its step came; in the latter case
    /// it was counted `received` too).
    pub implausible: u64,
}

/// What the receiver's fault injection needs to judge a message on this link.
pub(super) struct Judge<'a> {
    pub faults: &'a FaultPlan,
    pub live: &'a LiveFaults,
    pub to: ShipId,
    pub receiver: Vec2,
    pub max_speed: f64,
    pub dt: f64,
    /// No fault can drop anything: neither the plan nor a live command (judged once per
    /// step instead of once per link).
    pub quiet: bool,
}

impl<'a> Judge<'a> {
    /// `plan_quiet`: the policy's fault plan drops nothing (its
    /// [`FaultPlan::drops_nothing`], judged once per ship).
    pub fn new(
        policy: &'a LinkPolicy,
        live: &'a LiveFaults,
        own: &ShipState,
        dt: f64,
        plan_quiet: bool,
    ) -> Self {
        Self {
            faults: &policy.faults,
            live,
            to: own.ship,
            receiver: own.pos,
            max_speed: policy.max_speed,
            dt,
            quiet: plan_quiet && live.is_empty(),
        }
    }
}

#[derive(Debug, Clone)]
pub(super) struct Link {
    pub from: ShipId,
    pub weight: f64,
    /// Received states not yet used, in step order.
    inbox: VecDeque<ShipState>,
    /// Newest step of this neighbour already judged.
    used: Option<u64>,
    /// Last delivered state.
    pub last: Option<ShipState>,
    /// The neighbour's liveliness is gone: do not wait for it.
    pub down: bool,
    /// Went down since `used`: the next gap is not a loss.
    down_gap: bool,
    /// Lockstep: the step given up on.
    given_up: Option<u64>,
    /// Step of the newest message that arrived at all.
    heard: Option<u64>,
    chain: BurstChain,
    pub stats: LinkStats,
    /// Whether the link is in the law (its last delivered state is fresh enough).
    pub live: bool,
    /// The last state delivered (step, position): what the next one must be reachable
    /// from. Forgotten when the neighbour's liveliness goes (it may come back anywhere).
    reference: Option<(u64, Vec2)>,
    /// The step of a held state already found reachable from `reference` as it still is
    /// (forgotten when `reference` changes): delivering it needs no second check.
    checked: Option<u64>,
}

impl Link {
    pub fn new(from: ShipId, weight: f64) -> Self {
        Self {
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
            reference: None,
            checked: None,
        }
    }

    /// Store a received state of this neighbour, unless its time is not its step's, or
    /// it implies a move faster than `max_speed` (m/s) from the last state delivered,
    /// `dt` seconds per step.
    pub fn receive(&mut self, s: ShipState, max_speed: f64, dt: f64) -> Receipt {
        if self.used.is_some_and(|u| s.step <= u) {
            return Receipt::Stale;
        }
        let moved = |r: (u64, Vec2)| plausible_move(r, (s.step, s.pos), max_speed, dt);
        if !plausible_time(s.step, s.t, dt) || self.reference.is_some_and(|r| !moved(r)) {
            self.stats.implausible += 1;
            return Receipt::Implausible;
        }
        // In order (the common case): after everything held.
        if self.inbox.back().is_none_or(|held| held.step < s.step) {
            self.inbox.push_back(s);
            return self.accepted(s.step);
        }
        match self.inbox.iter().position(|held| held.step >= s.step) {
            Some(i) if self.inbox[i].step == s.step => return Receipt::Duplicate,
            Some(i) => self.inbox.insert(i, s),
            None => self.inbox.push_back(s),
        }
        self.accepted(s.step)
    }

    fn accepted(&mut self, step: u64) -> Receipt {
        self.checked = self.reference.map(|_| step);
        self.stats.received += 1;
        self.heard = self.heard.max(Some(step));
        self.down = false;
        Receipt::Accepted
    }

    /// The neighbour's liveliness changed.
    pub fn set_alive(&mut self, alive: bool) {
        self.down = !alive;
        if !alive {
            self.down_gap = true;
            self.reference = None;
            self.checked = None;
        }
    }

    /// Forget what was received (a ship resuming from another step).
    pub fn reset(&mut self) {
        self.inbox.clear();
        self.used = None;
        self.given_up = None;
        self.reference = None;
        self.checked = None;
    }

    pub fn holds(&self, k: u64) -> bool {
        self.inbox.iter().any(|s| s.step == k)
    }

    /// Whether lockstep still waits for this link's message of step k: not when the
    /// neighbour is dead, was given up on, or has been silent for longer than
    /// `max_age_steps` (until it speaks; one never heard counts as heard at step 0).
    pub fn awaits(&self, k: u64, max_age_steps: u64) -> bool {
        !(self.down || self.given_up == Some(k))
            && self.heard.unwrap_or(0).saturating_add(max_age_steps) >= k
    }

    /// Lockstep: stop waiting for step k unless it is already held.
    pub fn give_up(&mut self, k: u64) {
        if !self.holds(k) {
            self.given_up = Some(k);
        }
    }

    fn deliver(&mut self, s: ShipState, j: &Judge) {
        // Checked again against the state delivered just before it: a forgery far ahead
        // (whose step gap made it look reachable when it came) never enters the law.
        if let Some(r) = self.reference.filter(|_| self.checked != Some(s.step)) {
            if !plausible_move(r, (s.step, s.pos), j.max_speed, j.dt) {
                self.stats.implausible += 1;
                return;
            }
        }
        let (faults, live) = (j.faults, j.live);
        let verdict = if j.quiet {
            None
        } else {
            faults.judge(
                live,
                &mut self.chain,
                self.from,
                j.to,
                s.step,
                s.t,
                s.pos,
                j.receiver,
            )
        };
        match verdict {
            None => {
                self.last = Some(s);
                self.reference = Some((s.step, s.pos));
                self.checked = None;
            }
            Some(_) => self.stats.dropped += 1,
        }
    }

    /// Lockstep: judge this neighbour's state of step k (held, or counted missing).
    pub fn use_step(&mut self, k: u64, j: &Judge) {
        while self.inbox.front().is_some_and(|s| s.step < k) {
            self.inbox.pop_front();
        }
        if self.inbox.front().is_some_and(|s| s.step == k) {
            // Copied out of the queue as it is (taking it as an Option moves its mode
            // byte, the Option's niche, on its own: a stall when it is read back whole).
            let s = self.inbox[0];
            self.inbox.pop_front();
            self.used = Some(k);
            self.deliver(s, j);
        } else if !self.down {
            self.stats.missing += 1;
            self.used = Some(k);
        }
    }

    /// Realtime: judge every held state whose delay has passed at time `now`, counting
    /// gaps in the sequence as missing.
    pub fn use_arrived(&mut self, now: f64, j: &Judge) {
        while let Some(s) = self.inbox.front().copied() {
            if s.t + j.faults.delay(self.from, j.to, s.step) > now + 1e-9 {
                break; // still in flight
            }
            self.inbox.pop_front();
            if let Some(u) = self.used {
                if s.step > u.saturating_add(1) && !self.down_gap {
                    self.stats.missing += s.step - u - 1;
                }
            }
            self.down_gap = false;
            self.used = Some(s.step);
            self.deliver(s, j);
        }
    }
}
