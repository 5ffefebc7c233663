//! The run's bookkeeping without zenoh: every sequence is fed by hand, with the time.

use std::sync::Arc;
use std::time::{Duration, Instant};

use shared::control::graph::ShipId;
use shared::control::ship::ShipEvent;
use shared::control::ship::ShipState;
use shared::protocol::events::Kind;
use shared::protocol::wire::{
    Clock, ControlMsg, EventMsg, RecordMsg, RecordQuery, RecordedEvent, RecordedState,
    ShipCounters, StateMsg,
};
use shared::run::scenario::Scenario;
use shared::run::world::World;

use super::super::report::End;
use super::{Action, Book, Input, Now, Settings};

/// Two followers and the leader (ship 3) past an island, 0.1 s steps: follower 1 hears the
/// leader, follower 2 hears follower 1 and the leader.
const FLEET: &str = include_str!("../../../../tests/fixtures/short.toml");

struct Run {
    book: Book,
    t0: Instant,
    /// Every step of the fleet as the simulator computes it.
    steps: Vec<Vec<ShipState>>,
}

impl Run {
    fn new(clock: Clock) -> Self {
        let s = Scenario::parse(FLEET).unwrap();
        let world = World::prepare(&s, s.build_map(None).unwrap()).unwrap();
        let mut steps = Vec::new();
        shared::run::sim::simulate(&s, &world, |states, _| steps.push(states.to_vec()));
        let settings = Settings {
            clock,
            time_warp: 10.0,
            ready_timeout: Duration::from_secs(30),
            orphan_end: 1000,
            orphan_timeout: Duration::from_secs(30),
        };
        let t0 = Instant::now();
        let book = Book::new(Arc::new(s), Arc::new(world), settings, at(t0, 0));
        Self { book, t0, steps }
    }

    fn at(&self, ms: u64) -> Now {
        at(self.t0, ms)
    }

    fn feed(&mut self, input: Input, ms: u64) -> Vec<Action> {
        let now = self.at(ms);
        self.book.handle(input, now);
        self.drain()
    }

    fn timeout(&mut self, ms: u64) -> Vec<Action> {
        let now = self.at(ms);
        self.book.handle_timeout(now);
        self.drain()
    }

    fn drain(&mut self) -> Vec<Action> {
        std::iter::from_fn(|| self.book.poll()).collect()
    }

    /// Every ship alive and ready: the run starts.
    fn start(&mut self) -> Vec<Action> {
        let mut out = Vec::new();
        for ship in 1..=3 {
            out.extend(self.feed(Input::Alive { ship, up: true }, 10));
            let ready = Input::Event {
                ship,
                step: 0,
                t: 0.0,
                msg: EventMsg::Ready,
            };
            out.extend(self.feed(ready, 20));
        }
        out
    }

    /// The states of step `k` of the given ships.
    fn step(&mut self, k: usize, ships: &[ShipId], ms: u64) -> Vec<Action> {
        let states: Vec<ShipState> = (self.steps[k].iter())
            .filter(|s| ships.contains(&s.ship))
            .copied()
            .collect();
        let mut out = Vec::new();
        for st in states {
            out.extend(self.feed(Input::State(st), ms));
        }
        out
    }
}

fn at(t0: Instant, ms: u64) -> Now {
    Now {
        at: t0 + Duration::from_millis(ms),
        unix_ns: 1_000_000_000 + ms * 1_000_000,
    }
}

fn recorded(actions: &[Action]) -> Vec<u64> {
    (actions.iter())
        .filter_map(|a| match a {
            Action::Record(states) => Some(states[0].step),
            _ => None,
        })
        .collect()
}

fn events(actions: &[Action]) -> Vec<(Option<ShipId>, Kind)> {
    (actions.iter())
        .filter_map(|a| match a {
            Action::Event(r) => Some((r.ship, r.kind)),
            _ => None,
        })
        .collect()
}

/// Ship `ship`'s final handover: its counters (and no event).
fn finished(ship: ShipId) -> Input {
    Input::Record {
        ship,
        query: RecordQuery::Final { at_step: 0 },
        msg: Box::new(RecordMsg {
            states: Vec::new(),
            events: Vec::new(),
            counters: Some(ShipCounters::default()),
            links: Vec::new(),
            more: false,
        }),
        bytes: 10,
    }
}

