//! End-to-end tests: real coordinator processes on the shipped scenarios.

use shoal_tests::{coordinator, shipped_scenarios, summary};

/// Each adaptive scenario reaches the goal with no obstacle or ship collision and ends
/// back in its normal shape within 1 m; each fixed-deviation scenario (section 3.2.2)
/// shows its collision with land.
#[test]
fn every_shipped_scenario_runs_to_its_thesis_outcome() {
    let scenarios = shipped_scenarios();
    assert!(
        scenarios.len() >= 6,
        "expected the thesis scenarios, found {scenarios:?}"
    );
    for path in scenarios {
        let text = std::fs::read_to_string(&path).unwrap();
        let s = shared::scenario::Scenario::parse(&text).unwrap();
        let out = tempfile::tempdir().unwrap();
        let o = coordinator(&[
            "simulate",
            path.to_str().unwrap(),
            "--out",
            out.path().to_str().unwrap(),
        ]);
        assert!(
            o.status.success(),
            "{}: {}",
            path.display(),
            String::from_utf8_lossy(&o.stderr)
        );
        let sum = summary(out.path());
        let name = path.display();
        if s.formation.adapt.adaptive {
            assert_eq!(sum["reached_goal"], true, "{name}");
            assert_eq!(sum["settled"], true, "{name}");
            assert_eq!(sum["obstacle_collisions"], 0, "{name}");
            assert_eq!(sum["ship_collisions"], 0, "{name}");
            let err = sum["final_formation_error_m"].as_f64().unwrap();
            assert!(err <= 1.0, "{name}: final formation error {err} m");
        } else {
            assert!(
                sum["obstacle_collisions"].as_u64().unwrap() > 0,
                "{name}: the fixed case must collide"
            );
        }
    }
}

