//! Everything zenoh of the agent: the session, its subscriptions (in-neighbours' states,
//! the control key, and the sea-area tiles the ship is in or near when it senses), the liveliness token, the map and status queries, the
//! queryable of its own record, and publishing with the quality of service of the clock.

use std::collections::BTreeMap;
use std::time::Duration;

use anyhow::{anyhow, bail, Context, Result};
use shared::control::graph::ShipId;
use shared::control::sensing::Tile;
use shared::control::ship::ShipState;
use shared::geometry::map::GridMap;
use shared::planning::planner::PlannedPath;
use shared::protocol::keys::Keys;
use shared::protocol::wire::{
    self, Clock, ControlMsg, Envelope, EventMsg, RecordMsg, RecordQuery, StatusMsg, WireError,
    COORDINATOR,
};
use shoal_io::session::{self, Answer};
use shoal_io::{Retry, ZenohOpts};
use tokio::sync::{mpsc, oneshot};
use zenoh::qos::CongestionControl;
use zenoh::Config;

use crate::cli::{Args, Mode};

/// What the session hears (the driver turns it into the core's input).
#[derive(Debug)]
pub enum Heard {
    /// An in-neighbour's state.
    State(ShipState),
    Control(ControlMsg),
    /// An in-neighbour's liveliness token appeared (true) or went away (false).
    Alive(ShipId, bool),
    /// The coordinator's liveliness token appeared (true) or went away (false).
    Coordinator(bool),
    /// The coordinator's picture of a sea-area tile at a step.
    Sea {
        tile: Tile,
        sea: wire::Sea,
    },
    /// A message that was refused.
    Refused(WireError),
    /// The coordinator asks for part of this ship's record.
    Record {
        query: RecordQuery,
        reply: oneshot::Sender<RecordMsg>,
    },
}

/// The zenoh configuration from the command line (and the file it names, if any).
pub fn config(args: &Args) -> Result<Config> {
    let file = args
        .zenoh_config
        .clone()
        .or_else(|| std::env::var_os("ZENOH_CONFIG").map(Into::into));
    if let Some(f) = &file {
        crate::identity::check(f, args.ship)?;
    }
    let mode = match args.mode {
        Mode::Client => shoal_io::Mode::Client,
        Mode::Peer => shoal_io::Mode::Peer,
    };
    let opts = ZenohOpts::new(mode)
        .listen(&args.listen)
        .connect(&args.connect)
        .file(file)
        .lease_ms(args.lease_ms)
        // Wait for a coordinator that is not up yet.
        .retry(Retry::Forever);
    Ok(shoal_io::config(&opts)?)
}

/// Where the agent looks for the coordinator, for what it says while it waits: its
/// `--connect` endpoints, else its zenoh configuration file's, else the default router.
pub fn coordinator_at(args: &Args) -> String {
    let file =
        (args.zenoh_config.clone()).or_else(|| std::env::var_os("ZENOH_CONFIG").map(Into::into));
    match (args.connect.as_slice(), file, args.mode) {
        ([_, ..], _, _) => args.connect.join(", "),
        ([], Some(f), _) => format!("the connect endpoints of {}", f.display()),
        ([], None, Mode::Client) => shoal_io::zconfig::DEFAULT_ENDPOINT.to_string(),
        ([], None, Mode::Peer) => "whichever peer dials this ship (no --connect)".to_string(),
    }
}

/// The agent's zenoh side.
pub struct Net {
    session: zenoh::Session,
    keys: Keys,
    run: String,
    ship: ShipId,
    publisher: zenoh::pubsub::Publisher<'static>,
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    /// The sea-area tiles heard, for sensing.
    sea: BTreeMap<Tile, zenoh::pubsub::Subscriber<()>>,
    tx: mpsc::UnboundedSender<Heard>,
    token: zenoh::liveliness::LivelinessToken,
    record_task: tokio::task::JoinHandle<()>,
}

/// The state publisher with the quality of service of the clock (docs/faults.md, "Real
/// networks", has the measurements):
/// - realtime: a state is worth nothing once the next one exists, so it is dropped rather
///   than wait for a destination that cannot take it, and sent at once (express);
/// - lockstep: every state is needed, so it waits for room (a destination stuck longer
///   than the session's `block_ms` is closed by zenoh), and it is batched under
///   back-pressure: express states each take a batch of their own, which filled the
///   queues in a lockstep burst until zenoh closed healthy transports.
async fn state_publisher(
    session: &zenoh::Session,
    key: String,
    clock: Clock,
) -> Result<zenoh::pubsub::Publisher<'static>> {
    let (cc, express) = match clock {
        Clock::Lockstep => (CongestionControl::Block, false),
        Clock::Realtime => (CongestionControl::Drop, true),
    };
    session
        .declare_publisher(key)
        .congestion_control(cc)
        .express(express)
        .await
        .map_err(|e| anyhow!("cannot declare the state publisher: {e}"))
}

