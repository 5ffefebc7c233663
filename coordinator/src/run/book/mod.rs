//! The coordinator's bookkeeping of one run as a sans-IO state machine: the ready gate,
//! the start, per-ship liveliness, silence and death, rejoining, the reassembly of fleet
//! steps and the end rule, lockstep flow control, the handover of what it missed from the
//! ships' own records, and the end of the run. It does no I/O: the driver in `run/mod.rs`
//! owns zenoh, files and the terminal.
//!
//! It speaks quinn-proto's verbs, as the agent's core does: [`Book::handle`] takes what was
//! heard with the time, [`Book::handle_timeout`] lets time pass, and each advances what it
//! can; [`Book::poll`] gives the next thing to do and [`Book::poll_timeout`] the next
//! deadline.
//!
//! Everything it sends is idempotent and repeated until it has had its effect: `Start`
//! until every ship is heard, the lockstep `Frontier` every half second, `Stop` until
//! every live ship has handed over its record. Nothing it sends needs a blocking put but
//! the lockstep sea-area pictures, which the sensing ships wait for.

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;
use std::time::{Duration, Instant};

use shared::control::faults::FaultCommand;
use shared::control::graph::ShipId;
use shared::control::sensing::{Picture, Quiet};
use shared::control::ship::ShipState;
use shared::protocol::events::{Kind, Record};
use shared::protocol::telemetry::LinkSample;
use shared::protocol::wire::{
    Clock, ControlMsg, EventMsg, RecordMsg, RecordQuery, ShipCounters, WireError,
};
use shared::run::assemble::{Assembler, Pushed};
use shared::run::metrics::Monitor;
use shared::run::scenario::Scenario;
use shared::run::world::World;

use super::report::{Counts, Death, End};

mod handle;
mod handover;
mod steps;
#[cfg(test)]
mod tests;

use steps::StepSet;

/// The coordinator publishes its recorded frontier every this many steps (and again
/// every [`REPEAT`]).
pub const FRONTIER_EVERY: u64 = 32;

/// The ships' realtime steps begin this long after the start command, so that it reaches
/// every ship.
pub const START_DELAY: Duration = Duration::from_millis(300);

/// How often a control message whose effect is not seen yet is sent again.
const REPEAT: Duration = Duration::from_millis(500);
/// `Start` is repeated at most this long, for ships that missed it.
const START_REPEAT_FOR: Duration = Duration::from_secs(10);
/// How long the stop waits for the ships' handovers at most.
const COLLECT: Duration = Duration::from_secs(10);

/// The time, as the book needs it: monotonic for its timers, Unix for the start instant.
#[derive(Debug, Clone, Copy)]
pub struct Now {
    pub at: Instant,
    pub unix_ns: u64,
}

/// How the run is clocked.
#[derive(Debug, Clone, Copy)]
pub struct Settings {
    pub clock: Clock,
    pub time_warp: f64,
    /// How long the ready gate waits for every ship.
    pub ready_timeout: Duration,
    /// Realtime: the step at which ships whose coordinator is gone end their run.
    pub orphan_end: u64,
    /// Lockstep: how long ships go on without the coordinator.
    pub orphan_timeout: Duration,
}

/// The run's clock as `Start` announced it (what a rejoining ship asks for).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartInfo {
    pub clock: Clock,
    pub time_warp: f64,
    pub t0_unix_ns: u64,
}

/// What was heard.
#[derive(Debug)]
pub enum Input {
    State(ShipState),
    /// An event from a ship, with the step and time of its envelope.
    Event {
        ship: ShipId,
        step: u64,
        t: f64,
        msg: EventMsg,
    },
    /// A ship's liveliness token appeared or went away.
    Alive {
        ship: ShipId,
        up: bool,
    },
    /// Someone sent this run a live fault command.
    Fault(FaultCommand),
    /// A stop on the control key (the coordinator's own, or someone else's).
    Stop,
    /// A refused message on a key of this run.
    Refused {
        key: String,
        error: WireError,
    },
    /// The process of a launched agent exited.
    Exited {
        ship: ShipId,
        status: String,
    },
    /// A ship answered a query of its record (`bytes` long on the wire).
    Record {
        ship: ShipId,
        query: RecordQuery,
        /// Boxed: it is by far the largest input.
        msg: Box<RecordMsg>,
        bytes: usize,
    },
    /// A ship did not answer a query of its record.
    RecordFailed {
        ship: ShipId,
        query: RecordQuery,
    },
    /// The user asked the coordinator to stop (Ctrl-C).
    Interrupt,
}

