//! Everything zenoh of the agent: the session, its subscriptions (in-neighbours' states
//! and the control key only), the liveliness token, the map query, and publishing.

use std::time::Duration;

use anyhow::{anyhow, bail, Context, Result};
use shared::graph::ShipId;
use shared::keys::Keys;
use shared::map::GridMap;
use shared::ship::ShipState;
use shared::wire::{self, ControlMsg, Envelope, EventMsg, StatusMsg, WireError, COORDINATOR};
use shoal_io::session::{self, Answer};
use shoal_io::{Retry, ZenohOpts};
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

/// The zenoh configuration from the command line (and the file it names, if any).
pub fn config(args: &Args) -> Result<Config> {
    let file = args
        .zenoh_config
        .clone()
        .or_else(|| std::env::var_os("ZENOH_CONFIG").map(Into::into));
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

/// The agent's zenoh side.
pub struct Net {
    session: zenoh::Session,
    keys: Keys,
    run: String,
    ship: ShipId,
    publisher: zenoh::pubsub::Publisher<'static>,
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    token: zenoh::liveliness::LivelinessToken,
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
        let session = session::open(config).await?;
        let (tx, rx) = mpsc::unbounded_channel();
        let mut subscribers = Vec::new();
        for &j in &in_neighbours {
            let run = run.clone();
            subscribers.push(
                session::subscribe(&session, keys.state(j), tx.clone(), move |sample| {
                    let bytes = sample.payload().to_bytes();
                    Some(match wire::decode_state(&bytes, &run, j) {
                        Ok(s) => Incoming::State(s),
                        Err(e) => Incoming::Refused(e),
                    })
                })
                .await?,
            );
            let k = keys.clone();
            subscribers.push(
                session::watch_liveliness(&session, keys.alive(j), tx.clone(), move |key, up| {
                    (k.ship_of(key, "alive") == Some(j)).then_some(Incoming::Alive(j, up))
                })
                .await?,
            );
        }
        subscribers.push(
            session::watch_liveliness(&session, keys.coordinator_alive(), tx.clone(), |_, up| {
                Some(Incoming::Coordinator(up))
            })
            .await?,
        );
        let ctl_run = run.clone();
        subscribers.push(
            session::subscribe(&session, keys.control(), tx, move |sample| {
                let bytes = sample.payload().to_bytes();
                Some(match wire::decode::<ControlMsg>(&bytes, &ctl_run, None) {
                    Ok(env) => Incoming::Control(env.body),
                    Err(e) => Incoming::Refused(e),
                })
            })
            .await?,
        );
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
        let net = Self {
            session,
            keys,
            run,
            ship,
            publisher,
            subscribers,
            token,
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

    /// Ask the coordinator for the map until it answers.
    pub async fn fetch_map(&self) -> Result<GridMap> {
        let key = self.keys.map();
        let mut last_log = tokio::time::Instant::now();
        loop {
            if let Some(bytes) = self.ask(&key, "map").await? {
                let env =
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
            subscribers,
            token,
            ..
        } = self;
        let _ = tokio::time::timeout(Duration::from_millis(300), async {
            let _ = token.undeclare().await;
            let _ = publisher.undeclare().await;
            for s in subscribers {
                let _ = s.undeclare().await;
            }
        })
        .await;
        session::close(session, Duration::from_millis(500)).await;
    }
}
