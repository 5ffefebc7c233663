//! `coordinator sweep`: one scenario over a grid of overridden keys and many seeds, run
//! in-process on every core, with what the varied keys cannot change computed once (the
//! map, the fields, the leader's plan); one row per run in `sweep.csv`, the statistics
//! per grid point in `sweep.json`, plots, and `--shard K/N` with `--merge` for studies
//! spread over many machines.

mod grid;
mod stats;

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use shared::control::corridor::Corridor;
use shared::control::ship::{EventAt, ShipState};
use shared::geometry::field::Fields;
use shared::geometry::map::GridMap;
use shared::planning::planner::{plan, PlannedPath};
use shared::run::scenario::overrides::{self, Override};
use shared::run::scenario::Scenario;
use shared::run::sim::{simulate_observed, Observer};
use shared::run::world::World;

use crate::files;
pub use grid::{Keep, Shard, Vary};
use stats::{Holds, Outcome, Row, Spread, METRICS};

/// What `coordinator sweep` was asked.
#[derive(Debug)]
pub struct Request {
    pub scenario: PathBuf,
    /// Overrides of every run, before the varied keys.
    pub set: Vec<Override>,
    pub vary: Vec<Vary>,
    pub seeds: Vec<u64>,
    pub jobs: usize,
    pub shard: Shard,
    pub out: PathBuf,
    /// `--keep-runs`: a run is written as `simulate` would if one of these keeps it.
    pub keep_runs: Vec<Keep>,
    /// Run each point's first seed over zenoh too, and compare.
    pub distributed: bool,
    pub plots: bool,
    /// Metrics to plot against a varied key, besides the success rate.
    pub metrics: Vec<String>,
}

/// The most runs one study may have (its rows are held in memory, about 200 bytes each).
const MAX_RUNS: usize = 10_000_000;

/// The metrics plotted by default.
pub const DEFAULT_METRICS: [&str; 3] = [
    "min_separation_m",
    "final_formation_error_m",
    "longest_hold_s",
];

/// `sweep.meta.json`: what the study is, so that shards can be checked and merged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Meta {
    scenario: String,
    /// SHA-256 of the scenario file's text.
    sha256: String,
    /// SHA-256 of every file the runs read besides it (map images, current grids), by
    /// the path the scenario gives: shards made from other files do not merge.
    #[serde(default)]
    inputs: BTreeMap<String, String>,
    set: Vec<String>,
    vary: Vec<(String, Vec<String>)>,
    seeds: Vec<u64>,
    shard: Shard,
    /// Runs of the whole study.
    runs: usize,
    /// Runs this directory holds.
    done: usize,
    interrupted: bool,
}

/// Runs of a study of `seeds` seeds over a grid of keys with these numbers of values
/// (`None` past `usize`).
fn grid_runs(seeds: usize, mut values: impl Iterator<Item = usize>) -> Option<usize> {
    values.try_fold(seeds, |n, v| n.checked_mul(v))
}

impl Meta {
    fn keys(&self) -> Vec<String> {
        self.vary.iter().map(|(k, _)| k.clone()).collect()
    }
    /// The grid's points, as the sweep made them.
    fn grid(&self) -> Vec<Vec<String>> {
        let vary: Vec<Vary> = (self.vary.iter())
            .map(|(key, values)| Vary {
                key: key.clone(),
                values: values.clone(),
            })
            .collect();
        grid::points(&vary)
    }
    /// A file both studies read whose contents differ.
    fn differing_input(&self, o: &Meta) -> Option<&str> {
        (self.inputs.iter())
            .find(|(path, hash)| o.inputs.get(*path).is_some_and(|h| h != *hash))
            .map(|(path, _)| path.as_str())
    }
    /// The same study, whatever the shard.
    fn same_study(&self, o: &Meta) -> bool {
        (
            &self.sha256,
            &self.set,
            &self.vary,
            &self.seeds,
            self.shard.n,
        ) == (&o.sha256, &o.set, &o.vary, &o.seeds, o.shard.n)
    }
}

/// Everything a point's runs share, computed once per distinct map, potential, leader and
/// planner, from the scenario file's text read once.
struct Cache {
    text: String,
    maps: HashMap<String, Arc<GridMap>>,
    fields: HashMap<String, Arc<Fields>>,
    plans: HashMap<String, (Arc<PlannedPath>, Arc<Corridor>)>,
    images: HashMap<String, Vec<u8>>,
    /// What [`Meta::inputs`] records.
    inputs: BTreeMap<String, String>,
}

