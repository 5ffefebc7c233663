//! The bench table: every figure a user waits on, next to its target and, for the
//! distributed runs, next to the floor (the bare zenoh one-way latency measured in the
//! same run). Core figures are measured in-process; fleets run the release binaries
//! (`coordinator run`, one agent process per ship over loopback zenoh).
//!
//! Needs release binaries: `cargo build --release -p agent -p coordinator`, then
//! `cargo bench -p shoal-tests --bench fleet` (about 10 minutes on 2 cores). Set
//! `SHOAL_BENCH_QUICK=1` to skip the 200-ship fleet and the harbour.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::Value;
use shared::geometry::edt::squared_edt;
use shared::geometry::field::Fields;
use shared::run::scenario::Scenario;
use shared::run::sim::simulate;
use shared::run::world::World;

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

/// The rows of the table: what, figure, target (or floor).
#[derive(Default)]
struct Table(Vec<[String; 3]>);

impl Table {
    fn row(&mut self, what: &str, figure: String, target: &str) {
        eprintln!("  {what}: {figure}");
        self.0.push([what.to_string(), figure, target.to_string()]);
    }

    fn print(&self) {
        println!("| measure | figure | target |");
        println!("| --- | --- | --- |");
        for [a, b, c] in &self.0 {
            println!("| {a} | {b} | {c} |");
        }
    }
}

fn median<T: Copy + PartialOrd>(mut v: Vec<T>) -> T {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn time<T>(runs: usize, mut f: impl FnMut() -> T) -> Duration {
    median(
        (0..runs)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(f());
                t.elapsed()
            })
            .collect(),
    )
}