mod distributed {
    use std::path::Path;
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};

    use shoal_tests::*;

    fn stderr(o: &std::process::Output) -> String {
        String::from_utf8_lossy(&o.stderr).to_string()
    }

    /// The headline property: one process per ship over zenoh, lockstep, gives exactly
    /// the in-process simulation. Also: nothing is left running or listening afterwards.
    #[test]
    fn lockstep_run_of_thesis_4_case1_equals_simulate() {
        let _serial = serial();
        let scenario = config("thesis-4-case1.toml");
        let sim = simulate(&scenario);
        let out = tempfile::tempdir().unwrap();
        let port = free_port();
        let run_id = format!("eq-{port}");
        let child = spawn_run(&scenario, out.path(), port, &["--run", &run_id]);
        let o = wait_with_deadline(child, "coordinator run", 300);
        assert!(o.status.success(), "{}", stderr(&o));
        assert_same_telemetry(sim.path(), out.path());
        let sum = summary(out.path());
        assert_eq!(sum["end"], "settled");
        assert_eq!(sum["decode_errors"], 0);
        let steps = sum["steps"].as_u64().unwrap();
        // Every ship published at least every recorded step, and every one was recorded.
        assert!(
            sum["messages_sent"].as_u64().unwrap() >= 5 * (steps + 1),
            "{sum}"
        );
        assert!(sum["messages_received"].as_u64().unwrap() >= 5 * (steps + 1));
        for a in sum["agents"].as_array().unwrap() {
            assert_eq!(a["exit"], "exit status: 0", "{a}");
        }
        assert!(port_is_free(port), "port {port} still in use after the run");
        assert!(
            processes_mentioning(&run_id).is_empty(),
            "{:?}",
            processes_mentioning(&run_id)
        );
    }

    #[test]
    fn lockstep_run_with_peer_agents_equals_simulate() {
        let _serial = serial();
        let scenario = fixture("short.toml");
        let sim = simulate(&scenario);
        let out = tempfile::tempdir().unwrap();
        let port = free_port();
        let base = free_port();
        let args = [
            "--agent-mode",
            "peer",
            "--peer-base-port",
            &base.to_string(),
        ];
        let o = wait_with_deadline(
            spawn_run(&scenario, out.path(), port, &args),
            "peer run",
            120,
        );
        assert!(o.status.success(), "{}", stderr(&o));
        assert_same_telemetry(sim.path(), out.path());
    }

    #[test]
    fn realtime_run_with_time_warp_reaches_the_goal_without_collision() {
        let _serial = serial();
        let out = tempfile::tempdir().unwrap();
        let port = free_port();
        let child = spawn_run(
            &fixture("short.toml"),
            out.path(),
            port,
            &["--clock", "realtime", "--time-warp", "20"],
        );
        let o = wait_with_deadline(child, "realtime run", 120);
        assert!(o.status.success(), "{}", stderr(&o));
        let sum = summary(out.path());
        assert_eq!(sum["clock"], "realtime");
        assert_eq!(sum["reached_goal"], true, "{sum}");
        assert_eq!(sum["obstacle_collisions"], 0);
        assert_eq!(sum["ship_collisions"], 0);
        assert!(sum["final_formation_error_m"].as_f64().unwrap() < 1.0);
        // The run took about its simulated time divided by the warp, not much less.
        let sim = sum["sim_time_s"].as_f64().unwrap();
        let wall = sum["wall_time_s"].as_f64().unwrap();
        assert!(
            wall > sim / 20.0 * 0.9,
            "realtime must follow the wall clock: {sim} s in {wall} s"
        );
    }

    fn spawn_agent(scenario: &Path, ship: u32, run: &str, port: u16) -> std::process::Child {
        Command::new(bin("agent"))
            .arg("--scenario")
            .arg(scenario)
            .args(["--ship", &ship.to_string(), "--run", run])
            .args(["--connect", &format!("tcp/127.0.0.1:{port}")])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("agent starts")
    }

    #[test]
    fn agents_started_before_the_coordinator_in_any_order_join_the_run() {
        let _serial = serial();
        let scenario = fixture("short.toml");
        let sim = simulate(&scenario);
        let port = free_port();
        let run = format!("early-{port}");
        // Leader first, then the followers in reverse order, all before any router exists.
        let agents: Vec<_> = [3, 2, 1]
            .into_iter()
            .map(|id| {
                let c = spawn_agent(&scenario, id, &run, port);
                std::thread::sleep(Duration::from_millis(150));
                c
            })
            .collect();
        std::thread::sleep(Duration::from_millis(500));
        let out = tempfile::tempdir().unwrap();
        let child = spawn_run(&scenario, out.path(), port, &["--no-launch", "--run", &run]);
        let o = wait_with_deadline(child, "coordinator --no-launch", 120);
        assert!(o.status.success(), "{}", stderr(&o));
        for a in agents {
            let o = wait_with_deadline(a, "agent", 10);
            assert!(o.status.success(), "agent: {}", stderr(&o));
        }
        assert_same_telemetry(sim.path(), out.path());
    }

    #[test]
    fn garbage_and_foreign_run_messages_are_counted_and_ignored() {
        let _serial = serial();
        let scenario = fixture("short.toml");
        let sim = simulate(&scenario);
        let port = free_port();
        let out = tempfile::tempdir().unwrap();
        // The coordinator waits for ships started by hand, so the injector is connected
        // and publishing before the run starts and all through it.
        let mut child = spawn_run(
            &scenario,
            out.path(),
            port,
            &["--run", "clean", "--no-launch"],
        );
        let rt = tokio::runtime::Builder::new_multi_thread()
            .enable_all()
            .build()
            .unwrap();
        let mut agents = Vec::new();
        let injected = rt.block_on(async {
            let mut c = zenoh::Config::default();
            c.insert_json5("mode", "\"client\"").unwrap();
            c.insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
                .unwrap();
            c.insert_json5("connect/timeout_ms", "20000").unwrap();
            c.insert_json5(
                "connect/retry",
                "{ period_init_ms: 50, period_max_ms: 200, period_increase_factor: 2 }",
            )
            .unwrap();
            c.insert_json5("scouting/multicast/enabled", "false")
                .unwrap();
            c.insert_json5("scouting/gossip/enabled", "false").unwrap();
            let session = zenoh::open(c).await.expect("connect to the coordinator");
            // Liveliness tokens for ships the fleet does not have: ignored, not a crash.
            for id in [0, 9] {
                let token = session
                    .liveliness()
                    .declare_token(format!("shoal/clean/ship/{id}/alive"))
                    .await
                    .unwrap();
                tokio::time::sleep(Duration::from_millis(50)).await;
                token.undeclare().await.unwrap();
            }
            let foreign_state = shared::ship::ShipState::at_rest(
                1,
                shared::Vec2::new(1e6, 1e6),
                shared::Vec2::zeros(),
            );
            let foreign = shared::wire::encode_state("another-run", &foreign_state);
            let mut n = 0;
            let deadline = Instant::now() + Duration::from_secs(60);
            while child.try_wait().unwrap().is_none() && Instant::now() < deadline {
                for bytes in [b"\x01\x00 this is not a state".to_vec(), foreign.clone()] {
                    session
                        .put("shoal/clean/ship/1/state", bytes)
                        .congestion_control(zenoh::qos::CongestionControl::Block)
                        .await
                        .unwrap();
                }
                n += 1;
                if n == 20 {
                    agents = (1..=3)
                        .map(|id| spawn_agent(&scenario, id, "clean", port))
                        .collect();
                }
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
            let _ = tokio::time::timeout(Duration::from_secs(2), session.close()).await;
            n
        });
        let o = wait_with_deadline(child, "coordinator run", 60);
        assert!(o.status.success(), "{}", stderr(&o));
        for a in agents {
            let o = wait_with_deadline(a, "agent", 10);
            assert!(o.status.success(), "agent: {}", stderr(&o));
        }
        assert!(injected > 20, "injected only {injected} rounds");
        let sum = summary(out.path());
        assert!(sum["decode_errors"].as_u64().unwrap() > 0, "{sum}");
        assert!(sum["foreign_messages"].as_u64().unwrap() > 0, "{sum}");
        // Ship 2 hears ship 1: it saw and refused them too.
        let ship2 = &sum["agents"][1];
        assert!(ship2["decode_errors"].as_u64().unwrap() > 0, "{ship2}");
        assert!(ship2["foreign"].as_u64().unwrap() > 0, "{ship2}");
        assert_same_telemetry(sim.path(), out.path());
    }

    #[test]
    fn two_runs_on_one_router_do_not_see_each_other() {
        let _serial = serial();
        let scenario = config("thesis-3.4-case1.toml");
        let sim = simulate(&scenario);
        let port = free_port();
        let (out_a, out_b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        // A router of its own, so that neither run's end takes the network down.
        let mut router = Command::new(bin("coordinator"))
            .args(["router", "--listen", &format!("tcp/127.0.0.1:{port}")])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let join = |run: &str, out: &Path| {
            Command::new(bin("coordinator"))
                .arg("run")
                .arg(&scenario)
                .arg("--out")
                .arg(out)
                .args(["--run", run, "--connect", &format!("tcp/127.0.0.1:{port}")])
                .stdin(Stdio::null())
                .stdout(Stdio::piped())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        };
        let (a, b) = (join("alpha", out_a.path()), join("beta", out_b.path()));
        let (oa, ob) = (
            wait_with_deadline(a, "run alpha", 300),
            wait_with_deadline(b, "run beta", 300),
        );
        let _ = router.kill();
        let _ = router.wait();
        assert!(oa.status.success(), "alpha: {}", stderr(&oa));
        assert!(ob.status.success(), "beta: {}", stderr(&ob));
        for out in [&out_a, &out_b] {
            assert_same_telemetry(sim.path(), out.path());
            let sum = summary(out.path());
            assert_eq!(sum["foreign_messages"], 0, "{sum}");
            assert_eq!(sum["decode_errors"], 0, "{sum}");
        }
    }

    #[test]
    fn scenario_without_spanning_tree_fails_before_any_process_is_launched() {
        let dir = tempfile::tempdir().unwrap();
        let text = std::fs::read_to_string(fixture("short.toml"))
            .unwrap()
            .replace("[1, 0, 1],", "[1, 0, 0],")
            .replace("[0, 0, 1],\n  [1, 0, 0],", "[0, 1, 0],\n  [1, 0, 0],");
        let scenario = dir.path().join("broken.toml");
        std::fs::write(&scenario, text).unwrap();
        let marker = dir.path().join("launched");
        let fake = dir.path().join("fake-agent.sh");
        std::fs::write(&fake, format!("#!/bin/sh\ntouch {}\n", marker.display())).unwrap();
        Command::new("chmod").arg("+x").arg(&fake).status().unwrap();
        let o = coordinator(&[
            "run",
            scenario.to_str().unwrap(),
            "--out",
            dir.path().join("out").to_str().unwrap(),
            "--agent-bin",
            fake.to_str().unwrap(),
            "--listen",
            &format!("tcp/127.0.0.1:{}", free_port()),
        ]);
        assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
        assert!(
            stderr(&o).contains("no path from the leader"),
            "{}",
            stderr(&o)
        );
        assert!(!marker.exists(), "an agent was launched");
    }

    #[test]
    fn ctrl_c_on_the_coordinator_stops_the_whole_fleet_cleanly() {
        let _serial = serial();
        let port = free_port();
        let out = tempfile::tempdir().unwrap();
        let run_id = format!("sigint-{port}");
        // Realtime at warp 1: the run would take minutes.
        let child = spawn_run(
            &config("thesis-4-case1.toml"),
            out.path(),
            port,
            &["--run", &run_id, "--clock", "realtime"],
        );
        let deadline = Instant::now() + Duration::from_secs(30);
        while !std::fs::read_to_string(out.path().join("telemetry.csv"))
            .is_ok_and(|t| t.lines().count() > 1)
        {
            assert!(Instant::now() < deadline, "the run never started");
            std::thread::sleep(Duration::from_millis(100));
        }
        std::thread::sleep(Duration::from_millis(1500));
        Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status()
            .unwrap();
        let o = wait_with_deadline(child, "interrupted coordinator", 10);
        assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
        let sum = summary(out.path());
        assert_eq!(sum["end"], "interrupted");
        assert!(sum["steps"].as_u64().unwrap() > 0);
        for a in sum["agents"].as_array().unwrap() {
            assert_eq!(
                a["exit"], "exit status: 0",
                "every agent stopped on the coordinator's stop: {a}"
            );
        }
        assert!(
            processes_mentioning(&run_id).is_empty(),
            "{:?}",
            processes_mentioning(&run_id)
        );
        assert!(port_is_free(port));
    }

    #[test]
    fn agents_stop_when_the_coordinator_dies() {
        let _serial = serial();
        let port = free_port();
        let run = format!("orphans-{port}");
        let out = tempfile::tempdir().unwrap();
        let mut child = spawn_run(
            &config("thesis-4-case1.toml"),
            out.path(),
            port,
            &["--run", &run, "--clock", "realtime"],
        );
        let mut lines = LineWatcher::stderr(&mut child);
        lines
            .wait_for("realtime clock", Duration::from_secs(30))
            .expect("run started");
        std::thread::sleep(Duration::from_secs(2));
        assert_eq!(
            processes_mentioning(&format!("--run {run} --prefix")).len(),
            5,
            "five agents running"
        );
        signal(child.id(), "KILL");
        let _ = child.wait();
        let deadline = Instant::now() + Duration::from_secs(5);
        while !processes_mentioning(&format!("--run {run} --prefix")).is_empty() {
            assert!(
                Instant::now() < deadline,
                "agents outlived their coordinator: {:?}",
                processes_mentioning(&run)
            );
            std::thread::sleep(Duration::from_millis(100));
        }
        let log = std::fs::read_to_string(out.path().join("agent-1.log")).unwrap();
        assert!(log.contains("the coordinator went away"), "{log}");
    }

    #[test]
    fn agent_shuts_down_within_a_second_on_sigterm() {
        // Nothing listens on this port: the agent is waiting to connect.
        let port = free_port();
        let mut agent = spawn_agent(&fixture("short.toml"), 1, "lonely", port);
        std::thread::sleep(Duration::from_millis(700));
        assert!(
            agent.try_wait().unwrap().is_none(),
            "agent should be waiting"
        );
        let t = Instant::now();
        Command::new("kill")
            .args(["-TERM", &agent.id().to_string()])
            .status()
            .unwrap();
        let status = loop {
            if let Some(s) = agent.try_wait().unwrap() {
                break s;
            }
            if t.elapsed() >= Duration::from_secs(1) {
                let _ = agent.kill();
                panic!("agent still running 1 s after SIGTERM");
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        assert_eq!(status.code(), Some(130));
    }
}

mod python_client {
    use std::process::Command;

    use shoal_tests::*;

    /// examples/watch.py (eclipse-zenoh 1.10) decodes live states of a real run and its
    /// stop command ends the run.
    #[test]
    fn watch_py_prints_live_states_and_stops_the_fleet() {
        let probe = Command::new("python3")
            .args(["-c", "import zenoh"])
            .output();
        assert!(
            probe.is_ok_and(|o| o.status.success()),
            "python3 with eclipse-zenoh is needed: pip install eclipse-zenoh==1.10.2 (.ci/run installs it)"
        );
        let _serial = serial();
        let port = free_port();
        let out = tempfile::tempdir().unwrap();
        let run = spawn_run(
            &config("thesis-3.4-case1.toml"),
            out.path(),
            port,
            &["--run", "watched"],
        );
        let watch = Command::new("python3")
            .arg(workspace_root().join("examples/watch.py"))
            .args([
                "--run",
                "watched",
                "--connect",
                &format!("tcp/127.0.0.1:{port}"),
            ])
            .args(["--count", "40", "--stop", "--timeout", "60"])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let w = wait_with_deadline(watch, "watch.py", 90);
        let printed = String::from_utf8_lossy(&w.stdout);
        assert!(
            w.status.success(),
            "watch.py: {}",
            String::from_utf8_lossy(&w.stderr)
        );
        let lines: Vec<&str> = printed.lines().filter(|l| l.starts_with("ship")).collect();
        assert!(lines.len() >= 40, "{printed}");
        assert!(
            lines.iter().any(|l| l.contains("ship   3")),
            "the leader's states: {printed}"
        );
        let o = wait_with_deadline(run, "coordinator run", 60);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let sum = summary(out.path());
        assert_eq!(sum["end"], "stopped_externally", "{sum}");
    }
}

mod faults {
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
        while std::fs::read_to_string(out.join("telemetry.csv")).map_or(0, |t| t.lines().count())
            < 2000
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
        assert_eq!(sum["dead_ships"][0][0], 2, "{sum}");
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
        let killed = sum["dead_ships"][0][1].as_u64().unwrap();
        let lost = ev
            .iter()
            .find(|e| e["ship"] == 3 && e["event"] == "link_lost" && e["from"] == 2)
            .expect("ship 3 lost its link from ship 2");
        assert!(
            lost["step"].as_u64().unwrap() <= killed + 12,
            "{lost} vs death at {killed}"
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
        lines
            .wait_for("ship 1 is heard again", Duration::from_secs(5))
            .unwrap_or_else(|| panic!("{}", lines.text()));
        let o = wait_with_deadline(child, "realtime run", 120);
        assert!(o.status.success(), "{}", lines.text());
        let ev = events(out.path());
        assert!(
            ev.iter()
                .any(|e| e["ship"] == 1 && e["event"] == "ship_silent"),
            "{ev:?}"
        );
        assert!(
            ev.iter()
                .any(|e| e["ship"] == 1 && e["event"] == "ship_rejoined"),
            "{ev:?}"
        );
        assert!(
            !ev.iter()
                .any(|e| e["ship"] == 1 && e["event"] == "ship_dead"),
            "liveliness outlives a 2 s freeze: {ev:?}"
        );
        // Ship 2 hears ship 1: it noticed the silence itself and kept the leader.
        assert!(
            ev.iter()
                .any(|e| e["ship"] == 2 && e["event"] == "link_lost" && e["from"] == 1),
            "{ev:?}"
        );
        assert!(
            ev.iter()
                .any(|e| e["ship"] == 2 && e["event"] == "link_restored" && e["from"] == 1),
            "{ev:?}"
        );
        let sum = summary(out.path());
        assert_eq!(sum["reached_goal"], true);
        let ship2 = sum["links"]
            .as_array()
            .unwrap()
            .iter()
            .find(|l| l["from"] == 1 && l["to"] == 2)
            .unwrap();
        assert!(
            ship2["missing"].as_u64().unwrap() == 0,
            "a frozen sender sends nothing to lose: {ship2}"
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
}
