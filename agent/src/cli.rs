//! Command-line arguments of the agent.

use std::path::PathBuf;

use clap::{Parser, ValueEnum};

/// One ship of a shoal fleet: connects to the coordinator over zenoh, fetches the map,
/// hears only its in-neighbours (its row of the adjacency matrix), publishes its state
/// every step and keeps its own record, until the coordinator stops the run (or, in
/// realtime, until the run's end without it).
///
/// Exits 0 after a clean run, 130 when interrupted (SIGINT/SIGTERM), 1 on error.
#[derive(Debug, Parser)]
#[command(name = "agent", version)]
pub struct Args {
    /// Scenario file (TOML); the agent reads its own parameters from it, not the map.
    #[arg(long)]
    pub scenario: PathBuf,
    /// This ship's id: followers 1..n, the leader n+1.
    #[arg(long)]
    pub ship: shared::control::graph::ShipId,
    /// Run id (default: the scenario's name).
    #[arg(long)]
    pub run: Option<String>,
    /// Log format on stderr: text for people, json for one object per line.
    #[arg(long, default_value = "text")]
    pub log_format: shoal_io::logging::LogFormat,
    /// Key prefix of the fleet.
    #[arg(long, default_value = shared::protocol::keys::DEFAULT_PREFIX)]
    pub prefix: String,
    /// Zenoh endpoint to connect to (repeatable). Default: tcp/127.0.0.1:7447.
    #[arg(long)]
    pub connect: Vec<String>,
    /// Zenoh endpoint to listen on (repeatable; peer mode). Default: none for a client,
    /// tcp/127.0.0.1:0 for a peer.
    #[arg(long)]
    pub listen: Vec<String>,
    /// Zenoh session mode.
    #[arg(long, value_enum, default_value_t = Mode::Client)]
    pub mode: Mode,
    /// Zenoh configuration file (JSON5); also taken from $ZENOH_CONFIG. Command-line
    /// endpoints and mode override it; multicast and gossip scouting are always off.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// Zenoh transport lease in milliseconds: a frozen or cut-off ship is declared dead by
    /// zenoh after this long.
    #[arg(long, default_value_t = shoal_io::zconfig::LEASE_MS)]
    pub lease_ms: u64,
    /// Give up if the coordinator has not answered (map, start) within this many seconds
    /// (0 = wait for ever).
    #[arg(long, default_value_t = 0)]
    pub wait_s: u64,
    /// Override one key of the scenario (`comms.drop=0.2`); repeatable; must match the
    /// coordinator's (`coordinator run --set` passes its own on).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<shared::run::scenario::overrides::Override>,
    /// Override the scenario's seed (fault injection); must match the coordinator's.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override the random loss probability of every link; must match the coordinator's.
    #[arg(long)]
    pub drop: Option<f64>,
    /// Rejoin a realtime run already under way (after a restart): take the run's clock and
    /// this ship's last recorded state from the coordinator instead of waiting for start.
    #[arg(long)]
    pub rejoin: bool,
    /// Where this ship keeps its own record (telemetry rows, events, counters, scenario
    /// and map). Default: `records/<run>/ship-<id>` under the current directory.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// In a peer mesh: announce readiness only once this many other ships are connected
    /// directly (the coordinator's commands give the ship's neighbour count, either way of
    /// the adjacency), so that no state is published before every direct link and its
    /// subscriptions are up.
    #[arg(long, default_value_t = 0)]
    pub peers: usize,
    /// Lockstep: seconds to go on without the coordinator (whose flow control paces the
    /// run) before giving up. A realtime ship sails on without it and ends its run
    /// `comms.linger` after the leader's planned arrival.
    #[arg(long, default_value_t = shared::protocol::wire::LOCKSTEP_ORPHAN_S)]
    pub orphan_timeout_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Mode {
    Client,
    Peer,
}

#[cfg(test)]
#[path = "../../tests/src/doc_commands.rs"]
mod doc_commands;

/// Every `agent ...` line the documents show is one this parser takes.
#[cfg(test)]
mod documented {
    use clap::Parser;

    use super::doc_commands::commands;
    use super::Args;

    #[test]
    fn every_agent_command_line_in_the_documents_parses() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let lines = commands(&root, "agent");
        assert!(
            lines.len() >= 3,
            "only {} agent command lines found in the documents",
            lines.len()
        );
        let bad: Vec<String> = lines
            .iter()
            .filter_map(|c| {
                Args::try_parse_from(&c.argv)
                    .err()
                    .map(|e| format!("{}: {}\n  {}", c.at, c.argv.join(" "), e.render()))
            })
            .collect();
        assert!(bad.is_empty(), "{}", bad.join("\n"));
    }
}
