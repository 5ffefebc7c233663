//! Telemetry from several sources, merged into one file in (step, ship) order with the
//! run's metrics recomputed: the end of a run whose coordinator took rows over from the
//! ships' records, and `coordinator merge`, which rebuilds a whole run from the ships'
//! own records alone.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::Serialize;
use shared::control::graph::ShipId;
use shared::control::ship::ShipState;
use shared::geometry::map::GridMap;
use shared::protocol::events::Record;
use shared::protocol::record::ShipMeta;
use shared::protocol::telemetry;
use shared::protocol::telemetry::LinkSample;
use shared::protocol::wire::{Clock, ShipCounters};
use shared::run::metrics::{EndRule, Monitor, ShipNetwork, Summary};
use shared::run::scenario::{MapSpec, Scenario};
use shared::run::world::World;

use shoal_view::data::{read_rows, Rows};

use crate::files::{self, Output};

/// Rows of every source in (step, ship) order; a row given twice is kept once.
pub fn merge_sorted(sources: Vec<Rows>) -> impl Iterator<Item = Result<ShipState>> {
    let mut sources = sources;
    let mut heap = BinaryHeap::new();
    let mut failed = None;
    for (i, src) in sources.iter_mut().enumerate() {
        match src.next() {
            Some(Ok(s)) => heap.push(Reverse(((s.step, s.ship), i, Key(s)))),
            Some(Err(e)) => failed = failed.or(Some(e)),
            None => {}
        }
    }
    let mut last: Option<(u64, u32)> = None;
    std::iter::from_fn(move || loop {
        if let Some(e) = failed.take() {
            return Some(Err(e));
        }
        let Reverse((key, i, Key(s))) = heap.pop()?;
        match sources[i].next() {
            Some(Ok(n)) => heap.push(Reverse(((n.step, n.ship), i, Key(n)))),
            Some(Err(e)) => failed = Some(e),
            None => {}
        }
        if last == Some(key) {
            continue;
        }
        last = Some(key);
        return Some(Ok(s));
    })
}

/// A state ordered only by its (step, ship) key in the heap.
struct Key(ShipState);
impl PartialEq for Key {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}
impl Eq for Key {}
impl PartialOrd for Key {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Key {
    fn cmp(&self, _: &Self) -> std::cmp::Ordering {
        std::cmp::Ordering::Equal
    }
}

/// Write `rows` as the telemetry file `path`, feeding the run's monitor step by step.
/// With `end_rule`, stop after the step at which the end rule ends the run (as a live
/// run would have); without, write them all. Returns the summary, the last step and the
/// end rule if it fired.
pub fn write_telemetry(
    path: PathBuf,
    rows: impl Iterator<Item = Result<ShipState>>,
    s: &Scenario,
    world: &World,
    end_rule: bool,
) -> Result<(Summary, Option<u64>, Option<EndRule>)> {
    let tmp = path.with_extension("csv.part");
    let mut out = Output::create(tmp.clone())?;
    let mut writer =
        telemetry::Writer::with_capacity(s.kinetic(), 1 << 16).with_georef(s.map.georef());
    out.write(writer.header_line())?;
    let mut monitor = Monitor::new(s, &world.path.timed);
    let (mut step, mut last) = (Vec::new(), None);
    let mut flush_step = |states: &mut Vec<ShipState>, out: &mut Output| -> Result<bool> {
        monitor.record(&world.map, &world.fields, states);
        writer.rows(states.iter());
        states.clear();
        out.write(writer.text())?;
        writer.clear();
        Ok(end_rule && monitor.finished())
    };
    let mut ended = false;
    for row in rows {
        let row = row?;
        let new_step = step.first().is_some_and(|f: &ShipState| f.step != row.step);
        if new_step && flush_step(&mut step, &mut out)? {
            ended = true;
            break;
        }
        last = Some(row.step);
        step.push(row);
    }
    if !ended && !step.is_empty() {
        flush_step(&mut step, &mut out)?;
    }
    out.flush()?;
    drop(out);
    std::fs::rename(&tmp, &path).with_context(|| format!("cannot write {}", path.display()))?;
    let mut summary = monitor.summary(0.0);
    summary.planner = world.path.report();
    let last = if ended { Some(summary.steps) } else { last };
    Ok((summary, last, monitor.end().filter(|_| end_rule)))
}

/// One ship's record directory, read.
struct ShipRecordDir {
    dir: PathBuf,
    meta: ShipMeta,
}

fn read_record_dir(dir: &Path) -> Result<ShipRecordDir> {
    let path = dir.join("ship.json");
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "{} is not a ship's record: cannot read {}",
            dir.display(),
            path.display()
        )
    })?;
    let meta: ShipMeta = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a ship's ship.json", path.display()))?;
    Ok(ShipRecordDir {
        dir: dir.to_path_buf(),
        meta,
    })
}

