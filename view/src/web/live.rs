//! The live view of `run --serve`: the run's driver feeds it what the book produces
//! (telemetry, events, link counters) and calls [`Live::publish`] often; a frame goes to
//! the pages at most [`MAX_HZ`] times per second, and the last one says how the run ended.
//! Pages keep that last picture. With `--keep-serving` the view is [kept](Live::end) past
//! the end, serving the last frame, until [`Live::replay`] hands the address over to a
//! replay of the finished run.

use std::future::Future;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Result;
use shared::control::graph::ShipId;
use shared::control::ship::ShipState;
use shared::protocol::events::Record;
use shared::protocol::telemetry::LinkSample;
use shared::run::scenario::Scenario;
use shared::run::world::World;
use tokio::sync::watch;

use super::trails::Trails;
use super::{Feed, Server, WireFrame, MAX_HZ};
use crate::board::Board;
use crate::overview::{map_png, Overview};

pub struct Live {
    board: Board,
    trails: Arc<Mutex<Trails>>,
    /// Gone once the run is over: the pages' streams end after the last frame.
    tx: Option<watch::Sender<Arc<str>>>,
    server: Server,
    /// `--keep-serving`: a completed run's address goes on as its replay.
    keep: bool,
    last_sent: Option<Instant>,
    /// States recorded since `rate_since`, and the rate over the last full second.
    heard: u64,
    rate_since: Instant,
    heard_per_s: f64,
    dirty: bool,
}

impl Live {
    /// Bind `addr` and start serving the page of this run; `keep`: go on serving it as a
    /// replay once the run is over (see [`Live::end`]).
    pub async fn start(addr: SocketAddr, s: &Scenario, world: &World, keep: bool) -> Result<Self> {
        let overview = Overview::new(s, world);
        let (w, h) = world.map.size();
        let trails = Arc::new(Mutex::new(Trails::new(w, h)));
        let (tx, rx) = watch::channel::<Arc<str>>(Arc::from(""));
        let feed = Feed::new(&overview, map_png(&world.map), rx, trails.clone(), None)?;
        let server = Server::start(addr, feed).await?;
        Ok(Self {
            board: Board::new(s),
            trails,
            tx: Some(tx),
            server,
            keep,
            last_sent: None,
            heard: 0,
            rate_since: Instant::now(),
            heard_per_s: 0.0,
            dirty: true,
        })
    }

    pub fn addr(&self) -> SocketAddr {
        self.server.addr
    }

    /// A complete fleet step.
    pub fn record(&mut self, states: &[ShipState]) {
        let mut trails = self.trails.lock().unwrap_or_else(|e| e.into_inner());
        for st in states {
            self.board.state(st);
            trails.push(st);
        }
        self.heard += states.len() as u64;
        self.dirty = true;
    }

    pub fn event(&mut self, r: &Record) {
        self.board.event(r);
        self.dirty = true;
    }

    pub fn sample(&mut self, ship: ShipId, sample: &LinkSample) {
        self.board.sample(ship, sample);
        self.dirty = true;
    }

    /// Send a frame if something changed and the last one is old enough.
    pub fn publish(&mut self) {
        let now = Instant::now();
        let since = now.duration_since(self.rate_since);
        if since >= Duration::from_secs(1) {
            self.heard_per_s = self.heard as f64 / since.as_secs_f64();
            (self.heard, self.rate_since) = (0, now);
        }
        let due = self
            .last_sent
            .is_none_or(|t| now.duration_since(t).as_secs_f64() >= 1.0 / MAX_HZ);
        if self.dirty && due {
            self.send(None, None);
            self.last_sent = Some(now);
        }
    }

    fn send(&mut self, ended: Option<String>, then: Option<&'static str>) {
        let epoch = self.trails.lock().unwrap_or_else(|e| e.into_inner()).epoch;
        let frame = self.board.frame(ended);
        let wire = WireFrame {
            frame: &frame,
            heard_per_s: Some(self.heard_per_s),
            epoch,
            replay: None,
            then,
        };
        let json: Arc<str> = serde_json::to_string(&wire).unwrap_or_default().into();
        if let Some(tx) = &self.tx {
            tx.send_replace(json);
        }
        self.dirty = false;
    }

    /// The run is over: the last frame says how, and the pages' streams end after it (a
    /// page keeps that picture). `completed`: the run ran to an end of its own (not
    /// interrupted, not failed). A view started with `keep` and a completed run is
    /// returned, serving that last frame to any page opened meanwhile, for
    /// [`Live::replay`]; otherwise the server stops once the open pages have the frame
    /// (two seconds at most) and `None` is returned.
    pub async fn end(mut self, how: &str, completed: bool) -> Option<Self> {
        let kept = self.keep && completed;
        self.send(Some(how.to_string()), kept.then_some("replay"));
        self.tx = None;
        if kept {
            return Some(self);
        }
        self.stop().await;
        None
    }

    /// Stop serving (two seconds at most for the open pages).
    pub async fn stop(self) {
        self.server.stop(Duration::from_secs(2)).await;
    }

    /// Serve the finished run in `dir` as a replay on this view's server until
    /// `shutdown` (what `coordinator view DIR --serve ADDRESS` serves): the same address
    /// and connections, with no moment in between when nothing answers.
    pub async fn replay(self, dir: &Path, shutdown: impl Future<Output = ()>) -> Result<()> {
        super::replay::take_over(self.server, dir, shutdown).await
    }
}
