//! The coordinator's command line on bad input: a clear error naming the problem and a
//! non-zero exit, never a panic.

use std::path::Path;
use std::process::{Command, Output};

fn coordinator(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_coordinator"))
        .args(args)
        .output()
        .expect("coordinator starts")
}

/// Two ships past a rock and a buoy (the scenario tests' fixture).
const SCENARIO: &str = include_str!("../../tests/fixtures/two-ships.toml");

/// The fixture with its map drawn from the image `file` instead of a size and obstacles.
fn image_map(file: &str) -> String {
    let (head, rest) = SCENARIO.split_once("[map]\n").expect("a [map] table");
    let (_, tail) = rest.split_once("\n[leader]").expect("a [leader] table");
    format!("{head}[map]\nimage = \"{file}\"\n\n[leader]{tail}")
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

/// Runs `check` and `simulate` on a scenario text; both must fail cleanly with a message
/// containing every `needle`.
fn assert_rejected(text: &str, needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "s.toml", text);
    for args in [
        vec!["check", &path],
        vec!["simulate", &path, "--out", dir.path().to_str().unwrap()],
    ] {
        let o = coordinator(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        for n in needles {
            assert!(err.contains(n), "{args:?}: {n:?} missing from: {err}");
        }
    }
}

#[test]
fn a_valid_scenario_checks_and_simulates() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "s.toml", SCENARIO);
    let o = coordinator(&["check", &path]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("follower 1"));
    let out = dir.path().join("run");
    let o = coordinator(&["simulate", &path, "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("telemetry.csv")).unwrap();
    assert!(csv.starts_with("step,t,ship,x,y,vx,vy,dx,dy"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "scenario",
        "steps",
        "sim_time_s",
        "wall_time_s",
        "reached_goal",
        "min_clearance_m",
        "obstacle_collisions",
        "min_separation_m",
        "ship_collisions",
        "final_formation_error_m",
        "ships",
    ] {
        assert!(json.get(key).is_some(), "summary.json lacks {key}");
    }
    // One row per ship per step, steps 0..=steps.
    let steps = json["steps"].as_u64().unwrap() as usize;
    assert_eq!(csv.lines().count(), 1 + 2 * (steps + 1));
}

#[test]
fn missing_map_file_is_named() {
    let text = image_map("nowhere.png");
    assert_rejected(&text, &["map.image", "nowhere.png"]);
}

#[test]
fn non_image_map_file_is_named() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "notes.png", "this is not a picture");
    let text = image_map("notes.png");
    let path = write(dir.path(), "s.toml", &text);
    let o = coordinator(&["check", &path]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("not a readable PNG or BMP"), "{err}");
}

#[test]
fn unknown_key_is_named_with_its_line() {
    assert_rejected(
        &SCENARIO.replace("speed = 2.0", "speed = 2.0\ncolour = \"red\""),
        &["colour", "line 19"],
    );
}

#[test]
fn wrong_deviation_count_is_named() {
    assert_rejected(
        &SCENARIO.replace("S2 = [-5, 0]", "S2 = [-5, 0, 3]"),
        &["follower[1].S2", "3 numbers"],
    );
    assert_rejected(
        &SCENARIO.replace(
            "adjacency = [[0, 1], [0, 0]]",
            "adjacency = [[0, 0, 1], [0, 0, 1], [0, 0, 0]]",
        ),
        &["2 followers", "1 [[follower]] tables"],
    );
}

#[test]
fn start_on_land_is_named() {
    assert_rejected(
        &SCENARIO.replace("start = [20, 50]", "start = [100, 10]"),
        &["leader.start", "on land"],
    );
}

#[test]
fn graph_without_spanning_tree_is_named() {
    let text = SCENARIO
        .replace(
            "adjacency = [[0, 1], [0, 0]]",
            "adjacency = [[0, 1, 0], [1, 0, 0], [0, 0, 0]]",
        )
        .replace(
            "S2 = [-5, 0]\n",
            "S2 = [-5, 0]\n[[follower]]\nstart = [10, 60]\nS1 = [-10, 10]\nS2 = [-5, 5]\n",
        );
    assert_rejected(&text, &["no path from the leader", "[1, 2]"]);
}

#[test]
fn missing_scenario_file_is_named() {
    let o = coordinator(&["check", "/nonexistent/x.toml"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent/x.toml"));
}

#[test]
fn help_says_what_each_command_writes() {
    for (cmd, needle) in [
        ("simulate", "telemetry.csv"),
        ("simulate", "events.jsonl"),
        ("simulate", shared::protocol::telemetry::HEADER),
        ("run", "events.jsonl"),
        ("plan", "distance.npy"),
        ("check", "Validate"),
    ] {
        let o = coordinator(&[cmd, "--help"]);
        assert!(o.status.success());
        assert!(
            String::from_utf8_lossy(&o.stdout).contains(needle),
            "{cmd} --help"
        );
    }
}

#[test]
fn plan_writes_npy_fields_with_the_map_shape() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "s.toml", SCENARIO);
    let out = dir.path().join("plan");
    let o = coordinator(&["plan", &path, "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for name in ["distance.npy", "potential.npy"] {
        let bytes = std::fs::read(out.join(name)).unwrap();
        assert_eq!(&bytes[..6], b"\x93NUMPY");
        let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        let header = std::str::from_utf8(&bytes[10..10 + hlen]).unwrap();
        assert!(
            header.contains("'shape': (100, 200)") && header.contains("<f4"),
            "{header}"
        );
        assert_eq!((10 + hlen) % 64, 0);
        assert_eq!(bytes.len(), 10 + hlen + 100 * 200 * 4);
    }
    // The distance is in metres in image row order: the bottom-left cell (last row) is on
    // land at x 90..110, so row 99, col 100 is 0; the top-left cell is far from land.
    let bytes = std::fs::read(out.join("distance.npy")).unwrap();
    let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let at = |r: usize, c: usize| {
        let o = 10 + hlen + (r * 200 + c) * 4;
        f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap())
    };
    assert_eq!(at(99, 100), 0.0);
    assert!(at(0, 0) > 80.0);
    let path_csv = std::fs::read_to_string(out.join("path.csv")).unwrap();
    assert!(path_csv.starts_with("t,x,y,vx,vy\n"));
}
