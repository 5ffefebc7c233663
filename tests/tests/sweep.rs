//! `coordinator sweep` and `--set`, end to end through the binary: rows equal the
//! `simulate` command each failed row prints, shards merge into the unsharded study, bad
//! points and bad commands are reported, Ctrl-C keeps what finished, `--keep-runs`
//! writes what `simulate` writes.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use shoal_tests::{bin, coordinator, fixture, summary, write_scenario};

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn ok(o: &std::process::Output, what: &str) {
    assert!(
        o.status.success(),
        "{what} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn json(p: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).expect("JSON")
}

/// short.toml with lossy links, so that seeds and loss rates change the runs.
fn lossy(dir: &Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(fixture("short.toml")).expect("short.toml");
    write_scenario(
        dir,
        "short-sweep.toml",
        &format!("{text}\n[comms]\ndrop = 0.1\n"),
    )
}

/// The study every test below varies: loss from 0 to 0.6 and the hold time, three seeds.
fn sweep(scenario: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "sweep",
        s(scenario),
        "--vary",
        "comms.drop=0:0.6:0.3",
        "--vary",
        "comms.hold_time=1,10",
        "--seeds",
        "1..=3",
        "--no-plots",
        "--out",
        s(out),
    ];
    args.extend_from_slice(extra);
    coordinator(&args)
}

/// `sweep --merge` of `dirs` into `out`, with or without plots.
fn merge<P: AsRef<Path>>(out: &Path, dirs: &[P], plots: bool) -> std::process::Output {
    let mut args = vec!["sweep", "--out", s(out)];
    if !plots {
        args.push("--no-plots");
    }
    args.push("--merge");
    args.extend(dirs.iter().map(|d| s(d.as_ref())));
    coordinator(&args)
}

/// The `--set`s of a grid point's reproducing command, split as a shell would.
fn command_args(command: &str) -> Vec<String> {
    command
        .split(' ')
        .skip(2)
        .map(|a| a.trim_matches('\'').to_string())
        .collect()
}