/// What the driver should do.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Publish on the control key.
    Publish(ControlMsg),
    /// The run has started: open the telemetry and `events.jsonl`.
    Started,
    /// A complete fleet step, ship 1 first: write it to the telemetry.
    Record(Vec<ShipState>),
    /// Publish the sea-area pictures of a complete step, for the ships' sensing.
    Sea {
        step: u64,
        t: f64,
        pictures: Vec<Picture>,
    },
    /// A line of `events.jsonl`.
    Event(Record),
    /// A ship's live link counters (for a live view; the records bring them all at the end).
    Links { ship: ShipId, sample: LinkSample },
    /// Query ship `ship`'s record (for `Steps`, every chunk until none is left).
    Fetch { ship: ShipId, query: RecordQuery },
    /// Tell the user (stderr).
    Say(String),
    /// Worth a warning in the log.
    Warn(String),
}

#[derive(Debug)]
enum Phase {
    Ready { deadline: Instant },
    Recording,
    Stopping { end: End, deadline: Instant },
    Done(Result<End, String>),
}

/// The handover of a ship at the end of the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Handover {
    NotAsked,
    Asked,
    Done,
    Failed,
}

#[derive(Debug, Clone)]
struct ShipBook {
    ready: bool,
    alive: bool,
    /// Its final counters, from its handover.
    counters: Option<ShipCounters>,
    handover: Handover,
    /// Dead now (a rejoined ship is alive again).
    dead: bool,
    /// Its launched process has exited: it will not come back.
    exited: bool,
    silent: bool,
    /// Heard again (realtime) at a step behind the run's front: a thawed process making
    /// up its missed ticks. Its rows are recorded late, and it is not waited for until it
    /// reaches the front, so that the others' steps (and the sea-area pictures made of
    /// them) do not wait for its burst.
    catching_up: bool,
    last_heard: Instant,
    /// The newest step heard since it was last taken back.
    last_step_heard: Option<u64>,
    /// Its last recorded state.
    last: Option<ShipState>,
    /// Its newest state heard (step, position): the next must be reachable from it.
    reference: Option<(u64, shared::geometry::map::Vec2)>,
    /// Steps of this ship the telemetry has (recorded live or handed over).
    have: StepSet,
    /// Its events as heard live; replaced by its own list at the handover.
    events: Vec<Record>,
    /// Its in-link counters once per simulated second, from its handover.
    links: Vec<LinkSample>,
    /// Steps asked of its record and not answered yet.
    fetching: usize,
}

/// The bookkeeping of one run.
pub struct Book {
    s: Arc<Scenario>,
    world: Arc<World>,
    settings: Settings,
    /// The sea-area tiles' width and how quiet steps are judged, when the followers
    /// sense (from the scenario, once).
    sea: Option<(f64, Quiet)>,
    phase: Phase,
    ships: Vec<ShipBook>,
    assembler: Assembler,
    monitor: Monitor,
    counts: Counts,
    deaths: Vec<Death>,
    /// The coordinator's own event lines (dead, silent, rejoined, fault commands).
    own_events: Vec<Record>,
    /// Ship events for steps not recorded yet (ships run ahead of the recording).
    pending_events: Vec<Record>,
    /// Rows handed over for steps already written without them.
    backfill: BTreeMap<(u64, ShipId), ShipState>,
    handover_bytes: u64,
    last_step: Option<u64>,
    last_frontier: u64,
    start: Option<StartInfo>,
    /// When the book was opened: the agents are launched (or awaited) from here.
    created_at: Instant,
    started_at: Option<Instant>,
    recorded_at: Option<Instant>,
    /// When a repeated control message was last sent.
    repeated_at: Option<Instant>,
    /// Since when the next step has been waiting to be complete.
    stalled_since: Option<Instant>,
    /// Since when no ship has been heard (every one silent or dead).
    quiet_since: Option<Instant>,
    actions: VecDeque<Action>,
}

