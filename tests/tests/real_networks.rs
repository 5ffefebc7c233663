//! Real faults, nothing injected: hosts in network namespaces (one per ship and one for
//! the coordinator) whose cables are pulled, partitions, a frozen process, a coordinator
//! killed with -9. Each costs only what it cuts, and the run's records stay complete.
//!
//! The fleet is a peer mesh (`--agent-mode peer --host ...`, the documented multi-host
//! set-up), started from the exact agent commands the coordinator prints.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use shoal_tests::netns::Lab;
use shoal_tests::*;

const SHIPS: usize = 5;

/// A run across the lab's hosts: the coordinator on host 0, ship i on host i.
struct NetRun {
    coordinator: Child,
    lines: LineWatcher,
    agents: Vec<Child>,
    out: PathBuf,
}

impl NetRun {
    fn start(lab: &Lab, scenario: &Path, out: &Path, run: &str, clock: &[&str]) -> NetRun {
        let mut args: Vec<String> = vec!["run".into(), scenario.display().to_string()];
        args.extend([
            "--out".into(),
            out.display().to_string(),
            "--no-launch".into(),
        ]);
        args.extend([
            "--run".into(),
            run.into(),
            "--agent-mode".into(),
            "peer".into(),
        ]);
        args.extend(["--listen".into(), format!("tcp/{}:7447", lab.addr(0))]);
        for i in 1..=SHIPS {
            args.extend(["--host".into(), format!("{i}={}", lab.addr(i))]);
        }
        args.extend(clock.iter().map(|s| s.to_string()));
        let mut coordinator = lab
            .command(0, &bin("coordinator"))
            .args(&args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("coordinator starts");
        let mut lines = LineWatcher::stderr(&mut coordinator);
        lines
            .wait_for(&format!("--ship {SHIPS} "), Duration::from_secs(30))
            .unwrap_or_else(|| panic!("no agent commands printed: {}", lines.text()));
        let text = lines.text();
        let agents = (1..=SHIPS)
            .map(|i| {
                // The coordinator's own line for this ship, as a user would copy it.
                let line = (text.lines())
                    .find(|l| {
                        l.trim_start().starts_with("agent ") && l.contains(&format!("--ship {i} "))
                    })
                    .unwrap_or_else(|| panic!("no command for ship {i}: {text}"));
                let words: Vec<&str> = line.split_whitespace().skip(1).collect();
                let record = out.join("ships").join(format!("ship-{i}"));
                lab.command(i, &bin("agent"))
                    .args(&words)
                    .arg("--record")
                    .arg(&record)
                    .stdin(Stdio::null())
                    .stdout(Stdio::null())
                    .stderr(std::fs::File::create(out.join(format!("agent-{i}.log"))).unwrap())
                    .spawn()
                    .expect("agent starts")
            })
            .collect();
        let deadline = Instant::now() + Duration::from_secs(30);
        while !std::fs::read_to_string(out.join("telemetry.csv"))
            .is_ok_and(|t| t.lines().count() > 1)
        {
            assert!(
                Instant::now() < deadline,
                "the run did not start: {}",
                lines.text()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        NetRun {
            coordinator,
            lines,
            agents,
            out: out.to_path_buf(),
        }
    }

    /// Wait for the run to end; every process must exit cleanly.
    fn finish(mut self) -> (serde_json::Value, String) {
        let deadline = Instant::now() + Duration::from_secs(240);
        let status = loop {
            if let Some(s) = self.coordinator.try_wait().unwrap() {
                break s;
            }
            assert!(
                Instant::now() < deadline,
                "the run did not end: {}",
                self.lines.text()
            );
            std::thread::sleep(Duration::from_millis(100));
        };
        let text = self.lines.text();
        assert!(status.success(), "coordinator: {text}");
        for (i, a) in self.agents.iter_mut().enumerate() {
            let deadline = Instant::now() + Duration::from_secs(20);
            while a.try_wait().unwrap().is_none() {
                assert!(Instant::now() < deadline, "agent {} did not exit", i + 1);
                std::thread::sleep(Duration::from_millis(50));
            }
            let log =
                std::fs::read_to_string(self.out.join(format!("agent-{}.log", i + 1))).unwrap();
            assert!(a.wait().unwrap().success(), "agent {}: {log}", i + 1);
        }
        (summary(&self.out), text)
    }
}

/// What a real-network run cost, for the guide (docs/faults.md, "Measured").
fn report(case: &str, sum: &serde_json::Value) {
    let degraded: Vec<String> = (sum["ships"].as_array().unwrap().iter())
        .map(|s| {
            format!(
                "{}: {:.1} s",
                s["ship"],
                s["degraded_s"].as_f64().unwrap_or(0.0)
            )
        })
        .collect();
    eprintln!(
        "{case}: degraded (simulated) {}; {} late rows, {} bytes of record replies",
        degraded.join(", "),
        sum["late_rows"],
        sum["handover_bytes"]
    );
}

/// Every ship has a row at every step of the run.
fn assert_complete(out: &Path, steps: u64) {
    let mut per_ship: BTreeMap<u32, Vec<u64>> = BTreeMap::new();
    for (step, ship, _) in telemetry_rows(out) {
        per_ship.entry(ship).or_default().push(step);
    }
    assert_eq!(per_ship.len(), SHIPS);
    for (ship, got) in per_ship {
        assert_eq!(
            got,
            (0..=steps).collect::<Vec<_>>(),
            "ship {ship} has a gap or a duplicate"
        );
    }
}

/// The events of ships other than `cut`: they may lose and regain their links from `cut`,
/// and steer clear of the fleet while `cut` is unheard or coming back and the pictures
/// they sense by are late (docs/faults.md, "Measured"): their safety filters may act and
/// fail to keep every barrier, and one held back may fall in behind the leader. None of
/// it before `max_age` ahead of the first link lost from `cut`, and each episode ends
/// before the run does; the seconds are printed. How long they last is not bounded here:
/// it follows how late the pictures are, which on a loaded 2-core machine at x10 on debug
/// builds (0.1 s of wall time is a simulated second, an 11 m disc in a 12.5 m line) was
/// up to 24 s on one ship in CI. The two causes of the weaving seen before (30 to 150 s)
/// have deterministic tests of their own: the coordinator's catching-up rule (book
/// tests) and the filter leaving a command that keeps every barrier alone (safety
/// tests). Nothing else: no other link, no hold, no stop.
fn assert_others_only_miss_or_avoid(ev: &[serde_json::Value], cut: u32) {
    let max_age = 1.5; // tests/fixtures/case1-rt.toml
    let t = |e: &serde_json::Value| e["t"].as_f64().unwrap();
    let quiet_from = (ev.iter())
        .filter(|e| e["event"] == "link_lost" && e["from"] == cut)
        .map(t)
        .fold(f64::INFINITY, f64::min)
        - max_age
        - 0.1;
    // Per ship and kind: when the open episode began, and the seconds of those ended.
    let mut open: BTreeMap<(u32, &str), (Option<f64>, f64)> = BTreeMap::new();
    let all = || {
        (ev.iter().map(|e| e.to_string()))
            .collect::<Vec<_>>()
            .join("\n")
    };
    for e in ev.iter().filter(|e| e["ship"] != cut) {
        let ship = e["ship"].as_u64().unwrap_or(0) as u32;
        let from_cut =
            e["from"] == cut && (e["event"] == "link_lost" || e["event"] == "link_restored");
        let episode = match (e["event"].as_str(), e["trailing"].as_bool()) {
            (Some("safety_engaged"), _) => Some(("safety", 1)),
            (Some("safety_released"), _) => Some(("safety", -1)),
            (Some("safety_infeasible"), _) => Some(("safety", 0)),
            (Some("formation_trail"), Some(true)) => Some(("trail", 1)),
            (Some("formation_trail"), Some(false)) => Some(("trail", -1)),
            _ => None,
        };
        if let Some((kind, d)) = episode {
            let (since, spent) = open.entry((ship, kind)).or_default();
            match d {
                1 => *since = since.or(Some(t(e))),
                -1 => *spent += since.take().map_or(0.0, |s| t(e) - s),
                _ => {}
            }
        }
        let avoiding = episode.is_some_and(|(_, d)| d < 0 || t(e) >= quiet_from);
        assert!(
            from_cut || avoiding,
            "ship {ship} should only lose its link from ship {cut}, or steer clear once it \
             is unheard (from t {quiet_from:.2}): {e}\nall events: {}",
            all()
        );
    }
    for ((ship, kind), (since, spent)) in open {
        assert!(
            since.is_none(),
            "ship {ship}'s {kind} episode ends before the run: {}",
            all()
        );
        eprintln!("ship {ship}: {spent:.1} s of {kind} episodes after ship {cut}'s fault");
    }
}

fn lab() -> Option<Lab> {
    Lab::new(SHIPS)
}

#[test]
fn lockstep_across_hosts_equals_simulate() {
    let _serial = serial();
    let Some(lab) = lab() else { return };
    let scenario = config("thesis-4-case1.toml");
    let sim = simulate(&scenario);
    let out = tempfile::tempdir().unwrap();
    let run = NetRun::start(&lab, &scenario, out.path(), "ns-lockstep", &[]);
    let (sum, _) = run.finish();
    assert_eq!(sum["end"], "settled");
    assert_same_telemetry(sim.path(), out.path());
    assert_eq!(sum["late_rows"], 0, "lockstep hears everything live");
}

#[test]
fn a_pulled_cable_costs_only_the_links_of_the_ship_behind_it() {
    let _serial = serial();
    let Some(lab) = lab() else { return };
    let out = tempfile::tempdir().unwrap();
    let realtime = ["--clock", "realtime", "--time-warp", "10"];
    let mut run = NetRun::start(
        &lab,
        &fixture("case1-rt.toml"),
        out.path(),
        "ns-cable",
        &realtime,
    );
    std::thread::sleep(Duration::from_secs(10));
    lab.cable(2, false);
    std::thread::sleep(Duration::from_secs(5));
    lab.cable(2, true);
    let restored = Instant::now();
    let back = run
        .lines
        .wait_for("ship 2 is heard again", Duration::from_secs(20))
        .unwrap_or_else(|| panic!("ship 2 never came back: {}", run.lines.text()));
    let (sum, _) = run.finish();
    let ev = events(out.path());
    assert_others_only_miss_or_avoid(&ev, 2);
    assert!(
        has_event(&ev, 2, "leader_path_lost", None),
        "ship 2 held: {ev:?}"
    );
    assert!(
        has_event(&ev, 2, "leader_path_regained", None),
        "ship 2 came back: {ev:?}"
    );
    assert_eq!(sum["reached_goal"], true, "{sum}");
    assert_eq!(sum["obstacle_collisions"], 0);
    assert_eq!(sum["ship_collisions"], 0);
    assert_complete(out.path(), sum["steps"].as_u64().unwrap());
    report("pulled cable", &sum);
    eprintln!(
        "pulled cable: heard again {:.2} s after the cable was back",
        back.saturating_duration_since(restored).as_secs_f64()
    );
    assert!(
        sum["late_rows"].as_u64().unwrap() > 0,
        "the cut steps came from ship 2's record"
    );
}

#[test]
fn a_fleet_in_a_peer_mesh_sails_on_while_the_coordinators_cable_is_pulled() {
    let _serial = serial();
    let Some(lab) = lab() else { return };
    let out = tempfile::tempdir().unwrap();
    let realtime = ["--clock", "realtime", "--time-warp", "10"];
    let run = NetRun::start(
        &lab,
        &fixture("case1-rt.toml"),
        out.path(),
        "ns-shore",
        &realtime,
    );
    std::thread::sleep(Duration::from_secs(10));
    // Four times hold_time (10 s) in simulated time.
    lab.cable(0, false);
    std::thread::sleep(Duration::from_secs(4));
    lab.cable(0, true);
    let (sum, text) = run.finish();
    let ev = events(out.path());
    // What the issue asks: no ship holds or stops. (A link lost everywhere at one step,
    // far from the cut, is the 2-core machine stalling every process past `max_age`, 50
    // ms of wall time at x10; seen once in CI while another build ran. It is reported.)
    let stops: Vec<_> = (ev.iter()).filter(|e| e["event"] == "safe_stop").collect();
    assert!(stops.is_empty(), "no ship stops: {stops:?}");
    let held: Vec<_> = (telemetry_rows(out.path()).into_iter())
        .filter(|(_, _, f)| f[11] == "2" || f[11] == "3")
        .map(|(step, ship, _)| (step, ship))
        .collect();
    assert!(
        held.is_empty(),
        "no ship holds or stops (step, ship): {held:?}"
    );
    let lost = (ev.iter()).filter(|e| e["event"] == "link_lost").count();
    eprintln!("coordinator's cable: {lost} link losses between ships");
    assert!(
        text.contains("silent"),
        "the coordinator noticed it heard nobody: {text}"
    );
    assert_eq!(sum["reached_goal"], true, "{sum}");
    assert_complete(out.path(), sum["steps"].as_u64().unwrap());
    report("coordinator's cable", &sum);
}

#[test]
fn a_partition_leaves_each_side_to_the_law_and_both_recover() {
    let _serial = serial();
    let Some(lab) = lab() else { return };
    let out = tempfile::tempdir().unwrap();
    let realtime = ["--clock", "realtime", "--time-warp", "10"];
    let run = NetRun::start(
        &lab,
        &fixture("case1-rt.toml"),
        out.path(),
        "ns-split",
        &realtime,
    );
    std::thread::sleep(Duration::from_secs(10));
    lab.partition(&[1, 2], true);
    std::thread::sleep(Duration::from_secs(3));
    lab.partition(&[1, 2], false);
    let (sum, _) = run.finish();
    let ev = events(out.path());
    // Ships 1 and 2 hear only ships across the cut (3 and the leader): they hold for
    // hold_time, then stop, and sail on when the partition heals.
    for ship in [1, 2] {
        for name in ["leader_path_lost", "safe_stop", "leader_path_regained"] {
            assert!(
                has_event(&ev, ship, name, None),
                "ship {ship} {name}: {ev:?}"
            );
        }
    }
    // Ship 3 loses ship 2, ship 4 loses ship 1; both keep the leader (degraded).
    assert!(has_event(&ev, 3, "link_lost", Some(2)) && has_event(&ev, 4, "link_lost", Some(1)));
    for ship in [3, 4, 5] {
        let own: Vec<String> = (ev.iter().filter(|e| e["ship"] == ship))
            .map(|e| e.to_string())
            .collect();
        assert!(
            !has_event(&ev, ship, "leader_path_lost", None),
            "ship {ship} kept the leader: {own:?}"
        );
    }
    assert_eq!(sum["reached_goal"], true, "{sum}");
    assert_eq!(sum["end"], "settled", "both sides back in formation: {sum}");
    assert_complete(out.path(), sum["steps"].as_u64().unwrap());
    report("partition", &sum);
}

#[test]
fn a_frozen_ship_finds_its_way_back_by_itself() {
    let _serial = serial();
    let out = tempfile::tempdir().unwrap();
    let port = free_port();
    let run = format!("frozen-ns-{port}");
    let realtime = ["--run", &run, "--clock", "realtime", "--time-warp", "10"];
    let mut child = spawn_run(&fixture("case1-rt.toml"), out.path(), port, &realtime);
    let mut lines = LineWatcher::stderr(&mut child);
    lines
        .wait_for("realtime clock", Duration::from_secs(30))
        .expect("run started");
    std::thread::sleep(Duration::from_secs(10));
    let pid = agent_pid(&run, 2).expect("agent 2");
    signal(pid, "STOP");
    std::thread::sleep(Duration::from_secs(5));
    signal(pid, "CONT");
    let thawed = Instant::now();
    let back = lines
        .wait_for("ship 2 is heard again", Duration::from_secs(20))
        .unwrap_or_else(|| panic!("ship 2 never came back: {}", lines.text()));
    let o = wait_with_deadline(child, "realtime run", 240);
    assert!(o.status.success(), "{}", lines.text());
    let sum = summary(out.path());
    let ev = events(out.path());
    assert_others_only_miss_or_avoid(&ev, 2);
    assert!(has_event(&ev, 2, "ship_rejoined", None), "{ev:?}");
    // Thawed, it makes up its missed ticks at once with what its sockets held; if that
    // was not enough to keep its links it held, and then it must have come back.
    if has_event(&ev, 2, "leader_path_lost", None) {
        assert!(has_event(&ev, 2, "leader_path_regained", None), "{ev:?}");
    }
    let last = telemetry_rows(out.path())
        .into_iter()
        .rev()
        .find(|(_, ship, _)| *ship == 2);
    assert_eq!(
        last.map(|(_, _, f)| f[11].clone()),
        Some("0".to_string()),
        "ship 2 ends in normal mode"
    );
    assert_eq!(sum["reached_goal"], true, "{sum}");
    assert_eq!(sum["ship_collisions"], 0);
    assert_complete(out.path(), sum["steps"].as_u64().unwrap());
    for a in sum["agents"].as_array().unwrap() {
        assert_eq!(a["exit"], "exit status: 0", "{a}");
    }
    report("SIGSTOP", &sum);
    eprintln!(
        "SIGSTOP: heard again {:.2} s after SIGCONT",
        back.saturating_duration_since(thawed).as_secs_f64()
    );
}

/// A stall of the whole machine (a laptop's lid, a paused VM): every process of the run
/// stopped together for 0.35 s, 3.5 s of simulated time at x10 (the fixture's `max_age`
/// is 1.5 s), under the coordinator's silence limit (0.5 s). Thawed, each ship makes up its missed ticks allowing
/// its neighbours the time it was behind itself: nobody failed, so no link is lost.
#[test]
fn a_whole_fleet_frozen_together_loses_no_link() {
    let _serial = serial();
    let out = tempfile::tempdir().unwrap();
    let port = free_port();
    let run = format!("machine-pause-{port}");
    let realtime = ["--run", &run, "--clock", "realtime", "--time-warp", "10"];
    let mut child = spawn_run(&fixture("case1-rt.toml"), out.path(), port, &realtime);
    let mut lines = LineWatcher::stderr(&mut child);
    lines
        .wait_for("realtime clock", Duration::from_secs(30))
        .expect("run started");
    std::thread::sleep(Duration::from_secs(8));
    let mut pids: Vec<String> = (1..=5)
        .map(|id| agent_pid(&run, id).expect("agent").to_string())
        .collect();
    pids.push(child.id().to_string());
    let kill = |sig: &str| {
        let ok = (std::process::Command::new("kill"))
            .arg(format!("-{sig}"))
            .args(&pids)
            .status();
        assert!(ok.is_ok_and(|s| s.success()), "kill -{sig} {pids:?}");
    };
    kill("STOP");
    std::thread::sleep(Duration::from_millis(350));
    kill("CONT");
    let o = wait_with_deadline(child, "realtime run", 240);
    assert!(o.status.success(), "{}", lines.text());
    let sum = summary(out.path());
    let ev = events(out.path());
    let lost: Vec<_> = (ev.iter())
        .filter(|e| e["event"] == "link_lost" || e["event"] == "ship_silent")
        .collect();
    assert!(lost.is_empty(), "{lost:?}");
    // The stall happened: every ship's worst tick was about 0.35 s late.
    for a in sum["agents"].as_array().unwrap() {
        let late = a["tick_late_max_us"].as_f64().unwrap_or(0.0);
        assert!(late > 250_000.0, "{a}");
        assert_eq!(a["exit"], "exit status: 0", "{a}");
    }
    assert_eq!(sum["reached_goal"], true, "{sum}");
    assert_complete(out.path(), sum["steps"].as_u64().unwrap());
    report("whole fleet frozen", &sum);
}

#[test]
fn ships_finish_the_mission_when_the_coordinator_is_killed_and_merge_rebuilds_the_run() {
    let _serial = serial();
    let out = tempfile::tempdir().unwrap();
    let port = free_port();
    let run = format!("orphans-{port}");
    let realtime = ["--run", &run, "--clock", "realtime", "--time-warp", "10"];
    let mut child = spawn_run(&fixture("case1-rt.toml"), out.path(), port, &realtime);
    let mut lines = LineWatcher::stderr(&mut child);
    lines
        .wait_for("realtime clock", Duration::from_secs(30))
        .expect("run started");
    std::thread::sleep(Duration::from_secs(23));
    signal(child.id(), "KILL");
    let _ = child.wait();
    // The ships sail on to the end of the mission and leave on their own.
    let deadline = Instant::now() + Duration::from_secs(120);
    while !processes_mentioning(&format!("--run {run} ")).is_empty() {
        assert!(
            Instant::now() < deadline,
            "agents still running: {:?}",
            processes_mentioning(&run)
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    let records: Vec<String> = (1..=SHIPS)
        .map(|i| {
            out.path()
                .join("ships")
                .join(format!("ship-{i}"))
                .display()
                .to_string()
        })
        .collect();
    let merged = tempfile::tempdir().unwrap();
    let mut args = vec!["merge"];
    args.extend(records.iter().map(String::as_str));
    args.extend(["--out", merged.path().to_str().unwrap()]);
    let o = coordinator(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let sum = summary(merged.path());
    assert_eq!(
        sum["end"], "settled",
        "the fleet arrived and settled: {sum}"
    );
    assert_eq!(sum["reached_goal"], true);
    assert_eq!(sum["obstacle_collisions"], 0);
    assert_eq!(sum["ship_collisions"], 0);
    assert_complete(merged.path(), sum["steps"].as_u64().unwrap());
    // The rebuilt run has what any run leaves: its log and its plots.
    for f in [
        "telemetry.mcap",
        "trajectories.png",
        "deviations.png",
        "links.csv",
    ] {
        assert!(merged.path().join(f).exists(), "merge wrote no {f}");
    }
    report("coordinator killed", &sum);
    for a in sum["agents"].as_array().unwrap() {
        assert_eq!(a["outcome"], "CompletedAlone", "{a}");
    }
    // The merged rows are the ships' own, byte for byte.
    let own = std::fs::read_to_string(out.path().join("ships/ship-3/telemetry.csv")).unwrap();
    let merged_rows = std::fs::read_to_string(merged.path().join("telemetry.csv")).unwrap();
    let of3: Vec<&str> = merged_rows
        .lines()
        .filter(|l| l.split(',').nth(2) == Some("3"))
        .collect();
    assert!(own.lines().skip(1).zip(&of3).all(|(a, b)| a == *b) && !of3.is_empty());
}

#[test]
fn a_secure_fleet_across_hosts_equals_simulate_and_no_ship_joins_as_another() {
    let _serial = serial();
    let Some(lab) = lab() else { return };
    let scenario = config("thesis-4-case1.toml");
    let sim = simulate(&scenario);
    let out = tempfile::tempdir().unwrap();
    let run = NetRun::start(&lab, &scenario, out.path(), "ns-secure", &["--secure"]);
    let secrets = out.path().join("secrets");
    // The certificates name the hosts' addresses, which the ships dial over TLS.
    let o = std::process::Command::new("openssl")
        .args(["x509", "-noout", "-ext", "subjectAltName", "-in"])
        .arg(secrets.join("ship-1.pem"))
        .output()
        .expect("openssl runs");
    let san = String::from_utf8_lossy(&o.stdout);
    for h in 0..=SHIPS {
        assert!(san.contains(&lab.addr(h)), "{} not in {san}", lab.addr(h));
    }
    // Ship 2's identity on ship 3's host cannot join as ship 3.
    let o = lab
        .command(3, &bin("agent"))
        .arg("--scenario")
        .arg(&scenario)
        .args(["--ship", "3", "--run", "ns-secure", "--connect"])
        .arg(format!("tls/{}:7447", lab.addr(0)))
        .arg("--zenoh-config")
        .arg(secrets.join("ship-2.json5"))
        .stdin(Stdio::null())
        .output()
        .expect("agent runs");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("\"ship-2\""), "{err}");
    let (sum, _) = run.finish();
    assert_eq!(sum["end"], "settled");
    assert_same_telemetry(sim.path(), out.path());
    assert_eq!(
        sum["late_rows"], 0,
        "lockstep hears everything live, over TLS too"
    );
}
