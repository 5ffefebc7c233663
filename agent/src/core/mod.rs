//! The agent's decisions as a sans-IO state machine: joining and the step-0 gate, the
//! lockstep loop (patience, the coordinator's flow-control window), realtime ticks, what a
//! ship does without its coordinator, the stop and the handover of its record. Feed it
//! what the session hears with the time; poll it for what to publish and record. The
//! driver in `run.rs` owns zenoh, the clock and the disk.

use std::collections::VecDeque;
use std::time::Duration;

use shared::control::graph::ShipId;
use shared::control::ship::{EventAt, Receipt, Ship, ShipState};
use shared::protocol::record::ShipRecord;
use shared::protocol::telemetry::{link_sample_every, LinkSample};
use shared::protocol::wire::{
    Clock, ControlMsg, RecordMsg, RecordQuery, ShipCounters, StatusMsg, WINDOW,
};
use tokio::time::Instant;

use crate::net::Incoming;

/// How often an agent announces it is ready until the run starts.
const READY_EVERY: Duration = Duration::from_millis(500);
/// How long step 0 waits for every in-neighbour's liveliness.
const GATE: Duration = Duration::from_secs(10);
/// After the stop: how long to wait for the coordinator's release at most, and once it
/// has taken the final handover.
const RELEASE_WAIT: Duration = Duration::from_secs(10);
const AFTER_HANDOVER: Duration = Duration::from_secs(1);

/// How the agent ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    Completed,
    /// The run went on without the coordinator to its natural end (realtime).
    CompletedAlone,
    Interrupted,
    /// It could not go on (the message says why).
    Failed(String),
}

/// What the driver measures of its process and clock, for the ship's counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Measured {
    /// Peak resident set size in KiB (0 where unknown).
    pub peak_rss_kib: u64,
    /// Realtime tick lateness in microseconds: median, 99th percentile, worst.
    pub tick_late_us: [u64; 3],
}

/// What the ship's run needs to know beyond the ship itself.
#[derive(Debug, Clone, Copy)]
pub struct Plan {
    pub dt: f64,
    pub max_steps: u64,
    /// Lockstep: how long to wait for a neighbour's message before stepping without it.
    pub patience: Duration,
    /// Lockstep: how long to go on without a coordinator before giving up.
    pub orphan_timeout: Duration,
    /// Realtime: the last step of a ship whose coordinator is gone.
    pub orphan_end: u64,
}

impl Plan {
    /// Link counters are sampled every this many steps.
    fn sample_every(&self) -> u64 {
        link_sample_every(self.dt)
    }
}

/// What the driver should do.
#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    /// Publish this ship's state and write it to the ship's record.
    State(ShipState),
    /// Publish one of the ship's events and write it to the record.
    Event(EventAt),
    /// Publish (for live views) and record the ship's in-link counters.
    Links(LinkSample),
    /// Announce readiness on the events key.
    Ready,
    /// Publish states with the congestion control of this clock from now on.
    Clock(Clock),
    /// Start realtime ticks: the tick of `step` is at `t0_unix_ns + step * period`.
    Ticks {
        t0_unix_ns: u64,
        period: Duration,
        step: u64,
    },
    /// Worth a line in the log.
    Say(String),
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Start {
    clock: Clock,
    time_warp: f64,
    t0_unix_ns: u64,
}

#[derive(Debug, Clone, PartialEq)]
enum Phase {
    Joining { next_ready: Instant },
    Gate { start: Start, deadline: Instant },
    Lockstep,
    Realtime { ticked: bool },
    Stopping { deadline: Instant },
    Done(Outcome),
}

/// Whether and since when the coordinator has been seen.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Shore {
    Unseen,
    Up,
    Gone(Instant),
}

/// One ship's agent, without I/O.
pub struct Core {
    ship: Ship,
    plan: Plan,
    phase: Phase,
    counters: ShipCounters,
    /// In-neighbours whose liveliness token is up.
    alive: Vec<ShipId>,
    shore: Shore,
    /// The coordinator's flow-control frontier (lockstep).
    frontier: u64,
    /// Lockstep: since when the ship has waited for its neighbours at a step.
    waiting_since: Option<(u64, Instant)>,
    record: ShipRecord,
    out: VecDeque<Effect>,
    /// Realtime: simulated seconds the ship allows its neighbours' states beyond
    /// `max_age` while it catches its clock up ([`step::catch_up`]).
    behind: f64,
}