fn load(path: &Path) -> Scenario {
    Scenario::parse(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn generate(dir: &Path, name: &str, args: &[&str]) -> PathBuf {
    let out = dir.join(format!("{name}.toml"));
    let o = Command::new(release_bin("coordinator"))
        .arg("generate")
        .args(args)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

/// A copy of `scenario` that ends at `max_steps`.
fn capped(dir: &Path, scenario: &Path, max_steps: u64) -> PathBuf {
    let text = std::fs::read_to_string(scenario).unwrap();
    let text: String = text
        .lines()
        .map(|l| {
            if l.starts_with("max_steps") {
                format!("max_steps = {max_steps}\n")
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    let name = scenario.file_stem().unwrap().to_string_lossy();
    shoal_tests::write_scenario(dir, &format!("{name}-{max_steps}.toml"), &text)
}

/// Core: distance transform, field, plan and the simulator loop on the thesis map.
fn core(t: &mut Table, case1: &Path, fifty: &Path) {
    let s = load(case1);
    let map = s.build_map(None).unwrap();
    let cells = (map.rows() * map.cols()) as f64;
    let land = map.land().to_bools();
    let edt = time(30, || squared_edt(&land, map.rows(), map.cols()));
    t.row(
        "distance transform, thesis map (1200 x 450)",
        format!("{:.1} ns/cell", edt.as_secs_f64() * 1e9 / cells),
        "",
    );
    let field = time(20, || Fields::new(&map, s.potential));
    t.row(
        "field (EDT + tiled potential), thesis map",
        format!("{:.1} ms", field.as_secs_f64() * 1e3),
        "",
    );
    let fields = Fields::new(&map, s.potential);
    let plan = time(10, || {
        shared::planning::planner::plan(&map, &fields, &s.leader, &s.planner).unwrap()
    });
    t.row(
        "plan, thesis-4-case1",
        format!("{:.2} ms", plan.as_secs_f64() * 1e3),
        "",
    );
    for (name, path) in [("thesis-4-case1", case1), ("50 ships", fifty)] {
        let s = load(path);
        let world = World::prepare(&s, s.build_map(None).unwrap()).unwrap();
        let mut steps = 0;
        // Runs of a few ms to a tenth of a second: after warming up, the median of many.
        time(3, || simulate(&s, &world, |_, _| {}));
        let d = time(31, || steps = simulate(&s, &world, |_, _| {}).steps + 1);
        let rate = (steps * s.ships() as u64) as f64 / d.as_secs_f64();
        t.row(
            &format!("simulator loop, {name} (metrics included)"),
            format!("{:.2} M ship-steps/s", rate / 1e6),
            ">= 10 M ship-steps/s",
        );
    }
    // Where the safety filter acts: 50 ships among islands, every follower sensing.
    let dir = fifty.parent().unwrap();
    let islands = generate(
        dir,
        "fifty-islands",
        &["--ships", "50", "--map", "islands", "--seed", "3"],
    );
    let s = load(&islands);
    let world = World::prepare(&s, s.build_map(None).unwrap()).unwrap();
    let mut sum = None;
    let d = time(5, || sum = Some(simulate(&s, &world, |_, _| {})));
    let sum = sum.unwrap();
    let acting: f64 = sum.ships.iter().map(|sh| sh.safety_s).sum();
    let followers = (s.ships() - 1) as f64;
    t.row(
        "simulator loop, 50 ships among islands (the filter acts)",
        format!(
            "{:.2} M ship-steps/s ({} steps; filter engaged {:.0} % of follower time, {} on land, {} pairs under min_separation)",
            ((sum.steps + 1) * s.ships() as u64) as f64 / d.as_secs_f64() / 1e6,
            sum.steps + 1,
            100.0 * acting / (followers * sum.steps as f64 * s.dt),
            sum.obstacle_collisions,
            sum.ship_collisions,
        ),
        "",
    );
}

/// Median one-way latency of a 40-byte put between two peers connected directly on
/// loopback (the path a state takes in the peer mesh), measured in one process.
fn zenoh_floor() -> Duration {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let port = shoal_tests::free_port();
        let ep = format!("tcp/127.0.0.1:{port}");
        let peer = |listen: bool| {
            let opts = shoal_io::ZenohOpts::new(shoal_io::Mode::Peer);
            let opts = if listen {
                opts.listen(std::slice::from_ref(&ep))
            } else {
                opts.connect(std::slice::from_ref(&ep))
            };
            zenoh::open(shoal_io::config(&opts).unwrap())
        };
        let a = peer(true).await.unwrap();
        let b = peer(false).await.unwrap();
        let sub = b.declare_subscriber("floor/x").await.unwrap();
        let publ = a
            .declare_publisher("floor/x")
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .express(true)
            .await
            .unwrap();
        tokio::time::sleep(Duration::from_millis(300)).await;
        let mut v = Vec::new();
        for i in 0..2100 {
            let t = Instant::now();
            publ.put(vec![0u8; 40]).await.unwrap();
            sub.recv_async().await.unwrap();
            if i >= 100 {
                v.push(t.elapsed());
            }
        }
        for s in [a, b] {
            let _ = tokio::time::timeout(Duration::from_secs(2), s.close()).await;
        }
        median(v)
    })
}

/// `coordinator run` of `scenario` with `extra` arguments: its summary and output dir.
fn run(scenario: &Path, name: &str, extra: &[&str]) -> (Value, tempfile::TempDir) {
    let out = tempfile::tempdir().unwrap();
    let port = shoal_tests::free_port();
    let o = Command::new(release_bin("coordinator"))
        .arg("run")
        .arg(scenario)
        .arg("--out")
        .arg(out.path())
        .args(["--listen", &format!("tcp/127.0.0.1:{port}")])
        .args(["--run", &format!("bench-{}", slug(name)), "--no-plots"])
        .args(extra)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{name}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    (shoal_tests::summary(out.path()), out)
}

/// `name` as a run id: letters and digits, the rest dashes.
fn slug(name: &str) -> String {
    let s: String = (name.chars())
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect();
    s.chars().take(50).collect()
}

fn agents_max(sum: &Value, key: &str) -> f64 {
    (sum["agents"].as_array().unwrap().iter())
        .filter_map(|a| a[key].as_f64())
        .fold(0.0, f64::max)
}

fn agents_sum(sum: &Value, key: &str) -> f64 {
    (sum["agents"].as_array().unwrap().iter())
        .filter_map(|a| a[key].as_f64())
        .sum()
}

fn mib(kib: f64) -> String {
    format!("{:.0} MB", kib / 1024.0)
}

/// Lockstep fleet rate against the floor, launch-to-start, peak RSS.
fn lockstep(t: &mut Table, name: &str, scenario: &Path, floor: Duration, target: &str) {
    let (sum, _out) = run(scenario, name, &[]);
    let rate = sum["fleet_steps_per_s"].as_f64().unwrap();
    // Messages per ship-step: what sensing costs against the law's in-neighbour states.
    let ship_steps =
        sum["steps"].as_f64().unwrap() * sum["agents"].as_array().unwrap().len() as f64;
    t.row(
        &format!("sensing traffic, {name}"),
        format!(
            "per ship-step: {:.2} in-neighbour states, {:.2} sea-area pictures holding {:.1} states",
            agents_sum(&sum, "received") / ship_steps,
            agents_sum(&sum, "sea_pictures") / ship_steps,
            agents_sum(&sum, "sea_states") / ship_steps,
        ),
        "pictures <= 4",
    );
    let per_step = 1.0 / rate;
    t.row(
        &format!("lockstep, {name}"),
        format!(
            "{rate:.0} fleet steps/s ({:.0} us/step = {:.1} x the floor)",
            per_step * 1e6,
            per_step / floor.as_secs_f64()
        ),
        target,
    );
    t.row(
        &format!("launch to start, {name}"),
        format!(
            "{:.2} s",
            sum["launch_to_start_s"].as_f64().unwrap_or(f64::NAN)
        ),
        if name.starts_with("50") { "<= 2 s" } else { "" },
    );
    t.row(
        &format!("peak RSS, {name}"),
        format!(
            "agent max {}, coordinator {}",
            mib(agents_max(&sum, "peak_rss_kib")),
            mib(sum["coordinator_peak_rss_kib"].as_f64().unwrap_or(0.0))
        ),
        if name.contains("case1") {
            "agent < 30 MB"
        } else {
            ""
        },
    );
}

/// Realtime at `hz` ticks per second: the agents' tick lateness, and what went wrong.
fn realtime(t: &mut Table, name: &str, scenario: &Path, hz: f64) {
    let s = load(scenario);
    let warp = hz * s.dt;
    let (sum, out) = run(
        scenario,
        name,
        &["--clock", "realtime", "--time-warp", &warp.to_string()],
    );
    let late = |k: &str| agents_max(&sum, k) / 1e3;
    t.row(
        &format!("realtime lateness, {name} at {hz} Hz"),
        format!(
            "worst agent p50 {:.2} ms, p99 {:.2} ms, max {:.1} ms",
            late("tick_late_p50_us"),
            late("tick_late_p99_us"),
            late("tick_late_max_us")
        ),
        "",
    );
    let ev = shoal_tests::events(out.path());
    let count = |kind: &str, after: f64| {
        ev.iter()
            .filter(|e| e["event"] == kind && e["t"].as_f64().unwrap_or(0.0) > after)
            .count()
    };
    t.row(
        &format!("realtime trouble, {name} at {hz} Hz"),
        format!(
            "{} safe stops, {} silent, {} links lost after 1 s",
            count("safe_stop", -1.0),
            count("ship_silent", -1.0),
            count("link_lost", 1.0)
        ),
        "none",
    );
}

/// The 8 km x 8 km harbour at 1 m with 10 followers: plan, simulate and lockstep.
fn harbour(t: &mut Table, dir: &Path) {
    let path = generate(
        dir,
        "harbour",
        &["--ships", "11", "--map", "harbour", "--size", "8000x8000"],
    );
    let s = load(&path);
    let start = Instant::now();
    let map = s.build_map(None).unwrap();
    let world = World::prepare(&s, map).unwrap();
    t.row(
        "harbour 8 x 8 km at 1 m: map, field and plan in-process",
        format!(
            "{:.2} s, fields {} in tiles",
            start.elapsed().as_secs_f64(),
            mib(world.fields.heap_bytes() as f64 / 1024.0)
        ),
        "plan < 2 s",
    );
    let sim = tempfile::tempdir().unwrap();
    // simulate's summary has no process figures: GNU time reports its peak RSS.
    let time = Path::new("/usr/bin/time");
    let mut cmd = if time.exists() {
        let mut c = Command::new(time);
        c.args(["-f", "peak_rss_kib=%M"])
            .arg(release_bin("coordinator"));
        c
    } else {
        Command::new(release_bin("coordinator"))
    };
    let o = (cmd.arg("simulate").arg(&path).arg("--out").arg(sim.path()))
        .arg("--no-plots")
        .output()
        .unwrap();
    assert!(o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    let rss = (stderr.lines())
        .find_map(|l| l.strip_prefix("peak_rss_kib="))
        .and_then(|v| v.trim().parse::<f64>().ok());
    t.row(
        "harbour: simulate peak RSS",
        rss.map_or("n/a (no /usr/bin/time)".into(), mib),
        "< 500 MB",
    );
    let (sum, out) = run(&path, "harbour", &[]);
    let same = std::fs::read(out.path().join("telemetry.csv")).unwrap()
        == std::fs::read(sim.path().join("telemetry.csv")).unwrap();
    t.row(
        "harbour: lockstep peak RSS, telemetry",
        format!(
            "agent max {}, coordinator {}; {}",
            mib(agents_max(&sum, "peak_rss_kib")),
            mib(sum["coordinator_peak_rss_kib"].as_f64().unwrap_or(0.0)),
            if same {
                "equals simulate"
            } else {
                "DIFFERS from simulate"
            }
        ),
        "agent < 150 MB, equal",
    );
}

/// `coordinator simulate` of the 50-ship fleet cut at 16,000 steps, every output written
/// (best of three: the figure is what the user waits for on a quiet machine).
fn whole_simulate(t: &mut Table, dir: &Path, fifty: &Path) {
    let text = std::fs::read_to_string(fifty).unwrap();
    let cut: String = (text.lines())
        .map(|l| match l.starts_with("max_steps") {
            true => "max_steps = 16000".to_string(),
            false => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n");
    let path = dir.join("fifty-16k.toml");
    std::fs::write(&path, cut + "\n").unwrap();
    // Each run writes into a fresh directory, after the dirty pages of the run before
    // are on disk (otherwise their writeback lands in the next run's time).
    let mut times = Vec::new();
    let mut steps = 0;
    for _ in 0..7 {
        let out = tempfile::tempdir().unwrap();
        let _ = Command::new("sync").status();
        let started = Instant::now();
        let o = Command::new(release_bin("coordinator"))
            .arg("simulate")
            .arg(&path)
            .arg("--out")
            .arg(out.path())
            .output()
            .unwrap();
        times.push(started.elapsed().as_secs_f64());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        steps = shoal_tests::summary(out.path())["steps"]
            .as_u64()
            .unwrap_or(0);
    }
    let (lo, hi) = (
        times.iter().copied().fold(f64::INFINITY, f64::min),
        times.iter().copied().fold(0.0, f64::max),
    );
    t.row(
        &format!("`coordinator simulate`, 50 ships x {steps} steps, every output"),
        format!("{:.2} s (median of 7; {lo:.2}-{hi:.2} s)", median(times)),
        "< 0.5 s",
    );
}

fn main() {
    let quick = std::env::var_os("SHOAL_BENCH_QUICK").is_some();
    let dir = tempfile::tempdir().unwrap();
    let case1 = shoal_tests::config("thesis-4-case1.toml");
    let fifty = generate(dir.path(), "fifty", &["--ships", "50", "--map", "channel"]);
    let mut t = Table::default();
    core(&mut t, &case1, &fifty);

    whole_simulate(&mut t, dir.path(), &fifty);

    let floor = zenoh_floor();
    t.row(
        "floor: zenoh one-way put -> subscriber, peer to peer on loopback",
        format!("{:.1} us (median of 2000)", floor.as_secs_f64() * 1e6),
        "",
    );
    lockstep(
        &mut t,
        "thesis-4-case1 (5 ships)",
        &case1,
        floor,
        ">= 5,000 fleet steps/s",
    );
    lockstep(&mut t, "50 ships", &fifty, floor, ">= 800 fleet steps/s");
    if !quick {
        let two_hundred = generate(
            dir.path(),
            "two-hundred",
            &["--ships", "200", "--map", "channel"],
        );
        let short = capped(dir.path(), &two_hundred, 2000);
        lockstep(
            &mut t,
            "200 ships (201 processes, 2,000 steps)",
            &short,
            floor,
            "completes",
        );
    }
    realtime(
        &mut t,
        "thesis-4-case1",
        &capped(dir.path(), &case1, 3000),
        100.0,
    );
    realtime(&mut t, "50 ships", &capped(dir.path(), &fifty, 300), 10.0);
    realtime(
        &mut t,
        "50 ships x10",
        &capped(dir.path(), &fifty, 4000),
        200.0,
    );
    if !quick {
        harbour(&mut t, dir.path());
    }
    println!();
    println!(
        "bench table, {} ({} cores)",
        std::env::var("SHOAL_BENCH_MACHINE").unwrap_or_else(|_| "this machine".into()),
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    t.print();
}
