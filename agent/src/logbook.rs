//! The ship's own record on its host, as a MOOS-IvP vehicle keeps its alog: every state
//! it computed (`telemetry.csv`, the rows of the run's telemetry), every event it
//! reported (`events.jsonl`), its in-link counters once per simulated second
//! (`links.csv`), with `ship.json` (who, which run, which clock, the final counters), the
//! scenario and the map it ran on. `coordinator merge` rebuilds a run from
//! these directories.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use shared::control::ship::{EventAt, ShipState};
use shared::geometry::map::GridMap;
use shared::protocol::events::Record;
use shared::protocol::telemetry;
use shared::protocol::wire::{Clock, ShipCounters};

pub use shared::protocol::record::ShipMeta as Meta;
use shared::protocol::telemetry::{push_link_rows, LinkSample, LINKS_HEADER};

/// A file being written, named in its errors.
struct Out {
    path: PathBuf,
    w: BufWriter<File>,
}

impl Out {
    fn open(path: PathBuf, append: bool, header: Option<&str>) -> Result<Self> {
        let existed = append && path.exists();
        let f = OpenOptions::new()
            .create(true)
            .write(true)
            .append(append)
            .truncate(!append)
            .open(&path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        let mut out = Self {
            path,
            w: BufWriter::with_capacity(1 << 16, f),
        };
        if let (Some(h), false) = (header, existed) {
            out.write(h)?;
            out.write("\n")?;
        }
        Ok(out)
    }

    fn write(&mut self, s: &str) -> Result<()> {
        self.w
            .write_all(s.as_bytes())
            .with_context(|| format!("cannot write {}", self.path.display()))
    }

    fn flush(&mut self) -> Result<()> {
        self.w
            .flush()
            .with_context(|| format!("cannot write {}", self.path.display()))
    }
}

/// The record being written.
pub struct Logbook {
    dir: PathBuf,
    meta: Meta,
    telemetry: Out,
    events: Out,
    links: Out,
    /// The telemetry row being written.
    rows: telemetry::Writer,
    /// The link rows being written.
    row: String,
    last_flush: Instant,
}

impl Logbook {
    /// Create the record in `dir` (appending to one already there when `resume`).
    pub fn create(
        dir: &Path,
        meta: Meta,
        scenario_text: &str,
        map: &GridMap,
        resume: bool,
        kinetic: bool,
        georef: Option<shared::geometry::chart::Georef>,
    ) -> Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| {
            format!(
                "cannot create the ship's record directory {}",
                dir.display()
            )
        })?;
        let write = |name: &str, bytes: &[u8]| {
            let p = dir.join(name);
            std::fs::write(&p, bytes).with_context(|| format!("cannot write {}", p.display()))
        };
        write("scenario.toml", scenario_text.as_bytes())?;
        write("map.png", &map.to_png())?;
        let rows = telemetry::Writer::with_capacity(kinetic, 256).with_georef(georef);
        let telemetry = Out::open(dir.join("telemetry.csv"), resume, Some(rows.header()))?;
        let events = Out::open(dir.join("events.jsonl"), resume, None)?;
        let links = Out::open(dir.join("links.csv"), resume, Some(LINKS_HEADER))?;
        let book = Self {
            dir: dir.to_path_buf(),
            meta,
            telemetry,
            events,
            links,
            rows,
            row: String::with_capacity(256),
            last_flush: Instant::now(),
        };
        book.write_meta()?;
        Ok(book)
    }

    fn write_meta(&self) -> Result<()> {
        let p = self.dir.join("ship.json");
        let text = serde_json::to_string_pretty(&self.meta).context("serialising ship.json")?;
        std::fs::write(&p, text + "\n").with_context(|| format!("cannot write {}", p.display()))
    }

    pub fn set_clock(&mut self, clock: Clock) -> Result<()> {
        self.meta.clock = Some(clock);
        self.write_meta()
    }

    pub fn state(&mut self, s: &ShipState) -> Result<()> {
        self.rows.row(s);
        let written = self.telemetry.write(self.rows.text());
        self.rows.clear();
        written?;
        self.flush_if_due()
    }

    pub fn event(&mut self, e: &EventAt) -> Result<()> {
        self.events.write(&Record::from(*e).to_json())?;
        self.events.write("\n")
    }

    /// The ship's in-link counters at a step, one line per in-link.
    pub fn links(&mut self, sample: &LinkSample) -> Result<()> {
        self.row.clear();
        push_link_rows(&mut self.row, self.meta.ship, sample);
        let rows = std::mem::take(&mut self.row);
        let r = self.links.write(&rows);
        self.row = rows;
        r
    }

    /// Flush at most every second, so a crash loses at most the last second.
    fn flush_if_due(&mut self) -> Result<()> {
        if self.last_flush.elapsed().as_secs() >= 1 {
            self.flush()?;
        }
        Ok(())
    }

    pub fn flush(&mut self) -> Result<()> {
        self.telemetry.flush()?;
        self.events.flush()?;
        self.links.flush()?;
        self.last_flush = Instant::now();
        Ok(())
    }

    /// The end: flush, and write the outcome and the final counters.
    pub fn finish(mut self, outcome: &str, counters: ShipCounters) -> Result<()> {
        self.flush()?;
        self.meta.outcome = Some(outcome.to_string());
        self.meta.counters = Some(counters);
        self.write_meta()
    }
}