#[test]
fn a_sweep_row_equals_the_summary_of_the_simulate_command_that_reproduces_it() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = lossy(dir.path());
    let out = dir.path().join("study");
    let o = sweep(&scenario, &out, &["--jobs", "2"]);
    ok(&o, "sweep");
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 3 * 2 * 3, "every point, every seed");
    // Sorted by point, then seed.
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r[0], (i / 3).to_string());
        assert_eq!(
            r[header.iter().position(|h| *h == "seed").unwrap()],
            ((i % 3) + 1).to_string()
        );
    }
    // Seeds and loss change what happens: the study is not one run copied.
    let lost = header.iter().position(|h| *h == "messages_lost").unwrap();
    let distinct: std::collections::BTreeSet<&str> = rows.iter().map(|r| r[lost]).collect();
    assert!(distinct.len() > 3, "messages lost: {distinct:?}");
    // Three rows, each against its own `simulate`: the point of 0.3 loss with a 1 s hold,
    // every seed, and a lossless one.
    let study = json(&out.join("sweep.json"));
    for (point, seed) in [(2usize, 1u64), (2, 3), (0, 2)] {
        let row = &rows[point * 3 + seed as usize - 1];
        let keys = ["comms.drop", "comms.hold_time"];
        let values = &study["points"][point]["values"];
        let mut args: Vec<String> = vec!["simulate".into(), s(&scenario).into()];
        for k in keys {
            args.push("--set".into());
            args.push(format!("{k}={}", values[k].as_str().unwrap()));
        }
        let run = dir.path().join(format!("run-{point}-{seed}"));
        args.extend([
            "--seed".into(),
            seed.to_string(),
            "--no-plots".into(),
            "--out".into(),
            s(&run).into(),
        ]);
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        ok(&coordinator(&refs), "simulate");
        let sum = summary(&run);
        let col = |name: &str| row[header.iter().position(|h| *h == name).unwrap()];
        let f = |name: &str| col(name).parse::<f64>().unwrap();
        assert_eq!(col("reached"), sum["reached_goal"].to_string());
        assert_eq!(
            f("min_clearance_m"),
            sum["min_clearance_m"].as_f64().unwrap()
        );
        assert_eq!(
            f("min_separation_m"),
            sum["min_separation_m"].as_f64().unwrap()
        );
        assert_eq!(
            f("final_formation_error_m"),
            sum["final_formation_error_m"].as_f64().unwrap()
        );
        assert_eq!(f("arrival_time_s"), sum["arrival_time_s"].as_f64().unwrap());
        assert_eq!(col("ship_collisions"), sum["ship_collisions"].to_string());
        let lost: u64 = sum["links"]
            .as_array()
            .unwrap()
            .iter()
            .map(|l| l["dropped_injected"].as_u64().unwrap() + l["missing"].as_u64().unwrap())
            .sum();
        assert_eq!(col("messages_lost"), lost.to_string());
        let degraded: f64 = sum["ships"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x["degraded_s"].as_f64().unwrap())
            .sum();
        assert_eq!(f("degraded_s"), degraded);
    }
    // The statistics: every point has its runs, a rate inside its Wilson interval.
    for p in study["points"].as_array().unwrap() {
        assert_eq!(p["runs"], 3);
        let rate = p["success_rate"].as_f64().unwrap();
        let (lo, hi) = (
            p["wilson95"][0].as_f64().unwrap(),
            p["wilson95"][1].as_f64().unwrap(),
        );
        assert!(lo <= rate && rate <= hi, "{p}");
        assert_eq!(p["metrics"]["min_separation_m"]["n"], 3);
        for f in p["failed"].as_array().unwrap() {
            let args = command_args(f["command"].as_str().unwrap());
            assert!(args.contains(&"--seed".to_string()), "{f}");
        }
    }
}

#[test]
fn merged_shards_equal_the_unsharded_sweep_and_bad_shard_sets_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = lossy(dir.path());
    let whole = dir.path().join("whole");
    ok(&sweep(&scenario, &whole, &["--jobs", "2"]), "sweep");
    let mut shards = Vec::new();
    for k in 0..3 {
        let d = dir.path().join(format!("shard{k}"));
        ok(
            &sweep(
                &scenario,
                &d,
                &["--jobs", "1", "--shard", &format!("{k}/3")],
            ),
            "a shard",
        );
        shards.push(d);
    }
    let merged = dir.path().join("merged");
    ok(&merge(&merged, &shards, false), "merge");
    for f in ["sweep.csv", "sweep.json", "sweep.meta.json"] {
        let (a, b) = (
            std::fs::read(whole.join(f)).unwrap(),
            std::fs::read(merged.join(f)).unwrap(),
        );
        assert!(
            a == b,
            "{f} differs between the whole study and its merged shards"
        );
    }
    // A missing shard, a shard twice, a shard of another study.
    let other = dir.path().join("other");
    let o = coordinator(&[
        "sweep",
        s(&scenario),
        "--vary",
        "comms.drop=0.5",
        "--shard",
        "1/3",
        "--no-plots",
        "--out",
        s(&other),
    ]);
    ok(&o, "another study");
    for (dirs, want) in [
        (vec![&shards[0], &shards[1]], "shards missing: 2/3"),
        (
            vec![&shards[0], &shards[1], &shards[1], &shards[2]],
            "given twice",
        ),
        (vec![&shards[0], &other, &shards[2]], "another study"),
    ] {
        let o = merge(&dir.path().join("bad"), &dirs, false);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(want), "{want}: {err}");
    }
}

