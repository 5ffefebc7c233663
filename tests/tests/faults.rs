//! Fault injection and real failures end to end: seeded loss, bursts and outages equal
//! the simulator in lockstep, blackouts hold then recover, killed and frozen ships are
//! noticed, restarted ones rejoin, live fault commands reach the fleet.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use shoal_tests::*;

fn simulate_with(scenario: &std::path::Path, extra: &[&str]) -> tempfile::TempDir {
    let out = tempfile::tempdir().unwrap();
    let mut args = vec![
        "simulate",
        scenario.to_str().unwrap(),
        "--out",
        out.path().to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = coordinator(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

fn injected(sum: &serde_json::Value) -> (u64, u64) {
    sum["links"]
        .as_array()
        .unwrap()
        .iter()
        .fold((0, 0), |(d, r), l| {
            (
                d + l["dropped_injected"].as_u64().unwrap(),
                r + l["received"].as_u64().unwrap(),
            )
        })
}

/// Measured on thesis-4-case1 (seed 1): the final formation error against S1 is
/// 0.085, 0.085, 0.090, 0.082 m at 0, 10, 30, 50 % loss (the end rule stops within
/// 0.1 m of the current deviation); asserted below 0.3 m.
#[test]
fn random_loss_up_to_half_keeps_the_fleet_safe_and_is_reproducible() {
    let scenario = config("thesis-4-case1.toml");
    for drop in ["0", "0.1", "0.3", "0.5"] {
        let a = simulate_with(&scenario, &["--drop", drop, "--seed", "1"]);
        let sum = summary(a.path());
        assert_eq!(sum["reached_goal"], true, "drop {drop}");
        assert_eq!(sum["obstacle_collisions"], 0, "drop {drop}");
        assert_eq!(sum["ship_collisions"], 0, "drop {drop}");
        let err = sum["final_formation_error_m"].as_f64().unwrap();
        assert!(err < 0.3, "drop {drop}: final formation error {err}");
        // Every message sent on a link is counted at most once at its receiver.
        for l in sum["links"].as_array().unwrap() {
            let n = |k: &str| l[k].as_u64().unwrap();
            assert!(n("received") + n("missing") <= n("sent"), "{l}");
            assert!(n("dropped_injected") <= n("received"), "{l}");
        }
        let (dropped, received) = injected(&sum);
        let p: f64 = drop.parse().unwrap();
        let sd = (p * (1.0 - p) * received as f64).sqrt();
        assert!(
            (dropped as f64 - p * received as f64).abs() <= 5.0 * sd + 1.0,
            "drop {drop}: {dropped} of {received} dropped"
        );
        // The same seed gives the same losses, value for value.
        let again = simulate_with(&scenario, &["--drop", drop, "--seed", "1"]);
        assert_same_telemetry(a.path(), again.path());
        if p > 0.0 {
            let other = simulate_with(&scenario, &["--drop", drop, "--seed", "2"]);
            let (d2, _) = injected(&summary(other.path()));
            let t1 = std::fs::read_to_string(a.path().join("telemetry.csv")).unwrap();
            let t2 = std::fs::read_to_string(other.path().join("telemetry.csv")).unwrap();
            assert!(
                t1 != t2 && d2 != dropped,
                "drop {drop}: another seed must lose other messages"
            );
        }
    }
}

#[test]
fn lockstep_run_with_faults_equals_simulate_with_the_same_faults() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let scenario = case1_with_comms(
        dir.path(),
        "drop = 0.3\nburst = { p_enter = 0.01, p_leave = 0.3 }\noutages = [{ ship = 4, from = 100.0, to = 103.0 }]",
    );
    let sim = simulate_with(&scenario, &[]);
    let out = tempfile::tempdir().unwrap();
    let o = wait_with_deadline(
        spawn_run(&scenario, out.path(), free_port(), &[]),
        "faulty run",
        300,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_telemetry(sim.path(), out.path());
    let key = |e: &serde_json::Value| e.to_string();
    let mut a: Vec<String> = events(sim.path()).iter().map(key).collect();
    let mut b: Vec<String> = events(out.path()).iter().map(key).collect();
    a.sort();
    b.sort();
    assert!(!a.is_empty(), "the outage must show in the events");
    assert_eq!(a, b, "the ships report the same events in both");
}

#[test]
fn fifteen_second_blackout_of_a_follower_holds_then_recovers() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = case1_with_comms(
        dir.path(),
        "hold_time = 20.0\noutages = [{ ship = 2, from = 150.0, to = 165.0 }]",
    );
    let out = simulate_with(&scenario, &[]);
    let sum = summary(out.path());
    assert_eq!(sum["reached_goal"], true);
    assert_eq!(sum["obstacle_collisions"], 0);
    assert_eq!(sum["ship_collisions"], 0);
    let ship2 = &sum["ships"][1];
    assert!(
        ship2["final_formation_error_m"].as_f64().unwrap() < 0.3,
        "{ship2}"
    );
    let degraded = ship2["degraded_s"].as_f64().unwrap();
    assert!(
        (14.0..16.5).contains(&degraded),
        "ship 2 degraded for {degraded} s"
    );
    let ev = events(out.path());
    let of2: Vec<(&str, f64)> = ev
        .iter()
        .filter(|e| e["ship"] == 2)
        .map(|e| (e["event"].as_str().unwrap(), e["t"].as_f64().unwrap()))
        .collect();
    let at = |name: &str| of2.iter().find(|(n, _)| *n == name).map(|(_, t)| *t);
    // Links are lost once max_age (0.5 s) has passed, then the path to the leader.
    let lost = at("leader_path_lost").expect("path lost");
    assert!((150.0..151.0).contains(&lost), "{of2:?}");
    let back = at("leader_path_regained").expect("path regained");
    assert!((165.0..165.5).contains(&back), "{of2:?}");
    assert_eq!(
        of2.iter().filter(|(n, _)| *n == "link_lost").count(),
        2,
        "{of2:?}"
    );
    assert_eq!(
        of2.iter().filter(|(n, _)| *n == "link_restored").count(),
        2,
        "{of2:?}"
    );
    assert!(
        at("safe_stop").is_none(),
        "a 15 s blackout is inside hold_time: {of2:?}"
    );
    // Ship 3 hears ship 2: it lost that link but kept the leader.
    assert!(ev
        .iter()
        .any(|e| e["ship"] == 3 && e["event"] == "link_lost" && e["from"] == 2));
    // During the blackout ship 2 was holding (mode 2) on the planned reference.
    let hold_rows = telemetry_rows(out.path())
        .into_iter()
        .filter(|(_, ship, f)| *ship == 2 && f[12] == "255" && f[11] == "2")
        .count();
    assert!(
        (280..320).contains(&hold_rows),
        "{hold_rows} rows of ship 2 in hold"
    );
}

fn kill_mid_run(
    ship: u32,
    scenario: &std::path::Path,
    out: &std::path::Path,
) -> (std::process::Output, Duration, String) {
    let port = free_port();
    let run = format!("kill{ship}-{port}");
    let mut child = spawn_run(scenario, out, port, &["--run", &run]);
    let mut lines = LineWatcher::stderr(&mut child);
    lines
        .wait_for("lockstep clock", Duration::from_secs(30))
        .expect("run started");
    let deadline = Instant::now() + Duration::from_secs(30);
    while std::fs::read_to_string(out.join("telemetry.csv")).map_or(0, |t| t.lines().count()) < 2000
    {
        assert!(Instant::now() < deadline, "no telemetry");
        std::thread::sleep(Duration::from_millis(50));
    }
    let pid = agent_pid(&run, ship).expect("the agent is running");
    let killed = Instant::now();
    signal(pid, "KILL");
    let seen = lines
        .wait_for(&format!("ship {ship} ("), Duration::from_secs(10))
        .unwrap_or_else(|| panic!("death not reported: {}", lines.text()));
    let o = wait_with_deadline(child, "coordinator after a kill", 300);
    (o, seen.saturating_duration_since(killed), lines.text())
}

#[test]
fn killed_follower_is_detected_within_a_second_and_the_rest_arrive_without_gaps() {
    let _serial = serial();
    let out = tempfile::tempdir().unwrap();
    let (o, detection, text) = kill_mid_run(2, &config("thesis-4-case1.toml"), out.path());
    assert!(o.status.success(), "{text}");
    assert!(
        detection < Duration::from_secs(1),
        "detected after {detection:?}"
    );
    let sum = summary(out.path());
    assert_eq!(sum["reached_goal"], true, "{sum}");
    assert_eq!(sum["obstacle_collisions"], 0);
    assert_eq!(sum["dead_ships"][0]["ship"], 2, "{sum}");
    // Every other ship has a row for every step.
    let rows = telemetry_rows(out.path());
    let steps = sum["steps"].as_u64().unwrap();
    let mut per_ship: BTreeMap<u32, Vec<u64>> = BTreeMap::new();
    for (step, ship, _) in &rows {
        per_ship.entry(*ship).or_default().push(*step);
    }
    for ship in [1, 3, 4, 5] {
        assert_eq!(
            per_ship[&ship],
            (0..=steps).collect::<Vec<_>>(),
            "ship {ship} has a gap"
        );
    }
    assert!(
        (per_ship[&2].len() as u64) < steps,
        "ship 2 stopped with its process"
    );
    let ev = events(out.path());
    assert!(ev
        .iter()
        .any(|e| e["ship"] == 2 && e["event"] == "ship_dead"));
    // Liveliness told ship 3 at once: it did not wait for a dead ship, so nobody else
    // looked silent, and messages a dead ship never sent are not counted missing.
    assert!(!ev.iter().any(|e| e["event"] == "ship_silent"), "{ev:?}");
    for l in sum["links"].as_array().unwrap() {
        assert_eq!(l["missing"], 0, "{l}");
    }
    // Ship 3 takes the link for lost once ship 2's last state is older than max_age (10
    // steps). The coordinator records the death at the step it was assembling then, which
    // may lag the ships' own: ship 2's last state may be later, in its rows or in its own
    // record.
    let killed = sum["dead_ships"][0]["step"].as_u64().unwrap();
    let own = out.path().join("ships").join("ship-2");
    let recorded = (per_ship[&2].iter().copied())
        .chain(
            own.join("telemetry.csv")
                .exists()
                .then(|| telemetry_rows(&own))
                .into_iter()
                .flatten()
                .filter(|r| r.1 == 2)
                .map(|r| r.0),
        )
        .max()
        .unwrap_or(0);
    let last = killed.max(recorded);
    let lost = ev
        .iter()
        .find(|e| e["ship"] == 3 && e["event"] == "link_lost" && e["from"] == 2)
        .expect("ship 3 lost its link from ship 2");
    eprintln!("death recorded at {killed}, ship 2's last state at {recorded}, {lost}");
    assert!(
        lost["step"].as_u64().unwrap() <= last + 12,
        "{lost} vs death at {killed}, ship 2's last state at {recorded}"
    );
}

#[test]
fn killed_leader_brings_every_follower_to_a_safe_stop() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let scenario = case1_with_comms(dir.path(), "hold_time = 5.0");
    let out = tempfile::tempdir().unwrap();
    let (o, detection, text) = kill_mid_run(5, &scenario, out.path());
    assert!(o.status.success(), "{text}");
    assert!(
        detection < Duration::from_secs(1),
        "detected after {detection:?}"
    );
    assert!(
        text.contains("the leader (ship 5) died")
            && text.contains("every follower reached a safe stop"),
        "{text}"
    );
    let sum = summary(out.path());
    assert_eq!(sum["end"], "safe_stop", "{sum}");
    assert_eq!(sum["all_stopped"], true);
    assert_eq!(sum["reached_goal"], false);
    let ev = events(out.path());
    for ship in 1..=4 {
        assert!(
            ev.iter()
                .any(|e| e["ship"] == ship && e["event"] == "safe_stop"),
            "ship {ship} did not report a safe stop: {ev:?}"
        );
    }
    // In a safe stop the followers are at rest.
    let rows = telemetry_rows(out.path());
    let last = rows.iter().map(|(s, _, _)| *s).max().unwrap();
    for (_, ship, f) in rows.iter().filter(|(s, _, _)| *s == last) {
        assert_eq!(
            (f[5].as_str(), f[6].as_str(), f[11].as_str()),
            ("0.0", "0.0", "3"),
            "ship {ship}"
        );
    }
}

#[test]
fn restarted_follower_rejoins_a_realtime_run_and_returns_to_its_place() {
    let _serial = serial();
    let scenario = fixture("short.toml");
    let port = free_port();
    let run = format!("rejoin-{port}");
    let out = tempfile::tempdir().unwrap();
    let mut child = spawn_run(
        &scenario,
        out.path(),
        port,
        &["--run", &run, "--clock", "realtime", "--time-warp", "4"],
    );
    let mut lines = LineWatcher::stderr(&mut child);
    lines
        .wait_for("realtime clock", Duration::from_secs(30))
        .expect("run started");
    std::thread::sleep(Duration::from_secs(3));
    signal(agent_pid(&run, 1).expect("agent 1"), "KILL");
    lines
        .wait_for("ship 1 (follower) died", Duration::from_secs(5))
        .expect("death reported");
    std::thread::sleep(Duration::from_secs(2));
    let rejoined = std::process::Command::new(bin("agent"))
        .arg("--scenario")
        .arg(&scenario)
        .args([
            "--ship",
            "1",
            "--run",
            &run,
            "--rejoin",
            "--connect",
            &format!("tcp/127.0.0.1:{port}"),
        ])
        .arg("--record")
        .arg(out.path().join("ships").join("ship-1"))
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    lines
        .wait_for("ship 1 is heard again", Duration::from_secs(10))
        .unwrap_or_else(|| panic!("{}", lines.text()));
    let o = wait_with_deadline(child, "realtime run", 120);
    assert!(o.status.success(), "{}", lines.text());
    let r = wait_with_deadline(rejoined, "rejoined agent", 10);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let sum = summary(out.path());
    assert_eq!(sum["reached_goal"], true, "{sum}");
    let err = sum["ships"][0]["final_formation_error_m"].as_f64().unwrap();
    assert!(err < 1.0, "ship 1 back in place within 1 m, was {err}");
    let ev = events(out.path());
    assert!(ev
        .iter()
        .any(|e| e["ship"] == 1 && e["event"] == "ship_dead"));
    assert!(ev
        .iter()
        .any(|e| e["ship"] == 1 && e["event"] == "ship_rejoined"));
}

/// A frozen process keeps its zenoh connection (and liveliness) until the lease runs
/// out: its silence must be noticed from the messages, by the coordinator and by the
/// neighbours, and it is taken back when it speaks again.
#[test]
fn frozen_follower_is_noticed_from_its_silence_and_taken_back_when_it_resumes() {
    let _serial = serial();
    let port = free_port();
    let run = format!("frozen-{port}");
    let out = tempfile::tempdir().unwrap();
    let mut child = spawn_run(
        &fixture("short.toml"),
        out.path(),
        port,
        &[
            "--run",
            &run,
            "--clock",
            "realtime",
            "--time-warp",
            "4",
            "--lease-ms",
            "10000",
        ],
    );
    let mut lines = LineWatcher::stderr(&mut child);
    lines
        .wait_for("realtime clock", Duration::from_secs(30))
        .expect("run started");
    std::thread::sleep(Duration::from_secs(3));
    let pid = agent_pid(&run, 1).expect("agent 1");
    let frozen = Instant::now();
    signal(pid, "STOP");
    let noticed = lines
        .wait_for("ship 1 silent", Duration::from_secs(5))
        .unwrap_or_else(|| panic!("{}", lines.text()));
    assert!(
        noticed.saturating_duration_since(frozen) < Duration::from_secs(1),
        "noticed after {:?}",
        noticed - frozen
    );
    std::thread::sleep(Duration::from_secs(2));
    signal(pid, "CONT");
    // The steps it missed: wall seconds frozen, at x4, in 0.1 s steps (short.toml).
    let missed = (frozen.elapsed().as_secs_f64() * 4.0 / 0.1) as u64;
    lines
        .wait_for("ship 1 is heard again", Duration::from_secs(5))
        .unwrap_or_else(|| panic!("{}", lines.text()));
    let o = wait_with_deadline(child, "realtime run", 120);
    assert!(o.status.success(), "{}", lines.text());
    let ev = events(out.path());
    assert!(has_event(&ev, 1, "ship_silent", None), "{ev:?}");
    assert!(has_event(&ev, 1, "ship_rejoined", None), "{ev:?}");
    assert!(
        !has_event(&ev, 1, "ship_dead", None),
        "liveliness outlives a 2 s freeze: {ev:?}"
    );
    // Ship 2 hears ship 1: it noticed the silence itself and kept the leader.
    assert!(has_event(&ev, 2, "link_lost", Some(1)), "{ev:?}");
    assert!(has_event(&ev, 2, "link_restored", Some(1)), "{ev:?}");
    let sum = summary(out.path());
    assert_eq!(sum["reached_goal"], true);
    let ship2 = sum["links"]
        .as_array()
        .unwrap()
        .iter()
        .find(|l| l["from"] == 1 && l["to"] == 2)
        .unwrap();
    // A frozen sender sends nothing to lose while frozen. Thawed, it computes the missed
    // ticks in a burst (MissedTickBehavior::Burst keeps its step on the wall clock), and
    // realtime states never block: on this 2-core machine zenoh dropped one of that burst
    // in two CI runs of about ten, and 4 in one after the coordinator stopped waiting for
    // such a burst (whether that is why was not measured). The freeze's own steps lost
    // would be all of them.
    assert!(
        ship2["missing"].as_u64().unwrap() <= missed / 4 && ship2["implausible"] == 0,
        "a frozen sender sends nothing to lose (it missed {missed} steps): {ship2}"
    );
}

#[test]
fn live_fault_commands_reach_the_fleet_and_are_recorded() {
    let _serial = serial();
    let port = free_port();
    let run = format!("live-{port}");
    let out = tempfile::tempdir().unwrap();
    // Realtime at warp 10: the short run lasts about 7 s of wall time.
    let mut child = spawn_run(
        &fixture("short.toml"),
        out.path(),
        port,
        &["--run", &run, "--clock", "realtime", "--time-warp", "10"],
    );
    let mut lines = LineWatcher::stderr(&mut child);
    lines
        .wait_for("realtime clock", Duration::from_secs(30))
        .expect("run started");
    std::thread::sleep(Duration::from_secs(2));
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let fault = |words: &[&str]| {
        let mut args = vec!["fault", "--run", &run, "--connect", &endpoint];
        args.extend_from_slice(words);
        let o = coordinator(&args);
        assert!(
            o.status.success(),
            "{words:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    };
    fault(&["kill-link-of", "2"]);
    std::thread::sleep(Duration::from_millis(800));
    fault(&["restore-all"]);
    let o = wait_with_deadline(child, "realtime run", 120);
    assert!(o.status.success(), "{}", lines.text());
    let ev = events(out.path());
    assert_eq!(
        ev.iter().filter(|e| e["event"] == "fault_command").count(),
        2,
        "{ev:?}"
    );
    // Ship 2 hears ship 1 and the leader (3): isolated, it loses both and its path.
    assert!(
        ev.iter()
            .any(|e| e["ship"] == 2 && e["event"] == "link_lost"),
        "{ev:?}"
    );
    assert!(
        ev.iter()
            .any(|e| e["ship"] == 2 && e["event"] == "leader_path_lost"),
        "{ev:?}"
    );
    assert!(
        ev.iter()
            .any(|e| e["ship"] == 2 && e["event"] == "leader_path_regained"),
        "{ev:?}"
    );
    let sum = summary(out.path());
    assert_eq!(sum["reached_goal"], true);
    let cut = sum["links"]
        .as_array()
        .unwrap()
        .iter()
        .find(|l| l["from"] == 3 && l["to"] == 2)
        .unwrap();
    assert!(cut["dropped_injected"].as_u64().unwrap() > 0, "{cut}");
}
