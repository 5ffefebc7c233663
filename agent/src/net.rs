//! Everything zenoh of the agent: the session, its subscriptions (in-neighbours' states
//! and the control key only), the liveliness token, the map query, and publishing.

use std::time::Duration;

use anyhow::{anyhow, bail, Context, Result};
use shared::graph::ShipId;
use shared::keys::Keys;
use shared::map::GridMap;
use shared::ship::ShipState;
use shared::wire::{
    self, ControlMsg, Envelope, EventMsg, MapMsg, StatusMsg, WireError, COORDINATOR,
};
use tokio::sync::mpsc;
use zenoh::qos::CongestionControl;
use zenoh::Config;

use crate::cli::{Args, Mode};

/// A message for the control loop.
#[derive(Debug)]
pub enum Incoming {
    State(ShipState),
    Control(ControlMsg),
    /// An in-neighbour's liveliness token appeared (true) or went away (false).
    Alive(ShipId, bool),
    /// The coordinator's liveliness token appeared (true) or went away (false).
    Coordinator(bool),
    /// A message that was refused; counted by the loop.
    Refused(WireError),
}

/// Build the zenoh configuration from the file (if any) and the command line.
pub fn config(args: &Args) -> Result<Config> {
    let file = args
        .zenoh_config
        .clone()
        .or_else(|| std::env::var_os("ZENOH_CONFIG").map(Into::into));
    let mut c = match &file {
        Some(p) => Config::from_file(p)
            .map_err(|e| anyhow!("cannot load zenoh config {}: {e}", p.display()))?,
        None => Config::default(),
    };
    let set = |c: &mut Config, key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| anyhow!("zenoh config {key} = {value}: {e}"))
    };
    let mode = match args.mode {
        Mode::Client => "client",
        Mode::Peer => "peer",
    };
    set(&mut c, "mode", format!("{mode:?}"))?;
    let list = |v: &[String]| serde_json::to_string(v).unwrap_or_default();
    if !args.connect.is_empty() || file.is_none() {
        let connect = if args.connect.is_empty() {
            vec!["tcp/127.0.0.1:7447".to_string()]
        } else {
            args.connect.clone()
        };
        set(&mut c, "connect/endpoints", list(&connect))?;
    }
    if !args.listen.is_empty() || file.is_none() {
        let listen = match (args.listen.is_empty(), args.mode) {
            (false, _) => args.listen.clone(),
            (true, Mode::Client) => vec![],
            (true, Mode::Peer) => vec!["tcp/127.0.0.1:0".to_string()],
        };
        set(&mut c, "listen/endpoints", list(&listen))?;
    }
    set(&mut c, "scouting/multicast/enabled", "false".into())?;
    set(&mut c, "scouting/gossip/enabled", "false".into())?;
    // Wait for a coordinator that is not up yet, retrying every 250 ms to 1 s.
    set(&mut c, "connect/timeout_ms", "-1".into())?;
    set(
        &mut c,
        "connect/retry",
        "{ period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 2 }".into(),
    )?;
    set(&mut c, "transport/link/tx/lease", args.lease_ms.to_string())?;
    Ok(c)
}

/// The agent's zenoh side.
pub struct Net {
    session: zenoh::Session,
    keys: Keys,
    run: String,
    ship: ShipId,
    publisher: zenoh::pubsub::Publisher<'static>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    _token: zenoh::liveliness::LivelinessToken,
}

