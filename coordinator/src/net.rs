//! Everything zenoh of the coordinator: the router (or client) session, the map and
//! status queryables, the telemetry, event, control and liveliness subscriptions, and
//! control messages. What it hears goes to the run as typed messages. A listen endpoint
//! that cannot be bound is an error that says what to do ([`check_listen`]).

use std::time::Duration;

use anyhow::{anyhow, Result};
use shared::control::faults::FaultCommand;
use shared::control::graph::ShipId;
use shared::control::sensing::Picture;
use shared::control::ship::ShipState;
use shared::protocol::keys::Keys;
use shared::protocol::wire::{
    self, Clock, ControlMsg, EventMsg, MapMsg, RecordMsg, RecordQuery, StatusMsg, WireError,
    COORDINATOR,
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

/// Who is opening a listening session, for the hint of a busy-port error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// `coordinator run`, as the fleet's router.
    Run,
    /// `coordinator router`.
    Router,
}

impl Role {
    /// What to do about an endpoint someone else listens on.
    fn busy_hint(self, endpoint: &str) -> String {
        match self {
            // A secure run is its own router: it cannot share one.
            Role::Run if endpoint.starts_with("tls/") => {
                "another run? pick another port with --listen (a secure run is its own \
                 router: it shares none)"
                    .to_string()
            }
            Role::Run => format!(
                "another run? pick another port with --listen, or share one router: \
                 `coordinator router --listen {endpoint}`, then each run with \
                 --connect {endpoint} --run NAME"
            ),
            Role::Router => format!(
                "another router or run? pick another port with --listen, or use the one \
                 there: run --connect {endpoint} --run NAME"
            ),
        }
    }
}

/// Refuse listen endpoints that cannot be bound before zenoh tries them, with an error
/// that says what to do (zenoh's own says neither, and logs its source paths): a TCP or
/// UDP endpoint (`tcp/`, `tls/`, `ws/`, `udp/`, `quic/`) is bound and let go at once.
/// Others, port 0 and names that do not resolve are left to zenoh, whose error
/// [`open_error`] explains in the same words.
pub fn check_listen(listen: &[String], role: Role) -> Result<()> {
    for endpoint in listen {
        let Some((proto, addr)) = endpoint.split_once('/') else {
            continue;
        };
        let addr = addr.split(['?', '#']).next().unwrap_or(addr);
        let Some(addr) = std::net::ToSocketAddrs::to_socket_addrs(addr)
            .ok()
            .and_then(|mut a| a.next())
        else {
            continue;
        };
        if addr.port() == 0 {
            continue;
        }
        let bound = match proto {
            "tcp" | "tls" | "ws" => std::net::TcpListener::bind(addr).map(drop),
            "udp" | "quic" => std::net::UdpSocket::bind(addr).map(drop),
            _ => continue,
        };
        if let Err(e) = bound {
            let why = match e.kind() {
                std::io::ErrorKind::AddrInUse => {
                    format!("the address is in use ({})", role.busy_hint(endpoint))
                }
                std::io::ErrorKind::AddrNotAvailable => {
                    "the address is not one of this host's".to_string()
                }
                std::io::ErrorKind::PermissionDenied => {
                    "permission denied (a port below 1024 needs privileges)".to_string()
                }
                _ => e.to_string(),
            };
            return Err(anyhow!("cannot listen on {endpoint}: {why}"));
        }
    }
    Ok(())
}