impl Book {
    /// The run's clock.
    pub fn clock(&self) -> Clock {
        self.settings.clock
    }

    pub fn new(s: Arc<Scenario>, world: Arc<World>, settings: Settings, now: Now) -> Self {
        let n = s.ships();
        let ship = ShipBook {
            ready: false,
            alive: false,
            counters: None,
            handover: Handover::NotAsked,
            dead: false,
            exited: false,
            silent: false,
            catching_up: false,
            last_heard: now.at,
            last_step_heard: None,
            last: None,
            reference: None,
            have: StepSet::default(),
            events: Vec::new(),
            links: Vec::new(),
            fetching: 0,
        };
        let sea = s.sensing_width().map(|w| (w, s.quiet()));
        Self {
            sea,
            monitor: Monitor::new(&s, &world.path.timed),
            assembler: Assembler::new(n),
            ships: vec![ship; n],
            phase: Phase::Ready {
                deadline: now.at + settings.ready_timeout,
            },
            s,
            world,
            settings,
            counts: Counts::default(),
            deaths: Vec::new(),
            own_events: Vec::new(),
            pending_events: Vec::new(),
            backfill: BTreeMap::new(),
            handover_bytes: 0,
            last_step: None,
            last_frontier: 0,
            start: None,
            created_at: now.at,
            started_at: None,
            recorded_at: None,
            repeated_at: None,
            stalled_since: None,
            quiet_since: None,
            actions: VecDeque::new(),
        }
    }

    /// The next thing to do, if any.
    pub fn poll(&mut self) -> Option<Action> {
        self.actions.pop_front()
    }

    /// How the run ended, once it has (an error is a run that could not start).
    pub fn outcome(&self) -> Option<&Result<End, String>> {
        match &self.phase {
            Phase::Done(r) => Some(r),
            _ => None,
        }
    }

    pub fn started(&self) -> bool {
        self.start.is_some()
    }

    /// The scenario's time step in seconds.
    pub fn dt(&self) -> f64 {
        self.s.dt
    }

    /// The next step to be recorded, and how many ships are alive (for progress lines).
    pub fn progress(&self) -> (u64, usize) {
        let alive = self.ships.iter().filter(|b| b.alive).count();
        (self.assembler.next_step(), alive)
    }

    fn ship(&mut self, id: ShipId) -> Option<&mut ShipBook> {
        self.ships.get_mut((id as usize).checked_sub(1)?)
    }

    fn say(&mut self, line: String) {
        self.actions.push_back(Action::Say(line));
    }

    fn fail(&mut self, why: String) {
        self.phase = Phase::Done(Err(why));
    }

    /// Write an event line (only once the run has started).
    fn event(&mut self, r: Record) {
        if self.started() {
            self.actions.push_back(Action::Event(r));
        }
    }

    /// An event of the coordinator's, stamped with the step being assembled.
    fn coordinator_event(&mut self, ship: Option<ShipId>, kind: Kind) {
        let step = self.assembler.next_step();
        let r = Record {
            kind,
            ship,
            step,
            t: step as f64 * self.s.dt,
        };
        if self.started() {
            self.own_events.push(r);
        }
        self.event(r);
    }

    /// Write the held ship events up to step `upto`.
    fn flush_events(&mut self, upto: u64) {
        let (now, later) = std::mem::take(&mut self.pending_events)
            .into_iter()
            .partition(|r| r.step <= upto);
        self.pending_events = later;
        for r in now {
            if let Some(b) = r.ship.and_then(|id| self.ship(id)) {
                b.events.push(r);
            }
            self.event(r);
        }
    }
}
