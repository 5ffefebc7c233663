//! The agent's decisions without zenoh: every sequence fed by hand, with the time.

use std::time::Duration;

use shared::control::graph::ShipId;
use shared::control::ship::ShipState;
use shared::protocol::wire::{Clock, ControlMsg, RecordQuery};
use shared::run::scenario::Scenario;
use shared::run::world::World;
use tokio::time::Instant;

use super::{Core, Effect, Measured, Outcome, Plan};
use crate::net::Incoming;

/// Follower 1 hears ship 2 and the leader (3); follower 2 hears the leader.
const FLEET: &str = r#"
name = "core"
dt = 0.1
max_steps = 3000
[map]
size = [300, 150]
[leader]
start = [30, 80]
goal = [280, 80]
speed = 4.0
[formation]
adjacency = [[0, 1, 1], [0, 0, 1], [0, 0, 0]]
normal = "S1"
safe = "S2"
[[follower]]
start = [10, 100]
S1 = [-20, 20]
S2 = [-20, 0]
[[follower]]
start = [10, 60]
S1 = [-20, -20]
S2 = [-40, 0]
"#;

struct Agent {
    core: Core,
    t0: Instant,
    world: World,
    s: Scenario,
}

impl Agent {
    fn new(id: ShipId) -> Self {
        let s = Scenario::parse(FLEET).unwrap();
        let world = World::prepare(&s, s.build_map(None).unwrap()).unwrap();
        let plan = Plan {
            dt: s.dt,
            max_steps: s.max_steps,
            patience: Duration::from_secs(1),
            orphan_timeout: Duration::from_secs(30),
            orphan_end: 100,
        };
        let t0 = Instant::now();
        let core = Core::new(world.ship(&s, id), plan, t0);
        Self { core, t0, world, s }
    }

    fn at(&self, ms: u64) -> Instant {
        self.t0 + Duration::from_millis(ms)
    }

    fn take(&mut self, msg: Incoming, ms: u64) -> Vec<Effect> {
        let now = self.at(ms);
        self.core.take(msg, now);
        self.core.advance(now);
        self.drain()
    }

    fn timer(&mut self, ms: u64) -> Vec<Effect> {
        let now = self.at(ms);
        self.core.timer(now);
        self.drain()
    }

    fn drain(&mut self) -> Vec<Effect> {
        std::iter::from_fn(|| self.core.poll()).collect()
    }

    /// The coordinator is up, the in-neighbours alive, and the run started with `clock`.
    fn start(&mut self, clock: Clock) -> Vec<Effect> {
        self.take(Incoming::Coordinator(true), 0);
        for j in [2, 3] {
            self.take(Incoming::Alive(j, true), 0);
        }
        let start = ControlMsg::Start {
            clock,
            time_warp: 10.0,
            t0_unix_ns: 5_000_000_000,
        };
        self.take(Incoming::Control(start), 10)
    }

    /// Ship `j`'s state at step `k` (another ship of the same fleet, at rest).
    fn neighbour(&self, j: ShipId, k: u64) -> Incoming {
        let s = *self.world.ship(&self.s, j).state();
        Incoming::State(ShipState {
            step: k,
            t: k as f64 * self.s.dt,
            ..s
        })
    }
}

fn states(effects: &[Effect]) -> Vec<u64> {
    (effects.iter())
        .filter_map(|e| match e {
            Effect::State(s) => Some(s.step),
            _ => None,
        })
        .collect()
}

#[test]
fn a_joining_agent_announces_itself_until_started() {
    let mut a = Agent::new(1);
    assert_eq!(a.timer(0), vec![Effect::Ready]);
    assert!(a.timer(100).is_empty());
    assert_eq!(a.timer(500), vec![Effect::Ready]);
}

#[test]
fn step_zero_waits_for_the_in_neighbours_liveliness_then_the_gate_gives_up() {
    let mut a = Agent::new(1);
    a.take(Incoming::Alive(3, true), 0);
    let start = ControlMsg::Start {
        clock: Clock::Lockstep,
        time_warp: 1.0,
        t0_unix_ns: 0,
    };
    let e = a.take(Incoming::Control(start), 10);
    assert!(states(&e).is_empty(), "ship 2 is not alive yet");
    let e = a.timer(10_100);
    assert_eq!(states(&e), vec![0], "after 10 s it starts without ship 2");
    assert!(e
        .iter()
        .any(|e| matches!(e, Effect::Say(l) if l.contains("never came alive"))));
}

#[test]
fn lockstep_steps_when_the_inputs_are_in_and_stops_at_the_window_edge() {
    let mut a = Agent::new(1);
    let e = a.start(Clock::Lockstep);
    assert!(e.contains(&Effect::Clock(Clock::Lockstep)));
    assert_eq!(states(&e), vec![0]);
    let mut published = Vec::new();
    for k in 0..300 {
        published.extend(states(&a.take(a.neighbour(2, k), 20)));
        published.extend(states(&a.take(a.neighbour(3, k), 20)));
    }
    assert_eq!(
        published.last(),
        Some(&256),
        "frontier 0: at most 256 steps ahead"
    );
    let e = a.take(Incoming::Control(ControlMsg::Frontier { step: 100 }), 30);
    assert_eq!(
        states(&e).last(),
        Some(&300),
        "every held step once the window moves"
    );
}