/// Zenoh's error opening a session that listens on `listen`, in the words of
/// [`check_listen`] when an endpoint could not be bound, and without the source paths
/// zenoh puts into its messages.
fn open_error(e: session::ZenohError, listen: &[String], role: Role) -> anyhow::Error {
    let message = without_source_paths(&e.message);
    let lower = message.to_lowercase();
    // The endpoint zenoh names, by itself or by its address (`tcp/` and `tls/` say
    // "bound to tcp/127.0.0.1:7447" and "listener on 127.0.0.1:7447").
    let named = |l: &&String| {
        let addr = l.split_once('/').map_or(l.as_str(), |(_, a)| a);
        let addr = addr.split(['?', '#']).next().unwrap_or(addr);
        message.contains(l.as_str()) || message.contains(addr)
    };
    let endpoint = match listen.iter().find(named) {
        Some(l) => l.clone(),
        None => listen.join(", "),
    };
    if lower.contains("address already in use") || lower.contains("address in use") {
        anyhow!(
            "cannot listen on {endpoint}: the address is in use ({})",
            role.busy_hint(&endpoint)
        )
    } else if !listen.is_empty() && lower.contains("listener") {
        anyhow!("cannot listen on {endpoint}: {message}")
    } else {
        anyhow!("{}: {message}", e.what)
    }
}

