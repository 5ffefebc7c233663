//! Secure runs: mutual TLS per run and access control from the adjacency matrix. Rogue
//! zenoh clients (`tests/python/rogue.py`) forge leader states and a stop, without
//! credentials (over tcp and over tls) and with ship 2's own; none steers the fleet.

use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use shoal_tests::*;

/// Where the rogues would like the leader to be: the island of short.toml (leader 3).
const SHORT: Target = Target {
    leader: "3",
    x: "150",
    y: "35",
};
/// The north shore of thesis-4-case1 (leader 5).
const CASE1: Target = Target {
    leader: "5",
    x: "600",
    y: "430",
};

struct Target {
    leader: &'static str,
    x: &'static str,
    y: &'static str,
}

fn rogue(t: &Target, args: &[&str]) -> std::process::Child {
    Command::new("python3")
        .arg(workspace_root().join("tests/python/rogue.py"))
        .args([
            "--run", "secure", "--leader", t.leader, "--x", t.x, "--y", t.y,
        ])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 runs")
}

fn report(child: std::process::Child, what: &str) -> serde_json::Value {
    let o = wait_with_deadline(child, what, 60);
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    serde_json::from_str(text.trim()).unwrap_or_else(|_| {
        panic!(
            "{what} printed no report: {text}\n{}",
            String::from_utf8_lossy(&o.stderr)
        )
    })
}

/// Whether Python's zenoh is here; when it is not, the test skips (one `SKIP` line; a
/// failure with `SHOAL_PYTHON=require`).
fn python_zenoh() -> bool {
    available(Tool::PythonZenoh)
}

fn mode(path: &Path) -> u32 {
    std::fs::metadata(path).unwrap().permissions().mode() & 0o777
}

