//! The agent's decisions without zenoh: every sequence fed by hand, with the time.

use std::time::{Duration, Instant};

use shared::control::graph::ShipId;
use shared::control::sensing::{heard_tiles, tile_of};
use shared::control::ship::ShipState;
use shared::protocol::wire::{Clock, ControlMsg, RecordQuery, Sea};
use shared::run::scenario::Scenario;
use shared::run::world::World;

use super::{Core, Effect, Input, Measured, Now, Outcome, Plan};

/// Two followers and the leader (ship 3), 0.1 s steps: follower 1 hears the leader,
/// follower 2 hears follower 1 and the leader.
const FLEET: &str = include_str!("../../../tests/fixtures/short.toml");

/// The run's step 0 is 300 ms after the agent's start (the Unix clock of [`Agent::at`]).
const T0_UNIX_NS: u64 = 1_300_000_000;

/// Realtime at warp 10: a step of 0.1 s every 10 ms, step `k` at this many ms.
fn step_ms(k: u64) -> u64 {
    300 + 10 * k
}

struct Agent {
    core: Core,
    t0: Instant,
    world: World,
    s: Scenario,
}

impl Agent {
    /// Ship `id`, without the safety filter (so without sensing: [`Agent::sensing`]).
    fn new(id: ShipId) -> Self {
        Self::meshed(id, 0, Vec::new())
    }

    /// Ship `id` of a peer mesh that waits for `peers` direct peers (its `neighbours`).
    fn meshed(id: ShipId, peers: usize, neighbours: Vec<ShipId>) -> Self {
        Self::of(
            &format!("{FLEET}\n[safety]\nenabled = false\n"),
            id,
            peers,
            neighbours,
        )
    }

    /// Ship `id` with the safety filter, sensing through sea-area pictures.
    fn sensing(id: ShipId) -> Self {
        Self::of(FLEET, id, 0, Vec::new())
    }

    fn of(text: &str, id: ShipId, peers: usize, neighbours: Vec<ShipId>) -> Self {
        let s = Scenario::parse(text).unwrap();
        let world = World::prepare(&s, s.build_map(None).unwrap()).unwrap();
        let plan = Plan {
            dt: s.dt,
            max_steps: s.max_steps,
            patience: Duration::from_secs(1),
            orphan_timeout: Duration::from_secs(30),
            orphan_end: 100,
            peers,
            neighbours,
        };
        let t0 = Instant::now();
        let core = Core::new(world.ship(&s, id), plan, at(t0, 0));
        Self { core, t0, world, s }
    }

    fn at(&self, ms: u64) -> Now {
        at(self.t0, ms)
    }

    fn handle(&mut self, input: Input, ms: u64) -> Vec<Effect> {
        let now = self.at(ms);
        self.core.handle(input, now);
        self.drain()
    }

    fn timeout(&mut self, ms: u64) -> Vec<Effect> {
        let now = self.at(ms);
        self.core.handle_timeout(now);
        self.drain()
    }

    fn drain(&mut self) -> Vec<Effect> {
        std::iter::from_fn(|| self.core.poll()).collect()
    }

    /// The coordinator is up, the in-neighbours alive, and the run started with `clock`
    /// at 10 ms (realtime: step 0 at 300 ms).
    fn start(&mut self, clock: Clock) -> Vec<Effect> {
        self.handle(Input::Coordinator(true), 0);
        let alive: Vec<ShipId> = self.core.ship().in_neighbours().collect();
        for j in alive {
            self.handle(Input::Alive(j, true), 0);
        }
        let start = ControlMsg::Start {
            clock,
            time_warp: 10.0,
            t0_unix_ns: T0_UNIX_NS,
        };
        self.handle(Input::Control(start), 10)
    }

    /// Ship `j`'s state at step `k` (another ship of the same fleet, at rest).
    fn neighbour(&self, j: ShipId, k: u64) -> Input {
        let s = *self.world.ship(&self.s, j).state();
        Input::State(ShipState {
            step: k,
            t: k as f64 * self.s.dt,
            ..s
        })
    }
}