/// `text` without the ` at /path/to/file.rs:LINE` locations zenoh appends to its errors.
fn without_source_paths(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find(" at ") {
        out.push_str(&rest[..i]);
        let after = &rest[i + 4..];
        let end = after
            .find(|c: char| c.is_whitespace() || c == ']')
            .unwrap_or(after.len());
        let location = after[..end].trim_end_matches('.');
        let is_source = location
            .rsplit_once(".rs:")
            .is_some_and(|(_, line)| !line.is_empty() && line.bytes().all(|b| b.is_ascii_digit()));
        if is_source {
            // The location goes with the full stop that ends it.
            rest = &after[end..];
        } else {
            out.push_str(" at ");
            rest = after;
        }
    }
    out.push_str(rest);
    out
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
    /// Open the session (listening on `listen` as the fleet's router, none as a client),
    /// serve the map with the plan, answer status queries through the run, and subscribe
    /// to every ship's state, the events, the control key and the liveliness tokens of
    /// this run.
    pub async fn open(
        config: Config,
        listen: &[String],
        keys: Keys,
        run: String,
        world: &World,
        ships: ShipId,
    ) -> Result<(Self, mpsc::UnboundedReceiver<Heard>)> {
        let session =
            (session::open(config).await).map_err(|e| open_error(e, listen, Role::Run))?;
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

    /// Publish a step's sea-area pictures, one per tile with a ship in it. In lockstep the
    /// ships wait for them, so each waits for room like a lockstep state; in realtime a
    /// picture is worth nothing once the next exists, and is dropped rather than wait.
    pub async fn sea(&self, step: u64, t: f64, pictures: &[Picture], clock: Clock) -> Result<()> {
        let (cc, express) = match clock {
            Clock::Lockstep => (CongestionControl::Block, false),
            Clock::Realtime => (CongestionControl::Drop, true),
        };
        for p in pictures {
            self.session
                .put(
                    self.keys.sea(p.tile),
                    wire::encode_sea(&self.run, step, t, &p.states, p.quiet),
                )
                .congestion_control(cc)
                .express(express)
                .await
                .map_err(|e| anyhow!("cannot publish a sea-area picture: {e}"))?;
        }
        Ok(())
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
    check_listen(listen, Role::Router)?;
    let session = (session::open(shoal_io::config(&opts)?).await)
        .map_err(|e| open_error(e, listen, Role::Router))?;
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

#[cfg(test)]
mod tests {
    use super::*;

    /// What zenoh 1.10 says when its TCP listener's port is taken.
    const ZENOH_BUSY: &str = "Can not create a new TCP listener bound to tcp/127.0.0.1:50487: \
        [127.0.0.1:50487: Address already in use (os error 98) at /root/.cargo/registry/src/\
        index.crates.io-1949cf8c6b5b557f/zenoh-link-commons-1.10.2/src/tcp.rs:61.] at \
        /root/.cargo/registry/src/index.crates.io-1949cf8c6b5b557f/zenoh-link-tcp-1.10.2/src/\
        unicast.rs:338.";

    #[test]
    fn zenoh_messages_lose_their_source_paths_and_keep_the_rest() {
        assert_eq!(
            without_source_paths(ZENOH_BUSY),
            "Can not create a new TCP listener bound to tcp/127.0.0.1:50487: \
             [127.0.0.1:50487: Address already in use (os error 98)]"
        );
        let plain = "Unable to connect to any of [tcp/127.0.0.1:1] at the router";
        assert_eq!(without_source_paths(plain), plain);
    }

    #[test]
    fn a_busy_port_in_zenohs_words_names_the_endpoint_and_the_flags_to_use() {
        let listen = vec!["tcp/127.0.0.1:50487".to_string()];
        let e = session::ZenohError {
            what: "cannot open the zenoh session".into(),
            message: ZENOH_BUSY.into(),
        };
        let run = open_error(e, &listen, Role::Run).to_string();
        assert!(
            run.starts_with("cannot listen on tcp/127.0.0.1:50487: the address is in use"),
            "{run}"
        );
        for flag in [
            "--listen",
            "--connect tcp/127.0.0.1:50487",
            "--run",
            "coordinator router",
        ] {
            assert!(run.contains(flag), "{run}");
        }
        assert!(!run.contains(".rs:"), "{run}");
        let tls = session::ZenohError {
            what: "cannot open the zenoh session".into(),
            message: "Can not create a new TLS listener on 127.0.0.1:50487: 127.0.0.1:50487: \
                Address already in use (os error 98) at /a/tcp.rs:61. at vendor/b/unicast.rs:421."
                .into(),
        };
        let listen = [
            "tls/127.0.0.1:7447".to_string(),
            "tls/127.0.0.1:50487".to_string(),
        ];
        let text = open_error(tls, &listen, Role::Run).to_string();
        assert!(
            text.starts_with("cannot listen on tls/127.0.0.1:50487: the address is in use"),
            "{text}"
        );
        let other = session::ZenohError {
            what: "cannot open the zenoh session".into(),
            message: "Unable to connect to any of [tcp/127.0.0.1:1] at /x/y/src/z.rs:12.".into(),
        };
        assert_eq!(
            open_error(other, &[], Role::Run).to_string(),
            "cannot open the zenoh session: Unable to connect to any of [tcp/127.0.0.1:1]"
        );
    }

    #[test]
    fn a_taken_port_is_refused_before_zenoh_opens_and_a_free_one_is_not() {
        let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = taken.local_addr().unwrap().port();
        for (role, flag) in [(Role::Run, "--run NAME"), (Role::Router, "run --connect")] {
            let e = check_listen(&[format!("tcp/127.0.0.1:{port}")], role).unwrap_err();
            let text = e.to_string();
            assert!(
                text.starts_with(&format!(
                    "cannot listen on tcp/127.0.0.1:{port}: the address is in use"
                )),
                "{text}"
            );
            assert!(text.contains("--listen") && text.contains(flag), "{text}");
        }
        let tls = check_listen(&[format!("tls/127.0.0.1:{port}#iface=lo")], Role::Run);
        assert!(tls.is_err(), "a TLS endpoint is a TCP port too");
        drop(taken);
        check_listen(&[format!("tcp/127.0.0.1:{port}")], Role::Run).unwrap();
        check_listen(
            &["tcp/127.0.0.1:0".into(), "unixsock-stream/x".into()],
            Role::Run,
        )
        .unwrap();
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn zenohs_own_bind_failure_comes_out_in_the_same_words() {
        let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let listen = vec![format!(
            "tcp/127.0.0.1:{}",
            taken.local_addr().unwrap().port()
        )];
        let config = config(&listen, &[], shoal_io::zconfig::LEASE_MS, None).unwrap();
        let Err(e) = session::open(config).await else {
            panic!("zenoh opened a session on a taken port");
        };
        let text = open_error(e, &listen, Role::Run).to_string();
        let expected = format!("cannot listen on {}: the address is in use (", listen[0]);
        assert!(text.starts_with(&expected), "{text}");
    }
}