#[test]
fn a_point_that_cannot_run_is_reported_in_its_rows_and_the_sweep_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = lossy(dir.path());
    let out = dir.path().join("study");
    let o = coordinator(&[
        "sweep",
        s(&scenario),
        "--vary",
        "comms.drop=0.2,1.5",
        "--seeds",
        "1,2",
        "--out",
        s(&out),
    ]);
    ok(&o, "sweep");
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let bad: Vec<&str> = csv.lines().filter(|l| l.starts_with("1,")).collect();
    assert_eq!(bad.len(), 2);
    for l in bad {
        assert!(l.contains("comms.drop") && l.contains(",false,"), "{l}");
    }
    assert!(
        csv.lines()
            .filter(|l| l.starts_with("0,"))
            .all(|l| l.ends_with(',')),
        "{csv}"
    );
    let study = json(&out.join("sweep.json"));
    assert_eq!(study["points"][1]["errors"], 2);
    assert_eq!(study["points"][1]["success_rate"], 0.0);
    let failed = std::fs::read_to_string(out.join("failed.txt")).unwrap();
    assert_eq!(failed.lines().count(), 2, "{failed}");
    assert!(
        failed.lines().all(|l| l.contains("--set comms.drop=1.5")),
        "{failed}"
    );
    assert!(out.join("success.png").exists() && out.join("min_separation_m.png").exists());
    // The leader's speed changes the plan: each point is planned for itself, and its
    // row is its own `simulate`'s.
    let speeds = dir.path().join("speeds");
    let o = coordinator(&[
        "sweep",
        s(&scenario),
        "--vary",
        "leader.speed=3.0,4.0",
        "--no-plots",
        "--out",
        s(&speeds),
    ]);
    ok(&o, "sweep over the leader's speed");
    let study = json(&speeds.join("sweep.json"));
    let arrival = |p: usize| {
        study["points"][p]["metrics"]["arrival_time_s"]["mean"]
            .as_f64()
            .unwrap()
    };
    let alone = dir.path().join("speed3");
    ok(
        &coordinator(&[
            "simulate",
            s(&scenario),
            "--set",
            "leader.speed=3.0",
            "--no-plots",
            "--out",
            s(&alone),
        ]),
        "simulate at 3 m/s",
    );
    assert_eq!(
        arrival(0),
        summary(&alone)["arrival_time_s"].as_f64().unwrap()
    );
    assert!(
        arrival(0) > arrival(1) + 10.0,
        "{} {}",
        arrival(0),
        arrival(1)
    );
    // Every point bad: the command is wrong, not the study.
    let o = coordinator(&[
        "sweep",
        s(&scenario),
        "--vary",
        "comms.drop=2,3",
        "--out",
        s(&out),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("no grid point can run"),
        "{err}"
    );
}