/// A finished ship's final counters and in-link samples from its own record (`None`
/// while it has not finished).
pub fn final_of_record(dir: &Path) -> Result<Option<(ShipCounters, Vec<LinkSample>)>> {
    let r = read_record_dir(dir)?;
    let Some(counters) = r.meta.counters else {
        return Ok(None);
    };
    let mut links = shoal_view::data::read_links(&dir.join("links.csv"))?;
    Ok(Some((
        counters,
        links.remove(&r.meta.ship).unwrap_or_default(),
    )))
}

/// The scenario and map the records were made with: `--scenario`, or the copy in the
/// first record (its map image is the record's `map.png`).
fn scenario_of(first: &Path, explicit: Option<&Path>) -> Result<(Scenario, World)> {
    let (s, map) = match explicit {
        Some(p) => {
            let loaded = files::load(p)?;
            (loaded.scenario, loaded.map)
        }
        None => {
            let path = first.join("scenario.toml");
            let text = std::fs::read_to_string(&path)
                .with_context(|| format!("cannot read {} (or give --scenario)", path.display()))?;
            let mut s = Scenario::parse(&text)
                .with_context(|| format!("invalid scenario {}", path.display()))?;
            if s.current_file.is_some() {
                let csv_path = first.join("current.csv");
                let csv = std::fs::read_to_string(&csv_path)
                    .with_context(|| format!("cannot read {}", csv_path.display()))?;
                s.set_current_csv(&csv)
                    .with_context(|| format!("invalid {}", csv_path.display()))?;
            }
            let png = first.join("map.png");
            let read_png =
                || std::fs::read(&png).with_context(|| format!("cannot read {}", png.display()));
            let map = match &s.map {
                MapSpec::Image { .. } => s.build_map(Some(&read_png()?)).map_err(Into::into),
                // The ship's record holds the chart's grid as it was rasterised.
                MapSpec::Chart { resolution, .. } => {
                    GridMap::from_image_bytes(&read_png()?, *resolution).map_err(Into::into)
                }
                MapSpec::Obstacles { .. } => s.build_map(None).map_err(anyhow::Error::from),
            }
            .with_context(|| format!("invalid scenario {}", path.display()))?;
            (s, map)
        }
    };
    let world = World::prepare(&s, map).context("the records' scenario")?;
    Ok((s, world))
}

/// `summary.json` of a merged run.
#[derive(Debug, Serialize)]
struct MergedSummary {
    #[serde(flatten)]
    base: Summary,
    run: String,
    clock: Option<Clock>,
    /// `settled`, `safe_stop` or `max_steps` when the end rule ended the run in the
    /// records; `records_end` when they stop before it does.
    end: String,
    merged_from: Vec<PathBuf>,
    agents: Vec<MergedAgent>,
}

#[derive(Debug, Serialize)]
struct MergedAgent {
    ship: ShipId,
    #[serde(flatten)]
    counters: Option<ShipCounters>,
    outcome: Option<String>,
}

/// The record directories, read and checked: one run, one record per ship.
fn read_records(dirs: &[PathBuf]) -> Result<Vec<ShipRecordDir>> {
    let records = dirs
        .iter()
        .map(|d| read_record_dir(d))
        .collect::<Result<Vec<_>>>()?;
    let first = &records[0];
    if let Some(other) = records.iter().find(|r| r.meta.run != first.meta.run) {
        bail!(
            "{} is a record of run {:?}, {} of run {:?}: merge the records of one run",
            other.dir.display(),
            other.meta.run,
            first.dir.display(),
            first.meta.run
        );
    }
    let mut ids: Vec<ShipId> = records.iter().map(|r| r.meta.ship).collect();
    ids.sort();
    if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
        bail!("two records of ship {}", w[0]);
    }
    Ok(records)
}

