//! The agent's command line on bad input: a clear error and a non-zero exit before any
//! network activity. (Its integration tests also make `cargo test --workspace` build the
//! `agent` binary that the end-to-end tests launch.)

use std::process::{Command, Output};

fn agent(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_agent"))
        .args(args)
        .output()
        .expect("agent starts")
}

fn scenario() -> String {
    concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../configs/thesis-4-case1.toml"
    )
    .to_string()
}

#[test]
fn ship_id_outside_the_fleet_is_rejected() {
    for id in ["0", "6"] {
        let o = agent(&["--scenario", &scenario(), "--ship", id]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains("ships 1..=5"), "{err}");
    }
}

#[test]
fn missing_scenario_file_is_named() {
    let o = agent(&["--scenario", "/nonexistent/s.toml", "--ship", "1"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent/s.toml"));
}

#[test]
fn run_id_that_breaks_key_expressions_is_rejected() {
    let o = agent(&["--scenario", &scenario(), "--ship", "1", "--run", "a/b*"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("run id"), "{err}");
}

#[test]
fn unreadable_zenoh_config_is_named() {
    let o = agent(&[
        "--scenario",
        &scenario(),
        "--ship",
        "1",
        "--zenoh-config",
        "/nonexistent/z.json5",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("/nonexistent/z.json5"), "{err}");
}
