//! The ship state machine: waiting, realtime freshness, loss, hold, safe stop, recovery.

use super::*;
use crate::control::faults::FaultPlan;
use crate::control::formation::AdaptParams;
use crate::geometry::field::PotentialParams;
use crate::geometry::map::GridMap;

fn open_fields() -> Arc<Fields> {
    let map = GridMap::from_obstacles(100.0, 100.0, 1.0, &[]).unwrap();
    Arc::new(Fields::new(&map, PotentialParams::default()))
}

fn params(normal: Vec2) -> FollowerParams {
    FollowerParams::new(
        normal,
        normal,
        AdaptParams::default(),
        1.0,
        8.0,
        crate::control::formation::Frame::World,
    )
}

fn straight() -> Arc<TimedPath> {
    Arc::new(TimedPath::from_polyline(
        vec![Vec2::new(50.0, 50.0), Vec2::new(90.0, 50.0)],
        1.0,
    ))
}

/// Follower 1 hearing ships 2 and 3 (3 is the leader).
fn follower(links: &[(ShipId, f64)], policy: LinkPolicy) -> Ship {
    let setup = FollowerSetup {
        id: 1,
        start: Vec2::zeros(),
        params: params(Vec2::new(-1.0, 0.0)),
        links: links.to_vec(),
        fields: open_fields(),
        reference: straight(),
        leader: 3,
    };
    Ship::follower(setup, 0.1, policy)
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
    let mut f = follower(&[(2, 1.0), (3, 1.0)], LinkPolicy::default());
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
    let next = follower_step(
        fields.repulsive_force(own.pos),
        0.0,
        &p,
        0.1,
        &own,
        [(1.0, &leader)],
    );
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
    let mut f = follower(&[(2, 1.0), (3, 1.0)], LinkPolicy::default());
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
    let only_2 = follower_step(
        fields.repulsive_force(before.pos),
        0.0,
        &params,
        0.1,
        &before,
        [(1.0, &at(2, 6, 11.0))],
    );
    assert_eq!(next.pos, only_2.pos, "η over the live link only");
    assert_eq!(next.mode, Mode::Degraded, "ship 2 still reaches the leader");
    let ev: Vec<ShipEvent> = f.take_events().into_iter().map(|e| e.event).collect();
    assert_eq!(ev, vec![ShipEvent::LinkLost { from: 3 }]);
}

