//! One process per ship over zenoh: lockstep equals the simulator, realtime follows the
//! wall clock, agents join in any order, bad messages are counted, runs share a router,
//! and every way of stopping leaves nothing behind.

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

/// With the safety filter acting (the bay holds follower 3 off its place and it falls in
/// behind the leader), one process per ship still gives the simulator's telemetry and
/// events exactly, and the same filter figures in the summary: each ship computes its
/// corridor from the coordinator's plan on fields it computes lazily.
#[test]
fn lockstep_run_where_the_safety_filter_acts_equals_simulate() {
    let _serial = serial();
    let scenario = fixture("bay.toml");
    let sim = simulate(&scenario);
    let sim_sum = summary(sim.path());
    let acting: Vec<_> = (sim_sum["ships"].as_array().unwrap().iter())
        .filter(|s| s["safety_s"].as_f64().unwrap() > 0.0)
        .map(|s| s["ship"].clone())
        .collect();
    assert!(!acting.is_empty(), "the filter acts in the bay");
    let out = tempfile::tempdir().unwrap();
    let port = free_port();
    let o = wait_with_deadline(
        spawn_run(&scenario, out.path(), port, &[]),
        "lockstep bay",
        300,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same_telemetry(sim.path(), out.path());
    let events = |d: &Path| std::fs::read_to_string(d.join("events.jsonl")).unwrap();
    assert_eq!(events(sim.path()), events(out.path()));
    let sum = summary(out.path());
    assert_eq!(sum["obstacle_collisions"], 0);
    for (a, b) in sim_sum["ships"]
        .as_array()
        .unwrap()
        .iter()
        .zip(sum["ships"].as_array().unwrap())
    {
        assert_eq!(a["safety_s"], b["safety_s"], "{a} {b}");
        assert_eq!(
            a["safety_max_correction_m_s"],
            b["safety_max_correction_m_s"]
        );
    }
}

/// Two followers that do not hear each other cross head on: each senses the other
/// through the coordinator's sea-area pictures, so one process per ship gives the
/// simulator's telemetry exactly (without the pictures they would not know each other and
/// would sail through each other), and in realtime they pass apart too.
#[test]
fn lockstep_run_where_ships_sense_ships_they_do_not_hear_equals_simulate() {
    let _serial = serial();
    let scenario = fixture("crossing-blind.toml");
    let sim = simulate(&scenario);
    let sim_sum = summary(sim.path());
    assert_eq!(sim_sum["ship_collisions"], 0, "{sim_sum}");
    let out = tempfile::tempdir().unwrap();
    let port = free_port();
    let o = wait_with_deadline(
        spawn_run(&scenario, out.path(), port, &[]),
        "lockstep crossing",
        300,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same_telemetry(sim.path(), out.path());
    let events = |d: &Path| std::fs::read_to_string(d.join("events.jsonl")).unwrap();
    assert_eq!(events(sim.path()), events(out.path()));
    assert!(
        !stderr(&o).contains("no sea-area picture"),
        "a step went without its picture:\n{}",
        stderr(&o)
    );

    let out = tempfile::tempdir().unwrap();
    let port = free_port();
    let child = spawn_run(
        &scenario,
        out.path(),
        port,
        &["--clock", "realtime", "--time-warp", "10"],
    );
    let o = wait_with_deadline(child, "realtime crossing", 300);
    assert!(o.status.success(), "{}", stderr(&o));
    let sum = summary(out.path());
    assert_eq!(sum["reached_goal"], true, "{sum}");
    assert_eq!(sum["ship_collisions"], 0, "{sum}");
    let closest = sum["min_separation_m"].as_f64().unwrap();
    assert!((2.0..10.0).contains(&closest), "{sum}");
}

/// The same bay in realtime at ten times the wall clock: no ship on land.
#[test]
fn realtime_run_where_the_safety_filter_acts_keeps_every_ship_off_land() {
    let _serial = serial();
    let out = tempfile::tempdir().unwrap();
    let port = free_port();
    let child = spawn_run(
        &fixture("bay.toml"),
        out.path(),
        port,
        &["--clock", "realtime", "--time-warp", "10"],
    );
    let o = wait_with_deadline(child, "realtime bay", 300);
    assert!(o.status.success(), "{}", stderr(&o));
    let sum = summary(out.path());
    assert_eq!(sum["reached_goal"], true, "{sum}");
    assert_eq!(sum["obstacle_collisions"], 0, "{sum}");
    assert_eq!(sum["ship_collisions"], 0, "{sum}");
}

#[test]
fn lockstep_run_with_client_agents_equals_simulate() {
    let _serial = serial();
    let scenario = fixture("short.toml");
    let sim = simulate(&scenario);
    let out = tempfile::tempdir().unwrap();
    let port = free_port();
    let args = ["--agent-mode", "client"];
    let o = wait_with_deadline(
        spawn_run(&scenario, out.path(), port, &args),
        "client run",
        120,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same_telemetry(sim.path(), out.path());
}

/// `run --set` reaches every launched agent: a lockstep run with overrides equals
/// `simulate` with the same overrides, and differs from the run without them.
#[test]
fn lockstep_run_with_set_overrides_equals_simulate_with_them() {
    let _serial = serial();
    let scenario = fixture("short.toml");
    let sets = ["--set", "comms.drop=0.25", "--set", "leader.speed=3.0"];
    let sim = tempfile::tempdir().unwrap();
    let mut args = vec!["simulate", scenario.to_str().unwrap(), "--no-plots"];
    args.extend(sets);
    args.extend(["--out", sim.path().to_str().unwrap()]);
    let o = shoal_tests::coordinator(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let plain = simulate(&scenario);
    assert_ne!(
        summary(sim.path())["arrival_time_s"],
        summary(plain.path())["arrival_time_s"],
        "the overrides change the run"
    );
    let out = tempfile::tempdir().unwrap();
    let o = wait_with_deadline(
        spawn_run(&scenario, out.path(), free_port(), &sets),
        "run with --set",
        120,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same_telemetry(sim.path(), out.path());
}

/// A kinetic model changes nothing of the above: Otters in a current, one process each,
/// give the simulator's telemetry (with its heading and yaw-rate columns) exactly.
#[test]
fn lockstep_run_of_otters_in_a_current_equals_simulate() {
    let _serial = serial();
    let scenario = fixture("short-otter.toml");
    let sim = simulate(&scenario);
    let header = std::fs::read_to_string(sim.path().join("telemetry.csv")).unwrap();
    assert!(header.starts_with("step,t,ship,x,y,vx,vy,dx,dy,ddx,ddy,mode,leader_hops,psi,r\n"));
    let out = tempfile::tempdir().unwrap();
    let port = free_port();
    let o = wait_with_deadline(
        spawn_run(&scenario, out.path(), port, &[]),
        "otter run",
        180,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same_telemetry(sim.path(), out.path());
    assert_eq!(summary(out.path())["reached_goal"], true);
}

/// A current read from a file: each agent reads it beside its own scenario file, keeps a
/// copy in its record, and the run still equals `simulate`.
#[test]
fn lockstep_run_of_otters_in_a_current_from_a_file_equals_simulate() {
    let _serial = serial();
    let scenario = fixture("short-otter-grid.toml");
    let sim = simulate(&scenario);
    let out = tempfile::tempdir().unwrap();
    let port = free_port();
    let o = wait_with_deadline(
        spawn_run(&scenario, out.path(), port, &[]),
        "otter grid run",
        180,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same_telemetry(sim.path(), out.path());
    let copy = out.path().join("ships/ship-1/current.csv");
    let original = workspace_root().join("tests/fixtures/currents-short.csv");
    assert_eq!(
        std::fs::read(&copy).unwrap(),
        std::fs::read(original).unwrap()
    );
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

fn spawn_agent(
    scenario: &Path,
    ship: u32,
    run: &str,
    port: u16,
    record: &Path,
) -> std::process::Child {
    Command::new(bin("agent"))
        .arg("--scenario")
        .arg(scenario)
        .args(["--ship", &ship.to_string(), "--run", run])
        .arg("--record")
        .arg(record.join(format!("ship-{ship}")))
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
    let records = tempfile::tempdir().unwrap();
    // Leader first, then the followers in reverse order, all before any router exists.
    let agents: Vec<_> = [3, 2, 1]
        .into_iter()
        .map(|id| {
            let c = spawn_agent(&scenario, id, &run, port, records.path());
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
        let opts = shoal_io::ZenohOpts::new(shoal_io::Mode::Client)
            .connect(&[format!("tcp/127.0.0.1:{port}")])
            .retry(shoal_io::Retry::For(Duration::from_secs(20)));
        let session = zenoh::open(shoal_io::config(&opts).unwrap())
            .await
            .expect("connect to the coordinator");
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
        let foreign_state = shared::control::ship::ShipState::at_rest(
            1,
            shared::Vec2::new(1e6, 1e6),
            shared::Vec2::zeros(),
        );
        let foreign = shared::protocol::wire::encode_state("another-run", &foreign_state);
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
                    .map(|id| spawn_agent(&scenario, id, "clean", port, out.path()))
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
fn agent_shuts_down_within_a_second_on_sigterm() {
    // Nothing listens on this port: the agent is waiting to connect.
    let port = free_port();
    let records = tempfile::tempdir().unwrap();
    let mut agent = spawn_agent(&fixture("short.toml"), 1, "lonely", port, records.path());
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