fn fetches(actions: &[Action]) -> Vec<(ShipId, RecordQuery)> {
    (actions.iter())
        .filter_map(|a| match a {
            Action::Fetch { ship, query } => Some((*ship, *query)),
            _ => None,
        })
        .collect()
}

#[test]
fn the_run_starts_once_every_ship_is_alive_and_has_the_map() {
    let mut run = Run::new(Clock::Realtime);
    let a = run.feed(Input::Alive { ship: 1, up: true }, 5);
    assert!(a.is_empty() && !run.book.started());
    assert!(run.book.status(1).is_err(), "no status before the start");
    let a = run.start();
    let start = a.iter().find_map(|a| match a {
        Action::Publish(ControlMsg::Start {
            clock, t0_unix_ns, ..
        }) => Some((*clock, *t0_unix_ns)),
        _ => None,
    });
    // Step 0 is 300 ms after the start command, in Unix time.
    assert_eq!(
        start,
        Some((Clock::Realtime, 1_000_000_000 + 20_000_000 + 300_000_000))
    );
    assert!(a.contains(&Action::Started));
    assert!(run.book.status(1).is_ok());
}

#[test]
fn ships_not_ready_in_time_are_named() {
    let mut run = Run::new(Clock::Lockstep);
    run.feed(Input::Alive { ship: 1, up: true }, 5);
    run.timeout(31_000);
    let err = run.book.outcome().unwrap().clone().unwrap_err();
    assert!(
        err.contains("1 (alive, no map yet)") && err.contains("2 (not alive)"),
        "{err}"
    );
}

#[test]
fn an_agent_that_exits_or_fails_before_the_start_fails_the_run() {
    let mut run = Run::new(Clock::Lockstep);
    run.feed(
        Input::Exited {
            ship: 2,
            status: "exit status: 1".into(),
        },
        5,
    );
    assert!(run.book.outcome().unwrap().is_err());
    let mut run = Run::new(Clock::Lockstep);
    let failed = Input::Event {
        ship: 1,
        step: 0,
        t: 0.0,
        msg: EventMsg::Failed {
            message: "no map".into(),
        },
    };
    run.feed(failed, 5);
    let err = run.book.outcome().unwrap().clone().unwrap_err();
    assert!(err.contains("ship 1 failed: no map"), "{err}");
}

#[test]
fn complete_steps_are_recorded_in_order_and_the_frontier_follows() {
    let mut run = Run::new(Clock::Lockstep);
    run.start();
    // Step 1 of everyone before step 0 of ship 2: nothing is recorded until step 0 is whole.
    let mut a = run.step(0, &[1, 3], 50);
    a.extend(run.step(1, &[1, 2, 3], 50));
    assert!(recorded(&a).is_empty());
    a.extend(run.step(0, &[2], 60));
    assert_eq!(recorded(&a), vec![0, 1]);
    let mut all = Vec::new();
    for k in 2..40 {
        all.extend(run.step(k, &[1, 2, 3], 100));
    }
    let frontiers: Vec<u64> = (all.iter())
        .filter_map(|a| match a {
            Action::Publish(ControlMsg::Frontier { step }) => Some(*step),
            _ => None,
        })
        .collect();
    assert_eq!(frontiers, vec![31], "every 32 recorded steps");
}

#[test]
fn a_dead_ship_stops_holding_the_others_back_and_is_taken_back_when_heard() {
    let mut run = Run::new(Clock::Realtime);
    run.start();
    run.step(0, &[1, 2, 3], 400);
    let a = run.feed(Input::Alive { ship: 2, up: false }, 410);
    assert!(a
        .iter()
        .any(|a| matches!(a, Action::Say(l) if l.contains("ship 2 (follower) died at step 1"))));
    assert_eq!(events(&a), vec![(Some(2), Kind::ShipDead)]);
    let a = run.step(1, &[1, 3], 420);
    assert_eq!(recorded(&a), vec![1], "step 1 goes without ship 2");
    // Ship 2 speaks again at step 3: step 2 goes without it, step 3 waits for it.
    let mut a = run.step(3, &[2], 430);
    assert_eq!(events(&a), vec![(Some(2), Kind::ShipRejoined)]);
    a.extend(run.step(2, &[1, 3], 440));
    a.extend(run.step(3, &[1, 3], 450));
    assert_eq!(recorded(&a), vec![2, 3]);
    let report = run.book.report(End::Interrupted, true);
    assert_eq!(report.dead_ships.len(), 1);
    assert_eq!(
        (report.dead_ships[0].ship, report.dead_ships[0].step),
        (2, 1)
    );
}

