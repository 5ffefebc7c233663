//! A port someone else listens on: `coordinator run` and `coordinator router` say so, name
//! the flags that get round it, and a run that fails before it launches any agent leaves
//! `--out` as it found it (a directory it made is gone, an existing one keeps every file
//! the run did not create).

use std::net::TcpListener;
use std::path::Path;
use std::process::{Command, Output, Stdio};

use shoal_tests::*;

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// The names in `dir`, sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = (std::fs::read_dir(dir).unwrap())
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// `coordinator run SCENARIO --out OUT` with `extra`, to its end (it must fail fast).
fn run(scenario: &Path, out: &Path, extra: &[&str]) -> Output {
    let child = Command::new(bin("coordinator"))
        .arg("run")
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("coordinator starts");
    wait_with_deadline(child, "coordinator run on a busy port", 120)
}

/// A loopback port held by a listener of the test's own.
fn taken_port() -> (TcpListener, String) {
    let l = TcpListener::bind("127.0.0.1:0").expect("a loopback port");
    let endpoint = format!("tcp/127.0.0.1:{}", l.local_addr().unwrap().port());
    (l, endpoint)
}

fn assert_says_busy(o: &Output, endpoint: &str, flags: &[&str]) {
    let err = stderr(o);
    assert!(!o.status.success(), "exit {:?}: {err}", o.status);
    let said = format!("cannot listen on {endpoint}: the address is in use");
    assert!(err.contains(&said), "expected {said:?} in:\n{err}");
    for flag in flags {
        assert!(err.contains(flag), "expected {flag:?} in:\n{err}");
    }
    // zenoh's own log lines are its business; the error is ours.
    let error = (err.lines())
        .find(|l| l.starts_with("error: "))
        .unwrap_or_else(|| panic!("no error line in:\n{err}"));
    assert!(!error.contains(".rs:"), "source paths in {error:?}");
}

#[test]
fn a_run_on_a_busy_port_names_listen_and_leaves_an_existing_out_as_it_was() {
    let (_held, endpoint) = taken_port();
    let out = tempfile::tempdir().unwrap();
    std::fs::write(out.path().join("marker.txt"), "the user's own").unwrap();
    let scenario = config("thesis-4-case1.toml");
    let o = run(&scenario, out.path(), &["--listen", &endpoint]);
    assert_says_busy(&o, &endpoint, &["--listen", "--connect", "--run NAME"]);
    assert_eq!(names(out.path()), ["marker.txt"]);
    let marker = std::fs::read_to_string(out.path().join("marker.txt")).unwrap();
    assert_eq!(marker, "the user's own");
}

#[test]
fn a_run_on_a_busy_port_leaves_no_out_dir_behind_when_it_made_it() {
    let (_held, endpoint) = taken_port();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("runs").join("first");
    let o = run(
        &config("thesis-4-case1.toml"),
        &out,
        &["--listen", &endpoint],
    );
    assert_says_busy(&o, &endpoint, &["--listen", "--run NAME"]);
    assert!(names(tmp.path()).is_empty(), "{:?}", names(tmp.path()));
}

/// Each endpoint alone is free, so the run gets past its own check and writes `path.csv`
/// and its secrets; zenoh then cannot bind the second copy of the port. Its error comes
/// out in the same words, and what the run wrote is removed again.
#[test]
fn zenohs_own_bind_failure_is_explained_and_undoes_what_the_run_wrote() {
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let scenario = config("thesis-4-case1.toml");
    let listen = ["--secure", "--listen", &endpoint, "--listen", &endpoint];
    // An existing --out with a file of the user's.
    let existing = tempfile::tempdir().unwrap();
    std::fs::write(existing.path().join("marker.txt"), "the user's own").unwrap();
    let o = run(&scenario, existing.path(), &listen);
    let tls = format!("tls/127.0.0.1:{port}");
    assert!(stderr(&o).contains("secure run"), "{}", stderr(&o));
    assert_says_busy(&o, &tls, &["--listen", "a secure run is its own router"]);
    assert_eq!(names(existing.path()), ["marker.txt"]);
    // A new one.
    let tmp = tempfile::tempdir().unwrap();
    let o = run(&scenario, &tmp.path().join("out"), &listen);
    assert_says_busy(&o, &tls, &["--listen"]);
    assert!(names(tmp.path()).is_empty(), "{:?}", names(tmp.path()));
}

#[test]
fn a_router_on_a_busy_port_names_listen() {
    let (_held, endpoint) = taken_port();
    let child = Command::new(bin("coordinator"))
        .args(["router", "--listen", &endpoint])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("coordinator starts");
    let o = wait_with_deadline(child, "coordinator router on a busy port", 60);
    assert_says_busy(&o, &endpoint, &["--listen", "run --connect"]);
}
