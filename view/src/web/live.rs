//! The live view of `run --serve`: the run's driver feeds it what the book produces
//! (telemetry, events, link counters) and calls [`Live::publish`] often; a frame goes to
//! the pages at most [`MAX_HZ`] times per second, and the last one says how the run ended.

use std::net::SocketAddr;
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
use super::{encode, Server, MAX_HZ};
use crate::board::Board;
use crate::overview::{map_png, Overview};

pub struct Live {
    board: Board,
    trails: Arc<Mutex<Trails>>,
    tx: watch::Sender<Arc<str>>,
    server: Server,
    last_sent: Option<Instant>,
    /// States recorded since `rate_since`, and the rate over the last full second.
    heard: u64,
    rate_since: Instant,
    heard_per_s: f64,
    dirty: bool,
}

impl Live {
    /// Bind `addr` and start serving the page of this run.
    pub async fn start(addr: SocketAddr, s: &Scenario, world: &World) -> Result<Self> {
        let overview = Overview::new(s, world);
        let (w, h) = world.map.size();
        let trails = Arc::new(Mutex::new(Trails::new(w, h)));
        let (tx, rx) = watch::channel::<Arc<str>>(Arc::from(""));
        let server = Server::start(
            addr,
            &overview,
            map_png(&world.map),
            rx,
            trails.clone(),
            None,
        )
        .await?;
        Ok(Self {
            board: Board::new(s),
            trails,
            tx,
            server,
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
            self.send(None);
            self.last_sent = Some(now);
        }
    }

    fn send(&mut self, ended: Option<String>) {
        let epoch = self.trails.lock().unwrap_or_else(|e| e.into_inner()).epoch;
        let frame = self.board.frame(ended);
        self.tx
            .send_replace(encode(&frame, Some(self.heard_per_s), epoch, None));
        self.dirty = false;
    }

    /// The run is over: the last frame says how, then the server stops once the open
    /// pages have it (two seconds at most).
    pub async fn end(mut self, how: &str) {
        self.send(Some(how.to_string()));
        let Live { tx, server, .. } = self;
        drop(tx);
        server.stop(Duration::from_secs(2)).await;
    }
}