#[test]
fn a_thawed_ship_making_up_its_ticks_is_not_waited_for_until_it_reaches_the_front() {
    // 0.1 s steps, max_age 0.5 s: a ship within 5 steps of the front is caught up.
    let mut run = Run::new(Clock::Realtime);
    run.start();
    run.step(0, &[1, 2, 3], 320);
    // Ship 2 freezes after step 0; the others sail on and it goes silent.
    for k in 1..=10 {
        run.step(k, &[1, 3], 320 + 10 * k as u64);
    }
    let a = run.timeout(900);
    assert_eq!(recorded(&a), (1..=10).collect::<Vec<_>>(), "{a:?}");
    // Thawed, it publishes its missed steps in a burst, from step 1 on.
    let a = run.step(1, &[2], 910);
    assert_eq!(events(&a), vec![(Some(2), Kind::ShipRejoined)]);
    let a = run.step(11, &[1, 3], 920);
    assert_eq!(recorded(&a), vec![11], "the burst is not waited for");
    let mut a = Vec::new();
    for k in 2..=6 {
        a.extend(run.step(k, &[2], 930));
    }
    assert_eq!(recorded(&run.step(12, &[1, 3], 935)), vec![12]);
    // Within max_age of the front it is waited for again, though each of its states
    // still comes after the others' of the same step.
    for k in 7..=12 {
        a.extend(run.step(k, &[2], 940));
    }
    assert!(recorded(&a).is_empty(), "{a:?}");
    assert!(recorded(&run.step(13, &[1, 3], 950)).is_empty());
    assert_eq!(recorded(&run.step(13, &[2], 960)), vec![13]);
    assert!(
        (0..=13).all(|k| run.book.ships[1].have.contains(k)),
        "every step of ship 2 is in the telemetry"
    );
}

#[test]
fn a_ship_that_dies_while_catching_up_is_not_called_silent_after() {
    let mut run = Run::new(Clock::Realtime);
    run.start();
    run.step(0, &[1, 2, 3], 320);
    for k in 1..=10 {
        run.step(k, &[1, 3], 320 + 10 * k as u64);
    }
    run.timeout(900);
    run.step(1, &[2], 910);
    let a = run.feed(Input::Alive { ship: 2, up: false }, 920);
    assert_eq!(events(&a), vec![(Some(2), Kind::ShipDead)]);
    // The others go on being heard; ship 2 is not.
    let mut a = Vec::new();
    for k in 11..=20 {
        a.extend(run.step(k, &[1, 3], 920 + 100 * (k as u64 - 10)));
    }
    a.extend(run.timeout(2100));
    assert!(events(&a).is_empty(), "{a:?}");
}

#[test]
fn a_silent_ship_is_noticed_after_its_limit() {
    // Realtime at warp 10: max_age 0.5 s simulated is 50 ms of wall time, so the 0.5 s
    // floor applies; ships are heard from 300 ms after the start on.
    let mut run = Run::new(Clock::Realtime);
    run.start();
    run.step(0, &[1, 2, 3], 320);
    let quiet = run.timeout(800);
    assert!(events(&quiet).is_empty(), "within the limit: {quiet:?}");
    let a = run.timeout(830);
    let silent: Vec<_> = events(&a)
        .into_iter()
        .filter(|(_, k)| *k == Kind::ShipSilent)
        .collect();
    assert_eq!(silent.len(), 3, "{a:?}");
}