/// The time `ms` after `t0`, on both clocks (the Unix clock at 1 s then).
fn at(t0: Instant, ms: u64) -> Now {
    Now {
        at: t0 + Duration::from_millis(ms),
        unix_ns: 1_000_000_000 + ms * 1_000_000,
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

fn said(effects: &[Effect]) -> Vec<&str> {
    (effects.iter())
        .filter_map(|e| match e {
            Effect::Say(l) => Some(l.as_str()),
            _ => None,
        })
        .collect()
}

#[test]
fn a_joining_agent_announces_itself_until_started_and_says_it_waits_for_the_start() {
    let mut a = Agent::new(1);
    assert_eq!(a.core.poll_timeout(), Some(a.at(0).at));
    assert_eq!(a.timeout(0), vec![Effect::Ready]);
    assert!(a.timeout(100).is_empty());
    assert_eq!(a.core.poll_timeout(), Some(a.at(500).at));
    assert_eq!(a.timeout(500), vec![Effect::Ready]);
    let mut lines = Vec::new();
    for ms in (1000..=8000).step_by(500) {
        let e = a.timeout(ms);
        assert!(e.contains(&Effect::Ready), "{ms}: {e:?}");
        lines.extend(said(&e).into_iter().map(|l| (ms, l.to_string())));
    }
    let times: Vec<u64> = lines.iter().map(|(ms, _)| *ms).collect();
    assert_eq!(times, vec![2000, 7000], "after 2 s, then every 5 s");
    assert!(lines[0].1.contains("waiting for the coordinator's start"));
}

#[test]
fn a_meshed_agent_is_ready_only_once_every_direct_link_is_up() {
    let mut a = Agent::meshed(2, 2, vec![1, 3]);
    assert_eq!(a.timeout(0), vec![Effect::CountPeers]);
    assert!(a.handle(Input::Peers(1), 0).is_empty(), "one peer of two");
    assert_eq!(a.timeout(2000), vec![Effect::CountPeers]);
    let e = a.handle(Input::Peers(1), 2000);
    assert_eq!(
        said(&e),
        vec!["waiting for the mesh: 1 of 2 peers connected directly (its neighbours: ships 1, 3)"]
    );
    assert!(!e.contains(&Effect::Ready));
    assert_eq!(a.timeout(2500), vec![Effect::CountPeers]);
    assert_eq!(a.handle(Input::Peers(2), 2500), vec![Effect::Ready]);
    // Once started it counts no more.
    a.start(Clock::Lockstep);
    assert!(a.handle(Input::Peers(0), 3000).is_empty());
}

#[test]
fn step_zero_waits_for_the_in_neighbours_liveliness_then_the_gate_gives_up() {
    let mut a = Agent::new(2);
    a.handle(Input::Alive(3, true), 0);
    let start = ControlMsg::Start {
        clock: Clock::Lockstep,
        time_warp: 1.0,
        t0_unix_ns: 0,
    };
    let e = a.handle(Input::Control(start), 10);
    assert!(states(&e).is_empty(), "ship 1 is not alive yet");
    assert_eq!(a.core.poll_timeout(), Some(a.at(10_010).at));
    let e = a.timeout(10_100);
    assert_eq!(states(&e), vec![0], "after 10 s it starts without ship 1");
    assert!(said(&e).iter().any(|l| l.contains("never came alive")));
}

#[test]
fn lockstep_steps_when_the_inputs_are_in_and_stops_at_the_window_edge() {
    let mut a = Agent::new(2);
    let e = a.start(Clock::Lockstep);
    assert!(e.contains(&Effect::Clock(Clock::Lockstep)));
    assert_eq!(states(&e), vec![0]);
    let mut published = Vec::new();
    for k in 0..300 {
        published.extend(states(&a.handle(a.neighbour(1, k), 20)));
        published.extend(states(&a.handle(a.neighbour(3, k), 20)));
    }
    assert_eq!(
        published.last(),
        Some(&256),
        "frontier 0: at most 256 steps ahead"
    );
    let e = a.handle(Input::Control(ControlMsg::Frontier { step: 100 }), 30);
    assert_eq!(
        states(&e).last(),
        Some(&300),
        "every held step once the window moves"
    );
}

/// The coordinator's picture of ship `a`'s own tile at step `k`, holding `ships`.
fn picture(a: &Agent, k: u64, ships: &[ShipId]) -> Input {
    quiet_picture(a, k, ships, 0)
}

/// The same, promising `quiet` steps after it.
fn quiet_picture(a: &Agent, k: u64, ships: &[ShipId], quiet: u32) -> Input {
    let width = a.s.safety.sensing_range;
    let own = a.core.ship().state().pos;
    let states = ships
        .iter()
        .map(|&j| match a.neighbour(j, k) {
            Input::State(s) => s,
            _ => unreachable!(),
        })
        .collect();
    Input::Sea {
        tile: tile_of(own, width),
        sea: Sea {
            step: k,
            quiet,
            states,
        },
    }
}

#[test]
fn a_sensing_agent_hears_its_tile_block_before_it_is_ready() {
    let mut a = Agent::sensing(1);
    let width = a.s.safety.sensing_range;
    let own = a.core.ship().state().pos;
    assert_eq!(a.drain(), vec![Effect::WatchSea(heard_tiles(own, width))]);
    assert_eq!(a.timeout(0), vec![Effect::Ready]);
}

#[test]
fn a_sensing_lockstep_ship_steps_only_with_its_tiles_picture_and_gives_up_after_its_patience() {
    let mut a = Agent::sensing(2);
    a.drain();
    assert_eq!(states(&a.start(Clock::Lockstep)), vec![0]);
    a.handle(a.neighbour(1, 0), 20);
    assert!(
        states(&a.handle(a.neighbour(3, 0), 20)).is_empty(),
        "no picture yet"
    );
    // A picture of another tile, or of another step, is not the one it needs.
    let mut other = picture(&a, 0, &[1, 2, 3]);
    if let Input::Sea { tile, .. } = &mut other {
        tile.0 += 1;
    }
    assert!(states(&a.handle(other, 25)).is_empty());
    assert!(states(&a.handle(picture(&a, 5, &[1, 2, 3]), 25)).is_empty());
    assert_eq!(states(&a.handle(picture(&a, 0, &[1, 2, 3]), 30)), vec![1]);
    // Step 1's picture never comes: after the patience the ship steps on its last states.
    a.handle(a.neighbour(1, 1), 40);
    assert!(states(&a.handle(a.neighbour(3, 1), 40)).is_empty());
    assert!(states(&a.timeout(900)).is_empty());
    let e = a.timeout(1100);
    assert_eq!(states(&e), vec![2]);
    assert!(said(&e)
        .iter()
        .any(|l| l.contains("no sea-area picture of step 1")));
}

#[test]
fn a_quiet_picture_lets_a_sensing_lockstep_ship_step_without_pictures_until_its_promise_ends() {
    let mut a = Agent::sensing(2);
    a.drain();
    a.start(Clock::Lockstep);
    a.handle(quiet_picture(&a, 0, &[1, 2, 3], 3), 20);
    let mut published = Vec::new();
    for k in 0..6 {
        published.extend(states(&a.handle(a.neighbour(1, k), 20)));
        published.extend(states(&a.handle(a.neighbour(3, k), 20)));
    }
    assert_eq!(
        published,
        vec![1, 2, 3, 4],
        "steps 1-3 quiet, step 4 waits for its picture"
    );
    assert_eq!(states(&a.handle(picture(&a, 4, &[1, 2, 3]), 30)), vec![5]);
}

#[test]
fn lockstep_gives_up_on_a_silent_neighbour_after_its_patience() {
    let mut a = Agent::new(2);
    a.start(Clock::Lockstep);
    a.handle(a.neighbour(3, 0), 20);
    assert!(states(&a.timeout(900)).is_empty());
    assert_eq!(
        a.core.poll_timeout(),
        Some(a.at(1010).at),
        "waiting since the start"
    );
    let e = a.timeout(1020);
    assert_eq!(states(&e), vec![1], "step 1 without ship 1's message");
    assert_eq!(a.core.counters().links[0].missing, 1);
}

#[test]
fn lockstep_without_its_coordinator_gives_up_after_the_orphan_timeout() {
    let mut a = Agent::new(1);
    a.start(Clock::Lockstep);
    let e = a.handle(Input::Coordinator(false), 100);
    assert!(said(&e).iter().any(|l| l.contains("sailing on")));
    a.timeout(20_000);
    assert!(a.core.outcome().is_none());
    a.timeout(30_100);
    assert!(matches!(a.core.outcome(), Some(Outcome::Failed(why)) if why.contains("flow control")));
}

#[test]
fn realtime_steps_come_at_their_scheduled_times() {
    let mut a = Agent::new(1);
    let e = a.start(Clock::Realtime);
    assert!(e.contains(&Effect::Clock(Clock::Realtime)));
    assert!(states(&e).is_empty(), "step 0 is at 300 ms");
    assert_eq!(a.core.poll_timeout(), Some(a.at(300).at));
    assert!(states(&a.timeout(299)).is_empty());
    assert_eq!(states(&a.timeout(300)), vec![0]);
    assert_eq!(a.core.poll_timeout(), Some(a.at(310).at));
    assert!(states(&a.timeout(305)).is_empty(), "not due yet");
    assert_eq!(states(&a.timeout(310)), vec![1]);
    assert_eq!(a.core.poll_timeout(), Some(a.at(320).at));
}

#[test]
fn a_late_realtime_ship_makes_its_steps_up_one_timeout_at_a_time_and_counts_the_lateness() {
    let mut a = Agent::new(1);
    a.start(Clock::Realtime);
    a.timeout(step_ms(0));
    // Frozen until 350 ms: steps 1..=5 were due at 310..=350.
    let mut made_up = Vec::new();
    while a.core.poll_timeout() <= Some(a.at(350).at) {
        made_up.extend(states(&a.timeout(350)));
    }
    assert_eq!(made_up, vec![1, 2, 3, 4, 5]);
    assert_eq!(a.core.poll_timeout(), Some(a.at(step_ms(6)).at));
    let c = a.core.counters_with(Measured::default());
    assert_eq!(c.tick_late_max_us, 40_000, "step 1 came 40 ms late");
    assert!(c.tick_late_p50_us <= 20_000 * 110 / 100, "{c:?}");
}

#[test]
fn a_ship_started_after_its_first_steps_time_starts_its_schedule_at_once() {
    let mut a = Agent::new(1);
    a.handle(Input::Coordinator(true), 0);
    a.handle(Input::Alive(3, true), 0);
    let start = ControlMsg::Start {
        clock: Clock::Realtime,
        time_warp: 10.0,
        t0_unix_ns: 1_000_000_000,
    };
    a.handle(Input::Control(start), 10);
    assert_eq!(a.core.poll_timeout(), Some(a.at(10).at));
    assert_eq!(states(&a.timeout(10)), vec![0]);
    let c = a.core.counters_with(Measured::default());
    assert_eq!(c.tick_late_max_us, 0, "the first offset is not lateness");
}

#[test]
fn realtime_sails_on_without_the_coordinator_to_the_orphan_end() {
    let mut a = Agent::new(2);
    a.start(Clock::Realtime);
    a.timeout(step_ms(0));
    a.handle(Input::Coordinator(false), step_ms(0) + 5);
    for k in 1..=100 {
        a.timeout(step_ms(k));
    }
    assert_eq!(a.core.ship().state().step, 100);
    assert!(a.core.outcome().is_none());
    a.timeout(step_ms(101));
    assert_eq!(a.core.outcome(), Some(&Outcome::CompletedAlone));
    assert_eq!(a.core.poll_timeout(), None);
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
    for k in 0..=150 {
        a.timeout(step_ms(k));
    }
    assert_eq!(
        a.core.ship().state().step,
        150,
        "past the orphan end: the coordinator is up"
    );
    let stop = Input::Control(ControlMsg::Stop { at_step: 120 });
    a.handle(stop, step_ms(150) + 5);
    assert_eq!(a.core.poll_timeout(), Some(a.at(step_ms(150) + 10_005).at));
    a.timeout(step_ms(151));
    assert_eq!(a.core.ship().state().step, 150, "no step after the stop");
    let reply = a.core.answer(
        RecordQuery::Steps { from: 100, to: 120 },
        Measured::default(),
        a.at(step_ms(152)),
    );
    assert_eq!(reply.states.len(), 21);
    let last = a.core.answer(
        RecordQuery::Final { at_step: 120 },
        Measured { peak_rss_kib: 1234 },
        a.at(step_ms(153)),
    );
    assert_eq!(
        last.counters.map(|c| (c.sent, c.peak_rss_kib)),
        Some((151, 1234))
    );
    a.handle(Input::Control(ControlMsg::Release), step_ms(154));
    assert_eq!(a.core.outcome(), Some(&Outcome::Completed));
}

#[test]
fn a_stopped_agent_leaves_when_its_coordinator_goes_or_after_the_handover() {
    let mut a = Agent::new(2);
    a.start(Clock::Realtime);
    a.handle(Input::Control(ControlMsg::Stop { at_step: 0 }), 100);
    a.handle(Input::Coordinator(false), 200);
    assert_eq!(a.core.outcome(), Some(&Outcome::Completed));
    let mut b = Agent::new(2);
    b.start(Clock::Realtime);
    b.handle(Input::Control(ControlMsg::Stop { at_step: 0 }), 100);
    b.core.answer(
        RecordQuery::Final { at_step: 0 },
        Measured::default(),
        b.at(200),
    );
    b.timeout(1100);
    assert!(b.core.outcome().is_none());
    b.timeout(1200);
    assert_eq!(b.core.outcome(), Some(&Outcome::Completed));
}

#[test]
fn an_interrupt_ends_the_agent_in_any_phase() {
    let mut a = Agent::new(1);
    a.handle(Input::Interrupt, 0);
    assert_eq!(a.core.outcome(), Some(&Outcome::Interrupted));
    let mut b = Agent::new(1);
    b.start(Clock::Lockstep);
    b.handle(Input::Interrupt, 50);
    assert_eq!(b.core.outcome(), Some(&Outcome::Interrupted));
}

#[test]
fn a_burst_of_late_steps_allows_its_largest_lateness_then_winds_down_on_time() {
    use super::step::catch_up;
    let dt = 0.05;
    // On time, nothing; half a period late is on time.
    assert_eq!(catch_up(0.0, 0.0, dt), 0.0);
    assert_eq!(catch_up(0.0, 0.5, dt), 0.0);
    // A stall of 12 periods: its first late step allows 12 steps, the burst's later
    // (less late) steps keep that.
    let mut allowed = catch_up(0.0, 12.0, dt);
    assert!((allowed - 0.6).abs() < 1e-12);
    for late in (1..12).rev() {
        allowed = catch_up(allowed, f64::from(late), dt);
        assert!((allowed - 0.6).abs() < 1e-12);
    }
    // Then a step less per step on time, down to nothing; NaN counts as on time.
    for k in 1..=12 {
        allowed = catch_up(allowed, if k % 2 == 0 { f64::NAN } else { 0.2 }, dt);
        assert!(
            (allowed - (0.6 - f64::from(k) * dt).max(0.0)).abs() < 1e-9,
            "{k}"
        );
    }
    // (0.6 less twelve 0.05s leaves a rounding's worth, gone at the next step.)
    assert!(allowed < 1e-12);
    assert_eq!(catch_up(allowed, 0.0, dt), 0.0);
}

#[test]
fn the_core_uses_no_tokio_zenoh_or_network_module() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/core");
    let mut read = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.file_name().is_some_and(|n| n == "tests.rs") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        for (i, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            for banned in ["tokio", "zenoh", "crate::net"] {
                assert!(
                    !code.contains(banned),
                    "{}:{}: {banned} in the core: {line}",
                    path.display(),
                    i + 1
                );
            }
        }
        read += 1;
    }
    assert!(read >= 4, "read {read} files of {}", dir.display());
}