#[test]
fn lockstep_gives_up_on_a_silent_neighbour_after_its_patience() {
    let mut a = Agent::new(1);
    a.start(Clock::Lockstep);
    a.take(a.neighbour(3, 0), 20);
    assert!(states(&a.timer(900)).is_empty());
    assert_eq!(
        a.core.deadline(),
        Some(a.at(1010)),
        "waiting since the start"
    );
    let e = a.timer(1020);
    assert_eq!(states(&e), vec![1], "step 1 without ship 2's message");
    assert_eq!(a.core.counters().links[0].missing, 1);
}

#[test]
fn lockstep_without_its_coordinator_gives_up_after_the_orphan_timeout() {
    let mut a = Agent::new(2);
    a.start(Clock::Lockstep);
    let e = a.take(Incoming::Coordinator(false), 100);
    assert!(e
        .iter()
        .any(|e| matches!(e, Effect::Say(l) if l.contains("sailing on"))));
    a.timer(20_000);
    assert!(a.core.outcome().is_none());
    a.timer(30_100);
    assert!(matches!(a.core.outcome(), Some(Outcome::Failed(why)) if why.contains("flow control")));
}

#[test]
fn realtime_sails_on_without_the_coordinator_to_the_orphan_end() {
    let mut a = Agent::new(2);
    let e = a.start(Clock::Realtime);
    assert!(e.contains(&Effect::Ticks {
        t0_unix_ns: 5_000_000_000,
        period: Duration::from_millis(10),
        step: 0
    }));
    a.core.tick(0.0);
    a.take(Incoming::Coordinator(false), 100);
    for _ in 0..100 {
        a.core.tick(0.0);
    }
    assert_eq!(a.core.ship().state().step, 100);
    assert!(a.core.outcome().is_none());
    a.core.tick(0.0);
    assert_eq!(a.core.outcome(), Some(&Outcome::CompletedAlone));
    assert_eq!(
        a.core.record().states().len(),
        101,
        "steps 0..=100 in its own record"
    );
}

#[test]
fn realtime_with_its_coordinator_waits_for_the_stop_then_the_release() {
    let mut a = Agent::new(2);
    a.start(Clock::Realtime);
    for _ in 0..=150 {
        a.core.tick(0.0);
    }
    assert_eq!(
        a.core.ship().state().step,
        150,
        "past the orphan end: the coordinator is up"
    );
    a.take(Incoming::Control(ControlMsg::Stop { at_step: 120 }), 200);
    a.core.tick(0.0);
    assert_eq!(a.core.ship().state().step, 150, "no step after the stop");
    let reply = a.core.answer(
        RecordQuery::Steps { from: 100, to: 120 },
        Measured::default(),
        a.at(210),
    );
    assert_eq!(reply.states.len(), 21);
    let last = a.core.answer(
        RecordQuery::Final { at_step: 120 },
        Measured {
            peak_rss_kib: 1234,
            tick_late_us: [0; 3],
        },
        a.at(220),
    );
    assert_eq!(
        last.counters.map(|c| (c.sent, c.peak_rss_kib)),
        Some((151, 1234))
    );
    a.take(Incoming::Control(ControlMsg::Release), 230);
    assert_eq!(a.core.outcome(), Some(&Outcome::Completed));
}

#[test]
fn a_stopped_agent_leaves_when_its_coordinator_goes_or_after_the_handover() {
    let mut a = Agent::new(2);
    a.start(Clock::Realtime);
    a.take(Incoming::Control(ControlMsg::Stop { at_step: 0 }), 100);
    a.take(Incoming::Coordinator(false), 200);
    assert_eq!(a.core.outcome(), Some(&Outcome::Completed));
    let mut b = Agent::new(2);
    b.start(Clock::Realtime);
    b.take(Incoming::Control(ControlMsg::Stop { at_step: 0 }), 100);
    b.core.answer(
        RecordQuery::Final { at_step: 0 },
        Measured::default(),
        b.at(200),
    );
    b.timer(1100);
    assert!(b.core.outcome().is_none());
    b.timer(1200);
    assert_eq!(b.core.outcome(), Some(&Outcome::Completed));
}

#[test]
fn a_burst_of_late_ticks_allows_its_largest_lateness_then_winds_down_on_time() {
    use super::step::catch_up;
    let dt = 0.05;
    // On time, nothing; half a period late is on time.
    assert_eq!(catch_up(0.0, 0.0, dt), 0.0);
    assert_eq!(catch_up(0.0, 0.5, dt), 0.0);
    // A stall of 12 periods: its first late tick allows 12 steps, the burst's later
    // (less late) ticks keep that.
    let mut allowed = catch_up(0.0, 12.0, dt);
    assert!((allowed - 0.6).abs() < 1e-12);
    for late in (1..12).rev() {
        allowed = catch_up(allowed, f64::from(late), dt);
        assert!((allowed - 0.6).abs() < 1e-12);
    }
    // Then a step less per tick on time, down to nothing; NaN counts as on time.
    for k in 1..=12 {
        allowed = catch_up(allowed, if k % 2 == 0 { f64::NAN } else { 0.2 }, dt);
        assert!(
            (allowed - (0.6 - f64::from(k) * dt).max(0.0)).abs() < 1e-9,
            "{k}"
        );
    }
    // (0.6 less twelve 0.05s leaves a rounding's worth, gone at the next tick.)
    assert!(allowed < 1e-12);
    assert_eq!(catch_up(allowed, 0.0, dt), 0.0);
}