mod step;
#[cfg(test)]
mod tests;

impl Core {
    pub fn new(ship: Ship, plan: Plan, now: Instant) -> Self {
        Self {
            ship,
            plan,
            phase: Phase::Joining { next_ready: now },
            counters: ShipCounters::default(),
            alive: Vec::new(),
            shore: Shore::Unseen,
            frontier: 0,
            waiting_since: None,
            record: ShipRecord::default(),
            out: VecDeque::new(),
            behind: 0.0,
        }
    }

    pub fn poll(&mut self) -> Option<Effect> {
        self.out.pop_front()
    }

    pub fn outcome(&self) -> Option<&Outcome> {
        match &self.phase {
            Phase::Done(o) => Some(o),
            _ => None,
        }
    }

    pub fn ship(&self) -> &Ship {
        &self.ship
    }

    /// The record of every state and event so far.
    #[cfg(test)]
    pub fn record(&self) -> &ShipRecord {
        &self.record
    }

    fn say(&mut self, line: String) {
        self.out.push_back(Effect::Say(line));
    }

    fn done(&mut self, outcome: Outcome) {
        self.phase = Phase::Done(outcome);
    }

    /// The counters so far (peak RSS is the driver's to fill in).
    pub fn counters(&self) -> ShipCounters {
        ShipCounters {
            degraded_s: self.ship.degraded_time(),
            links: self.ship.link_stats(),
            ..self.counters.clone()
        }
    }

    /// The counters with what the driver measured of the process and its clock.
    pub fn counters_with(&self, m: Measured) -> ShipCounters {
        ShipCounters {
            peak_rss_kib: m.peak_rss_kib,
            tick_late_p50_us: m.tick_late_us[0],
            tick_late_p99_us: m.tick_late_us[1],
            tick_late_max_us: m.tick_late_us[2],
            ..self.counters()
        }
    }

    /// Answer a handover query from the ship's record. A final one means the coordinator
    /// has ended the run: the ship stops stepping, and leaves soon after.
    pub fn answer(&mut self, q: RecordQuery, m: Measured, now: Instant) -> RecordMsg {
        if let RecordQuery::Final { .. } = q {
            if !matches!(self.phase, Phase::Done(_)) {
                self.phase = Phase::Stopping {
                    deadline: now + AFTER_HANDOVER,
                };
            }
        }
        let counters = self.counters_with(m);
        self.record.answer(q, || counters)
    }

    /// The user interrupted the agent.
    pub fn interrupt(&mut self) {
        self.done(Outcome::Interrupted);
    }

    /// When the core next needs [`Core::timer`] at the latest.
    pub fn deadline(&self) -> Option<Instant> {
        match &self.phase {
            Phase::Joining { next_ready } => Some(*next_ready),
            Phase::Gate { deadline, .. } | Phase::Stopping { deadline } => Some(*deadline),
            Phase::Lockstep => {
                let patience = self
                    .waiting_since
                    .map(|(_, since)| since + self.plan.patience);
                let orphan = match self.shore {
                    Shore::Gone(since) => Some(since + self.plan.orphan_timeout),
                    _ => None,
                };
                patience.into_iter().chain(orphan).min()
            }
            Phase::Realtime { .. } | Phase::Done(_) => None,
        }
    }

    /// Take one message from the session.
    pub fn take(&mut self, msg: Incoming, now: Instant) {
        match msg {
            Incoming::State(s) => {
                if self.ship.receive(s) == Receipt::Accepted {
                    self.counters.received += 1;
                }
            }
            Incoming::Alive(j, up) => {
                self.alive.retain(|&a| a != j);
                if up {
                    self.alive.push(j);
                } else {
                    self.say(format!("in-neighbour {j} lost its liveliness"));
                }
                self.ship.set_neighbour_alive(j, up);
            }
            Incoming::Coordinator(up) => self.shore(up, now),
            Incoming::Refused(e) => {
                if e.is_foreign() {
                    self.counters.foreign += 1;
                } else {
                    self.counters.decode_errors += 1;
                }
            }
            Incoming::Control(ControlMsg::Fault(cmd)) => {
                self.say(format!("fault command {cmd:?}"));
                self.ship.apply_fault(cmd);
            }
            Incoming::Control(c) => self.control(c, now),
        }
    }

