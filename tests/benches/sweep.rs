//! `coordinator sweep` against the same runs as separate `coordinator simulate --no-plots`
//! invocations, side by side in one run: runs per second of each, the ratio, the sweep's
//! peak RSS. Release builds: `cargo build --release -p coordinator && cargo bench -p
//! shoal-tests --bench sweep`. `SHOAL_SWEEP_RUNS` sets the study's size (default 1000);
//! `SHOAL_SWEEP_SEPARATE` how many of its runs are timed as separate invocations (default:
//! all of them; each writes its outputs, 16 MB, removed before the next; the rate is per
//! run either way).

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

fn release_bin(name: &str) -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| shoal_tests::workspace_root().join("target"));
    let p = target.join("release").join(name);
    if !p.exists() {
        eprintln!(
            "{} missing: run `cargo build --release -p coordinator` first",
            p.display()
        );
        std::process::exit(2);
    }
    p
}

fn env(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() {
    let runs = env("SHOAL_SWEEP_RUNS", 1000);
    let separate = env("SHOAL_SWEEP_SEPARATE", runs).min(runs);
    let coordinator = release_bin("coordinator");
    let case1 = shoal_tests::config("thesis-4-case1.toml");
    let dir = tempfile::tempdir().unwrap();

    let out = dir.path().join("study");
    let started = Instant::now();
    let o = Command::new(&coordinator)
        .arg("sweep")
        .arg(&case1)
        .args(["--set", "comms.drop=0.2", "--seeds", &format!("1..={runs}")])
        .args(["--no-plots", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let sweep_s = started.elapsed().as_secs_f64();
    let said = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{said}");
    let rss = said
        .split("peak RSS ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .unwrap_or("?")
        .to_string();

    let started = Instant::now();
    for seed in 1..=separate {
        let run = dir.path().join("alone");
        let o = Command::new(&coordinator)
            .arg("simulate")
            .arg(&case1)
            .args(["--set", "comms.drop=0.2", "--seed", &seed.to_string()])
            .args(["--no-plots", "--out"])
            .arg(&run)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::remove_dir_all(&run).unwrap();
    }
    let alone_s = started.elapsed().as_secs_f64();

    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let (sweep_rate, alone_rate) = (runs as f64 / sweep_s, separate as f64 / alone_s);
    println!("| what | figure | target |");
    println!("| --- | --- | --- |");
    println!(
        "| sweep, case 1 at 20 % loss, {runs} runs on {cores} cores | {sweep_s:.2} s, {sweep_rate:.1} runs/s | |"
    );
    println!(
        "| separate `simulate --no-plots`, one after another, {separate} of the runs | {alone_s:.2} s, {alone_rate:.2} runs/s | |"
    );
    println!(
        "| ratio (runs per second) | {:.1}x | >= 15x |",
        sweep_rate / alone_rate
    );
    println!("| sweep peak RSS | {rss} MiB | < 300 MB |");
}