#[test]
fn lost_message_is_replaced_by_the_extrapolated_last_state() {
    let mut plan = FaultPlan::none(0);
    plan.outages.push(crate::control::faults::Outage {
        scope: crate::control::faults::Scope::Link { from: 3, to: 1 },
        from: 0.05,
        to: 0.25,
    });
    let comms = LinkPolicy {
        faults: Arc::new(plan),
        ..LinkPolicy::default()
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
    let mut reference = follower(&[(3, 1.0)], LinkPolicy::default());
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
    let comms = LinkPolicy {
        max_age: 0.3,
        hold_time: 1.0,
        faults: Arc::new(FaultPlan::none(0)),
        max_speed: f64::INFINITY,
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
    let mut f = follower(&[(2, 1.0), (3, 1.0)], LinkPolicy::default());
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
    let comms = LinkPolicy {
        faults: Arc::new(plan),
        ..LinkPolicy::default()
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

#[test]
fn a_neighbour_state_implying_a_jump_faster_than_any_ship_is_refused_and_counted() {
    // 10 m/s at dt 0.1: one step reaches 1 m, ten steps 10 m.
    let policy = LinkPolicy {
        max_speed: 10.0,
        ..LinkPolicy::default()
    };
    let mut f = follower(&[(3, 1.0)], policy);
    assert_eq!(f.receive(at(3, 0, 5.0)), Receipt::Accepted);
    assert!(f.step().is_some(), "step 0 used: the reference");
    assert_eq!(f.receive(at(3, 1, 5.9)), Receipt::Accepted);
    // A forged state "teleporting" the leader 40 m is never stored.
    assert_eq!(f.receive(at(3, 2, 45.0)), Receipt::Implausible);
    // Nor one whose time is not its step's (it would hold up a realtime inbox).
    let mut late = at(3, 2, 6.5);
    late.t += 1000.0;
    assert_eq!(f.receive(late), Receipt::Implausible);
    // Far ahead, a long way off looks reachable when it comes...
    assert_eq!(f.receive(at(3, 40, 40.0)), Receipt::Accepted);
    assert_eq!(f.receive(at(3, 12, f64::NAN)), Receipt::Implausible);
    // ... but its step comes after the real states', and it is refused then.
    for k in 1..40 {
        let x = 5.9 + 0.1 * (k - 1) as f64;
        if k > 1 {
            assert_eq!(f.receive(at(3, k, x)), Receipt::Accepted, "step {k}");
        }
        assert!(f.step().is_some());
    }
    assert!(f.step().is_some(), "step 40: the forgery is judged");
    let stats = f.link_stats()[0];
    assert_eq!(stats.implausible, 4, "{stats:?}");
    // A neighbour whose liveliness went may come back anywhere (a restarted ship).
    f.set_neighbour_alive(3, false);
    assert_eq!(f.receive(at(3, 60, 90.0)), Receipt::Accepted);
}

/// The reach test without its square root where it cannot matter gives the plain test's
/// answer: near the edge of the reach (along axes and diagonals, a few ulps either side),
/// far inside and outside, with NaN, infinite and negative inputs.
#[test]
fn a_plausible_move_is_the_plain_distance_test() {
    let plain = |from: (u64, Vec2), to: (u64, Vec2), max_speed: f64, dt: f64| {
        if !max_speed.is_finite() {
            return true;
        }
        let steps = to.0.abs_diff(from.0) as f64;
        let reach = max_speed * steps * dt * (1.0 + 1e-6) + 1e-6;
        (to.1 - from.1).norm() <= reach
    };
    let mut x: u64 = 0x1234_5678_9abc_def1;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let mut near_edge = 0;
    for i in 0..300_000u64 {
        let (max_speed, dt) = match i % 5 {
            0 => (-1.0, 0.05),
            1 => (f64::NAN, 0.05),
            _ => (
                (next() % 1000) as f64 / 100.0,
                [0.05, 0.01, 0.1][(i % 3) as usize],
            ),
        };
        let steps = next() % 4;
        let reach = max_speed * steps as f64 * dt * (1.0 + 1e-6) + 1e-6;
        let angle = (next() % 8) as f64 * std::f64::consts::FRAC_PI_4;
        let r = match i % 4 {
            0 => f64::from_bits(reach.to_bits().wrapping_add((next() % 9).wrapping_sub(4))),
            1 => reach * (1.0 - 1e-9) * (1.0 + ((next() % 9) as f64 - 4.0) * 1e-16),
            2 => (next() % 10_000) as f64 / 100.0,
            _ => f64::from_bits(next()),
        };
        let from = (100 + next() % 5, Vec2::new(12.5, -3.0));
        let to = (
            from.0 + steps,
            from.1 + Vec2::new(r * angle.cos(), r * angle.sin()),
        );
        near_edge += usize::from(i % 4 < 2);
        assert_eq!(
            plausible_move(from, to, max_speed, dt),
            plain(from, to, max_speed, dt),
            "{from:?} -> {to:?} at {max_speed} m/s"
        );
    }
    assert!(near_edge > 100_000);
}

/// A ship catching up on late ticks allows its neighbours' states the time it was behind,
/// for that step only; on time, `max_age` alone.
#[test]
fn a_ship_catching_up_its_clock_keeps_the_neighbours_it_could_not_hear() {
    let mut f = follower(&[(2, 1.0), (3, 1.0)], LinkPolicy::default());
    f.receive(at(2, 0, 11.0));
    f.receive(at(3, 0, -9.0));
    f.step_latest();
    for k in 1..6 {
        f.receive(at(2, k, 11.0));
        f.step_latest();
    }
    // Step 6: ship 3's state is 0.6 s old, 0.1 s over max_age (0.5 s).
    f.receive(at(2, 6, 11.0));
    let mut late = f.clone();
    assert_eq!(late.step_latest_catching_up(0.15).mode, Mode::Normal);
    assert!(
        late.take_events().is_empty(),
        "no link lost while catching up"
    );
    // NaN and negative lateness allow nothing more; the next step, on time, neither.
    let mut nan = f.clone();
    assert_eq!(nan.step_latest_catching_up(f64::NAN).mode, Mode::Degraded);
    let mut negative = f.clone();
    assert_eq!(negative.step_latest_catching_up(-1.0).mode, Mode::Degraded);
    late.receive(at(2, 7, 11.0));
    assert_eq!(late.step_latest().mode, Mode::Degraded);
    // Exactly as much more as it was behind: 0.3 s keeps 3's state up to 0.8 s old (3's
    // state is 0.6 s old at step 6, 0.8 s at 8).
    let mut behind = f.clone();
    for k in 6..9 {
        assert_eq!(
            behind.step_latest_catching_up(0.3).mode,
            Mode::Normal,
            "step {k}"
        );
        behind.receive(at(2, k + 1, 11.0));
    }
    assert_eq!(behind.step_latest_catching_up(0.3).mode, Mode::Degraded);
}
