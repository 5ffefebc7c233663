//! Distributed speed against its floors: lockstep fleet steps per second of `coordinator
//! run` (one agent process per ship over loopback zenoh) for thesis-4-case1, the same
//! steps computed in-process, the one-way latency of a bare zenoh put -> subscriber
//! through a router, and every agent's peak RSS. Prints figures.
//!
//! Needs release binaries: `cargo build --release -p agent -p coordinator`, then
//! `cargo bench -p shoal-tests --bench fleet`.

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

use shared::scenario::Scenario;
use shared::sim::simulate;
use shared::world::World;

fn release_bin(name: &str) -> PathBuf {
    let p = shoal_tests::workspace_root()
        .join("target/release")
        .join(name);
    if !p.exists() {
        eprintln!(
            "{} missing: run `cargo build --release -p agent -p coordinator` first",
            p.display()
        );
        std::process::exit(2);
    }
    p
}

fn in_process_steps_per_s(path: &std::path::Path) -> (u64, f64) {
    let s = Scenario::parse(&std::fs::read_to_string(path).unwrap()).unwrap();
    let world = World::prepare(&s, s.build_map(None).unwrap()).unwrap();
    let mut best = f64::INFINITY;
    let mut steps = 0;
    for _ in 0..5 {
        let t = Instant::now();
        let sum = simulate(&s, &world, |_, _| {});
        best = best.min(t.elapsed().as_secs_f64());
        steps = sum.steps + 1;
    }
    (steps, steps as f64 / best)
}

/// Median one-way latency of a 40-byte put from one client to another through a router
/// on loopback, measured in one process (one clock).
fn zenoh_floor() -> Duration {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let port = shoal_tests::free_port();
        let ep = format!("tcp/127.0.0.1:{port}");
        let open = |mode, ep: &str| {
            let opts = shoal_io::ZenohOpts::new(mode);
            let opts = match mode {
                shoal_io::Mode::Router => opts.listen(&[ep.to_string()]),
                _ => opts.connect(&[ep.to_string()]),
            };
            zenoh::open(shoal_io::config(&opts).unwrap())
        };
        let router = open(shoal_io::Mode::Router, &ep).await.unwrap();
        let client = || open(shoal_io::Mode::Client, &ep);
        let a = client().await.unwrap();
        let b = client().await.unwrap();
        let sub = b.declare_subscriber("floor/x").await.unwrap();
        let publ = a
            .declare_publisher("floor/x")
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .express(true)
            .await
            .unwrap();
        tokio::time::sleep(Duration::from_millis(200)).await;
        let mut v = Vec::new();
        for i in 0..2100 {
            let t = Instant::now();
            publ.put(vec![0u8; 40]).await.unwrap();
            sub.recv_async().await.unwrap();
            if i >= 100 {
                v.push(t.elapsed());
            }
        }
        v.sort();
        for s in [a, b, router] {
            let _ = tokio::time::timeout(Duration::from_secs(2), s.close()).await;
        }
        v[v.len() / 2]
    })
}

fn main() {
    let scenario = shoal_tests::config("thesis-4-case1.toml");
    let (steps, inproc) = in_process_steps_per_s(&scenario);
    println!("in-process: {steps} fleet steps of 5 ships at {inproc:.0} fleet steps/s (best of 5)");

    let floor = zenoh_floor();
    println!(
        "zenoh floor: one-way put -> subscriber via a router on loopback, median of 2000: {:.1} us",
        floor.as_secs_f64() * 1e6
    );

    let coordinator = release_bin("coordinator");
    release_bin("agent");
    for (run, mode) in ["peer", "client", "peer", "client", "peer", "client"]
        .into_iter()
        .enumerate()
    {
        let out = tempfile::tempdir().unwrap();
        let port = shoal_tests::free_port();
        let o = Command::new(&coordinator)
            .arg("run")
            .arg(&scenario)
            .arg("--out")
            .arg(out.path())
            .args([
                "--listen",
                &format!("tcp/127.0.0.1:{port}"),
                "--run",
                &format!("bench-{run}"),
                "--agent-mode",
                mode,
            ])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let sum = shoal_tests::summary(out.path());
        let rate = sum["fleet_steps_per_s"].as_f64().unwrap();
        let per_step = 1.0 / rate;
        let rss: Vec<String> = sum["agents"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| {
                format!(
                    "{}: {:.1} MB",
                    a["ship"],
                    a["peak_rss_kib"].as_f64().unwrap_or(0.0) / 1024.0
                )
            })
            .collect();
        println!(
            "distributed lockstep run {run} ({mode} agents): {} steps in {:.2} s = {rate:.0} fleet steps/s ({:.0} us per step = {:.2}x the zenoh floor; in-process is {:.0}x faster); agent peak RSS {}",
            sum["steps"],
            sum["run_phase_s"].as_f64().unwrap(),
            per_step * 1e6,
            per_step / floor.as_secs_f64(),
            inproc / rate,
            rss.join(", ")
        );
    }
}