#[test]
fn bad_sweep_and_set_arguments_get_an_error_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = lossy(dir.path());
    let out = dir.path().join("o");
    for (args, want) in [
        (
            vec![
                "sweep",
                s(&scenario),
                "--vary",
                "comms.latency=0,1",
                "--out",
                s(&out),
            ],
            "does nothing in a sweep",
        ),
        (
            vec!["sweep", s(&scenario), "--seeds", "1..5", "--out", s(&out)],
            "1..=50",
        ),
        (
            vec!["sweep", s(&scenario), "--shard", "3/3", "--out", s(&out)],
            "0 <= K < N",
        ),
        (
            vec!["sweep", s(&scenario), "--metric", "speed", "--out", s(&out)],
            "not a metric",
        ),
        (
            vec![
                "sweep",
                s(&scenario),
                "--vary",
                "comms.drop=0,1",
                "--vary",
                "comms.drop=0.5",
                "--out",
                s(&out),
            ],
            "varied twice",
        ),
        (
            vec![
                "sweep",
                s(&scenario),
                "--set",
                "comms.links.4.drop=1",
                "--out",
                s(&out),
            ],
            "--set comms.links.4.drop=1",
        ),
        (
            vec![
                "simulate",
                s(&scenario),
                "--set",
                "comms.drop=2",
                "--out",
                s(&out),
            ],
            "--set comms.drop=2",
        ),
        (
            vec![
                "simulate",
                s(&scenario),
                "--set",
                "comms.dorp=0.2",
                "--out",
                s(&out),
            ],
            "dorp",
        ),
        (
            vec!["simulate", s(&scenario), "--set", "comms", "--out", s(&out)],
            "expected KEY=VALUE",
        ),
    ] {
        let o = coordinator(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} succeeded");
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn keep_runs_writes_what_simulate_writes() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = lossy(dir.path());
    let out = dir.path().join("study");
    let o = coordinator(&[
        "sweep",
        s(&scenario),
        "--vary",
        "comms.drop=0.3",
        "--seeds",
        "4",
        "--keep-runs",
        "all",
        "--no-plots",
        "--out",
        s(&out),
    ]);
    ok(&o, "sweep");
    let kept = out.join("runs/point0-seed4");
    let alone = dir.path().join("alone");
    ok(
        &coordinator(&[
            "simulate",
            s(&scenario),
            "--set",
            "comms.drop=0.3",
            "--seed",
            "4",
            "--no-plots",
            "--out",
            s(&alone),
        ]),
        "simulate",
    );
    let mut names: Vec<String> = std::fs::read_dir(&alone)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert!(names.contains(&"telemetry.csv".to_string()), "{names:?}");
    for name in names {
        let (a, b) = (
            std::fs::read(alone.join(&name)).unwrap(),
            std::fs::read(kept.join(&name)).unwrap_or_else(|_| panic!("{name} not kept")),
        );
        if name == "summary.json" {
            let strip = |v: &[u8]| {
                let mut j: serde_json::Value = serde_json::from_slice(v).unwrap();
                j.as_object_mut().unwrap().remove("wall_time_s");
                j
            };
            assert_eq!(strip(&a), strip(&b));
        } else {
            assert!(a == b, "{name} differs");
        }
    }
}

/// A study whose runs read a current grid: its shards merge into the whole study byte for
/// byte (the grid's SHA-256 in the meta, once); a shard whose runs read another grid
/// than the others' is not merged, and both shards and the file are named.
#[test]
fn shards_that_read_different_input_files_are_not_merged() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(fixture("short-otter-grid.toml")).unwrap();
    let scenario = write_scenario(dir.path(), "grid.toml", &text);
    let csv = dir.path().join("currents-short.csv");
    let grid = std::fs::read_to_string(fixture("currents-short.csv")).unwrap();
    std::fs::write(&csv, &grid).unwrap();
    let study = |out: &Path, shard: Option<&str>| {
        let mut args = vec![
            "sweep",
            s(&scenario),
            "--set",
            "max_steps=20",
            "--vary",
            "leader.speed=1.0,1.5",
            "--seeds",
            "1,2",
            "--no-plots",
            "--out",
            s(out),
        ];
        if let Some(k) = shard {
            args.extend(["--shard", k]);
        }
        ok(&coordinator(&args), "sweep");
    };
    let (whole, a, b) = (
        dir.path().join("whole"),
        dir.path().join("shard0"),
        dir.path().join("shard1"),
    );
    study(&whole, None);
    study(&a, Some("0/2"));
    study(&b, Some("1/2"));
    let merged = dir.path().join("merged");
    ok(&merge(&merged, &[&a, &b], false), "merge");
    for f in ["sweep.csv", "sweep.json", "sweep.meta.json"] {
        let (x, y) = (
            std::fs::read(whole.join(f)).unwrap(),
            std::fs::read(merged.join(f)).unwrap(),
        );
        assert!(
            x == y,
            "{f} differs between the whole study and its merged shards"
        );
    }
    let meta = json(&whole.join("sweep.meta.json"));
    assert_eq!(
        meta["inputs"]
            .as_object()
            .map(|o| o.keys().cloned().collect::<Vec<_>>()),
        Some(vec!["currents-short.csv".to_string()])
    );
    std::fs::write(&csv, grid.replacen("0.25", "0.35", 1)).unwrap();
    let changed = dir.path().join("shard1-changed");
    study(&changed, Some("1/2"));
    let o = merge(&dir.path().join("bad"), &[&a, &changed], false);
    assert!(!o.status.success());
    let said = String::from_utf8_lossy(&o.stderr);
    assert!(
        said.contains("their runs read different currents-short.csv")
            && said.contains("shard0")
            && said.contains("shard1-changed"),
        "{said}"
    );
}