impl Cache {
    /// The scenario at `path` with `sets`, and its world, from what is cached.
    fn point(&mut self, path: &Path, sets: &[Override]) -> Result<(Scenario, World)> {
        let text = overrides::apply(&self.text, sets)
            .with_context(|| format!("invalid scenario {}", path.display()))?;
        let mut s = files::parse_with(path, &text, sets)?;
        if let Some(text) = files::load_current(path, &mut s)? {
            let rel = s.current_file.clone().expect("a current grid was read");
            // Hashed once a study: every point reads the same file.
            self.inputs.entry(rel).or_insert_with(|| sha256(text));
        }
        let map_key = format!("{:?}", s.map);
        let map = match self.maps.get(&map_key) {
            Some(m) => m.clone(),
            None => {
                let image = match files::map_file(&s.map) {
                    Some((what, rel)) => {
                        let full = files::resolve(path, rel);
                        let key = full.display().to_string();
                        if !self.images.contains_key(&key) {
                            let bytes = std::fs::read(&full).with_context(|| {
                                format!("{what}: cannot read {}", full.display())
                            })?;
                            self.inputs.insert(rel.to_string(), sha256(&bytes));
                            self.images.insert(key.clone(), bytes);
                        }
                        Some(self.images[&key].as_slice())
                    }
                    None => None,
                };
                let m = Arc::new(s.build_map(image).context("invalid scenario")?);
                self.maps.insert(map_key.clone(), m.clone());
                m
            }
        };
        let fields_key = format!("{map_key}{:?}", s.potential);
        let fields = self
            .fields
            .entry(fields_key.clone())
            .or_insert_with(|| Arc::new(Fields::new(&map, s.potential)))
            .clone();
        let plan_key = format!("{fields_key}{:?}{:?}", s.leader, s.planner);
        // The scenario's positions are checked before planning, as `World::prepare` does.
        World::check(&s, &map).context("invalid scenario")?;
        let (path_arc, corridor) = match self.plans.get(&plan_key) {
            Some(p) => p.clone(),
            None => {
                let p = plan(&map, &fields, &s.leader, &s.planner)
                    .map_err(shared::run::world::SetupError::from)
                    .context("invalid scenario")?;
                let c = Corridor::new(&p.timed, &fields, map.resolution());
                let v = (Arc::new(p), Arc::new(c));
                self.plans.insert(plan_key, v.clone());
                v
            }
        };
        let world =
            World::from_parts(&s, map, fields, path_arc, corridor).context("invalid scenario")?;
        Ok((s, world))
    }
}

/// What a sweep run's observer keeps: the holds and safe stops from the events.
struct Watch(Holds);

impl Observer for Watch {
    fn step(&mut self, _states: &[ShipState], events: &[EventAt]) {
        for e in events {
            self.0.event(e.ship, e.t, &e.event);
        }
    }
}

/// One run of a prepared point.
fn one_run(s: &Scenario, world: &World, seed: u64) -> Outcome {
    let mut s = s.clone();
    s.set_seed(seed);
    let mut watch = Watch(Holds::default());
    let summary = simulate_observed(&s, world, &mut watch);
    Outcome::new(&summary, &watch.0)
}

/// The overrides of grid point `values`: the fixed ones, then the varied keys.
fn point_sets(req_set: &[Override], vary: &[Vary], values: &[String]) -> Result<Vec<Override>> {
    let mut sets = req_set.to_vec();
    for (v, x) in vary.iter().zip(values) {
        sets.push(format!("{}={x}", v.key).parse()?);
    }
    Ok(sets)
}

