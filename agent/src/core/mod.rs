//! The agent's decisions as a sans-IO state machine: joining (the wait for a peer mesh,
//! readiness) and the step-0 gate, the lockstep loop (patience, the coordinator's
//! flow-control window), the realtime schedule, what a ship does without its coordinator,
//! the stop and the handover of its record. The driver in `run.rs` owns zenoh, the clock
//! and the disk; nothing here does I/O or knows tokio or zenoh.
//!
//! It speaks quinn-proto's verbs, as the coordinator's book does: [`Core::handle`] takes an
//! [`Input`] with the time, [`Core::handle_timeout`] lets time pass, and each advances what
//! it can; [`Core::poll`] gives the next [`Effect`] and [`Core::poll_timeout`] the next
//! deadline. A realtime step's scheduled instant (a "tick" in the counters' names) is one
//! of those deadlines.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use shared::control::graph::ShipId;
use shared::control::sensing::{heard_tiles, Tile};
use shared::control::ship::{EventAt, Receipt, Ship, ShipState};
use shared::protocol::record::ShipRecord;
use shared::protocol::telemetry::{link_sample_every, LinkSample};
use shared::protocol::wire::{
    Clock, ControlMsg, RecordMsg, RecordQuery, Sea, ShipCounters, StatusMsg, WireError, WINDOW,
};

pub use lateness::Lateness;
pub use reminder::Reminder;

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

/// The time, as the core needs it: monotonic for its timers, Unix for the run's start
/// instant (as the coordinator's book has it).
#[derive(Debug, Clone, Copy)]
pub struct Now {
    pub at: Instant,
    pub unix_ns: u64,
}

/// What the driver measures of its process, for the ship's counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Measured {
    /// Peak resident set size in KiB (0 where unknown).
    pub peak_rss_kib: u64,
}

/// What the core is told: what the session heard, what the driver counted for it, and the
/// user's interrupt.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// An in-neighbour's state.
    State(ShipState),
    Control(ControlMsg),
    /// An in-neighbour's liveliness token appeared (true) or went away (false).
    Alive(ShipId, bool),
    /// The coordinator's liveliness token appeared (true) or went away (false).
    Coordinator(bool),
    /// A message that was refused; counted.
    Refused(WireError),
    /// How many peers the session is connected to directly (the answer to
    /// [`Effect::CountPeers`]).
    Peers(usize),
    /// The coordinator's picture of a sea-area tile at a step (`SeaMsg`).
    Sea {
        tile: Tile,
        sea: Sea,
    },
    /// The user interrupted the agent.
    Interrupt,
}

/// What the ship's run needs to know beyond the ship itself.
#[derive(Debug, Clone)]
pub struct Plan {
    pub dt: f64,
    pub max_steps: u64,
    /// Lockstep: how long to wait for a neighbour's message before stepping without it.
    pub patience: Duration,
    /// Lockstep: how long to go on without a coordinator before giving up.
    pub orphan_timeout: Duration,
    /// Realtime: the last step of a ship whose coordinator is gone.
    pub orphan_end: u64,
    /// In a peer mesh: how many peers must be connected directly before the ship is ready
    /// (0: none are waited for).
    pub peers: usize,
    /// The ships it hears or is heard by (named while it waits for the mesh).
    pub neighbours: Vec<ShipId>,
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
    /// Count the peers the session is connected to directly, and hand the number back as
    /// [`Input::Peers`].
    CountPeers,
    /// Publish states with the congestion control of this clock from now on.
    Clock(Clock),
    /// Hear the sea-area pictures of these tiles (and no others): the ship's own and those
    /// it is near (`heard_tiles`). Carried out before the state that follows it is
    /// published, so that the coordinator knows the subscription before it can record
    /// that state's step and publish its pictures.
    WatchSea(Vec<Tile>),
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
    /// Waiting for the start: announcing readiness every [`READY_EVERY`] (once the mesh is
    /// up), and saying now and then what it waits for.
    Joining {
        next_ready: Instant,
        waiting: Reminder,
    },
    Gate {
        start: Start,
        deadline: Instant,
    },
    Lockstep,
    /// The next realtime step is due at `due`, then every `period`; the first publishes
    /// the starting state (`published` from then on), each later one a step.
    Realtime {
        due: Instant,
        period: Duration,
        published: bool,
    },
    Stopping {
        deadline: Instant,
    },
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
    /// How late the realtime steps came against their schedule.
    late: Lateness,
    /// Sensing through the coordinator's sea-area pictures, when the ship senses.
    sea: Option<Sensing>,
}

