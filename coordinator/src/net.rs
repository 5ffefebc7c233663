//! Everything zenoh of the coordinator: the router (or client) session, the map
//! queryable, the telemetry, event and liveliness subscriptions, and control messages.

use std::time::Duration;

use anyhow::{anyhow, Result};
use shared::graph::ShipId;
use shared::keys::Keys;
use shared::map::GridMap;
use shared::ship::ShipState;
use std::sync::{Arc, Mutex};

use shared::faults::FaultCommand;
use shared::wire::{
    self, Clock, ControlMsg, EventMsg, MapMsg, StateMsg, StatusMsg, WireError, COORDINATOR,
};
use tokio::sync::mpsc;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;
use zenoh::Config;

/// What the session hears, in arrival order.
#[derive(Debug)]
pub enum Heard {
    State(ShipState),
    /// An event from a ship, with the step and time of its envelope.
    Event(ShipId, u64, f64, EventMsg),
    Alive(ShipId, bool),
    /// A live fault command someone sent to this run.
    Fault(FaultCommand),
    /// A refused message on a key of this run.
    Refused {
        key: String,
        error: WireError,
    },
}

/// Zenoh configuration of the coordinator: a router listening on `listen`, or a client of
/// the routers in `connect`. Multicast and gossip scouting off.
pub fn config(listen: &[String], connect: &[String], lease_ms: u64) -> Result<Config> {
    let mut c = Config::default();
    let list = |v: &[String]| serde_json::to_string(v).unwrap_or_default();
    let mut set = |key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| anyhow!("zenoh config {key} = {value}: {e}"))
    };
    if connect.is_empty() {
        set("mode", "\"router\"".into())?;
        set("listen/endpoints", list(listen))?;
        set("connect/endpoints", "[]".into())?;
        set("scouting/delay", "0".into())?;
    } else {
        set("mode", "\"client\"".into())?;
        set("connect/endpoints", list(connect))?;
        set("listen/endpoints", "[]".into())?;
        set("connect/timeout_ms", "10000".into())?;
    }
    set("scouting/multicast/enabled", "false".into())?;
    set("scouting/gossip/enabled", "false".into())?;
    set("transport/link/tx/lease", lease_ms.to_string())?;
    Ok(c)
}

/// The coordinator's session and declarations.
pub struct Net {
    session: zenoh::Session,
    keys: Keys,
    run: String,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    _liveliness: zenoh::pubsub::Subscriber<()>,
    map_task: tokio::task::JoinHandle<()>,
    status_task: tokio::task::JoinHandle<()>,
    _token: zenoh::liveliness::LivelinessToken,
}

/// What a rejoining ship asks for: the clock of the run and its last recorded state.
#[derive(Debug, Default)]
pub struct StatusBoard {
    /// (clock, time warp, t0) once started.
    pub start: Option<(Clock, f64, u64)>,
    pub last: Vec<Option<ShipState>>,
    pub last_step: u64,
}