#[test]
fn a_fleet_out_of_reach_is_waited_for_until_it_would_end_on_its_own() {
    // Every ship silent: the coordinator's own link may be the one cut. Ships alone end
    // at step 1000, i.e. 10 s of wall time at warp 10 after step 0 (20 ms + 300 ms).
    let mut run = Run::new(Clock::Realtime);
    run.start();
    run.step(0, &[1, 2, 3], 320);
    run.timeout(900);
    assert!(run.book.outcome().is_none());
    let stop = |a: &[Action]| {
        a.iter()
            .any(|a| matches!(a, Action::Publish(ControlMsg::Stop { .. })))
    };
    assert!(
        !stop(&run.timeout(12_000)),
        "not before the ships would have ended"
    );
    let a = run.timeout(15_400);
    assert!(
        stop(&a)
            && a.iter()
                .any(|a| matches!(a, Action::Say(l) if l.contains("fleet is lost"))),
        "{a:?}"
    );
    let asked: Vec<ShipId> = fetches(&a)
        .iter()
        .filter(|(_, q)| matches!(q, RecordQuery::Final { .. }))
        .map(|(s, _)| *s)
        .collect();
    assert_eq!(
        asked,
        vec![1, 2, 3],
        "silent but alive: each is asked for its handover"
    );
    for ship in 1..=3 {
        run.feed(finished(ship), 15_500);
    }
    assert_eq!(run.book.outcome(), Some(&Ok(End::FleetLost)));
}

#[test]
fn a_fleet_whose_agents_have_all_exited_is_lost_at_once() {
    let mut run = Run::new(Clock::Realtime);
    run.start();
    run.step(0, &[1, 2, 3], 320);
    for ship in 1..=3 {
        run.feed(
            Input::Exited {
                ship,
                status: "signal: 9".into(),
            },
            400,
        );
    }
    for ship in 1..=3 {
        run.feed(Input::Alive { ship, up: false }, 400);
    }
    assert_eq!(run.book.outcome(), Some(&Ok(End::FleetLost)));
}

#[test]
fn a_lockstep_ship_held_back_by_the_frontier_is_not_silent() {
    let mut run = Run::new(Clock::Lockstep);
    run.start();
    // Ship 1 runs to the window's edge (frontier 0: step 255) while ship 2 is stuck at 0.
    run.step(0, &[1, 2, 3], 100);
    for k in 1..=255 {
        run.step(k, &[1, 3], 100);
    }
    let a = run.timeout(5_000);
    let silent: Vec<_> = events(&a)
        .into_iter()
        .filter(|(_, k)| *k == Kind::ShipSilent)
        .collect();
    assert_eq!(
        silent,
        vec![(Some(2), Kind::ShipSilent)],
        "only the one not at the edge"
    );
}

#[test]
fn the_end_rule_stops_the_fleet_and_the_counters_are_collected_before_release() {
    let mut run = Run::new(Clock::Lockstep);
    run.start();
    let last = run.steps.len() - 1;
    let mut a = Vec::new();
    for k in 0..=last {
        a.extend(run.step(k, &[1, 2, 3], 1000));
    }
    assert!(a.contains(&Action::Publish(ControlMsg::Stop {
        at_step: last as u64
    })));
    assert!(run.book.outcome().is_none(), "waiting for the counters");
    run.feed(finished(1), 1100);
    run.feed(finished(2), 1100);
    let a = run.feed(finished(3), 1100);
    assert!(a.contains(&Action::Publish(ControlMsg::Release)));
    assert_eq!(run.book.outcome(), Some(&Ok(End::Settled)));
    let report = run.book.report(End::Settled, true);
    assert_eq!(report.base.steps, last as u64);
    assert!(report.base.reached_goal);
}

#[test]
fn a_ship_gone_before_its_handover_is_not_waited_for() {
    let mut run = Run::new(Clock::Lockstep);
    run.start();
    run.step(0, &[1, 2, 3], 100);
    run.feed(Input::Interrupt, 200);
    run.feed(finished(1), 210);
    run.feed(finished(3), 210);
    assert!(run.book.outcome().is_none(), "ship 2 may still hand over");
    let a = run.feed(Input::Alive { ship: 2, up: false }, 220);
    assert!(a.contains(&Action::Publish(ControlMsg::Release)));
    assert_eq!(run.book.outcome(), Some(&Ok(End::Interrupted)));
}

#[test]
fn the_stop_is_repeated_until_the_handovers_are_in_and_gives_up_after_its_deadline() {
    let mut run = Run::new(Clock::Lockstep);
    run.start();
    run.step(0, &[1, 2, 3], 100);
    run.feed(Input::Interrupt, 200);
    let stops = |a: &[Action]| {
        a.iter()
            .filter(|a| matches!(a, Action::Publish(ControlMsg::Stop { .. })))
            .count()
    };
    assert_eq!(stops(&run.timeout(600)), 0);
    assert_eq!(stops(&run.timeout(710)), 1, "again after half a second");
    assert!(run.book.outcome().is_none());
    run.timeout(10_300);
    assert_eq!(run.book.outcome(), Some(&Ok(End::Interrupted)));
    assert!(run
        .book
        .report(End::Interrupted, true)
        .agents
        .iter()
        .all(|a| a.counters.is_none()));
}