    fn shore(&mut self, up: bool, now: Instant) {
        let was = self.shore;
        self.shore = match (up, was) {
            (true, _) => Shore::Up,
            (false, Shore::Up) => Shore::Gone(now),
            (false, other) => other,
        };
        match (&self.phase, was, self.shore) {
            (Phase::Stopping { .. }, _, Shore::Gone(_)) => self.done(Outcome::Completed),
            (_, Shore::Up, Shore::Gone(_)) => self
                .say("the coordinator went away; sailing on (its liveliness token is gone)".into()),
            (_, Shore::Gone(_), Shore::Up) => self.say("the coordinator is back".into()),
            _ => {}
        }
    }

    fn control(&mut self, c: ControlMsg, now: Instant) {
        match (c, &self.phase) {
            (_, Phase::Done(_)) => {}
            (
                ControlMsg::Start {
                    clock,
                    time_warp,
                    t0_unix_ns,
                },
                Phase::Joining { .. },
            ) => {
                let start = Start {
                    clock,
                    time_warp,
                    t0_unix_ns,
                };
                self.phase = Phase::Gate {
                    start,
                    deadline: now + GATE,
                };
            }
            (ControlMsg::Stop { .. }, Phase::Stopping { .. }) => {}
            (ControlMsg::Stop { .. }, Phase::Joining { .. } | Phase::Gate { .. }) => {
                self.done(Outcome::Completed)
            }
            (ControlMsg::Stop { .. }, _) => {
                self.phase = Phase::Stopping {
                    deadline: now + RELEASE_WAIT,
                }
            }
            (ControlMsg::Frontier { step }, _) => self.frontier = self.frontier.max(step),
            (ControlMsg::Release, Phase::Stopping { .. }) => self.done(Outcome::Completed),
            _ => {}
        }
    }

    /// A deadline passed: announce readiness, open the gate, give up waiting, give up on
    /// the coordinator, or leave after the stop.
    pub fn timer(&mut self, now: Instant) {
        match self.phase.clone() {
            Phase::Joining { next_ready } if now >= next_ready => {
                self.out.push_back(Effect::Ready);
                self.phase = Phase::Joining {
                    next_ready: now + READY_EVERY,
                };
            }
            Phase::Gate { deadline, .. } if now >= deadline => {
                // A neighbour that never showed up is dead for this ship: not waited for.
                let missing: Vec<ShipId> = (self.ship.in_neighbours())
                    .filter(|j| !self.alive.contains(j))
                    .collect();
                for j in missing {
                    self.say(format!(
                        "in-neighbour {j} never came alive; starting without it"
                    ));
                    self.ship.set_neighbour_alive(j, false);
                }
            }
            Phase::Lockstep => self.lockstep_timer(now),
            Phase::Stopping { deadline } if now >= deadline => self.done(Outcome::Completed),
            _ => {}
        }
        self.advance(now);
    }

    /// A restarted ship: continue in realtime from the run's current step, at the state
    /// the coordinator last recorded for it.
    pub fn rejoin(&mut self, status: &StatusMsg, now_unix_ns: u64) -> Result<(), String> {
        if status.clock != Clock::Realtime {
            return Err(
                "--rejoin needs a realtime run (this run is lockstep: a lost ship cannot catch up)"
                    .into(),
            );
        }
        let dt = self.plan.dt;
        let elapsed =
            now_unix_ns.saturating_sub(status.t0_unix_ns) as f64 * 1e-9 * status.time_warp;
        let step = (elapsed / dt).ceil() as u64 + 1;
        let id = self.ship.id();
        let mut state = match &status.last {
            Some(m) => m
                .to_state(id, step, step as f64 * dt)
                .map_err(|e| e.to_string())?,
            None => *self.ship.state(),
        };
        state.step = step;
        state.t = step as f64 * dt;
        state.vel = shared::Vec2::zeros();
        state.dev_rate = shared::Vec2::zeros();
        // At rest: not turning either (a kinetic ship restarts its body from this).
        state.r = 0.0;
        self.ship.resume(state);
        self.shore = Shore::Up;
        self.say(format!("rejoining the run at step {step}"));
        let start = Start {
            clock: Clock::Realtime,
            time_warp: status.time_warp,
            t0_unix_ns: status.t0_unix_ns,
        };
        self.begin(start);
        Ok(())
    }
}
