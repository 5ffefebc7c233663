//! Everything zenoh of the coordinator: the router (or client) session, the map and
//! status queryables, the telemetry, event, control and liveliness subscriptions, and
//! control messages. What it hears goes to the run as typed messages.

use std::time::Duration;

use anyhow::{anyhow, Result};
use shared::control::faults::FaultCommand;
use shared::control::graph::ShipId;
use shared::control::ship::ShipState;
use shared::protocol::keys::Keys;
use shared::protocol::wire::{
    self, ControlMsg, EventMsg, MapMsg, RecordMsg, RecordQuery, StatusMsg, WireError, COORDINATOR,
};
use shared::run::world::World;
use shoal_io::session;
use shoal_io::{Mode, ZenohOpts};
use tokio::sync::{mpsc, oneshot};
use zenoh::qos::CongestionControl;
use zenoh::Config;

/// What the session hears, in arrival order, decoded: the run turns it into the book's
/// inputs.
#[derive(Debug)]
pub enum Heard {
    State(ShipState),
    /// An event from a ship, with the step and time of its envelope.
    Event {
        ship: ShipId,
        step: u64,
        t: f64,
        msg: EventMsg,
    },
    /// A ship's liveliness token appeared or went away.
    Alive {
        ship: ShipId,
        up: bool,
    },
    /// A control message on this run's key (the coordinator's own, or someone else's).
    Control(ControlMsg),
    /// A refused message on a key of this run.
    Refused {
        key: String,
        error: WireError,
    },
    /// A ship answered a query of its record (`bytes` long on the wire).
    Record {
        ship: ShipId,
        query: RecordQuery,
        msg: Box<RecordMsg>,
        bytes: usize,
    },
    /// A ship did not answer a query of its record.
    RecordFailed {
        ship: ShipId,
        query: RecordQuery,
    },
    /// A rejoining ship asks for the run's clock and its last state.
    Status {
        ship: ShipId,
        reply: oneshot::Sender<Result<StatusMsg, String>>,
    },
}

/// Zenoh configuration of the coordinator: a router listening on `listen`, or a client of
/// the routers in `connect`.
pub fn config(
    listen: &[String],
    connect: &[String],
    lease_ms: u64,
    file: Option<&std::path::Path>,
) -> Result<Config> {
    let opts = if connect.is_empty() {
        ZenohOpts::new(Mode::Router).listen(listen)
    } else {
        ZenohOpts::new(Mode::Client).connect(connect)
    };
    let opts = opts.lease_ms(lease_ms).file(file.map(Into::into));
    Ok(shoal_io::config(&opts)?)
}

/// The coordinator's session and declarations.
pub struct Net {
    session: zenoh::Session,
    keys: Keys,
    run: String,
    tx: mpsc::UnboundedSender<Heard>,
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    tasks: Vec<tokio::task::JoinHandle<()>>,
    token: zenoh::liveliness::LivelinessToken,
}

fn refused(key: &str, error: WireError) -> Heard {
    Heard::Refused {
        key: key.to_string(),
        error,
    }
}

impl Net {
    /// Open the session, serve the map with the plan, answer status queries through the run, and
    /// subscribe to every ship's state, the events, the control key and the liveliness
    /// tokens of this run.
    pub async fn open(
        config: Config,
        keys: Keys,
        run: String,
        world: &World,
        ships: ShipId,
    ) -> Result<(Self, mpsc::UnboundedReceiver<Heard>)> {
        let session = session::open(config).await?;
        let (tx, rx) = mpsc::unbounded_channel();
        let subscribers = subscriptions(&session, &keys, &run, ships, &tx).await?;
        let me = tx.clone();
        let tasks = vec![
            serve_map(&session, &keys, &run, world).await?,
            serve_status(&session, &keys, &run, tx).await?,
        ];
        // Agents watch this token.
        let token = session
            .liveliness()
            .declare_token(keys.coordinator_alive())
            .await
            .map_err(|e| anyhow!("cannot declare the coordinator's liveliness token: {e}"))?;
        let net = Self {
            session,
            keys,
            run,
            tx: me,
            subscribers,
            tasks,
            token,
        };
        Ok((net, rx))
    }