#[test]
fn ship_events_wait_for_their_step_and_those_past_the_end_are_dropped() {
    let mut run = Run::new(Clock::Lockstep);
    run.start();
    let lost = |step| Input::Event {
        ship: 1,
        step,
        t: step as f64 * 0.1,
        msg: EventMsg::Ship(shared::control::ship::ShipEvent::LinkLost { from: 3 }),
    };
    assert!(events(&run.feed(lost(1), 50)).is_empty());
    run.feed(lost(5), 50);
    let mut a = run.step(0, &[1, 2, 3], 60);
    a.extend(run.step(1, &[1, 2, 3], 60));
    assert_eq!(events(&a), vec![(Some(1), Kind::LinkLost { from: 3 })]);
    run.feed(Input::Interrupt, 70);
    // Ship 1's own list has both; only the recorded step's is part of the run.
    let own = |step| RecordedEvent {
        step,
        t: step as f64 * 0.1,
        event: ShipEvent::LinkLost { from: 3 },
    };
    let mut last = finished(1);
    if let Input::Record { msg, .. } = &mut last {
        msg.events = vec![own(1), own(5)];
    }
    run.feed(last, 80);
    for ship in 2..=3 {
        run.feed(finished(ship), 80);
    }
    let lines = run.book.events();
    assert_eq!(lines.len(), 1, "step 5 was never recorded: {lines:?}");
    assert_eq!(run.book.report(End::Interrupted, true).events, 1);
}

/// Ship `ship`'s states of steps `from..=to` as its record has them.
fn record_of(run: &Run, ship: ShipId, from: u64, to: u64) -> Input {
    let states = (from..=to)
        .map(|k| {
            let s = run.steps[k as usize][ship as usize - 1];
            RecordedState {
                step: s.step,
                t: s.t,
                state: StateMsg::from_state(&s),
            }
        })
        .collect();
    Input::Record {
        ship,
        query: RecordQuery::Steps { from, to },
        msg: Box::new(RecordMsg {
            states,
            events: Vec::new(),
            counters: None,
            links: Vec::new(),
            more: false,
        }),
        bytes: 100,
    }
}

#[test]
fn a_ship_heard_again_after_a_cut_hands_over_what_the_coordinator_missed() {
    let mut run = Run::new(Clock::Realtime);
    run.start();
    for k in 0..3 {
        run.step(k, &[1, 2, 3], 320);
    }
    // Ship 2's cable is cut after step 2: it goes silent, the others go on.
    for k in 3..10 {
        run.step(k, &[1, 3], 890);
    }
    let silent = events(&run.timeout(900));
    assert_eq!(silent, vec![(Some(2), Kind::ShipSilent)]);
    // It is heard again at step 10: its steps 3..=9 are asked of its record.
    let a = run.step(10, &[2], 1000);
    assert_eq!(
        fetches(&a),
        vec![(2, RecordQuery::Steps { from: 3, to: 9 })]
    );
    run.step(10, &[1, 3], 1000);
    run.feed(record_of(&run, 2, 3, 9), 1010);
    let back: Vec<(u64, ShipId)> = run.book.backfill().map(|s| (s.step, s.ship)).collect();
    assert_eq!(back, (3..10).map(|k| (k, 2)).collect::<Vec<_>>());
    assert_eq!(run.book.report(End::Interrupted, true).late_rows, 7);
    assert_eq!(run.book.report(End::Interrupted, true).handover_bytes, 100);
}

#[test]
fn a_state_lost_on_the_way_is_fetched_from_the_ships_record() {
    let mut run = Run::new(Clock::Realtime);
    run.start();
    run.step(0, &[1, 2, 3], 320);
    // Ship 1's state of step 1 never arrives; its steps 2 and 3 do.
    run.step(1, &[2, 3], 330);
    run.step(2, &[1, 2, 3], 330);
    let a = run.step(3, &[1, 2, 3], 340);
    assert!(recorded(&a).is_empty(), "step 1 waits for ship 1");
    assert!(
        fetches(&run.timeout(360)).is_empty(),
        "within the 50 ms a reordering may take"
    );
    let a = run.timeout(420);
    assert_eq!(
        fetches(&a),
        vec![(1, RecordQuery::Steps { from: 1, to: 2 })]
    );
    let a = run.feed(record_of(&run, 1, 1, 2), 430);
    assert_eq!(
        recorded(&a),
        vec![1, 2, 3],
        "the step completes from the record"
    );
    assert_eq!(
        run.book.backfill().count(),
        0,
        "nothing had been written without it"
    );
}

