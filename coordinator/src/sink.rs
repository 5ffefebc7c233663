//! Where `simulate` writes as the run goes: the telemetry rows and the MCAP log, each on
//! its own thread fed in blocks of steps, and the run's data for the plots, kept in
//! memory (nothing is read back from the files).

use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;

use anyhow::{anyhow, Context, Result};
use shared::control::graph::ShipId;
use shared::control::ship::{EventAt, ShipState};
use shared::protocol::events::Record;
use shared::protocol::telemetry;
use shared::protocol::telemetry::{push_link_rows, LinkSample, LINKS_HEADER};
use shared::run::scenario::Scenario;
use shared::run::sim::Observer;
use shared::run::world::World;

use crate::files::Output;
use shoal_view::data::{Point, RunData};
use shoal_view::mcap::Stream;

/// What the run produced, in the order the log takes it: for each step, its states and
/// link samples, then its events (see [`Stream`]).
enum Item {
    Begin(u64),
    Event(Record),
    Sample(ShipId, LinkSample),
    State(ShipState),
}

/// Steps' worth of items sent to the writers at once.
type Block = Arc<Vec<Item>>;

/// Items per block: large enough that the channel costs nothing per item, small enough
/// that the writers start early and the blocks in flight stay a few MB.
const BLOCK: usize = 4096;

/// Blocks in flight per writer before the simulator waits for it (the two share them):
/// at most about 30 MB (an item is 120 bytes). The writers are slower than the simulator;
/// with 8 it waited for them all along, with 64 it ends earlier and the plots are drawn
/// while the writers finish (50 ships x 16,000 steps: 0.48 -> 0.44 s, peak RSS 89 ->
/// 113 MB).
const IN_FLIGHT: usize = 64;

/// The simulator's observer: it feeds the two writers and keeps what the plots need.
pub struct Sink {
    block: Vec<Item>,
    /// Events labelled with the step being logged or later: they go after its states.
    held: Vec<Record>,
    csv: (SyncSender<Block>, JoinHandle<Result<()>>),
    mcap: (SyncSender<Block>, JoinHandle<Result<PathBuf>>),
    data: RunData,
    events: String,
    links: String,
}

impl Sink {
    /// Start writing `telemetry.csv` and `telemetry.mcap` in `out`.
    pub fn start(out: &Path, s: &Scenario, world: &World) -> Result<Self> {
        let mut csv = Output::create(out.join("telemetry.csv"))?;
        let rows =
            telemetry::Writer::with_capacity(s.kinetic(), 1 << 17).with_georef(s.map.georef());
        csv.write(rows.header_line())?;
        let (csv_tx, csv_rx) = sync_channel::<Block>(IN_FLIGHT);
        let csv = spawn("csv writer", move || write_csv(csv, rows, csv_rx))?;
        let stream = Stream::create(out, s, world)?;
        let (mcap_tx, mcap_rx) = sync_channel::<Block>(IN_FLIGHT);
        let mcap = spawn("mcap writer", move || write_mcap(stream, mcap_rx))?;
        Ok(Self {
            block: Vec::with_capacity(BLOCK),
            held: Vec::new(),
            csv: (csv_tx, csv),
            mcap: (mcap_tx, mcap),
            data: RunData {
                tracks: vec![Vec::new(); s.ships()],
                ..RunData::default()
            },
            events: String::new(),
            links: format!("{LINKS_HEADER}\n"),
        })
    }

    fn push(&mut self, item: Item) {
        self.block.push(item);
        if self.block.len() >= BLOCK {
            self.send();
        }
    }

    /// Send the block to both writers (a writer that has stopped has failed: its error
    /// comes out of [`Writers::wait`]).
    fn send(&mut self) {
        let block: Block = Arc::new(std::mem::replace(
            &mut self.block,
            Vec::with_capacity(BLOCK),
        ));
        let _ = self.csv.0.send(Arc::clone(&block));
        let _ = self.mcap.0.send(block);
    }

    /// The run has ended: send what is left to the writers and hand over the run's data
    /// for the plots, its `events.jsonl` and its `links.csv` text, while they finish.
    pub fn close(mut self) -> (RunData, String, String, Writers) {
        for e in std::mem::take(&mut self.held) {
            self.push(Item::Event(e));
        }
        self.send();
        let Self {
            csv: (csv_tx, csv),
            mcap: (mcap_tx, mcap),
            data,
            events,
            links,
            ..
        } = self;
        drop((csv_tx, mcap_tx));
        (data, events, links, Writers { csv, mcap })
    }
}

/// The two writers, finishing what they were sent.
pub struct Writers {
    csv: JoinHandle<Result<()>>,
    mcap: JoinHandle<Result<PathBuf>>,
}

impl Writers {
    /// Wait for both; the MCAP file's path, or what went wrong (both, if both failed).
    pub fn wait(self) -> Result<PathBuf> {
        let csv = join(self.csv, "telemetry.csv");
        let mcap = join(self.mcap, "telemetry.mcap");
        match (csv, mcap) {
            (Ok(()), mcap) => mcap,
            (Err(e), Ok(_)) => Err(e),
            (Err(csv), Err(mcap)) => Err(csv.context(format!("and {mcap:#}"))),
        }
    }
}

fn spawn<T: Send + 'static>(
    name: &str,
    f: impl FnOnce() -> Result<T> + Send + 'static,
) -> Result<JoinHandle<Result<T>>> {
    (std::thread::Builder::new().name(name.into()))
        .spawn(f)
        .with_context(|| format!("cannot start the {name}"))
}