    /// Publish a control message. It never blocks on a destination that cannot take it:
    /// the run repeats every control message until it has had its effect.
    pub async fn control(&self, msg: ControlMsg) -> Result<()> {
        self.session
            .put(
                self.keys.control(),
                wire::encode(&self.run, COORDINATOR, 0, 0.0, msg),
            )
            .congestion_control(CongestionControl::Drop)
            .await
            .map_err(|e| anyhow!("cannot publish control message: {e}"))
    }

    /// Query ship `ship`'s record in a task of its own (every chunk of a `Steps` range,
    /// each tried three times); the answers come back as the run's inputs.
    pub fn fetch(&self, ship: ShipId, query: RecordQuery) {
        let (session, tx) = (self.session.clone(), self.tx.clone());
        let (key, run) = (self.keys.record(ship), self.run.clone());
        tokio::spawn(async move {
            let mut query = query;
            loop {
                let Some((msg, bytes)) = ask_record(&session, &key, &run, ship, query).await else {
                    let _ = tx.send(Heard::RecordFailed { ship, query });
                    return;
                };
                let next = match (query, msg.states.last()) {
                    (RecordQuery::Steps { to, .. }, Some(last)) if msg.more => {
                        Some(RecordQuery::Steps {
                            from: last.step + 1,
                            to,
                        })
                    }
                    _ => None,
                };
                let _ = tx.send(Heard::Record {
                    ship,
                    query,
                    msg: Box::new(msg),
                    bytes,
                });
                match next {
                    Some(q) => query = q,
                    None => return,
                }
            }
        });
    }

    /// Close the session, bounded in time.
    pub async fn close(self) {
        self.tasks.iter().for_each(|t| t.abort());
        let _ = tokio::time::timeout(Duration::from_millis(300), self.token.undeclare()).await;
        drop(self.subscribers);
        session::close(self.session, Duration::from_secs(2)).await;
    }
}

/// Every ship's state, the events, the control key (for fault commands someone else
/// sends) and the ships' liveliness: decoded and queued as the run's inputs.
async fn subscriptions(
    session: &zenoh::Session,
    keys: &Keys,
    run: &str,
    ships: ShipId,
    tx: &mpsc::UnboundedSender<Heard>,
) -> Result<Vec<zenoh::pubsub::Subscriber<()>>> {
    // Ids come from keys and envelopes anyone can write: only 1..=ships are ours.
    let ours = move |id: ShipId| (1..=ships).contains(&id);
    let mut subscribers = Vec::new();
    let (k, r) = (keys.clone(), run.to_string());
    subscribers.push(
        session::subscribe(session, keys.all_states(), tx.clone(), move |sample| {
            let key = sample.key_expr().as_str();
            let id = k.ship_of(key, "state")?;
            if !ours(id) {
                return Some(refused(key, WireError::UnknownShip(id)));
            }
            let bytes = sample.payload().to_bytes();
            Some(match wire::decode_state(&bytes, &r, id) {
                Ok(s) => Heard::State(s),
                Err(error) => refused(key, error),
            })
        })
        .await?,
    );
    let (ke, r) = (keys.clone(), run.to_string());
    subscribers.push(
        session::subscribe(session, keys.all_events(), tx.clone(), move |sample| {
            let key = sample.key_expr().as_str();
            let id = ke.events_ship(key)?;
            if !ours(id) {
                return Some(refused(key, WireError::UnknownShip(id)));
            }
            let bytes = sample.payload().to_bytes();
            // The envelope's sender must be the ship whose key it came on.
            Some(match wire::decode::<EventMsg>(&bytes, &r, Some(id)) {
                Ok(env) => Heard::Event {
                    ship: env.sender,
                    step: env.step,
                    t: env.time,
                    msg: env.body,
                },
                Err(error) => refused(key, error),
            })
        })
        .await?,
    );
    let r = run.to_string();
    subscribers.push(
        session::subscribe(session, keys.control(), tx.clone(), move |sample| {
            let bytes = sample.payload().to_bytes();
            let msg = wire::decode::<ControlMsg>(&bytes, &r, None).ok()?.body;
            matches!(msg, ControlMsg::Fault(_) | ControlMsg::Stop { .. })
                .then_some(Heard::Control(msg))
        })
        .await?,
    );
    let k = keys.clone();
    subscribers.push(
        session::watch_liveliness(session, keys.all_alive(), tx.clone(), move |key, up| {
            let ship = k.ship_of(key, "alive").filter(|id| ours(*id))?;
            Some(Heard::Alive { ship, up })
        })
        .await?,
    );
    Ok(subscribers)
}