impl Net {
    /// Open the session, subscribe to the in-neighbours' states and the control key, then
    /// declare the liveliness token (after the subscriptions, so that whoever sees the
    /// token also sees them), and return the receiving end of the message queue.
    pub async fn open(
        config: Config,
        keys: Keys,
        run: String,
        ship: ShipId,
        in_neighbours: Vec<ShipId>,
    ) -> Result<(Self, mpsc::UnboundedReceiver<Heard>)> {
        let session = session::open(config).await?;
        let (tx, rx) = mpsc::unbounded_channel();
        let mut subscribers = Vec::new();
        for &j in &in_neighbours {
            let run = run.clone();
            subscribers.push(
                session::subscribe(&session, keys.state(j), tx.clone(), move |sample| {
                    let bytes = sample.payload().to_bytes();
                    Some(match wire::decode_state(&bytes, &run, j) {
                        Ok(s) => Heard::State(s),
                        Err(e) => Heard::Refused(e),
                    })
                })
                .await?,
            );
            let k = keys.clone();
            subscribers.push(
                session::watch_liveliness(&session, keys.alive(j), tx.clone(), move |key, up| {
                    (k.ship_of(key, "alive") == Some(j)).then_some(Heard::Alive(j, up))
                })
                .await?,
            );
        }
        subscribers.push(
            session::watch_liveliness(&session, keys.coordinator_alive(), tx.clone(), |_, up| {
                Some(Heard::Coordinator(up))
            })
            .await?,
        );
        let ctl_run = run.clone();
        subscribers.push(
            session::subscribe(&session, keys.control(), tx.clone(), move |sample| {
                let bytes = sample.payload().to_bytes();
                Some(match wire::decode::<ControlMsg>(&bytes, &ctl_run, None) {
                    Ok(env) => Heard::Control(env.body),
                    Err(e) => Heard::Refused(e),
                })
            })
            .await?,
        );
        let publisher = state_publisher(&session, keys.state(ship), Clock::Lockstep).await?;
        let record_task = serve_record(&session, &keys, &run, ship, tx.clone()).await?;
        let token = session
            .liveliness()
            .declare_token(keys.alive(ship))
            .await
            .map_err(|e| anyhow!("cannot declare the liveliness token: {e}"))?;
        let net = Self {
            session,
            keys,
            run,
            ship,
            publisher,
            subscribers,
            sea: BTreeMap::new(),
            tx,
            token,
            record_task,
        };
        Ok((net, rx))
    }

    /// One query to the coordinator: the payload of its first reply, `None` when nobody
    /// answered yet, an error when it refused (`what` names the request in messages).
    async fn ask(&self, key: &str, what: &str) -> Result<Option<Vec<u8>>> {
        match session::ask(&self.session, key, Duration::from_secs(5)).await? {
            Answer::Reply(bytes) => Ok(Some(bytes)),
            Answer::Refused(why) => bail!("the coordinator refused the {what} query: {why}"),
            Answer::Nobody => Ok(None),
        }
    }

    /// Ask the coordinator once for the map, with the leader's plan made on it: `None`
    /// while nobody serves it.
    pub async fn map(&self) -> Result<Option<(GridMap, PlannedPath)>> {
        let Some(bytes) = self.ask(&self.keys.map(), "map").await? else {
            return Ok(None);
        };
        let env = wire::decode_map(&bytes, &self.run).context("the coordinator's map reply")?;
        let map = env.body.to_map().context("the coordinator's map")?;
        let plan = (env.body.plan.to_path(&map)).context("the coordinator's plan")?;
        Ok(Some((map, plan)))
    }

    /// The key the map is asked on.
    pub fn map_key(&self) -> String {
        self.keys.map()
    }