/// Every ship's events up to `last`, in step order, written to `path`.
fn write_events(records: &[ShipRecordDir], last: u64, path: PathBuf) -> Result<Vec<Record>> {
    let mut events = Vec::new();
    for r in records {
        // Every ship's record has its events file, empty or not.
        let path = r.dir.join("events.jsonl");
        if !path.exists() {
            bail!(
                "cannot read {}: the ship's record has no events",
                path.display()
            );
        }
        events.extend(shoal_view::data::read_events(&path)?);
    }
    events.retain(|e| e.step <= last);
    events.sort_by_key(|e| (e.step, e.ship.unwrap_or(0)));
    let mut text = String::new();
    for e in &events {
        text.push_str(&e.to_json());
        text.push('\n');
    }
    std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(events)
}

/// Every ship's link samples up to `last` (from the records' `links.csv`), written to
/// `path` in step order.
fn write_links(records: &[ShipRecordDir], last: u64, path: &Path) -> Result<()> {
    let mut samples = Vec::new();
    for r in records {
        for (to, list) in shoal_view::data::read_links(&r.dir.join("links.csv"))? {
            samples.extend(list.into_iter().filter(|s| s.step <= last).map(|s| (to, s)));
        }
    }
    samples.sort_by_key(|(to, s)| (s.step, *to));
    shoal_view::data::write_links(path, samples.iter().map(|(to, s)| (*to, s)))
}

/// `coordinator merge`: rebuild a run from its ships' own records.
pub fn merge_cmd(dirs: &[PathBuf], out: &Path, scenario: Option<&Path>, plots: bool) -> Result<()> {
    let records = read_records(dirs)?;
    let first = &records[0];
    let (s, world) = scenario_of(&first.dir, scenario)?;
    if let Some(r) = (records.iter()).find(|r| r.meta.ship as usize > s.ships() || r.meta.ship == 0)
    {
        let (dir, ship) = (r.dir.display(), r.meta.ship);
        bail!("{dir}: ship {ship} is not part of scenario {:?}", s.name);
    }
    files::out_dir(out)?;
    let sources = (records.iter())
        .map(|r| read_rows(&r.dir.join("telemetry.csv")))
        .collect::<Result<Vec<_>>>()?;
    let telemetry = out.join("telemetry.csv");
    let (mut base, last, rule) =
        write_telemetry(telemetry, merge_sorted(sources), &s, &world, true)?;
    let events = write_events(&records, last.unwrap_or(0), out.join("events.jsonl"))?;
    write_links(&records, last.unwrap_or(0), &out.join("links.csv"))?;
    let network: Vec<ShipNetwork> = (records.iter())
        .filter_map(|r| {
            r.meta.counters.as_ref().map(|c| ShipNetwork {
                ship: r.meta.ship,
                sent: c.sent,
                links: c.links.clone(),
                degraded_s: c.degraded_s,
            })
        })
        .collect();
    base.add_network(&network);
    base.add_safety(&events);
    let end = match rule {
        Some(rule) => serde_json::to_value(rule)?
            .as_str()
            .unwrap_or_default()
            .to_string(),
        None => "records_end".to_string(),
    };
    let summary = MergedSummary {
        base,
        run: first.meta.run.clone(),
        clock: first.meta.clock,
        end,
        merged_from: dirs.to_vec(),
        agents: (records.iter())
            .map(|r| MergedAgent {
                ship: r.meta.ship,
                counters: r.meta.counters.clone(),
                outcome: r.meta.outcome.clone(),
            })
            .collect(),
    };
    files::write_json(out.join("summary.json"), &summary)?;
    let (_, data) = shoal_view::write(out, &s, &world, plots)?;
    crate::geo::write_run(out, &s, &world, &data)?;
    let (run, steps) = (&summary.run, summary.base.steps + 1);
    shoal_io::say!(
        "{run}: merged {} ship records, {steps} steps ({}), {} events -> {}",
        records.len(),
        summary.end,
        events.len(),
        out.display()
    );
    Ok(())
}