/// `--keep-runs KEY=VALUE,seed=N` writes exactly the chosen runs (repeatable: the union),
/// and a choice the study does not have is refused before anything runs.
#[test]
fn keep_runs_of_chosen_points_writes_those_runs_only() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = lossy(dir.path());
    let out = dir.path().join("study");
    let o = sweep(
        &scenario,
        &out,
        &[
            "--keep-runs",
            "comms.drop=0.30,comms.hold_time=10",
            "--keep-runs",
            "comms.drop=0,seed=2",
        ],
    );
    ok(&o, "sweep");
    let mut kept: Vec<String> = std::fs::read_dir(out.join("runs"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    kept.sort();
    // The grid: drop 0, 0.3, 0.6 (slowest) x hold_time 1, 10; point 3 is (0.3, 10).
    assert_eq!(
        kept,
        [
            "point0-seed2",
            "point1-seed2",
            "point3-seed1",
            "point3-seed2",
            "point3-seed3"
        ]
    );
    for d in &kept {
        assert!(
            out.join("runs").join(d).join("telemetry.csv").is_file(),
            "{d}"
        );
    }
    let bad = sweep(
        &scenario,
        &dir.path().join("bad"),
        &["--keep-runs", "comms.drop=0.5"],
    );
    assert!(!bad.status.success());
    let said = String::from_utf8_lossy(&bad.stderr);
    assert!(
        said.contains("--keep-runs comms.drop=0.5: comms.drop takes 0.0, 0.3, 0.6"),
        "{said}"
    );
    assert!(!dir.path().join("bad").join("sweep.csv").exists());
}

/// With several varied keys, each metric is plotted against each key, pooled over the
/// others' values (a main-effects plot); two keys also give the heat map, one key the
/// plain plots.
#[test]
fn studies_of_two_and_three_keys_plot_each_key_pooled_over_the_others() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = lossy(dir.path());
    let all = [
        "comms.drop=0,0.4",
        "comms.hold_time=1,10",
        "comms.max_age=0.5,1",
    ];
    for n in [2, 3] {
        let out = dir.path().join(format!("study{n}"));
        let mut args = vec!["sweep", s(&scenario)];
        for v in &all[..n] {
            args.extend(["--vary", v]);
        }
        args.extend([
            "--seeds",
            "1,2",
            "--metric",
            "min_separation_m",
            "--out",
            s(&out),
        ]);
        ok(&coordinator(&args), "sweep");
        for v in &all[..n] {
            let key = v.split('=').next().unwrap();
            for what in ["success", "min_separation_m"] {
                let png = out.join(format!("{what}_by_{key}.png"));
                let bytes =
                    std::fs::read(&png).unwrap_or_else(|e| panic!("{}: {e}", png.display()));
                assert!(bytes.starts_with(b"\x89PNG"), "{}", png.display());
            }
        }
        assert_eq!(out.join("success_heatmap.png").exists(), n == 2, "{n} keys");
        assert!(!out.join("success.png").exists());
    }
}