#[test]
fn a_stop_someone_else_sent_ends_the_run_as_stopped_externally() {
    let mut run = Run::new(Clock::Lockstep);
    run.start();
    run.step(0, &[1, 2, 3], 100);
    let a = run.feed(Input::Stop, 110);
    assert_eq!(fetches(&a).len(), 3);
    for ship in 1..=3 {
        run.feed(finished(ship), 120);
    }
    assert_eq!(run.book.outcome(), Some(&Ok(End::StoppedExternally)));
}

#[test]
fn start_is_repeated_until_every_ship_is_heard_and_the_frontier_in_lockstep() {
    let mut run = Run::new(Clock::Lockstep);
    run.start();
    let starts = |a: &[Action]| {
        a.iter()
            .filter(|a| matches!(a, Action::Publish(ControlMsg::Start { .. })))
            .count()
    };
    let frontiers = |a: &[Action]| {
        a.iter()
            .filter(|a| matches!(a, Action::Publish(ControlMsg::Frontier { .. })))
            .count()
    };
    let a = run.timeout(530);
    assert_eq!((starts(&a), frontiers(&a)), (1, 1));
    run.step(0, &[1, 2, 3], 600);
    let a = run.timeout(1040);
    assert_eq!(
        (starts(&a), frontiers(&a)),
        (0, 1),
        "everyone heard: no more starts"
    );
}

#[test]
fn a_forged_state_that_teleports_a_ship_is_refused_and_counted() {
    let mut run = Run::new(Clock::Lockstep);
    run.start();
    for k in 0..3 {
        run.step(k, &[1, 2, 3], 100 + k as u64 * 10);
    }
    // Ship 2's next step, 100 m away from where it was.
    let mut forged = run.steps[3][1];
    assert_eq!(forged.ship, 2);
    forged.pos.y += 100.0;
    let out = run.feed(Input::State(forged), 200);
    assert!(
        out.iter()
            .any(|a| matches!(a, Action::Warn(w) if w.contains("ship 2 at step 3"))),
        "{out:?}"
    );
    assert_eq!(run.book.counts.implausible, 1);
    // The real state of that step is still taken, and the step recorded.
    let out = run.step(3, &[1, 2, 3], 210);
    assert_eq!(recorded(&out), vec![3]);
}

#[test]
fn counters_whose_handover_was_lost_are_taken_from_the_ships_record() {
    let mut run = Run::new(Clock::Lockstep);
    run.start();
    run.step(0, &[1, 2, 3], 60);
    run.feed(Input::Interrupt, 70);
    run.feed(finished(1), 80);
    run.feed(finished(3), 80);
    assert_eq!(run.book.without_final_counters(), vec![2]);
    let counters = ShipCounters {
        sent: 7,
        ..ShipCounters::default()
    };
    run.book.final_from_record(2, counters, Vec::new());
    assert!(run.book.without_final_counters().is_empty());
    let report = run.book.report(End::Interrupted, true);
    assert_eq!(report.messages_sent, 7, "the record's count is in the sums");
    // A late handover does not overwrite what was taken; the record's is not taken twice.
    run.book
        .final_from_record(2, ShipCounters::default(), Vec::new());
    assert_eq!(run.book.report(End::Interrupted, true).messages_sent, 7);
}

#[test]
fn the_next_timeout_is_the_ready_gates_then_none_while_recording_then_the_stops() {
    let mut run = Run::new(Clock::Lockstep);
    assert_eq!(run.book.poll_timeout(), Some(run.at(30_000).at));
    run.start();
    assert_eq!(run.book.poll_timeout(), None);
    run.step(0, &[1, 2, 3], 100);
    run.feed(Input::Interrupt, 200);
    assert_eq!(
        run.book.poll_timeout(),
        Some(run.at(10_200).at),
        "the handovers are awaited 10 s at most"
    );
}