/// A sensing ship's sea-area pictures.
#[derive(Debug, Clone)]
struct Sensing {
    width: f64,
    /// The tiles the driver is told to hear.
    watched: Vec<Tile>,
    /// Lockstep: the pictures of steps not taken yet.
    pending: Vec<(Tile, Sea)>,
    /// Lockstep: the last step that needs no picture (a quiet picture said so).
    quiet_until: Option<u64>,
    /// Lockstep: the last step whose picture the ship has sensed (or given up on).
    sensed: Option<u64>,
    /// Lockstep: the steps stepped without their picture.
    missed: u64,
}

mod lateness;
mod reminder;
mod step;
#[cfg(test)]
mod tests;

impl Core {
    pub fn new(ship: Ship, plan: Plan, now: Now) -> Self {
        let sea = ship.sensing_range().map(|width| Sensing {
            width,
            quiet_until: None,
            watched: heard_tiles(ship.state().pos, width),
            pending: Vec::new(),
            sensed: None,
            missed: 0,
        });
        let mut out = VecDeque::new();
        if let Some(sea) = &sea {
            // Before readiness: a ship hears its first pictures once it has started.
            out.push_back(Effect::WatchSea(sea.watched.clone()));
        }
        Self {
            sea,
            ship,
            plan,
            phase: Phase::Joining {
                next_ready: now.at,
                waiting: Reminder::new(now.at),
            },
            counters: ShipCounters::default(),
            alive: Vec::new(),
            shore: Shore::Unseen,
            frontier: 0,
            waiting_since: None,
            record: ShipRecord::default(),
            out,
            behind: 0.0,
            late: Lateness::default(),
        }
    }

    /// The next thing to do, if any.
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

    /// The counters with what the driver measured of the process, and the lateness of the
    /// realtime steps (median, 99th percentile, worst).
    pub fn counters_with(&self, m: Measured) -> ShipCounters {
        ShipCounters {
            peak_rss_kib: m.peak_rss_kib,
            tick_late_p50_us: self.late.quantile_us(0.5),
            tick_late_p99_us: self.late.quantile_us(0.99),
            tick_late_max_us: self.late.max_us(),
            ..self.counters()
        }
    }

    /// Answer a handover query from the ship's record. A final one means the coordinator
    /// has ended the run: the ship stops stepping, and leaves soon after.
    pub fn answer(&mut self, q: RecordQuery, m: Measured, now: Now) -> RecordMsg {
        if let RecordQuery::Final { .. } = q {
            if !matches!(self.phase, Phase::Done(_)) {
                self.phase = Phase::Stopping {
                    deadline: now.at + AFTER_HANDOVER,
                };
            }
        }
        let counters = self.counters_with(m);
        self.record.answer(q, || counters)
    }

    /// When the core next needs [`Core::handle_timeout`] at the latest.
    pub fn poll_timeout(&self) -> Option<Instant> {
        match &self.phase {
            Phase::Joining { next_ready, .. } => Some(*next_ready),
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
            Phase::Realtime { due, .. } => Some(*due),
            Phase::Done(_) => None,
        }
    }

    /// Take one input, and advance what it allows.
    pub fn handle(&mut self, input: Input, now: Now) {
        self.take(input, now.at);
        self.advance(now);
    }