/// Start a secure run of short.toml; wait for its first telemetry row.
fn secure_run(
    scenario: &Path,
    out: &Path,
    port: u16,
    clock: &[&str],
) -> (std::process::Child, LineWatcher) {
    let mut extra = vec!["--run", "secure", "--secure"];
    extra.extend(clock);
    let mut run = spawn_run(scenario, out, port, &extra);
    let mut lines = LineWatcher::stderr(&mut run);
    assert!(
        lines
            .wait_for("zenoh router on tls/", Duration::from_secs(30))
            .is_some(),
        "{}",
        lines.text()
    );
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    while !std::fs::read_to_string(out.join("telemetry.csv")).is_ok_and(|t| t.lines().count() > 1) {
        assert!(
            std::time::Instant::now() < deadline,
            "the run did not start: {}",
            lines.text()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    (run, lines)
}

#[test]
fn rogues_with_and_without_credentials_cannot_steer_a_secure_realtime_run() {
    if !python_zenoh() {
        return;
    }
    let _serial = serial();
    let out = tempfile::tempdir().unwrap();
    let port = free_port();
    let (run, mut lines) = secure_run(
        &fixture("short.toml"),
        out.path(),
        port,
        &["--clock", "realtime", "--time-warp", "4"],
    );
    let secrets = out.path().join("secrets");
    assert_eq!(mode(&secrets), 0o700, "the secrets directory is private");
    for f in std::fs::read_dir(&secrets).unwrap() {
        let f = f.unwrap().path();
        assert_eq!(mode(&f), 0o600, "{} is private", f.display());
    }
    let (tcp, tls) = (
        format!("tcp/127.0.0.1:{port}"),
        format!("tls/127.0.0.1:{port}"),
    );
    let ca = secrets.join("ca.pem");
    let (ship2, observer) = (secrets.join("ship-2.json5"), secrets.join("observer.json5"));
    // A legitimate observer watches the leader's key for forged positions meanwhile.
    let watcher = rogue(
        &SHORT,
        &[
            "--connect",
            &tls,
            "--zenoh-config",
            observer.to_str().unwrap(),
            "--count-forged",
            "--seconds",
            "8",
        ],
    );
    let bare_tcp = rogue(&SHORT, &["--connect", &tcp, "--seconds", "2"]);
    let bare_tls = rogue(
        &SHORT,
        &[
            "--connect",
            &tls,
            "--ca",
            ca.to_str().unwrap(),
            "--seconds",
            "2",
        ],
    );
    let insider = rogue(
        &SHORT,
        &[
            "--connect",
            &tls,
            "--zenoh-config",
            ship2.to_str().unwrap(),
            "--as-ship",
            "2",
            "--seconds",
            "6",
        ],
    );
    for (child, what) in [
        (bare_tcp, "the rogue over tcp"),
        (bare_tls, "the rogue over tls"),
    ] {
        let r = report(child, what);
        assert_eq!(r["connected"], false, "{what} got in: {r}");
    }
    let r = report(insider, "the rogue with ship 2's credentials");
    assert_eq!(r["connected"], true, "{r}");
    assert!(r["puts"].as_u64().unwrap() > 100, "{r}");
    // Ship 2 hears ships 1 and 3: the rogue could follow the run's steps.
    assert!(r["heard"].as_u64().unwrap() > 0, "{r}");
    let w = report(watcher, "the observer");
    assert!(
        w["states"].as_u64().unwrap() > 10,
        "the observer heard the leader: {w}"
    );
    assert_eq!(w["forged"], 0, "a forged leader state got through: {w}");

    let o = wait_with_deadline(run, "the secure run", 120);
    let text = lines.text();
    assert!(o.status.success(), "{text}");
    let sum = summary(out.path());
    assert_eq!(
        sum["end"], "settled",
        "not stopped by the forged stop: {sum}"
    );
    assert_eq!(sum["reached_goal"], true);
    assert_eq!(sum["obstacle_collisions"], 0);
    // What ship 2's credentials allow (its own key) is refused by the envelope check (a
    // sender that is not ship 2) and the speed check (a jump to the island), and counted.
    assert!(sum["foreign_messages"].as_u64().unwrap() > 50, "{sum}");
    assert!(sum["implausible_states"].as_u64().unwrap() > 50, "{sum}");
    assert!(text.contains("a jump faster than any ship"), "{text}");
}

#[test]
fn a_secure_lockstep_run_under_attack_equals_simulate() {
    if !python_zenoh() {
        return;
    }
    let _serial = serial();
    // Long enough a lockstep run (9,000 steps) for the rogue to act during it.
    let scenario = config("thesis-4-case1.toml");
    let sim = simulate(&scenario);
    let out = tempfile::tempdir().unwrap();
    let port = free_port();
    let (run, mut lines) = secure_run(&scenario, out.path(), port, &[]);
    let ship2 = out.path().join("secrets/ship-2.json5");
    let insider = rogue(
        &CASE1,
        &[
            "--connect",
            &format!("tls/127.0.0.1:{port}"),
            "--zenoh-config",
            ship2.to_str().unwrap(),
            "--as-ship",
            "2",
            "--seconds",
            "3",
        ],
    );
    let r = report(insider, "the rogue with ship 2's credentials");
    assert_eq!(r["connected"], true, "{r}");
    let o = wait_with_deadline(run, "the secure run", 240);
    assert!(o.status.success(), "{}", lines.text());
    let sum = summary(out.path());
    assert!(
        sum["implausible_states"].as_u64().unwrap() > 0,
        "the rogue acted during the run: {sum}"
    );
    assert_same_telemetry(sim.path(), out.path());
}

#[test]
fn secrets_are_private_name_the_hosts_and_an_agent_refuses_another_ships_identity() {
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().join("fleet-secrets");
    let o = coordinator(&[
        "secrets",
        fixture("short.toml").to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--host",
        "10.77.0.1",
        "--host",
        "ship-1.example",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(mode(&dir), 0o700);
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    names.sort();
    for f in &names {
        assert_eq!(mode(&dir.join(f)), 0o600, "{f}");
    }
    for want in [
        "ca.pem",
        "coordinator.json5",
        "observer.json5",
        "ship-1.json5",
        "ship-3.json5",
        "ship-3.key",
        "ship-3.pem",
    ] {
        assert!(names.iter().any(|n| n == want), "no {want} in {names:?}");
    }
    assert!(!names
        .iter()
        .any(|n| n.starts_with("ca.") && n.ends_with("key")));
    let cfg = std::fs::read_to_string(dir.join("ship-1.json5")).unwrap();
    assert!(
        cfg.contains("tls/10.77.0.1:7447"),
        "ships connect to the first host"
    );
    if available(Tool::Openssl) {
        let o = Command::new("openssl")
            .args([
                "x509",
                "-noout",
                "-subject",
                "-ext",
                "subjectAltName",
                "-in",
            ])
            .arg(dir.join("ship-1.pem"))
            .output()
            .expect("openssl runs");
        let text = String::from_utf8_lossy(&o.stdout);
        for want in ["CN = ship-1", "10.77.0.1", "ship-1.example", "127.0.0.1"] {
            assert!(text.contains(want), "no {want} in the certificate: {text}");
        }
    }
    // Python's zenoh loads the file as it is.
    if python_zenoh() {
        let st = Command::new("python3")
            .args([
                "-c",
                "import sys, zenoh; zenoh.Config.from_file(sys.argv[1])",
            ])
            .arg(dir.join("ship-1.json5"))
            .status()
            .unwrap();
        assert!(st.success());
    }
    let o = Command::new(bin("agent"))
        .arg("--scenario")
        .arg(fixture("short.toml"))
        .args(["--ship", "3", "--zenoh-config"])
        .arg(dir.join("ship-2.json5"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("\"ship-2\"") && err.contains("not of ship 3"),
        "{err}"
    );
    // A bad host name is named.
    let o = coordinator(&[
        "secrets",
        fixture("short.toml").to_str().unwrap(),
        "--out",
        out.path().join("bad").to_str().unwrap(),
        "--host",
        "not a host",
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a host"));
}

#[test]
fn a_plain_run_without_secure_still_speaks_tcp() {
    let _serial = serial();
    let out = tempfile::tempdir().unwrap();
    let port = free_port();
    let run = spawn_run(
        &fixture("short.toml"),
        out.path(),
        port,
        &["--run", "plain"],
    );
    let o = wait_with_deadline(run, "the plain run", 120);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("zenoh router on tcp/"), "{err}");
    assert!(!out.path().join("secrets").exists());
    assert_same_telemetry(simulate(&fixture("short.toml")).path(), out.path());
}

#[test]
fn a_run_refuses_secrets_made_for_another_run_and_secure_with_an_outside_router() {
    let dir = tempfile::tempdir().unwrap();
    let secrets = dir.path().join("s");
    let o = coordinator(&[
        "secrets",
        fixture("short.toml").to_str().unwrap(),
        "--out",
        secrets.to_str().unwrap(),
        "--host",
        "127.0.0.1",
        "--run",
        "alpha",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.path().join("out");
    let port = free_port().to_string();
    let listen = format!("tcp/127.0.0.1:{port}");
    let o = coordinator(&[
        "run",
        fixture("short.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--listen",
        &listen,
        "--run",
        "beta",
        "--secrets",
        secrets.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("shoal/alpha/**") && err.contains("again"),
        "{err}"
    );
    let o = coordinator(&[
        "run",
        fixture("short.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--connect",
        &listen,
        "--secure",
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--connect"));
}