/// `text` on one line: line breaks and the indentation after them become one space.
fn one_line(text: &str) -> String {
    text.split(['\n', '\r'])
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

/// The `simulate` command that reproduces a run, writing it to `out`.
fn reproduce(scenario: &str, sets: &[String], seed: u64, out: &str) -> String {
    let mut cmd = vec![
        "coordinator".to_string(),
        "simulate".into(),
        files::shell(scenario),
    ];
    for s in sets {
        cmd.push("--set".into());
        cmd.push(files::shell(s));
    }
    cmd.extend([
        "--seed".into(),
        seed.to_string(),
        "--out".into(),
        files::shell(out),
    ]);
    cmd.join(" ")
}

/// The run directory name of a point and seed (`--keep-runs`, and the commands).
fn run_name(point: usize, seed: u64) -> String {
    format!("runs/point{point}-seed{seed}")
}

/// `coordinator sweep` from its arguments; exit 130 when interrupted.
pub fn run(args: crate::cli::SweepArgs) -> Result<std::process::ExitCode> {
    let metrics: Vec<String> = match args.metrics.is_empty() {
        true => DEFAULT_METRICS.iter().map(|m| m.to_string()).collect(),
        false => args.metrics,
    };
    for m in &metrics {
        if !METRICS.iter().any(|(k, _)| k == m) {
            let names: Vec<&str> = METRICS.iter().map(|(k, _)| *k).collect();
            bail!(
                "--metric {m:?}: not a metric; the metrics are {}",
                names.join(", ")
            );
        }
    }
    if !args.merge.is_empty() {
        merge_cmd(&args.merge, &args.out, !args.no_plots, &metrics)?;
        return Ok(std::process::ExitCode::SUCCESS);
    }
    let scenario = args.scenario.expect("clap requires it without --merge");
    let jobs = match args.jobs {
        Some(0) => bail!("--jobs must be at least 1"),
        Some(j) => j,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let req = Request {
        scenario,
        set: args.set,
        vary: args
            .vary
            .iter()
            .map(|v| Vary::parse(v))
            .collect::<Result<_>>()?,
        seeds: grid::seeds(&args.seeds)?,
        jobs,
        shard: args
            .shard
            .as_deref()
            .map_or(Ok(Shard::WHOLE), Shard::parse)?,
        out: args.out,
        keep_runs: args
            .keep_runs
            .iter()
            .map(|k| Keep::parse(k))
            .collect::<Result<_>>()?,
        distributed: args.distributed,
        plots: !args.no_plots,
        metrics,
    };
    let keys: Vec<&str> = req.vary.iter().map(|v| v.key.as_str()).collect();
    if let Some(k) = keys
        .iter()
        .enumerate()
        .find_map(|(i, k)| keys[..i].contains(k).then_some(k))
    {
        bail!("--vary {k}: the key is varied twice");
    }
    for k in &req.keep_runs {
        k.check(&req.vary, &req.seeds)?;
    }
    Ok(match sweep_cmd(&req)? {
        true => std::process::ExitCode::SUCCESS,
        false => std::process::ExitCode::from(130),
    })
}

/// `coordinator sweep`: `false` when interrupted (what finished is written).
pub fn sweep_cmd(req: &Request) -> Result<bool> {
    let started = Instant::now();
    let text = std::fs::read_to_string(&req.scenario)
        .with_context(|| format!("cannot read scenario file {}", req.scenario.display()))?;
    // The fixed overrides must reach their keys (the values are judged with each point's).
    overrides::apply(&text, &req.set)
        .with_context(|| format!("invalid scenario {}", req.scenario.display()))?;
    let total = grid_runs(req.seeds.len(), req.vary.iter().map(|v| v.values.len()))
        .filter(|&n| n <= MAX_RUNS)
        .with_context(|| {
            format!("the grid times the seeds is more than {MAX_RUNS} runs: split the study")
        })?;
    let points = grid::points(&req.vary);
    let meta = Meta {
        scenario: req.scenario.display().to_string(),
        sha256: sha256(&text),
        inputs: BTreeMap::new(),
        set: req.set.iter().map(|s| s.to_string()).collect(),
        vary: req
            .vary
            .iter()
            .map(|v| (v.key.clone(), v.values.clone()))
            .collect(),
        seeds: req.seeds.clone(),
        shard: req.shard,
        runs: total,
        done: 0,
        interrupted: false,
    };
    files::out_dir(&req.out)?;
    // Each point's scenario and world, or why it cannot run.
    let owned: Vec<usize> = (0..total).filter(|&i| req.shard.owns(i)).collect();
    let mut wanted: Vec<bool> = vec![false; points.len()];
    for &i in &owned {
        wanted[i / req.seeds.len()] = true;
    }
    let mut cache = Cache {
        text,
        maps: HashMap::new(),
        fields: HashMap::new(),
        plans: HashMap::new(),
        images: HashMap::new(),
        inputs: BTreeMap::new(),
    };
    let mut prepared: Vec<Option<Result<(Scenario, World), String>>> = Vec::new();
    for (p, values) in points.iter().enumerate() {
        if !wanted[p] {
            prepared.push(None);
            continue;
        }
        let r = point_sets(&req.set, &req.vary, values)
            .and_then(|sets| cache.point(&req.scenario, &sets))
            // One line: toml's messages quote the file over several.
            .map_err(|e| one_line(&format!("{e:#}")));
        prepared.push(Some(r));
    }
    let meta = Meta {
        inputs: cache.inputs,
        ..meta
    };
    // A study none of whose points can run is a mistake in the command, not a finding.
    // (A shard's own points may all be bad in a study that is not: it runs and says so.)
    if req.shard == Shard::WHOLE && prepared.iter().flatten().all(|p| p.is_err()) {
        if let Some(Err(first)) = prepared.iter().flatten().next() {
            bail!("no grid point can run; the first: {first}");
        }
    }
    let stop = Arc::new(AtomicBool::new(false));
    watch_interrupt(stop.clone());
    let bar = progress(owned.len() as u64);
    let next = AtomicUsize::new(0);
    let rows = Mutex::new(Vec::with_capacity(owned.len()));
    std::thread::scope(|scope| {
        for _ in 0..req.jobs.max(1) {
            scope.spawn(|| loop {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                let n = next.fetch_add(1, Ordering::Relaxed);
                let Some(&i) = owned.get(n) else { break };
                let (p, k) = (i / req.seeds.len(), i % req.seeds.len());
                let seed = req.seeds[k];
                let outcome = match prepared[p].as_ref().expect("an owned point is prepared") {
                    Ok((s, world)) => Ok(one_run(s, world, seed)),
                    Err(e) => Err(e.clone()),
                };
                let row = Row {
                    point: p,
                    values: points[p].clone(),
                    seed,
                    outcome,
                };
                rows.lock()
                    .expect("no worker panics holding it")
                    .push((i, row));
                bar.inc(1);
            });
        }
    });
    bar.finish_and_clear();
    let mut rows = rows.into_inner().expect("the workers are done");
    rows.sort_by_key(|(i, _)| *i);
    let rows: Vec<Row> = rows.into_iter().map(|(_, r)| r).collect();
    let interrupted = rows.len() < owned.len();
    let meta = Meta {
        done: rows.len(),
        interrupted,
        ..meta
    };
    let elapsed = started.elapsed().as_secs_f64();
    let written = write_study(&req.out, &meta, &rows, req.plots, &req.metrics)?;
    if !req.keep_runs.is_empty() {
        keep_runs(req, &prepared, &rows)?;
    }
    let mut differs = Vec::new();
    if req.distributed && !interrupted {
        differs = distributed(req, &points, &prepared)?;
    }
    let ok = rows.iter().filter(|r| r.success()).count();
    shoal_io::say!(
        "sweep: {} runs ({} points x {} seeds{}) in {elapsed:.1} s, {:.1} runs/s on {} jobs, \
         peak RSS {:.1} MiB; {ok} succeeded -> {} ({})",
        rows.len(),
        points.len(),
        req.seeds.len(),
        if req.shard == Shard::WHOLE {
            String::new()
        } else {
            format!(", shard {}/{}", req.shard.k, req.shard.n)
        },
        rows.len() as f64 / elapsed.max(1e-9),
        req.jobs,
        shoal_io::process::peak_rss_kib() as f64 / 1024.0,
        req.out.display(),
        written.join(", ")
    );
    if interrupted {
        shoal_io::say!(
            "sweep: interrupted after {} of {} runs; what finished is in {}",
            rows.len(),
            owned.len(),
            req.out.display()
        );
    }
    if !differs.is_empty() {
        bail!(
            "over zenoh, {} differ from the in-process runs (distributed.json)",
            differs.join(", ")
        );
    }
    Ok(!interrupted)
}

/// One point's first seed run over zenoh, against the same run in-process.
#[derive(Debug, Serialize)]
struct Distributed {
    point: usize,
    seed: u64,
    /// The lockstep run's telemetry equals the in-process run's, byte for byte.
    equal: bool,
    /// Where both runs are (`run/`, `simulate/`).
    dir: String,
    /// Why the run over zenoh failed, if it did.
    error: Option<String>,
}

/// `--distributed`: each point's first seed (of this shard's runs) as a real lockstep
/// fleet, one agent process per ship, launched by `coordinator run`; its telemetry
/// against the in-process run's. Writes `distributed.json`; the points that differ.
fn distributed(
    req: &Request,
    points: &[Vec<String>],
    prepared: &[Option<Result<(Scenario, World), String>>],
) -> Result<Vec<String>> {
    let exe = std::env::current_exe().context("the coordinator's own executable")?;
    let mut out = Vec::new();
    for (p, values) in points.iter().enumerate() {
        let Some(Ok((s, world))) = &prepared[p] else {
            continue;
        };
        if !req.shard.owns(p * req.seeds.len()) {
            continue;
        }
        let seed = req.seeds[0];
        let dir = req.out.join(format!("distributed/point{p}-seed{seed}"));
        let (sim, net) = (dir.join("simulate"), dir.join("run"));
        let mut one = s.clone();
        one.set_seed(seed);
        crate::offline::write_simulation(&sim, &one, world, false, Instant::now(), false)?;
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .context("a free loopback port for the run's router")?
            .port();
        let mut cmd = std::process::Command::new(&exe);
        cmd.arg("run").arg(&req.scenario);
        for set in point_sets(&req.set, &req.vary, values)? {
            cmd.arg("--set").arg(set.to_string());
        }
        cmd.args(["--seed", &seed.to_string(), "--no-plots", "--run"])
            .arg(format!("sweep-point{p}"))
            .arg("--listen")
            .arg(format!("tcp/127.0.0.1:{port}"))
            .arg("--out")
            .arg(&net);
        files::out_dir(&dir)?;
        let log = std::fs::File::create(dir.join("run.log"))
            .with_context(|| format!("cannot write {}", dir.join("run.log").display()))?;
        let status = cmd
            .stdin(std::process::Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log)
            .status()
            .context("cannot start `coordinator run`")?;
        let read = |d: &Path| std::fs::read(d.join("telemetry.csv")).ok();
        let (error, equal) = if status.success() {
            (None, read(&sim).is_some() && read(&sim) == read(&net))
        } else {
            (
                Some(format!(
                    "`coordinator run` exited with {status}; see run.log"
                )),
                false,
            )
        };
        shoal_io::say!(
            "sweep: point {p} seed {seed} over zenoh: {}",
            match (&error, equal) {
                (Some(e), _) => e.clone(),
                (None, true) => "equals the in-process run".into(),
                (None, false) => "DIFFERS from the in-process run".into(),
            }
        );
        out.push(Distributed {
            point: p,
            seed,
            equal,
            dir: dir.display().to_string(),
            error,
        });
    }
    files::write_json(req.out.join("distributed.json"), &out)?;
    Ok(out
        .iter()
        .filter(|d| !d.equal)
        .map(|d| format!("point {} seed {}", d.point, d.seed))
        .collect())
}

/// A progress bar on a terminal (runs done, time left), nothing elsewhere.
fn progress(len: u64) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} runs, {eta} left")
    {
        bar.set_style(style);
    }
    bar
}

