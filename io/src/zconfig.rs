//! Zenoh configuration, built in one place for every session of the project: the
//! agent's, the coordinator's (router or client), the fault and router commands', the
//! tests' and the benches'. Multicast and gossip scouting are always off; without
//! endpoints a session stays on loopback.

use std::path::PathBuf;
use std::time::Duration;

use zenoh::Config;

/// The router endpoint everything defaults to.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// Transport lease (zenoh's default): a peer silent this long is declared gone and its
/// transport closed. The fleet does not wait for it: a ship notices a silent neighbour from
/// its messages (`comms.max_age`), the coordinator a silent ship likewise, and a killed
/// process closes its sockets at once. A cut shorter than the lease leaves the transports
/// up; a longer one closes them, and at that moment zenoh recomputes its routes: measured
/// in network namespaces, a ship whose neighbours were cut off for longer than a 3 s lease
/// missed its other neighbours' states for 0.4 s then (docs/faults.md, "Real networks").
pub const LEASE_MS: u64 = 10_000;

/// How long a blocking message waits for room in the queue of a destination that cannot
/// take it before zenoh closes that destination's transport (zenoh's default: 5 s).
///
/// Zenoh pushes declarations while holding its routing tables, so while one waits for a
/// stuck destination (a pulled cable, a frozen process) nothing else is routed, not even
/// the states that never block. Measured in network namespaces (docs/faults.md, "Real networks"):
/// with the default, one cut ship of a star around the coordinator's router stalled
/// everybody's states for seconds and the fleet fell into safe stops; with 1 s on the
/// agents of a peer mesh, the leader lost its followers for 0.3 s when two of them were
/// partitioned off; at 50 ms a cut ship's neighbours still lost their links for a step at
/// realtime x10 (where `max_age` is 50 ms of wall time); at 10 ms nothing but the cut
/// ships' own links degraded, and lockstep runs (whose states block, batched) still equal
/// the simulator. A healthy destination never gets there: the queue is full only once the
/// TCP buffers are.
pub const BLOCK_MS: u64 = 10;

const WAIT_BEFORE_CLOSE: &str =
    "transport/link/tx/queue/congestion_control/block/wait_before_close";

/// Zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Client,
    Peer,
    Router,
}

impl Mode {
    fn name(self) -> &'static str {
        match self {
            Mode::Client => "client",
            Mode::Peer => "peer",
            Mode::Router => "router",
        }
    }
}

/// How long opening a session tries its `connect` endpoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Retry {
    /// Until they answer (an agent started before its coordinator), every 250 ms to 1 s.
    Forever,
    /// At most this long, every 50 to 200 ms.
    For(Duration),
}

/// What a session is configured from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ZenohOpts {
    pub mode: Mode,
    /// Endpoints to listen on; empty means the mode's default: `DEFAULT_ENDPOINT` for a
    /// router, `tcp/127.0.0.1:0` for a peer, none for a client (or the file's).
    pub listen: Vec<String>,
    /// Endpoints to connect to; empty means `DEFAULT_ENDPOINT` for a client, none
    /// otherwise (or the file's).
    pub connect: Vec<String>,
    /// A zenoh JSON5 configuration file to start from; the endpoints given above override
    /// its own, and scouting is turned off whatever it says.
    pub file: Option<PathBuf>,
    /// Transport lease: a peer silent this long is declared gone.
    pub lease_ms: u64,
    /// How long a blocking message waits for a destination that cannot take it before
    /// zenoh closes that destination's transport (see [`BLOCK_MS`]).
    pub block_ms: u64,
    pub retry: Retry,
}

impl ZenohOpts {
    /// A session of `mode` with the defaults above.
    pub fn new(mode: Mode) -> Self {
        Self {
            mode,
            listen: Vec::new(),
            connect: Vec::new(),
            file: None,
            lease_ms: LEASE_MS,
            block_ms: BLOCK_MS,
            retry: Retry::For(Duration::from_secs(10)),
        }
    }

    pub fn block_ms(mut self, ms: u64) -> Self {
        self.block_ms = ms;
        self
    }

    pub fn listen(mut self, endpoints: &[String]) -> Self {
        self.listen = endpoints.to_vec();
        self
    }

    pub fn connect(mut self, endpoints: &[String]) -> Self {
        self.connect = endpoints.to_vec();
        self
    }

    pub fn lease_ms(mut self, ms: u64) -> Self {
        self.lease_ms = ms;
        self
    }

    pub fn retry(mut self, retry: Retry) -> Self {
        self.retry = retry;
        self
    }

    pub fn file(mut self, file: Option<PathBuf>) -> Self {
        self.file = file;
        self
    }
}

/// Why a configuration cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot load zenoh config {path}: {message}")]
    File { path: String, message: String },
    #[error("zenoh config {key} = {value}: {message}")]
    Key {
        key: String,
        value: String,
        message: String,
    },
}

fn set(c: &mut Config, key: &str, value: String) -> Result<(), ConfigError> {
    c.insert_json5(key, &value).map_err(|e| ConfigError::Key {
        key: key.to_string(),
        value,
        message: e.to_string(),
    })
}

