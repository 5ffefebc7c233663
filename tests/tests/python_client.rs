//! The Python client of the wire format (`examples/watch.py`) against a real run.

use std::process::Command;

use shoal_tests::*;

/// examples/watch.py (eclipse-zenoh 1.10) decodes live states of a real run and its
/// stop command ends the run.
#[test]
fn watch_py_prints_live_states_and_stops_the_fleet() {
    if !available(Tool::PythonZenoh) {
        return;
    }
    let _serial = serial();
    let port = free_port();
    let out = tempfile::tempdir().unwrap();
    let run = spawn_run(
        &config("thesis-3.4-case1.toml"),
        out.path(),
        port,
        // Realtime, so that the states of every ship come interleaved while it watches.
        &[
            "--run",
            "watched",
            "--clock",
            "realtime",
            "--time-warp",
            "20",
        ],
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

/// The Python client speaks the wire format's version (it refuses any other).
#[test]
fn watch_py_has_the_wire_formats_version() {
    let text = std::fs::read_to_string(workspace_root().join("examples/watch.py")).unwrap();
    let line = (text.lines())
        .find(|l| l.starts_with("VERSION = "))
        .expect("watch.py declares VERSION");
    assert_eq!(
        line.trim_start_matches("VERSION = ").trim(),
        shared::protocol::wire::VERSION.to_string(),
        "bump examples/watch.py with shared::protocol::wire::VERSION"
    );
}