/// Set `stop` on the first Ctrl-C (or SIGTERM): the runs under way finish, no more start.
fn watch_interrupt(stop: Arc<AtomicBool>) {
    std::thread::spawn(move || {
        let Ok(rt) = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
        else {
            return;
        };
        rt.block_on(async { shoal_io::signal::shutdown_signal().await });
        stop.store(true, Ordering::Relaxed);
        shoal_io::say!("sweep: stopping after the runs under way (again to quit at once)");
        // A second signal ends the process, wherever the sweep is (writing, plotting,
        // keeping runs, running fleets).
        rt.block_on(async { shoal_io::signal::shutdown_signal().await });
        std::process::exit(130);
    });
}

fn sha256(bytes: impl AsRef<[u8]>) -> String {
    use sha2::Digest;
    let d = sha2::Sha256::digest(bytes.as_ref());
    d.iter().map(|b| format!("{b:02x}")).collect()
}

/// One grid point's statistics in `sweep.json`.
#[derive(Debug, Serialize)]
struct PointStats {
    point: usize,
    values: serde_json::Map<String, serde_json::Value>,
    runs: usize,
    successes: usize,
    /// Runs that could not start (the point's scenario is invalid).
    errors: usize,
    success_rate: f64,
    wilson95: (f64, f64),
    metrics: serde_json::Map<String, serde_json::Value>,
    failed: Vec<Failed>,
}