fn list(v: &[String]) -> String {
    serde_json::to_string(v).unwrap_or_else(|_| "[]".into())
}

/// Build the zenoh configuration.
pub fn config(o: &ZenohOpts) -> Result<Config, ConfigError> {
    let mut c = match &o.file {
        Some(p) => {
            let failed = |message: String| ConfigError::File {
                path: p.display().to_string(),
                message,
            };
            // zenoh's own message carries its source location; the OS error says it all.
            std::fs::metadata(p).map_err(|e| failed(e.to_string()))?;
            Config::from_file(p).map_err(|e| failed(e.to_string()))?
        }
        None => Config::default(),
    };
    let from_file = o.file.is_some();
    set(&mut c, "mode", format!("{:?}", o.mode.name()))?;
    let default_listen: Vec<String> = match o.mode {
        Mode::Router => vec![DEFAULT_ENDPOINT.into()],
        Mode::Peer => vec!["tcp/127.0.0.1:0".into()],
        Mode::Client => vec![],
    };
    let default_connect: Vec<String> = match o.mode {
        Mode::Client => vec![DEFAULT_ENDPOINT.into()],
        _ => vec![],
    };
    for (key, given, default) in [
        ("listen/endpoints", &o.listen, default_listen),
        ("connect/endpoints", &o.connect, default_connect),
    ] {
        if !given.is_empty() {
            set(&mut c, key, list(given))?;
        } else if !from_file {
            set(&mut c, key, list(&default))?;
        }
    }
    set(&mut c, "scouting/multicast/enabled", "false".into())?;
    set(&mut c, "scouting/gossip/enabled", "false".into())?;
    if o.mode != Mode::Client {
        // Endpoints are explicit: nothing to wait for at start.
        set(&mut c, "scouting/delay", "0".into())?;
    }
    match o.retry {
        Retry::Forever => {
            set(&mut c, "connect/timeout_ms", "-1".into())?;
            set(
                &mut c,
                "connect/retry",
                "{ period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 2 }".into(),
            )?;
        }
        Retry::For(d) => {
            set(&mut c, "connect/timeout_ms", d.as_millis().to_string())?;
            set(
                &mut c,
                "connect/retry",
                "{ period_init_ms: 50, period_max_ms: 200, period_increase_factor: 2 }".into(),
            )?;
        }
    }
    set(&mut c, "transport/link/tx/lease", o.lease_ms.to_string())?;
    // Keep a value the file chose; replace zenoh's default.
    if c.get_json(WAIT_BEFORE_CLOSE).is_ok_and(|v| v == "5000000") {
        set(&mut c, WAIT_BEFORE_CLOSE, (o.block_ms * 1000).to_string())?;
    }
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn get(c: &Config, key: &str) -> String {
        c.get_json(key).unwrap()
    }

    #[test]
    fn every_mode_stays_on_loopback_without_scouting_by_default() {
        for mode in [Mode::Client, Mode::Peer, Mode::Router] {
            let c = config(&ZenohOpts::new(mode)).unwrap();
            assert_eq!(get(&c, "scouting/multicast/enabled"), "false");
            assert_eq!(get(&c, "scouting/gossip/enabled"), "false");
            let endpoints = get(&c, "listen/endpoints") + &get(&c, "connect/endpoints");
            assert!(
                !endpoints.contains("0.0.0.0") && !endpoints.contains("[::]"),
                "{endpoints}"
            );
        }
        let client = config(&ZenohOpts::new(Mode::Client)).unwrap();
        assert!(get(&client, "connect/endpoints").contains(DEFAULT_ENDPOINT));
        let router = config(&ZenohOpts::new(Mode::Router)).unwrap();
        assert!(get(&router, "listen/endpoints").contains(DEFAULT_ENDPOINT));
        assert_eq!(get(&router, WAIT_BEFORE_CLOSE), "10000");
    }

    #[test]
    fn a_file_keeps_its_endpoints_but_never_its_multicast() {
        let dir = std::env::temp_dir().join(format!("zconf-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("z.json5");
        std::fs::write(
            &path,
            r#"{ mode: "peer", connect: { endpoints: ["tcp/127.0.0.1:9999"] }, scouting: { multicast: { enabled: true } } }"#,
        )
        .unwrap();
        let c = config(&ZenohOpts::new(Mode::Peer).file(Some(path.clone()))).unwrap();
        assert!(get(&c, "connect/endpoints").contains("9999"));
        assert_eq!(get(&c, "scouting/multicast/enabled"), "false");
        let given = ["tcp/127.0.0.1:1234".to_string()];
        let c = config(&ZenohOpts::new(Mode::Peer).file(Some(path)).connect(&given)).unwrap();
        assert!(get(&c, "connect/endpoints").contains("1234"));
        let missing = ZenohOpts::new(Mode::Client).file(Some("/nonexistent/z.json5".into()));
        assert!(config(&missing)
            .unwrap_err()
            .to_string()
            .contains("/nonexistent/z.json5"));
        std::fs::remove_dir_all(dir).ok();
    }
}