/// One query of a ship's record, tried three times: the reply and its size.
async fn ask_record(
    session: &zenoh::Session,
    key: &str,
    run: &str,
    ship: ShipId,
    query: RecordQuery,
) -> Option<(RecordMsg, usize)> {
    let payload = wire::encode(run, COORDINATOR, 0, 0.0, query);
    for _ in 0..3 {
        let replies = session
            .get(key)
            .payload(payload.clone())
            .timeout(Duration::from_secs(2))
            .await
            .ok()?;
        if let Ok(reply) = replies.recv_async().await {
            let bytes = reply.result().ok()?.payload().to_bytes();
            return match wire::decode_record(&bytes, run, ship) {
                Ok(env) => Some((env.body, bytes.len())),
                Err(e) => {
                    tracing::warn!("ship {ship}'s record reply refused: {e}");
                    None
                }
            };
        }
    }
    None
}

/// Answer every map query with the map and the plan made on it.
async fn serve_map(
    session: &zenoh::Session,
    keys: &Keys,
    run: &str,
    world: &World,
) -> Result<tokio::task::JoinHandle<()>> {
    let msg = MapMsg::new(&world.map, &world.path);
    let reply = wire::encode(run, COORDINATOR, 0, 0.0, msg);
    let queryable = session
        .declare_queryable(keys.map())
        .await
        .map_err(|e| anyhow!("cannot serve the map: {e}"))?;
    let key = keys.map();
    Ok(tokio::spawn(async move {
        while let Ok(query) = queryable.recv_async().await {
            if let Err(e) = query.reply(key.clone(), reply.clone()).await {
                tracing::warn!("map reply failed: {e}");
            }
        }
    }))
}

/// Answer status queries with what the run says.
async fn serve_status(
    session: &zenoh::Session,
    keys: &Keys,
    run: &str,
    tx: mpsc::UnboundedSender<Heard>,
) -> Result<tokio::task::JoinHandle<()>> {
    let status = session
        .declare_queryable(keys.all_status())
        .await
        .map_err(|e| anyhow!("cannot serve the run status: {e}"))?;
    let (keys, run) = (keys.clone(), run.to_string());
    Ok(tokio::spawn(async move {
        while let Ok(query) = status.recv_async().await {
            let key = query.key_expr().as_str().to_string();
            let answer = match keys.status_ship(&key) {
                None => Err(format!("{key} is not a ship's status key")),
                Some(ship) => {
                    let (reply, rx) = oneshot::channel();
                    let _ = tx.send(Heard::Status { ship, reply });
                    rx.await.unwrap_or_else(|_| Err("the run is over".into()))
                }
            };
            let sent = match answer {
                Ok(msg) => {
                    query
                        .reply(key, wire::encode(&run, COORDINATOR, 0, 0.0, msg))
                        .await
                }
                Err(e) => query.reply_err(e.into_bytes()).await,
            };
            if let Err(e) = sent {
                tracing::warn!("status reply failed: {e}");
            }
        }
    }))
}

/// Serve as a plain router until `shutdown` resolves.
pub async fn router(
    listen: &[String],
    lease_ms: u64,
    block_ms: u64,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<()> {
    let opts = ZenohOpts::new(Mode::Router)
        .listen(listen)
        .lease_ms(lease_ms)
        .block_ms(block_ms);
    let session = session::open(shoal_io::config(&opts)?).await?;
    shoal_io::say!("coordinator: zenoh router on {}", listen.join(", "));
    shutdown.await;
    session::close(session, Duration::from_secs(2)).await;
    Ok(())
}

/// Send one live fault command to run `run` through the router at `connect`.
pub async fn send_fault(
    connect: &[String],
    keys: &Keys,
    run: &str,
    cmd: FaultCommand,
    file: Option<&std::path::Path>,
) -> Result<()> {
    let session = session::open(config(&[], connect, shoal_io::zconfig::LEASE_MS, file)?)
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
    session::close(session, Duration::from_secs(2)).await;
    put
}