    /// Ask the coordinator for the run's clock and this ship's last recorded state.
    pub async fn fetch_status(&self) -> Result<StatusMsg> {
        let key = self.keys.status(self.ship);
        for _ in 0..250 {
            if let Some(bytes) = self.ask(&key, "status").await? {
                let env: Envelope<StatusMsg> = wire::decode(&bytes, &self.run, Some(COORDINATOR))
                    .context("the coordinator's status reply")?;
                return Ok(env.body);
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        bail!("no coordinator answered the status query on {key}")
    }

    /// How many peers this session is connected to directly.
    pub async fn direct_peers(&self) -> usize {
        self.session.info().peers_zid().await.count()
    }

    /// From now on publish states with the quality of service of `clock`.
    pub async fn set_clock(&mut self, clock: Clock) -> Result<()> {
        let publisher = state_publisher(&self.session, self.keys.state(self.ship), clock).await?;
        let old = std::mem::replace(&mut self.publisher, publisher);
        let _ = old.undeclare().await;
        Ok(())
    }

    /// Publish this ship's state.
    pub async fn publish_state(&self, s: &ShipState) -> Result<()> {
        self.publisher
            .put(wire::encode_state(&self.run, s))
            .await
            .map_err(|e| anyhow!("cannot publish state: {e}"))
    }

    /// Publish an event on the run's events key. Never blocking: the ship's own record
    /// keeps every event, and the coordinator takes them over at the end.
    pub async fn publish_event(&self, step: u64, time: f64, event: EventMsg) -> Result<()> {
        self.session
            .put(
                self.keys.events(self.ship),
                wire::encode(&self.run, self.ship, step, time, event),
            )
            .congestion_control(CongestionControl::Drop)
            .await
            .map_err(|e| anyhow!("cannot publish event: {e}"))
    }

    /// Hear the sea-area pictures of the tiles `want`, and stop hearing any other's.
    pub async fn watch_sea(&mut self, want: Vec<Tile>) -> Result<()> {
        let gone: Vec<Tile> = (self.sea.keys())
            .filter(|t| !want.contains(t))
            .copied()
            .collect();
        for t in gone {
            if let Some(sub) = self.sea.remove(&t) {
                let _ = sub.undeclare().await;
            }
        }
        for tile in want {
            if self.sea.contains_key(&tile) {
                continue;
            }
            let run = self.run.clone();
            let sub = session::subscribe(
                &self.session,
                self.keys.sea(tile),
                self.tx.clone(),
                move |sample| {
                    let bytes = sample.payload().to_bytes();
                    Some(match wire::decode_sea(&bytes, &run) {
                        Ok(sea) => Heard::Sea { tile, sea },
                        Err(e) => Heard::Refused(e),
                    })
                },
            )
            .await?;
            self.sea.insert(tile, sub);
        }
        Ok(())
    }

    /// Undeclare everything and close the session, bounded in time.
    pub async fn close(self) {
        let Net {
            session,
            publisher,
            subscribers,
            sea,
            token,
            record_task,
            ..
        } = self;
        record_task.abort();
        let _ = tokio::time::timeout(Duration::from_millis(300), async {
            let _ = token.undeclare().await;
            let _ = publisher.undeclare().await;
            for s in subscribers.into_iter().chain(sea.into_values()) {
                let _ = s.undeclare().await;
            }
        })
        .await;
        session::close(session, Duration::from_millis(500)).await;
    }
}

/// Answer queries of this ship's record (the payload is a [`RecordQuery`]) with what the
/// core says.
async fn serve_record(
    session: &zenoh::Session,
    keys: &Keys,
    run: &str,
    ship: ShipId,
    tx: mpsc::UnboundedSender<Heard>,
) -> Result<tokio::task::JoinHandle<()>> {
    let queryable = session
        .declare_queryable(keys.record(ship))
        .await
        .map_err(|e| anyhow!("cannot serve this ship's record: {e}"))?;
    let (key, run) = (keys.record(ship), run.to_string());
    Ok(tokio::spawn(async move {
        while let Ok(query) = queryable.recv_async().await {
            let asked = query
                .payload()
                .map(|p| p.to_bytes().into_owned())
                .unwrap_or_default();
            let sent = match wire::decode::<RecordQuery>(&asked, &run, Some(COORDINATOR)) {
                Ok(env) => {
                    let (reply, answer) = oneshot::channel();
                    let _ = tx.send(Heard::Record {
                        query: env.body,
                        reply,
                    });
                    match answer.await {
                        Ok(msg) => {
                            let bytes = wire::encode(&run, ship, 0, 0.0, msg);
                            query.reply(key.clone(), bytes).await
                        }
                        Err(_) => query.reply_err("the ship is shutting down").await,
                    }
                }
                Err(e) => query.reply_err(format!("bad record query: {e}")).await,
            };
            if let Err(e) = sent {
                tracing::debug!("record reply failed: {e}");
            }
        }
    }))
}