#[test]
fn an_interrupted_sweep_keeps_the_runs_that_finished_and_exits_130() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = lossy(dir.path());
    let out = dir.path().join("study");
    let mut child = Command::new(bin("coordinator"))
        .args([
            "sweep",
            s(&scenario),
            "--seeds",
            "1..=100000",
            "--jobs",
            "1",
            "--no-plots",
            "--out",
            s(&out),
        ])
        .stderr(Stdio::piped())
        .spawn()
        .expect("coordinator starts");
    // Long enough for runs to finish (each a few milliseconds), far from all of them.
    std::thread::sleep(Duration::from_secs(3));
    shoal_tests::signal(child.id(), "INT");
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        assert!(Instant::now() < deadline, "the sweep did not stop");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(status.code(), Some(130));
    let meta = json(&out.join("sweep.meta.json"));
    assert_eq!(meta["interrupted"], true);
    let done = meta["done"].as_u64().unwrap();
    let rows = std::fs::read_to_string(out.join("sweep.csv"))
        .unwrap()
        .lines()
        .count() as u64
        - 1;
    assert!(
        done > 0 && done < 100_000 && rows == done,
        "{done} done, {rows} rows"
    );
    // An interrupted shard cannot be merged as if it were whole.
    let o = merge(&dir.path().join("m"), &[&out], false);
    assert!(String::from_utf8_lossy(&o.stderr).contains("interrupted"));
}

#[test]
fn a_distributed_sweep_runs_each_points_first_seed_over_zenoh_and_finds_it_equal() {
    let _serial = shoal_tests::serial();
    let dir = tempfile::tempdir().unwrap();
    let scenario = lossy(dir.path());
    let out = dir.path().join("study");
    let o = coordinator(&[
        "sweep",
        s(&scenario),
        "--vary",
        "comms.drop=0,0.3",
        "--seeds",
        "5,6",
        "--distributed",
        "--no-plots",
        "--out",
        s(&out),
    ]);
    ok(&o, "distributed sweep");
    let checks = json(&out.join("distributed.json"));
    let checks = checks.as_array().unwrap();
    assert_eq!(checks.len(), 2, "{checks:?}");
    for (p, c) in checks.iter().enumerate() {
        assert_eq!(c["point"], p);
        assert_eq!(c["seed"], 5);
        assert_eq!(c["equal"], true, "{c}");
        let run = out.join(format!("distributed/point{p}-seed5"));
        let rows = std::fs::read_to_string(run.join("run/telemetry.csv")).unwrap();
        assert!(
            rows.lines().count() > 100,
            "a real run: {} rows",
            rows.lines().count()
        );
    }
    // The lossy point's run over zenoh lost messages as the in-process one did.
    let lossy_run = summary(&out.join("distributed/point1-seed5/run"));
    let lost: u64 = lossy_run["links"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["dropped_injected"].as_u64().unwrap())
        .sum();
    assert!(lost > 0, "{lossy_run}");
}

/// A point whose value the parser refuses with a message over several lines, and a
/// shard that owns no run: the shards still merge into the whole study.
#[test]
fn shards_with_a_refused_point_and_an_empty_shard_merge_into_the_whole_study() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = lossy(dir.path());
    let study = |out: &Path, shard: Option<&str>| {
        let mut args = vec![
            "sweep",
            s(&scenario),
            "--vary",
            "comms.drop=0.1,abc",
            "--out",
            s(out),
        ];
        if let Some(k) = shard {
            args.extend(["--shard", k]);
        }
        let o = coordinator(&args);
        ok(&o, "sweep");
    };
    let whole = dir.path().join("whole");
    study(&whole, None);
    let csv = std::fs::read_to_string(whole.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "one line a row: {csv}");
    let merged = dir.path().join("merged");
    let shards: Vec<_> = (0..3).map(|k| dir.path().join(format!("s{k}"))).collect();
    for (k, d) in shards.iter().enumerate() {
        study(d, Some(&format!("{k}/3")));
    }
    ok(&merge(&merged, &shards, true), "merge");
    for f in ["sweep.csv", "sweep.json", "failed.txt"] {
        assert!(
            std::fs::read(whole.join(f)).unwrap() == std::fs::read(merged.join(f)).unwrap(),
            "{f} differs"
        );
    }
}