fn join<T>(handle: JoinHandle<Result<T>>, file: &str) -> Result<T> {
    (handle.join()).map_err(|_| anyhow!("the writer of {file} panicked"))?
}

impl Observer for Sink {
    fn step(&mut self, states: &[ShipState], events: &[EventAt]) {
        let step = states.first().map_or(0, |s| s.step);
        for e in events {
            let record = Record::from(*e);
            self.events.push_str(&record.to_json());
            self.events.push('\n');
            self.data.events.push(record);
            self.held.push(record);
        }
        // The events of the steps before, in the order they came.
        let (before, later): (Vec<Record>, Vec<Record>) = std::mem::take(&mut self.held)
            .into_iter()
            .partition(|e| e.step < step);
        self.held = later;
        for e in before {
            self.push(Item::Event(e));
        }
        self.push(Item::Begin(step));
        for st in states {
            if let Some(track) = (st.ship as usize)
                .checked_sub(1)
                .and_then(|i| self.data.tracks.get_mut(i))
            {
                track.push(Point::from(st));
            }
            self.push(Item::State(*st));
        }
    }

    fn links(&mut self, ship: ShipId, sample: &LinkSample) {
        push_link_rows(&mut self.links, ship, sample);
        self.data
            .links
            .entry(ship)
            .or_default()
            .push(sample.clone());
        self.push(Item::Sample(ship, sample.clone()));
    }
}

/// The CSV writer: every state's row, in blocks.
fn write_csv(mut csv: Output, mut rows: telemetry::Writer, rx: Receiver<Block>) -> Result<()> {
    for block in rx {
        for item in block.iter() {
            if let Item::State(st) = item {
                rows.row(st);
            }
        }
        csv.write(rows.text())?;
        rows.clear();
    }
    csv.flush()
}

/// The MCAP writer: every item, in order.
fn write_mcap(mut log: Stream, rx: Receiver<Block>) -> Result<PathBuf> {
    for block in rx {
        for item in block.iter() {
            match item {
                Item::Begin(step) => log.begin(*step)?,
                Item::Event(e) => log.event(e)?,
                Item::Sample(to, sm) => log.sample(*to, sm)?,
                Item::State(st) => log.state(st)?,
            }
        }
    }
    log.finish().context("finishing the MCAP log")
}

#[cfg(test)]
mod tests {
    use super::*;
    use shoal_view::mcap;

    #[test]
    fn the_blocks_in_flight_stay_within_their_memory_bound() {
        assert!(std::mem::size_of::<Item>() <= 120);
        assert!(std::mem::size_of::<Item>() * BLOCK * IN_FLIGHT <= 32 << 20);
    }
    use shared::run::sim::simulate_observed;

    /// Every message of a log, in file order: topic, sequence, log time, bytes.
    fn messages(path: &Path) -> Vec<(String, u32, u64, Vec<u8>)> {
        let buf = std::fs::read(path).unwrap();
        (::mcap::MessageStream::new(&buf).unwrap())
            .map(|m| {
                let m = m.unwrap();
                let topic = m.channel.topic.clone();
                (topic, m.sequence, m.log_time, m.data.into_owned())
            })
            .collect()
    }

    #[test]
    fn the_log_streamed_by_simulate_is_the_one_written_from_its_files() {
        // Faults: events, lost messages and link samples that change the scene.
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../tests/fixtures/case1-faults.toml"
        );
        let loaded = crate::files::load(Path::new(path)).unwrap();
        let world = World::prepare(&loaded.scenario, loaded.map).unwrap();
        let s = loaded.scenario;
        let streamed = tempfile::tempdir().unwrap();
        let mut sink = Sink::start(streamed.path(), &s, &world).unwrap();
        simulate_observed(&s, &world, &mut sink);
        let (data, events, links, writers) = sink.close();
        writers.wait().unwrap();
        assert!(!data.events.is_empty() && data.any_loss());
        let from_files = tempfile::tempdir().unwrap();
        for (name, text) in [("events.jsonl", &events), ("links.csv", &links)] {
            std::fs::write(from_files.path().join(name), text).unwrap();
        }
        std::fs::copy(
            streamed.path().join("telemetry.csv"),
            from_files.path().join("telemetry.csv"),
        )
        .unwrap();
        let loaded = RunData::load(from_files.path(), s.ships()).unwrap();
        assert_eq!(loaded.tracks, data.tracks);
        assert_eq!(loaded.events, data.events);
        assert_eq!(loaded.links, data.links);
        mcap::write(from_files.path(), &s, &world, &loaded).unwrap();
        let (a, b) = (
            messages(&streamed.path().join(mcap::FILE)),
            messages(&from_files.path().join(mcap::FILE)),
        );
        assert!(a.len() > 45_000, "{}", a.len());
        // Its states read back are the rows, exactly.
        let rows: Vec<ShipState> =
            shoal_view::data::read_rows(&streamed.path().join("telemetry.csv"))
                .unwrap()
                .map(|r| r.unwrap())
                .collect();
        let recording = mcap::read(&streamed.path().join(mcap::FILE)).unwrap();
        assert_eq!(recording.states, rows);
        let first = a.iter().zip(&b).position(|(x, y)| x != y);
        assert!(
            a == b,
            "the two logs differ ({} and {} messages), first at {first:?}: {:?} / {:?}",
            a.len(),
            b.len(),
            first.map(|i| (&a[i].0, a[i].1, a[i].2)),
            first.map(|i| (&b[i].0, b[i].1, b[i].2)),
        );
    }
}