impl Net {
    /// Open the session, serve `map`, and subscribe to every ship's state, the events and
    /// the liveliness tokens of this run.
    pub async fn open(
        config: Config,
        keys: Keys,
        run: String,
        map: &GridMap,
        board: Arc<Mutex<StatusBoard>>,
        ships: u32,
    ) -> Result<(Self, mpsc::UnboundedReceiver<Heard>)> {
        // Ids come from keys and envelopes anyone can write: only 1..=ships are ours.
        let ours = move |id: ShipId| (1..=ships).contains(&id);
        let session = zenoh::open(config)
            .await
            .map_err(|e| anyhow!("cannot open the zenoh session: {e}"))?;
        let (tx, rx) = mpsc::unbounded_channel();

        let mut subscribers = Vec::new();
        let (k, r, t) = (keys.clone(), run.clone(), tx.clone());
        subscribers.push(
            session
                .declare_subscriber(keys.all_states())
                .callback(move |sample| {
                    let key = sample.key_expr().as_str();
                    let bytes = sample.payload().to_bytes();
                    let msg = match k.ship_of(key, "state") {
                        Some(id) if !ours(id) => Heard::Refused {
                            key: key.to_string(),
                            error: WireError::UnknownShip(id),
                        },
                        Some(id) => match wire::decode_state(&bytes, &r, id) {
                            Ok(s) => Heard::State(s),
                            Err(error) => Heard::Refused {
                                key: key.to_string(),
                                error,
                            },
                        },
                        None => return,
                    };
                    let _ = t.send(msg);
                })
                .await
                .map_err(|e| anyhow!("cannot subscribe to ship states: {e}"))?,
        );
        let (r, t) = (run.clone(), tx.clone());
        subscribers.push(
            session
                .declare_subscriber(keys.events())
                .callback(move |sample| {
                    let bytes = sample.payload().to_bytes();
                    let msg = match wire::decode::<EventMsg>(&bytes, &r, None) {
                        Ok(env) if !ours(env.sender) => Heard::Refused {
                            key: sample.key_expr().as_str().to_string(),
                            error: WireError::UnknownShip(env.sender),
                        },
                        Ok(env) => Heard::Event(env.sender, env.step, env.time, env.body),
                        Err(error) => Heard::Refused {
                            key: sample.key_expr().as_str().to_string(),
                            error,
                        },
                    };
                    let _ = t.send(msg);
                })
                .await
                .map_err(|e| anyhow!("cannot subscribe to events: {e}"))?,
        );
        let (r, t) = (run.clone(), tx.clone());
        subscribers.push(
            session
                .declare_subscriber(keys.control())
                .callback(move |sample| {
                    let bytes = sample.payload().to_bytes();
                    if let Ok(env) = wire::decode::<ControlMsg>(&bytes, &r, None) {
                        if let ControlMsg::Fault(cmd) = env.body {
                            let _ = t.send(Heard::Fault(cmd));
                        }
                    }
                })
                .await
                .map_err(|e| anyhow!("cannot subscribe to the control key: {e}"))?,
        );
        let (k, t) = (keys.clone(), tx);
        let liveliness = session
            .liveliness()
            .declare_subscriber(keys.all_alive())
            .history(true)
            .callback(move |sample| {
                if let Some(id) = k
                    .ship_of(sample.key_expr().as_str(), "alive")
                    .filter(|id| ours(*id))
                {
                    let _ = t.send(Heard::Alive(id, sample.kind() == SampleKind::Put));
                }
            })
            .await
            .map_err(|e| anyhow!("cannot watch liveliness: {e}"))?;

        let reply = wire::encode(&run, COORDINATOR, 0, 0.0, MapMsg::from_map(map));
        let queryable = session
            .declare_queryable(keys.map())
            .await
            .map_err(|e| anyhow!("cannot serve the map: {e}"))?;
        let map_key = keys.map();
        let map_task = tokio::spawn(async move {
            while let Ok(query) = queryable.recv_async().await {
                if let Err(e) = query.reply(map_key.clone(), reply.clone()).await {
                    tracing::warn!("map reply failed: {e}");
                }
            }
        });
        let status = session
            .declare_queryable(keys.all_status())
            .await
            .map_err(|e| anyhow!("cannot serve the run status: {e}"))?;
        let (k, r) = (keys.clone(), run.clone());
        let status_task = tokio::spawn(async move {
            while let Ok(query) = status.recv_async().await {
                let key = query.key_expr().as_str().to_string();
                let reply = {
                    let b = board.lock().unwrap_or_else(|e| e.into_inner());
                    match (k.status_ship(&key), b.start) {
                        (Some(id), Some((clock, time_warp, t0_unix_ns))) => Ok(StatusMsg {
                            clock,
                            time_warp,
                            t0_unix_ns,
                            last: b
                                .last
                                .get(id as usize - 1)
                                .copied()
                                .flatten()
                                .map(|s| StateMsg::from_state(&s)),
                            last_step: b.last_step,
                        }),
                        (None, _) => Err(format!("{key} is not a ship's status key")),
                        (_, None) => Err("the run has not started".to_string()),
                    }
                };
                let sent = match reply {
                    Ok(msg) => {
                        query
                            .reply(key.clone(), wire::encode(&r, COORDINATOR, 0, 0.0, msg))
                            .await
                    }
                    Err(e) => query.reply_err(e.into_bytes()).await,
                };
                if let Err(e) = sent {
                    tracing::warn!("status reply failed: {e}");
                }
            }
        });
        // Agents watch this token: if the coordinator dies, they stop instead of waiting.
        let token = session
            .liveliness()
            .declare_token(keys.coordinator_alive())
            .await
            .map_err(|e| anyhow!("cannot declare the coordinator's liveliness token: {e}"))?;
        Ok((
            Self {
                session,
                keys,
                run,
                _subscribers: subscribers,
                _liveliness: liveliness,
                map_task,
                status_task,
                _token: token,
            },
            rx,
        ))
    }

    /// Publish a control message (never dropped).
    pub async fn control(&self, msg: ControlMsg) -> Result<()> {
        self.session
            .put(
                self.keys.control(),
                wire::encode(&self.run, COORDINATOR, 0, 0.0, msg),
            )
            .congestion_control(CongestionControl::Block)
            .await
            .map_err(|e| anyhow!("cannot publish control message: {e}"))
    }

    /// Close the session, bounded in time.
    pub async fn close(self) {
        self.map_task.abort();
        self.status_task.abort();
        let _ = tokio::time::timeout(Duration::from_millis(300), self._token.undeclare()).await;
        drop(self._subscribers);
        drop(self._liveliness);
        if tokio::time::timeout(Duration::from_secs(2), self.session.close())
            .await
            .is_err()
        {
            tracing::warn!("zenoh session did not close within 2 s");
        }
    }
}

/// Serve as a plain router until `shutdown` resolves.
pub async fn router(
    listen: &[String],
    lease_ms: u64,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<()> {
    let session = zenoh::open(config(listen, &[], lease_ms)?)
        .await
        .map_err(|e| anyhow!("cannot open the zenoh router: {e}"))?;
    eprintln!("coordinator: zenoh router on {}", listen.join(", "));
    shutdown.await;
    if tokio::time::timeout(Duration::from_secs(2), session.close())
        .await
        .is_err()
    {
        tracing::warn!("zenoh router did not close within 2 s");
    }
    Ok(())
}

/// Send one live fault command to run `run` through the router at `connect`.
pub async fn send_fault(
    connect: &[String],
    keys: &Keys,
    run: &str,
    cmd: FaultCommand,
) -> Result<()> {
    let session = zenoh::open(config(&[], connect, 3000)?)
        .await
        .map_err(|e| anyhow!("cannot reach the fleet at {}: {e}", connect.join(", ")))?;
    let put = session
        .put(
            keys.control(),
            wire::encode(run, COORDINATOR, 0, 0.0, ControlMsg::Fault(cmd)),
        )
        .congestion_control(CongestionControl::Block)
        .await
        .map_err(|e| anyhow!("cannot send the fault command: {e}"));
    // Let the put leave before the session closes (closing can drop what is queued).
    tokio::time::sleep(Duration::from_millis(200)).await;
    let _ = tokio::time::timeout(Duration::from_secs(2), session.close()).await;
    put
}