#[derive(Debug, Serialize)]
struct Failed {
    seed: u64,
    why: String,
    command: String,
}

#[derive(Debug, Serialize)]
struct StudyJson<'a> {
    scenario: &'a str,
    set: &'a [String],
    vary: &'a [(String, Vec<String>)],
    seeds: &'a [u64],
    runs: usize,
    interrupted: bool,
    /// Success: the run ended settled (the leader arrived and every follower is in its
    /// place), with no ship on land and no pair under `min_separation`.
    points: Vec<PointStats>,
}

/// Why a run failed, in words.
fn why(row: &Row) -> String {
    match &row.outcome {
        Err(e) => format!("not run: {e}"),
        Ok(o) => {
            let mut w = Vec::new();
            if o.end != "settled" {
                w.push(format!("ended by {}", o.end));
            }
            if o.ship_collisions > 0 {
                w.push(format!(
                    "{} pair-steps under min_separation",
                    o.ship_collisions
                ));
            }
            if o.obstacle_collisions > 0 {
                w.push(format!("{} ship-steps on land", o.obstacle_collisions));
            }
            w.join(", ")
        }
    }
}

/// The statistics of every point from rows sorted by point and seed.
fn point_stats(meta: &Meta, rows: &[Row]) -> Vec<PointStats> {
    let keys = meta.keys();
    let mut out: Vec<PointStats> = Vec::new();
    let mut at = 0;
    while at < rows.len() {
        let p = rows[at].point;
        let end = at + rows[at..].iter().take_while(|r| r.point == p).count();
        let group: Vec<&Row> = rows[at..end].iter().collect();
        at = end;
        let values = &group[0].values;
        let sets: Vec<String> = (meta.set.iter().cloned())
            .chain(keys.iter().zip(values).map(|(k, v)| format!("{k}={v}")))
            .collect();
        let failed = group
            .iter()
            .filter(|r| !r.success())
            .map(|r| Failed {
                seed: r.seed,
                why: why(r),
                command: reproduce(&meta.scenario, &sets, r.seed, &run_name(p, r.seed)),
            })
            .collect();
        out.push(stats_of(p, &keys, values, &group, failed));
    }
    out
}

/// The statistics of the runs `group`, point `p` with `values` of `keys`.
fn stats_of(
    p: usize,
    keys: &[String],
    values: &[String],
    group: &[&Row],
    failed: Vec<Failed>,
) -> PointStats {
    let successes = group.iter().filter(|r| r.success()).count();
    let errors = group.iter().filter(|r| r.outcome.is_err()).count();
    let mut metrics = serde_json::Map::new();
    for (name, worse) in METRICS {
        let v: Vec<f64> = group
            .iter()
            .filter_map(|r| r.outcome.as_ref().ok()?.metric(name))
            .collect();
        metrics.insert(
            name.into(),
            serde_json::to_value(Spread::of(&v, worse)).expect("plain numbers"),
        );
    }
    PointStats {
        point: p,
        values: (keys.iter().zip(values))
            .map(|(k, v)| (k.clone(), serde_json::Value::String(v.clone())))
            .collect(),
        runs: group.len(),
        successes,
        errors,
        success_rate: successes as f64 / group.len() as f64,
        wilson95: stats::wilson(successes, group.len()),
        metrics,
        failed,
    }
}

