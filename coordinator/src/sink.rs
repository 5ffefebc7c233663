//! Where `simulate` writes as the run goes: the telemetry rows and the MCAP log, each on
//! its own thread fed in blocks of steps, and the run's data for the plots, kept in
//! memory (nothing is read back from the files).

use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;

use anyhow::{anyhow, Context, Result};
use shared::events::Record;
use shared::graph::ShipId;
use shared::record::{push_link_rows, LinkSample, LINKS_HEADER};
use shared::scenario::Scenario;
use shared::ship::{EventAt, ShipState};
use shared::sim::Observer;
use shared::telemetry;
use shared::world::World;

use crate::files::Output;
use crate::products::data::{Point, RunData};
use crate::products::mcap::Stream;

/// What the run produced, in the order the log takes it: for each step, its beginning,
/// its events and link samples, then its states.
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

/// Blocks in flight per writer before the simulator waits for it.
const IN_FLIGHT: usize = 8;

/// The simulator's observer: it feeds the two writers and keeps what the plots need.
pub struct Sink {
    block: Vec<Item>,
    /// The last step's states, held until its link samples have come (the log takes
    /// them first, as when it is written from the run's files).
    pending: Vec<ShipState>,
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
        csv.write(telemetry::header(s.kinetic()))?;
        csv.write("\n")?;
        let kinetic = s.kinetic();
        let (csv_tx, csv_rx) = sync_channel::<Block>(IN_FLIGHT);
        let csv = std::thread::spawn(move || write_csv(csv, kinetic, csv_rx));
        let stream = Stream::create(out, s, world)?;
        let (mcap_tx, mcap_rx) = sync_channel::<Block>(IN_FLIGHT);
        let mcap = std::thread::spawn(move || write_mcap(stream, mcap_rx));
        Ok(Self {
            block: Vec::with_capacity(BLOCK),
            pending: Vec::new(),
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
    /// comes out of [`Sink::finish`]).
    fn send(&mut self) {
        let block: Block = Arc::new(std::mem::replace(
            &mut self.block,
            Vec::with_capacity(BLOCK),
        ));
        let _ = self.csv.0.send(Arc::clone(&block));
        let _ = self.mcap.0.send(block);
    }

    fn flush_pending(&mut self) {
        let pending = std::mem::take(&mut self.pending);
        for st in pending {
            self.push(Item::State(st));
        }
    }

    /// Wait for both writers; the run's data for the plots, its `events.jsonl` and its
    /// `links.csv` text, and the MCAP file's path.
    pub fn finish(mut self) -> Result<(RunData, String, String, PathBuf)> {
        self.flush_pending();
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
        let csv = join(csv);
        let path = join(mcap)?;
        csv?;
        Ok((data, events, links, path))
    }
}

fn join<T>(handle: JoinHandle<Result<T>>) -> Result<T> {
    handle
        .join()
        .map_err(|_| anyhow!("a telemetry writer thread panicked"))?
}

impl Observer for Sink {
    fn step(&mut self, states: &[ShipState], events: &[EventAt]) {
        self.flush_pending();
        if let Some(first) = states.first() {
            self.push(Item::Begin(first.step));
        }
        for e in events {
            let record = Record::from(*e);
            self.events.push_str(&record.to_json());
            self.events.push('\n');
            self.data.events.push(record);
            self.push(Item::Event(record));
        }
        for st in states {
            if let Some(track) = (st.ship as usize)
                .checked_sub(1)
                .and_then(|i| self.data.tracks.get_mut(i))
            {
                track.push(Point::from(st));
            }
        }
        self.pending.extend_from_slice(states);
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
fn write_csv(mut csv: Output, kinetic: bool, rx: Receiver<Block>) -> Result<()> {
    let mut text = String::with_capacity(1 << 17);
    for block in rx {
        for item in block.iter() {
            if let Item::State(st) = item {
                telemetry::push_row_as(&mut text, st, kinetic);
            }
        }
        csv.write(&text)?;
        text.clear();
    }
    csv.flush()
}

/// The MCAP writer: every item, in order.
fn write_mcap(mut log: Stream, rx: Receiver<Block>) -> Result<PathBuf> {
    for block in rx {
        for item in block.iter() {
            match item {
                Item::Begin(step) => {
                    log.begin(*step)?;
                }
                Item::Event(e) => log.event(e)?,
                Item::Sample(to, sm) => log.sample(*to, sm)?,
                Item::State(st) => log.state(st)?,
            }
        }
    }
    log.finish().context("finishing the MCAP log")
}