/// Decode the ship id of a liveliness key, or 0.
fn alive_ship(keys: &Keys, key: &str) -> ShipId {
    keys.ship_of(key, "alive").unwrap_or(0)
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
    ) -> Result<(Self, mpsc::UnboundedReceiver<Incoming>)> {
        let session = zenoh::open(config)
            .await
            .map_err(|e| anyhow!("cannot open the zenoh session: {e}"))?;
        let (tx, rx) = mpsc::unbounded_channel();
        let mut subscribers = Vec::new();
        for &j in &in_neighbours {
            let tx = tx.clone();
            let run = run.clone();
            let sub = session
                .declare_subscriber(keys.state(j))
                .callback(move |sample| {
                    let bytes = sample.payload().to_bytes();
                    let msg = match wire::decode_state(&bytes, &run, j) {
                        Ok(s) => Incoming::State(s),
                        Err(e) => Incoming::Refused(e),
                    };
                    let _ = tx.send(msg);
                })
                .await
                .map_err(|e| anyhow!("cannot subscribe to ship {j}: {e}"))?;
            subscribers.push(sub);
        }
        for j in &in_neighbours {
            let (tx, k, j) = (tx.clone(), keys.clone(), *j);
            let sub = session
                .liveliness()
                .declare_subscriber(keys.alive(j))
                .history(true)
                .callback(move |sample| {
                    if alive_ship(&k, sample.key_expr().as_str()) == j {
                        let up = sample.kind() == zenoh::sample::SampleKind::Put;
                        let _ = tx.send(Incoming::Alive(j, up));
                    }
                })
                .await
                .map_err(|e| anyhow!("cannot watch ship {j}'s liveliness: {e}"))?;
            subscribers.push(sub);
        }
        let t = tx.clone();
        let coordinator = session
            .liveliness()
            .declare_subscriber(keys.coordinator_alive())
            .history(true)
            .callback(move |sample| {
                let _ = t.send(Incoming::Coordinator(
                    sample.kind() == zenoh::sample::SampleKind::Put,
                ));
            })
            .await
            .map_err(|e| anyhow!("cannot watch the coordinator's liveliness: {e}"))?;
        subscribers.push(coordinator);
        let ctl_run = run.clone();
        let ctl = session
            .declare_subscriber(keys.control())
            .callback(move |sample| {
                let bytes = sample.payload().to_bytes();
                let msg = match wire::decode::<ControlMsg>(&bytes, &ctl_run, None) {
                    Ok(env) => Incoming::Control(env.body),
                    Err(e) => Incoming::Refused(e),
                };
                let _ = tx.send(msg);
            })
            .await
            .map_err(|e| anyhow!("cannot subscribe to the control key: {e}"))?;
        subscribers.push(ctl);
        let publisher = session
            .declare_publisher(keys.state(ship))
            .congestion_control(CongestionControl::Block)
            .express(true)
            .await
            .map_err(|e| anyhow!("cannot declare the state publisher: {e}"))?;
        let token = session
            .liveliness()
            .declare_token(keys.alive(ship))
            .await
            .map_err(|e| anyhow!("cannot declare the liveliness token: {e}"))?;
        Ok((
            Self {
                session,
                keys,
                run,
                ship,
                publisher,
                _subscribers: subscribers,
                _token: token,
            },
            rx,
        ))
    }

    /// One query to the coordinator: the payload of its first reply, `None` when nobody
    /// answered yet, an error when it refused (`what` names the request in messages).
    async fn ask(&self, key: &str, what: &str) -> Result<Option<Vec<u8>>> {
        let replies = self
            .session
            .get(key)
            .timeout(Duration::from_secs(5))
            .await
            .map_err(|e| anyhow!("{what} query failed: {e}"))?;
        match replies.recv_async().await {
            Ok(reply) => match reply.result() {
                Ok(sample) => Ok(Some(sample.payload().to_bytes().into_owned())),
                Err(e) => bail!(
                    "the coordinator refused the {what} query: {}",
                    e.payload().try_to_string().unwrap_or_default()
                ),
            },
            Err(_) => Ok(None),
        }
    }

    /// Ask the coordinator for the map until it answers.
    pub async fn fetch_map(&self) -> Result<GridMap> {
        let key = self.keys.map();
        let mut last_log = tokio::time::Instant::now();
        loop {
            if let Some(bytes) = self.ask(&key, "map").await? {
                let env: Envelope<MapMsg> =
                    wire::decode_map(&bytes, &self.run).context("the coordinator's map reply")?;
                return env.body.to_map().context("the coordinator's map");
            }
            if last_log.elapsed() > Duration::from_secs(5) {
                tracing::info!("waiting for the coordinator's map on {key}");
                last_log = tokio::time::Instant::now();
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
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

    /// Publish this ship's state (never dropped: congestion control Block).
    pub async fn publish_state(&self, s: &ShipState) -> Result<()> {
        self.publisher
            .put(wire::encode_state(&self.run, s))
            .await
            .map_err(|e| anyhow!("cannot publish state: {e}"))
    }

    /// Publish an event on the run's events key.
    pub async fn publish_event(&self, step: u64, time: f64, event: EventMsg) -> Result<()> {
        self.session
            .put(
                self.keys.events(),
                wire::encode(&self.run, self.ship, step, time, event),
            )
            .congestion_control(CongestionControl::Block)
            .await
            .map_err(|e| anyhow!("cannot publish event: {e}"))
    }

    /// Undeclare everything and close the session, bounded in time.
    pub async fn close(self) {
        let Net {
            session,
            publisher,
            _subscribers,
            _token,
            ..
        } = self;
        let _ = tokio::time::timeout(Duration::from_millis(300), async {
            let _ = _token.undeclare().await;
            let _ = publisher.undeclare().await;
            for s in _subscribers {
                let _ = s.undeclare().await;
            }
        })
        .await;
        if tokio::time::timeout(Duration::from_millis(500), session.close())
            .await
            .is_err()
        {
            tracing::warn!("zenoh session did not close within 500 ms; exiting anyway");
        }
    }
}