/// Write `sweep.csv`, `sweep.json`, `sweep.meta.json` and the plots from `rows` (sorted
/// by point and seed); the names of what was written.
fn write_study(
    out: &Path,
    meta: &Meta,
    rows: &[Row],
    plots: bool,
    metrics: &[String],
) -> Result<Vec<String>> {
    let mut csv = stats::header(&meta.keys());
    csv.push('\n');
    for r in rows {
        csv.push_str(&r.csv());
        csv.push('\n');
    }
    let csv_path = out.join("sweep.csv");
    std::fs::write(&csv_path, csv)
        .with_context(|| format!("cannot write {}", csv_path.display()))?;
    let stats = point_stats(meta, rows);
    let json = StudyJson {
        scenario: &meta.scenario,
        set: &meta.set,
        vary: &meta.vary,
        seeds: &meta.seeds,
        runs: rows.len(),
        interrupted: meta.interrupted,
        points: stats,
    };
    files::write_json(out.join("sweep.json"), &json)?;
    files::write_json(out.join("sweep.meta.json"), meta)?;
    // Every failed run's reproducing command, one a line, for a shell.
    let failed: String = json
        .points
        .iter()
        .flat_map(|p| p.failed.iter().map(|f| format!("{}\n", f.command)))
        .collect();
    let failed_path = out.join("failed.txt");
    std::fs::write(&failed_path, failed)
        .with_context(|| format!("cannot write {}", failed_path.display()))?;
    let mut written = vec![
        "sweep.csv".to_string(),
        "sweep.json".into(),
        "failed.txt".into(),
    ];
    if plots && !json.points.is_empty() {
        written.extend(draw(out, meta, rows, &json.points, metrics)?);
    }
    for p in json.points.iter().filter(|p| !p.failed.is_empty()) {
        for f in p.failed.iter().take(3) {
            shoal_io::say!(
                "sweep: point {} seed {} failed ({}): {}",
                p.point,
                f.seed,
                f.why,
                f.command
            );
        }
        if p.failed.len() > 3 {
            shoal_io::say!(
                "sweep: point {}: {} more failed runs, each with its command in sweep.json",
                p.point,
                p.failed.len() - 3
            );
        }
    }
    Ok(written)
}

/// The plots: the success rate and `metrics` against the varied key (one key); with
/// several keys, the same against each key, pooled over the others' values (a main-effects
/// plot), and for two keys the success rate as a heat map too.
fn draw(
    out: &Path,
    meta: &Meta,
    rows: &[Row],
    points: &[PointStats],
    metrics: &[String],
) -> Result<Vec<String>> {
    use shoal_view::plots::sweep::Heat;
    let keys = meta.keys();
    if keys.len() == 1 {
        return draw_against(out, &keys[0], None, points, metrics);
    }
    let mut written = Vec::new();
    for (i, key) in keys.iter().enumerate() {
        let others: Vec<&str> = (keys.iter().enumerate())
            .filter(|&(j, _)| j != i)
            .map(|(_, k)| k.as_str())
            .collect();
        let pooled = pool_by(meta, rows, i);
        written.extend(draw_against(
            out,
            key,
            Some(&others.join(", ")),
            &pooled,
            metrics,
        )?);
    }
    if keys.len() == 2 {
        let (kx, ky) = (&keys[1], &keys[0]);
        let (xs, ys) = (&meta.vary[1].1, &meta.vary[0].1);
        let mut rate = vec![vec![None; xs.len()]; ys.len()];
        for p in points {
            let (iy, ix) = (p.point / xs.len(), p.point % xs.len());
            rate[iy][ix] = Some(p.success_rate);
        }
        let heat = Heat {
            xkey: kx.clone(),
            ykey: ky.clone(),
            xs: xs.clone(),
            ys: ys.clone(),
            rate,
        };
        shoal_view::plots::render_png(&heat, &out.join("success_heatmap.png"))?;
        written.push("success_heatmap.png".to_string());
    }
    Ok(written)
}

/// The statistics of the study's rows grouped by the value of varied key `i` alone,
/// pooled over the other keys' values (the value's index as the point; no failed runs
/// listed: the plots do not show them).
fn pool_by(meta: &Meta, rows: &[Row], i: usize) -> Vec<PointStats> {
    let (key, values) = &meta.vary[i];
    let mut groups: Vec<Vec<&Row>> = vec![Vec::new(); values.len()];
    for r in rows {
        if let Some(v) = values.iter().position(|x| *x == r.values[i]) {
            groups[v].push(r);
        }
    }
    let keys = [key.clone()];
    (groups.iter().enumerate())
        .filter(|(_, g)| !g.is_empty())
        .map(|(v, g)| stats_of(v, &keys, std::slice::from_ref(&values[v]), g, Vec::new()))
        .collect()
}

/// The success rate and `metrics` against `key`, one plot each: `success.png` and
/// `<metric>.png` for a single key, `success_by_<key>.png` and `<metric>_by_<key>.png`
/// pooled over the keys `others`.
fn draw_against(
    out: &Path,
    key: &str,
    others: Option<&str>,
    points: &[PointStats],
    metrics: &[String],
) -> Result<Vec<String>> {
    use shoal_view::plots::sweep::Line;
    let mut written = Vec::new();
    let suffix = others.map_or(String::new(), |_| format!("_by_{key}"));
    let pooled = others.map(str::to_string);
    let xs: Vec<String> = points
        .iter()
        .map(|p| p.values[key].as_str().unwrap_or("").to_string())
        .collect();
    let success = Line {
        key: key.to_string(),
        ylabel: "success rate (95 % Wilson interval)".into(),
        xs: xs.clone(),
        mean: points.iter().map(|p| Some(p.success_rate)).collect(),
        band: points.iter().map(|p| Some(p.wilson95)).collect(),
        worst: None,
        runs: points.iter().map(|p| p.runs).collect(),
        pooled: pooled.clone(),
    };
    let name = format!("success{suffix}.png");
    shoal_view::plots::render_png(&success, &out.join(&name))?;
    written.push(name);
    for m in metrics {
        let spread = |p: &PointStats, f: &str| p.metrics[m][f].as_f64();
        let line = Line {
            key: key.to_string(),
            ylabel: format!("{m} (mean ± std, worst)"),
            xs: xs.clone(),
            mean: points.iter().map(|p| spread(p, "mean")).collect(),
            band: points
                .iter()
                .map(|p| {
                    let (m, s) = (spread(p, "mean")?, spread(p, "std").unwrap_or(0.0));
                    Some((m - s, m + s))
                })
                .collect(),
            worst: Some(points.iter().map(|p| spread(p, "worst")).collect()),
            runs: points.iter().map(|p| p.runs).collect(),
            pooled: pooled.clone(),
        };
        let name = format!("{m}{suffix}.png");
        shoal_view::plots::render_png(&line, &out.join(&name))?;
        written.push(name);
    }
    Ok(written)
}

