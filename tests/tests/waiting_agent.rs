//! An agent started before its coordinator says what it waits for, where, and carries
//! none of the zenoh warnings the project's configuration makes expected.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use shoal_tests::{bin, fixture, free_port, wait_with_deadline};

/// Start ship 2 of short.toml with `extra` arguments, let it wait `secs`, interrupt it,
/// and return its exit code and stderr.
fn wait_and_interrupt(record: &Path, extra: &[&str], secs: u64) -> (Option<i32>, String) {
    let child = Command::new(bin("agent"))
        .arg("--scenario")
        .arg(fixture("short.toml"))
        .args(["--ship", "2", "--run", "lonely"])
        .arg("--record")
        .arg(record)
        .args(extra)
        .env_remove("RUST_LOG")
        .env_remove("ZENOH_CONFIG")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("agent starts");
    std::thread::sleep(Duration::from_secs(secs));
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(killed.success());
    let out = wait_with_deadline(child, "the interrupted agent", 10);
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The zenoh warnings in a log.
fn zenoh_warnings(log: &str) -> Vec<&str> {
    (log.lines())
        .filter(|l| l.contains("WARN") && l.contains("zenoh"))
        .collect()
}

#[test]
fn a_client_agent_without_its_coordinator_says_where_it_waits_for_it() {
    let port = free_port();
    let records = tempfile::tempdir().unwrap();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let (code, log) = wait_and_interrupt(records.path(), &["--connect", &endpoint], 4);
    assert_eq!(code, Some(130), "{log}");
    let waiting: Vec<&str> = (log.lines())
        .filter(|l| l.contains(&format!("waiting for the coordinator at {endpoint}")))
        .collect();
    assert_eq!(
        waiting.len(),
        1,
        "once in 4 s (after 2 s, then every 5 s):\n{log}"
    );
    assert!(zenoh_warnings(&log).is_empty(), "{log}");
}

#[test]
fn a_peer_agent_without_its_coordinator_says_it_waits_for_the_map_without_zenoh_warnings() {
    let (router, own) = (free_port(), free_port());
    let records = tempfile::tempdir().unwrap();
    let router = format!("tcp/127.0.0.1:{router}");
    let own = format!("tcp/127.0.0.1:{own}");
    let args = [
        "--mode",
        "peer",
        "--listen",
        &own,
        "--connect",
        &router,
        "--peers",
        "2",
    ];
    let (code, log) = wait_and_interrupt(records.path(), &args, 4);
    assert_eq!(code, Some(130), "{log}");
    assert!(
        log.contains(&format!(
            "waiting for the coordinator's map on shoal/lonely/map (the coordinator at {router})"
        )),
        "{log}"
    );
    assert!(zenoh_warnings(&log).is_empty(), "{log}");
    for expected in ["Gossip is disabled", "Scouting delay elapsed"] {
        assert!(!log.contains(expected), "{expected}: {log}");
    }
}
