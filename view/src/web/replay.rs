//! `coordinator view DIR --serve ADDR`: replay a finished run from its `telemetry.mcap`
//! in the live view's page, with play, pause, speed and seek. A [`Player`] (pure: a
//! playhead over the recording) makes the frames; a task ticks it at [`MAX_HZ`]. The same
//! replay can [take over](take_over) the server of a finished run's live view
//! (`run --serve --keep-serving`).

use std::future::Future;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use shared::control::graph::ShipId;
use shared::control::ship::ShipState;
use shared::protocol::events::Record;
use shared::protocol::telemetry::LinkSample;
use tokio::sync::{mpsc, watch};

use super::trails::Trails;
use super::{encode, Control, Feed, ReplayInfo, Server, MAX_HZ};
use crate::board::Board;
use crate::mcap::{self, Recording};
use crate::overview::Overview;

/// A playhead over a recording, and the fleet's picture at it.
pub struct Player {
    states: Vec<ShipState>,
    events: Vec<Record>,
    links: Vec<(ShipId, LinkSample)>,
    fresh: Board,
    board: Board,
    /// Next index of each list not yet applied to the board.
    next: (usize, usize, usize),
    trails: Arc<Mutex<Trails>>,
    pub at: f64,
    pub playing: bool,
    pub speed: f64,
    pub duration: f64,
}

impl Player {
    pub fn new(rec: Recording, board: Board, trails: Arc<Mutex<Trails>>) -> Self {
        let duration = rec.states.last().map_or(0.0, |s| s.t);
        let mut p = Self {
            states: rec.states,
            events: rec.events,
            links: rec.links,
            fresh: board.clone(),
            board,
            next: (0, 0, 0),
            trails,
            at: 0.0,
            playing: true,
            speed: 1.0,
            duration,
        };
        p.advance_to(0.0);
        p
    }

    /// Apply everything up to simulated time `t` (starting over when `t` is behind).
    fn advance_to(&mut self, t: f64) {
        let mut trails = self.trails.lock().unwrap_or_else(|e| e.into_inner());
        if t < self.at {
            self.board = self.fresh.clone();
            self.next = (0, 0, 0);
            trails.clear();
        }
        self.at = t.clamp(0.0, self.duration);
        let at = self.at;
        // The first step is always shown, whatever its time.
        while let Some(st) = self
            .states
            .get(self.next.0)
            .filter(|s| s.t <= at || s.step == 0)
        {
            self.board.state(st);
            trails.push(st);
            self.next.0 += 1;
        }
        while let Some(e) = self.events.get(self.next.1).filter(|e| e.t <= at) {
            self.board.event(e);
            self.next.1 += 1;
        }
        while let Some((to, sm)) = self.links.get(self.next.2).filter(|(_, sm)| sm.t <= at) {
            self.board.sample(*to, sm);
            self.next.2 += 1;
        }
    }

    pub fn control(&mut self, c: Control) {
        if let Some(speed) = c.speed {
            self.speed = speed;
        }
        if let Some(t) = c.seek {
            self.advance_to(t);
            // A page's own trail has a jump in it now: it fetches the whole one again.
            self.trails.lock().unwrap_or_else(|e| e.into_inner()).epoch += 1;
        }
        if let Some(play) = c.play {
            // Play at the end starts over.
            if play && self.at >= self.duration {
                self.advance_to(0.0);
            }
            self.playing = play;
        }
    }

    /// Let `wall` of real time pass.
    pub fn tick(&mut self, wall: Duration) {
        if self.playing {
            self.advance_to(self.at + wall.as_secs_f64() * self.speed);
            if self.at >= self.duration {
                self.playing = false;
            }
        }
    }

    pub fn frame(&self) -> Arc<str> {
        let epoch = self.trails.lock().unwrap_or_else(|e| e.into_inner()).epoch;
        let ended = (self.at >= self.duration).then(|| "end of the recording".to_string());
        let info = ReplayInfo {
            playing: self.playing,
            speed: self.speed,
            at: self.at,
            duration: self.duration,
        };
        encode(&self.board.frame(ended), None, epoch, Some(info))
    }
}

/// The recording in `dir` (a run's directory, or the `.mcap` file itself).
fn recording_of(dir: &Path) -> Result<Recording> {
    let path = if dir.is_dir() {
        dir.join(mcap::FILE)
    } else {
        dir.to_path_buf()
    };
    if !path.exists() {
        bail!(
            "{}: no such file (a run's directory holds {} since this version)",
            path.display(),
            mcap::FILE
        );
    }
    mcap::read(&path)
}

/// Serve the replay of `dir` at `addr` until `shutdown`.
pub async fn view(dir: &Path, addr: SocketAddr, shutdown: impl Future<Output = ()>) -> Result<()> {
    let (replay, feed) = Replay::of(dir)?;
    let server = Server::start(addr, feed).await?;
    replay.play(server, shutdown).await
}

/// Serve the replay of `dir` on `server` (a finished run's live view: same address, same
/// open connections) until `shutdown`.
pub async fn take_over(
    server: Server,
    dir: &Path,
    shutdown: impl Future<Output = ()>,
) -> Result<()> {
    let (replay, feed) = Replay::of(dir)?;
    server.swap(feed);
    replay.play(server, shutdown).await
}

/// A recording ready to play, and what its page is fed with.
struct Replay {
    player: Player,
    name: String,
    ships: usize,
    tx: watch::Sender<Arc<str>>,
    ctl_rx: mpsc::UnboundedReceiver<Control>,
}

impl Replay {
    fn of(dir: &Path) -> Result<(Self, Feed)> {
        let rec = recording_of(dir)?;
        if rec.states.is_empty() {
            bail!("{}: the recording has no telemetry", dir.display());
        }
        let overview: Overview = rec.overview.clone();
        let map_png = rec.map_png.clone();
        let board = Board::from_overview(&overview);
        let trails = Arc::new(Mutex::new(Trails::new(
            overview.map.width_m,
            overview.map.height_m,
        )));
        let player = Player::new(rec, board, trails.clone());
        // The first frame is there before any page asks.
        let (tx, rx) = watch::channel::<Arc<str>>(player.frame());
        let (ctl_tx, ctl_rx) = mpsc::unbounded_channel();
        let feed = Feed::new(&overview, map_png, rx, trails, Some(ctl_tx))?;
        let replay = Self {
            player,
            name: overview.name.clone(),
            ships: overview.ships.len(),
            tx,
            ctl_rx,
        };
        Ok((replay, feed))
    }

    async fn play(mut self, server: Server, shutdown: impl Future<Output = ()>) -> Result<()> {
        shoal_io::say!(
            "coordinator: replaying {:?} ({:.1} s simulated, {} ships) at http://{}/ (Ctrl-C to stop)",
            self.name,
            self.player.duration,
            self.ships,
            server.addr
        );
        tokio::pin!(shutdown);
        let mut tick = tokio::time::interval(Duration::from_secs_f64(1.0 / MAX_HZ));
        let mut last = Instant::now();
        loop {
            tokio::select! {
                _ = tick.tick() => {
                    let now = Instant::now();
                    self.player.tick(now - last);
                    last = now;
                }
                Some(c) = self.ctl_rx.recv() => self.player.control(c),
                _ = &mut shutdown => break,
            }
            let frame = self.player.frame();
            if *frame != **self.tx.borrow() {
                self.tx.send_replace(frame);
            }
        }
        drop(self.tx);
        server.stop(Duration::from_secs(1)).await;
        Ok(())
    }
}