/// `--keep-runs`: the chosen runs again, written as `simulate` writes them.
fn keep_runs(
    req: &Request,
    prepared: &[Option<Result<(Scenario, World), String>>],
    rows: &[Row],
) -> Result<()> {
    let keys: Vec<String> = req.vary.iter().map(|v| v.key.clone()).collect();
    for r in rows {
        let kept = (req.keep_runs.iter()).any(|k| k.keeps(&keys, &r.values, r.seed, r.success()));
        if !kept {
            continue;
        }
        let Some(Ok((s, world))) = &prepared[r.point] else {
            continue;
        };
        let mut s = s.clone();
        s.set_seed(r.seed);
        let dir = req.out.join(run_name(r.point, r.seed));
        crate::offline::write_simulation(&dir, &s, world, req.plots, Instant::now(), false)?;
    }
    Ok(())
}

/// `coordinator sweep --merge DIR...`: the shards of one study joined, with its tables,
/// statistics and plots as if it had run at once.
pub fn merge_cmd(dirs: &[PathBuf], out: &Path, plots: bool, metrics: &[String]) -> Result<()> {
    let mut metas: Vec<(PathBuf, Meta)> = Vec::new();
    for d in dirs {
        let p = d.join("sweep.meta.json");
        let text = std::fs::read_to_string(&p)
            .with_context(|| format!("cannot read {} (not a sweep directory?)", p.display()))?;
        let meta: Meta =
            serde_json::from_str(&text).with_context(|| format!("invalid {}", p.display()))?;
        metas.push((d.clone(), meta));
    }
    let first = metas[0].1.clone();
    let n = first.shard.n;
    for (d, m) in &metas {
        let runs = grid_runs(m.seeds.len(), m.vary.iter().map(|(_, v)| v.len()));
        if m.shard.n == 0 || m.shard.k >= m.shard.n || runs != Some(m.runs) {
            bail!(
                "{}: sweep.meta.json is not a sweep's (shard {}/{}, {} runs for the grid)",
                d.display(),
                m.shard.k,
                m.shard.n,
                m.runs
            );
        }
    }
    let grid = first.grid();
    let mut seen = vec![None::<PathBuf>; n];
    for (d, m) in &metas {
        if !m.same_study(&first) {
            bail!(
                "{}: a shard of another study than {} (scenario, overrides, grid, seeds or \
                 shard count differ)",
                d.display(),
                metas[0].0.display()
            );
        }
        let differs = (metas.iter()).find_map(|(od, o)| Some((od, m.differing_input(o)?)));
        if let Some((od, file)) = differs {
            bail!(
                "{} and {}: their runs read different {file} (its SHA-256 differs)",
                od.display(),
                d.display()
            );
        }
        if let Some(other) = &seen[m.shard.k] {
            bail!(
                "shard {}/{n} is given twice: {} and {}",
                m.shard.k,
                other.display(),
                d.display()
            );
        }
        if m.interrupted {
            bail!(
                "{}: shard {}/{n} was interrupted ({} runs done); run it again",
                d.display(),
                m.shard.k,
                m.done
            );
        }
        seen[m.shard.k] = Some(d.clone());
    }
    let missing: Vec<String> = (0..n)
        .filter(|&k| seen[k].is_none())
        .map(|k| format!("{k}/{n}"))
        .collect();
    if !missing.is_empty() {
        bail!("shards missing: {}", missing.join(", "));
    }
    let keys = first.keys();
    let per_point = first.seeds.len();
    let mut rows: Vec<(usize, Row)> = Vec::new();
    for (d, m) in &metas {
        let p = d.join("sweep.csv");
        let text =
            std::fs::read_to_string(&p).with_context(|| format!("cannot read {}", p.display()))?;
        let mut lines = text.lines();
        if lines.next() != Some(stats::header(&keys).as_str()) {
            bail!("{}: not this study's header", p.display());
        }
        let mut count = 0;
        for (n, line) in lines.enumerate() {
            let row = Row::parse(line, keys.len())
                .with_context(|| format!("{} line {}", p.display(), n + 2))?;
            let k = first
                .seeds
                .iter()
                .position(|&s| s == row.seed)
                .with_context(|| {
                    format!(
                        "{} line {}: seed {} is not the study's",
                        p.display(),
                        n + 2,
                        row.seed
                    )
                })?;
            let i = row.point * per_point + k;
            if !m.shard.owns(i) || i >= first.runs {
                bail!("{} line {}: a run of another shard", p.display(), n + 2);
            }
            if grid.get(row.point) != Some(&row.values) {
                bail!(
                    "{} line {}: point {}'s values are not the grid's",
                    p.display(),
                    n + 2,
                    row.point
                );
            }
            rows.push((i, row));
            count += 1;
        }
        if count != m.done {
            bail!("{}: {count} rows, its meta says {}", p.display(), m.done);
        }
    }
    rows.sort_by_key(|(i, _)| *i);
    if let Some(w) = rows.windows(2).find(|w| w[0].0 == w[1].0) {
        bail!("run {} appears twice", w[0].0);
    }
    if rows.len() != first.runs {
        bail!(
            "{} runs in the shards, the study has {}",
            rows.len(),
            first.runs
        );
    }
    let rows: Vec<Row> = rows.into_iter().map(|(_, r)| r).collect();
    let inputs = (metas.iter()).flat_map(|(_, m)| m.inputs.clone()).collect();
    let meta = Meta {
        shard: Shard::WHOLE,
        done: rows.len(),
        interrupted: false,
        inputs,
        ..first
    };
    files::out_dir(out)?;
    let written = write_study(out, &meta, &rows, plots, metrics)?;
    shoal_io::say!(
        "sweep: merged {} shards, {} runs -> {} ({})",
        n,
        rows.len(),
        out.display(),
        written.join(", ")
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reproducing_command_quotes_what_a_shell_would_split() {
        let c = reproduce(
            "configs/a b.toml",
            &["comms.drop=0.2".into(), "leader.start=[1, 2]".into()],
            7,
            "runs/point0-seed7",
        );
        assert_eq!(
            c,
            "coordinator simulate 'configs/a b.toml' --set comms.drop=0.2 \
             --set 'leader.start=[1, 2]' --seed 7 --out runs/point0-seed7"
        );
    }

    /// A meta written before the input files' hashes were recorded still reads, with
    /// none.
    #[test]
    fn a_meta_without_input_hashes_still_reads() {
        let meta: Meta = serde_json::from_str(
            r#"{"scenario": "s.toml", "sha256": "ab", "set": [], "vary": [["a", ["1"]]],
                "seeds": [1], "shard": {"k": 0, "n": 1}, "runs": 1, "done": 1,
                "interrupted": false}"#,
        )
        .unwrap();
        assert!(meta.inputs.is_empty());
    }

    /// Pooled by one key, a value's statistics are those of every run with that value,
    /// whatever the other keys: successes counted over them, metrics over all their runs.
    #[test]
    fn pooling_by_a_key_counts_every_run_with_its_value() {
        let meta = Meta {
            scenario: "s.toml".into(),
            sha256: String::new(),
            set: Vec::new(),
            vary: vec![
                ("a".into(), vec!["1".into(), "2".into()]),
                ("b".into(), vec!["x".into(), "y".into()]),
            ],
            seeds: vec![1, 2],
            inputs: BTreeMap::new(),
            shard: Shard::WHOLE,
            runs: 8,
            done: 8,
            interrupted: false,
        };
        let outcome = |success: bool, sep: f64| Outcome {
            success,
            end: if success { "settled" } else { "max_steps" }.into(),
            reached: true,
            arrival_time_s: Some(10.0),
            min_clearance_m: 5.0,
            min_separation_m: sep,
            ship_collisions: 0,
            obstacle_collisions: 0,
            final_formation_error_m: 0.1,
            degraded_s: 0.0,
            longest_hold_s: 0.0,
            safe_stops: 0,
            safety_s: 0.0,
            messages_lost: 0,
        };
        let mut rows = Vec::new();
        for (p, values) in meta.grid().into_iter().enumerate() {
            for seed in [1, 2] {
                // Only a = 2, b = y, seed 2 fails; separation 10 * point + seed.
                let fail = p == 3 && seed == 2;
                rows.push(Row {
                    point: p,
                    values: values.clone(),
                    seed,
                    outcome: Ok(outcome(!fail, 10.0 * p as f64 + seed as f64)),
                });
            }
        }
        let by_a = pool_by(&meta, &rows, 0);
        assert_eq!(by_a.len(), 2);
        assert_eq!((by_a[0].runs, by_a[0].successes), (4, 4));
        assert_eq!((by_a[1].runs, by_a[1].successes), (4, 3));
        assert_eq!(by_a[1].values["a"], "2");
        // a = 2 is points 2 and 3: separations 21, 22, 31, 32.
        assert_eq!(by_a[1].metrics["min_separation_m"]["mean"], 26.5);
        assert_eq!(by_a[1].metrics["min_separation_m"]["worst"], 21.0);
        let by_b = pool_by(&meta, &rows, 1);
        assert_eq!((by_b[1].runs, by_b[1].successes), (4, 3));
        assert_eq!(by_b[1].values["b"], "y");
        // b = y is points 1 and 3: separations 11, 12, 31, 32.
        assert_eq!(by_b[1].metrics["min_separation_m"]["mean"], 21.5);
    }
}