    fn take(&mut self, input: Input, now: Instant) {
        match input {
            Input::State(s) => {
                if self.ship.receive(s) == Receipt::Accepted {
                    self.counters.received += 1;
                }
            }
            Input::Alive(j, up) => {
                self.alive.retain(|&a| a != j);
                if up {
                    self.alive.push(j);
                } else {
                    self.say(format!("in-neighbour {j} lost its liveliness"));
                }
                self.ship.set_neighbour_alive(j, up);
            }
            Input::Coordinator(up) => self.shore(up, now),
            Input::Refused(e) => {
                if e.is_foreign() {
                    self.counters.foreign += 1;
                } else {
                    self.counters.decode_errors += 1;
                }
            }
            Input::Control(ControlMsg::Fault(cmd)) => {
                self.say(format!("fault command {cmd:?}"));
                self.ship.apply_fault(cmd);
            }
            Input::Control(c) => self.control(c, now),
            Input::Peers(up) => self.peers(up, now),
            Input::Sea { tile, sea } => self.sea(tile, sea),
            Input::Interrupt => self.done(Outcome::Interrupted),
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

    /// Time passed: announce readiness (once the mesh is up), open the gate, take a
    /// realtime step, give up waiting, give up on the coordinator, or leave after the stop;
    /// then advance what that allows.
    pub fn handle_timeout(&mut self, now: Now) {
        match self.phase.clone() {
            Phase::Joining {
                next_ready,
                waiting,
            } if now.at >= next_ready => {
                self.phase = Phase::Joining {
                    next_ready: now.at + READY_EVERY,
                    waiting,
                };
                if self.plan.peers == 0 {
                    self.announce(now.at);
                } else {
                    self.out.push_back(Effect::CountPeers);
                }
            }
            Phase::Gate { deadline, .. } if now.at >= deadline => {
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
            Phase::Lockstep => self.lockstep_timeout(now.at),
            Phase::Realtime { due, .. } if now.at >= due => self.realtime_step(now.at),
            Phase::Stopping { deadline } if now.at >= deadline => self.done(Outcome::Completed),
            _ => {}
        }
        self.advance(now);
    }

    /// The session counted `up` direct peers: with every direct link of the mesh up, the
    /// ship is ready (a state published before the direct link to a neighbour is up is
    /// lost for it); else it says now and then which it waits for.
    fn peers(&mut self, up: usize, now: Instant) {
        if !matches!(self.phase, Phase::Joining { .. }) {
            return;
        }
        let wanted = self.plan.peers;
        if up >= wanted {
            return self.announce(now);
        }
        if self.reminded(now) {
            let ships: Vec<String> = self.plan.neighbours.iter().map(|j| j.to_string()).collect();
            self.say(format!(
                "waiting for the mesh: {up} of {wanted} peers connected directly (its neighbours: ships {})",
                ships.join(", ")
            ));
        }
    }

    /// Announce readiness; once it has, say now and then that it waits for the start.
    fn announce(&mut self, now: Instant) {
        self.out.push_back(Effect::Ready);
        if self.reminded(now) {
            self.say(
                "ready; waiting for the coordinator's start (it starts the run once every ship is alive and ready)"
                    .into(),
            );
        }
    }

    /// Whether it is time to say again what a joining ship waits for.
    fn reminded(&mut self, now: Instant) -> bool {
        match &mut self.phase {
            Phase::Joining { waiting, .. } => waiting.due(now),
            _ => false,
        }
    }

    /// A restarted ship: continue in realtime from the run's current step, at the state
    /// the coordinator last recorded for it.
    pub fn rejoin(&mut self, status: &StatusMsg, now: Now) -> Result<(), String> {
        if status.clock != Clock::Realtime {
            return Err(
                "--rejoin needs a realtime run (this run is lockstep: a lost ship cannot catch up)"
                    .into(),
            );
        }
        let dt = self.plan.dt;
        let elapsed =
            now.unix_ns.saturating_sub(status.t0_unix_ns) as f64 * 1e-9 * status.time_warp;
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
        self.begin(start, now);
        Ok(())
    }
}
