//! Command-line interface of the coordinator.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

/// Coordinated path planning for a fleet of unmanned surface ships (potential-field leader
/// path, consensus formation tracking with adaptive deviations).
#[derive(Debug, Parser)]
#[command(name = "coordinator", version)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// Log format on stderr: text for people, json for one object per line (the lines
    /// the coordinator tells its user included).
    #[arg(long, global = true, default_value = "text")]
    pub log_format: shoal_io::logging::LogFormat,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a scenario in one process (every ship's step over an in-memory bus).
    ///
    /// Writes DIR/telemetry.csv (one row per ship per step:
    /// step,t,ship,x,y,vx,vy,dx,dy,ddx,ddy,mode,leader_hops; ships 1..n are followers, n+1
    /// the leader; dx,dy the deviation and ddx,ddy its rate; mode 0 normal, 1 degraded,
    /// 2 hold, 3 stopped; leader_hops 255 without a path), DIR/events.jsonl (link and
    /// leader-path changes, safe stops), DIR/summary.json (outcome, clearances, collisions,
    /// separations, formation error, per-ship and per-link figures), DIR/path.csv (the
    /// leader's timed path), DIR/links.csv (each receiver's link counters about once a
    /// simulated second), DIR/telemetry.mcap (the run for Foxglove or `coordinator view`)
    /// and the plots trajectories.png/.svg, deviations.png/.svg, field.png and, when links
    /// were degraded, comms.png. Exits 0 when the run completed, whatever its outcome;
    /// non-zero on bad input.
    Simulate {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        faults: FaultArgs,
        /// Do not draw the plots.
        #[arg(long)]
        no_plots: bool,
    },
    /// Run a study: the scenario in-process over a grid of overridden keys and many
    /// seeds, on every core, the map, fields and plan computed once where the varied keys
    /// leave them alone.
    ///
    /// Writes DIR/sweep.csv (one row per run: the varied values, the seed, success, how
    /// the run ended, arrival, clearances, separations, collisions, formation error,
    /// degraded seconds, the longest hold, safe stops, the filter's seconds, messages
    /// lost), DIR/sweep.json (per grid point: the success rate with its 95 % Wilson
    /// interval, mean, standard deviation and worst of every metric, and each failed run
    /// with the `simulate` command that reproduces it), DIR/failed.txt (those commands),
    /// DIR/sweep.meta.json (the study, for
    /// --merge) and the plots: success.png and one per --metric against a single varied
    /// key, success_heatmap.png for two. Success: the run ended settled with no ship on
    /// land and no pair under `min_separation`. Ctrl-C keeps what finished (exit 130).
    Sweep(Box<SweepArgs>),
    /// Plan the leader's path and export the fields.
    ///
    /// Writes DIR/path.csv (t,x,y,vx,vy at every dt), DIR/raw_path.csv (the gradient-descent
    /// points), DIR/waypoints.csv, DIR/distance.npy (float32 [rows, cols], image row order,
    /// metres to the nearest land, exact up to twice the potential's influence distance plus
    /// two cells, that value from there on), DIR/potential.npy (the total potential, same
    /// layout) and DIR/field.png (the distance field with the path).
    Plan {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
        /// Do not draw field.png.
        #[arg(long)]
        no_plots: bool,
    },
    /// Run a scenario over zenoh with one `agent` process per ship.
    ///
    /// Opens a zenoh router on --listen (default tcp/127.0.0.1:7447), serves the map,
    /// launches one agent per ship (unless --no-launch), waits until every ship is alive
    /// and has the map, starts the clock, and records every ship's state messages.
    /// Writes DIR/telemetry.csv, DIR/events.jsonl and DIR/summary.json with the schema of
    /// `simulate` (the summary adds end, messages_sent, messages_received, decode_errors,
    /// foreign_messages, dead_ships and each agent's counters; the events add ship_dead,
    /// ship_silent, ship_rejoined and fault_command), DIR/path.csv, DIR/links.csv,
    /// DIR/telemetry.mcap and the plots as `simulate` does, and `DIR/agent-<id>.log` for
    /// launched agents. With --serve, a live view of the fleet in the browser. Exits 0
    /// when the run completed, 130 when interrupted.
    Run(Box<RunArgs>),
    /// Run a bare zenoh router (no scenario) until SIGINT/SIGTERM, for fleets whose runs
    /// join it with `run --connect` (several runs, or a router on its own host).
    Router {
        /// Endpoint to listen on (repeatable).
        #[arg(long, default_value = "tcp/127.0.0.1:7447")]
        listen: Vec<String>,
        /// Zenoh transport lease in milliseconds.
        #[arg(long, default_value_t = shoal_io::zconfig::LEASE_MS)]
        lease_ms: u64,
        /// How long a blocking message waits for a destination that cannot take it before
        /// that destination's transport is closed, in milliseconds (docs/faults.md,
        /// "Quality of service follows meaning").
        #[arg(long, default_value_t = shoal_io::zconfig::BLOCK_MS)]
        block_ms: u64,
    },
    /// Send a live fault command to a running fleet over its control key.
    ///
    /// COMMAND is one of: `cut '5->3'` (cut the directed link 5 -> 3; quoted, since a shell
    /// takes an unquoted `>` for a redirection), `restore '5->3'`,
    /// `kill-link-of 2` (cut every link into and out of ship 2), `drop 0.2` (random loss
    /// on every link; `drop off` clears it), `restore-all`. Receivers apply it where they
    /// receive; the coordinator records it in events.jsonl.
    Fault {
        /// Run id of the fleet.
        #[arg(long)]
        run: String,
        /// Key prefix of the fleet.
        #[arg(long, default_value = shared::protocol::keys::DEFAULT_PREFIX)]
        prefix: String,
        /// Zenoh router of the fleet (tls/... for a secure run).
        #[arg(long, default_value = "tcp/127.0.0.1:7447")]
        connect: Vec<String>,
        /// A secure run: the coordinator's zenoh configuration (`<out>/secrets/coordinator.json5`),
        /// since only the coordinator may send control messages.
        #[arg(long, value_name = "FILE")]
        zenoh_config: Option<PathBuf>,
        /// The command, e.g. `cut '5->3'`.
        #[arg(required = true, num_args = 1..)]
        command: Vec<String>,
    },
    /// Rebuild a run from the ships' own records: DIR/telemetry.csv (every ship, every
    /// step, cut where the end rule ends the run), DIR/events.jsonl, DIR/summary.json,
    /// DIR/links.csv, DIR/telemetry.mcap and the plots.
    ///
    /// RECORDS are the ships' record directories (`agent --record`; a launched fleet keeps
    /// them in `<run out>/ships/ship-<id>`), one per ship, of one run. The scenario is the
    /// one the ships ran (kept in each record) unless --scenario says otherwise. For a run
    /// whose coordinator was lost, as for one whose telemetry is to be checked.
    Merge {
        /// The ships' record directories.
        #[arg(required = true, num_args = 1..)]
        records: Vec<PathBuf>,
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
        /// The scenario file, instead of the copy in the records.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Write no plots (telemetry.mcap is still written).
        #[arg(long)]
        no_plots: bool,
    },
    /// Make a fleet's mutual-TLS material ahead of time, for ships on other hosts: a run
    /// CA, and for the coordinator, an observer and every ship a certificate (every
    /// --host as a subject name), a key and a ready zenoh configuration
    /// (`DIR/<name>.json5`, for `agent --zenoh-config` or any zenoh client), with access
    /// control generated from the adjacency matrix. DIR is made 0700, its files 0600; the
    /// CA's key is not kept. Then `run --secrets DIR`.
    Secrets {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// A name or address the coordinator or a ship is reached at (repeatable; at least
        /// one). 127.0.0.1 and localhost are always added.
        #[arg(long = "host", value_name = "NAME_OR_ADDR", required = true)]
        hosts: Vec<String>,
        /// Where the ships reach the coordinator (repeatable; default `tls/<first host>:7447`).
        #[arg(long, value_name = "ENDPOINT")]
        coordinator: Vec<String>,
        /// Run id (default: the scenario's name).
        #[arg(long)]
        run: Option<String>,
        /// Key prefix of the fleet.
        #[arg(long, default_value = shared::protocol::keys::DEFAULT_PREFIX)]
        prefix: String,
    },
    /// Write a valid scenario for a fleet of any size: followers in a shape behind the
    /// leader (S1) and a file behind it (S2), no two ships closer than 10 m in either, a
    /// spanning tree rooted at the leader, and a map: narrows that make the fleet shrink to
    /// S2 and expand back, a harbour, islands on the leader's way, a winding strait, or
    /// open water. The file is parsed and its leader's path planned before it is written;
    /// drawn land is drawn again until the starts and the leader's plan keep clear of it.
    Generate {
        /// Ships in all, the leader included (2..=1000).
        #[arg(long)]
        ships: usize,
        /// The normal shape S1.
        #[arg(long, value_enum, default_value_t = crate::generate::Shape::V)]
        shape: crate::generate::Shape,
        /// The map.
        #[arg(long, value_enum, default_value_t = crate::generate::MapKind::Channel)]
        map: crate::generate::MapKind,
        /// Who hears whom: a tree of bounded out-degree, or one chain.
        #[arg(long, value_enum, default_value_t = crate::generate::GraphKind::Tree)]
        graph: crate::generate::GraphKind,
        /// Tree: at most this many followers hear any one ship.
        #[arg(long, default_value_t = 2)]
        degree: usize,
        /// WIDTHxHEIGHT in metres (default: fitted to the fleet).
        #[arg(long, value_parser = crate::generate::parse_size)]
        size: Option<(f64, f64)>,
        /// Where the land of `harbour`, `islands` and `strait` is drawn from (the same seed
        /// gives the same file); also the scenario's `seed`.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// The scenario's name (default: from the options).
        #[arg(long)]
        name: Option<String>,
        /// The scenario file to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Print a docker-compose file for the scenario: a coordinator service (router,
    /// recorder, live view on 127.0.0.1:8080, the telemetry volume) and one service per
    /// ship running `agent`, on a user-defined network. Paths are relative to the current
    /// directory, where the compose file is meant to be.
    Compose {
        /// Scenario file (TOML), relative to where the compose file will be.
        scenario: PathBuf,
        /// Image with both binaries (default: shoal:latest, built from ./Dockerfile).
        #[arg(long)]
        image: Option<String>,
        /// Mutual TLS and access control: each service mounts its own identity from
        /// --secrets (made with `coordinator secrets`, as the file's header says).
        #[arg(long)]
        secure: bool,
        /// Where the identities are, relative to the compose file.
        #[arg(long, default_value = "./secrets")]
        secrets: String,
        /// The run's clock.
        #[arg(long, value_enum, default_value_t = ClockArg::Realtime)]
        clock: ClockArg,
        /// Realtime: simulated seconds per wall-clock second.
        #[arg(long, default_value_t = 1.0)]
        time_warp: f64,
    },
    /// Replay a finished run from its telemetry.mcap in the web view, with play, pause,
    /// speed and seek, until Ctrl-C.
    View {
        /// The run's output directory (or its telemetry.mcap).
        dir: PathBuf,
        /// Where to serve the page: open http://ADDRESS/ in a browser.
        #[arg(long, value_name = "ADDRESS", default_value = shoal_view::web::DEFAULT_ADDR, value_parser = shoal_view::web::parse_addr)]
        serve: std::net::SocketAddr,
    },
    /// Validate a scenario (its file, its map, its positions against the map, and the
    /// leader's plan) and print what it contains (ships, graph, shapes, map).
    Check {
        /// Scenario file (TOML).
        scenario: PathBuf,
    },
    /// Crop a land chart (GeoJSON in WGS 84 lon/lat) to a bbox and rasterise it as a
    /// scenario's `[map] chart` would be.
    ///
    /// A FeatureCollection is read feature by feature: features whose extent misses the
    /// bbox are skipped, not kept. Writes DIR/land.geojson (the features that meet the
    /// bbox, clipped to it: a chart for `[map] chart` with this bbox), DIR/map.png (water
    /// white, land black, one pixel a cell), DIR/map.pgw and DIR/map.prj (a world file and
    /// the projection, for GIS tools) and DIR/chart.json (the report it prints: cells,
    /// land fraction and, with --from and --to, the route the leader would plan and the
    /// narrowest passage on it).
    Chart {
        /// The land chart (GeoJSON).
        chart: PathBuf,
        /// lon_min,lat_min,lon_max,lat_max (degrees).
        #[arg(
            long,
            value_name = "W,S,E,N",
            value_delimiter = ',',
            allow_negative_numbers = true
        )]
        bbox: Vec<f64>,
        /// Metres per cell.
        #[arg(long, default_value_t = 1.0)]
        resolution: f64,
        /// The route's start, LON,LAT.
        #[arg(
            long,
            value_name = "LON,LAT",
            value_delimiter = ',',
            allow_negative_numbers = true,
            requires = "to"
        )]
        from: Option<Vec<f64>>,
        /// The route's goal, LON,LAT.
        #[arg(
            long,
            value_name = "LON,LAT",
            value_delimiter = ',',
            allow_negative_numbers = true,
            requires = "from"
        )]
        to: Option<Vec<f64>>,
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
    },
}

/// Clock of a distributed run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ClockArg {
    /// A ship computes step k+1 once it holds every in-neighbour's step k: as fast as
    /// the network allows, and equal to `simulate` value for value.
    Lockstep,
    /// Every ship ticks every dt / time-warp of wall time with its neighbours' latest
    /// states (older than comms.max_age are not used).
    Realtime,
}

impl ClockArg {
    /// As on the command line.
    pub fn name(self) -> &'static str {
        match self {
            ClockArg::Lockstep => "lockstep",
            ClockArg::Realtime => "realtime",
        }
    }
}

impl From<ClockArg> for shared::protocol::wire::Clock {
    fn from(c: ClockArg) -> Self {
        match c {
            ClockArg::Lockstep => shared::protocol::wire::Clock::Lockstep,
            ClockArg::Realtime => shared::protocol::wire::Clock::Realtime,
        }
    }
}

#[derive(Debug, Args)]
pub struct SweepArgs {
    /// Scenario file (TOML).
    #[arg(required_unless_present = "merge")]
    pub scenario: Option<PathBuf>,
    /// A key to vary, dotted as in the file: KEY=V1,V2,... (TOML values) or
    /// KEY=START:STOP:STEP (STOP included within half a step); repeatable, the grid is
    /// the product.
    #[arg(long = "vary", value_name = "KEY=LIST|START:STOP:STEP")]
    pub vary: Vec<String>,
    /// Override a key in every run (as `simulate --set`), before the varied ones.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<shared::run::scenario::overrides::Override>,
    /// The seeds every grid point runs with: A..=B (inclusive) or a list 1,2,3.
    #[arg(long, default_value = "1")]
    pub seeds: String,
    /// Runs at once (default: every core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Run only the K-th (0-based) of N interleaved shares of the runs, for
    /// `sweep --merge` to join (a cluster's job array: Slurm --array, indexed Jobs).
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// Join the shards in these directories into one study in --out.
    #[arg(long, value_name = "DIR", num_args = 1.., conflicts_with_all = ["scenario", "vary", "set", "shard", "keep_runs", "distributed"])]
    pub merge: Vec<PathBuf>,
    /// Also run each grid point's first seed as a real fleet (`coordinator run`, lockstep,
    /// one agent process per ship) and check that its telemetry equals the in-process
    /// run's; writes DIR/distributed.json and both runs in DIR/distributed/, and fails if
    /// one differs.
    #[arg(long)]
    pub distributed: bool,
    /// Also write these runs as `simulate` would, in `DIR/runs/point<P>-seed<S>`: failed,
    /// all, or chosen points KEY=VALUE[,KEY=VALUE...] over the varied keys and seed
    /// (repeatable: a run is kept if one matches).
    #[arg(long, value_name = "failed|all|KEY=VALUE,...")]
    pub keep_runs: Vec<String>,
    /// A metric plotted against each varied key, besides the success rate (repeatable;
    /// default min_separation_m, final_formation_error_m, longest_hold_s).
    #[arg(long = "metric")]
    pub metrics: Vec<String>,
    /// Output directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Draw no plots.
    #[arg(long)]
    pub no_plots: bool,
}

/// Overrides of the scenario's fault plan.
#[derive(Debug, Clone, Default, Args)]
pub struct FaultArgs {
    /// Override one key of the scenario, dotted as in the file (`comms.drop=0.2`,
    /// `comms.links.0.drop=0.5`, `safety.enabled=false`); repeatable, a later one wins.
    /// Applied to the file's text before it is validated; launched agents get the same.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<shared::run::scenario::overrides::Override>,
    /// Seed of the fault injection (default: the scenario's `seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Random loss probability on every link, overriding `[comms] drop`.
    #[arg(long)]
    pub drop: Option<f64>,
}

impl FaultArgs {
    /// Apply the overrides to a scenario.
    pub fn apply(&self, s: &mut shared::run::scenario::Scenario) -> anyhow::Result<()> {
        if let Some(seed) = self.seed {
            s.set_seed(seed);
        }
        if let Some(drop) = self.drop {
            s.set_drop(drop)?;
        }
        Ok(())
    }
}

#[derive(Debug, Args)]
pub struct RunArgs {
    /// Scenario file (TOML).
    pub scenario: PathBuf,
    /// Output directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Clock.
    #[arg(long, value_enum, default_value_t = ClockArg::Lockstep)]
    pub clock: ClockArg,
    /// Realtime only: simulated seconds per wall-clock second.
    #[arg(long, default_value_t = 1.0)]
    pub time_warp: f64,
    /// Endpoint the coordinator's zenoh router listens on (repeatable).
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    pub listen: Vec<String>,
    /// Join an existing zenoh router at this endpoint as a client instead of being the
    /// router (repeatable); agents are pointed there too.
    #[arg(long)]
    pub connect: Vec<String>,
    /// Do not launch agents: wait for ships started by hand or on other hosts.
    #[arg(long)]
    pub no_launch: bool,
    /// The agent binary to launch (default: `agent` next to this executable).
    #[arg(long)]
    pub agent_bin: Option<PathBuf>,
    /// Run id (default: the scenario's name).
    #[arg(long)]
    pub run: Option<String>,
    /// Key prefix of the fleet.
    #[arg(long, default_value = shared::protocol::keys::DEFAULT_PREFIX)]
    pub prefix: String,
    /// Seconds to wait for every ship to be alive and have the map (default 30 plus one
    /// per ship, or 600 with --no-launch).
    #[arg(long)]
    pub ready_timeout: Option<f64>,
    /// Zenoh transport lease in milliseconds (for the coordinator and launched agents).
    #[arg(long, default_value_t = shoal_io::zconfig::LEASE_MS)]
    pub lease_ms: u64,
    /// How the agents join: `peer` (the default: a mesh in which every agent listens and
    /// connects to its neighbours in the communication graph and to the router, so
    /// ship-to-ship states never pass through the coordinator, and the fleet sails on
    /// without it) or `client` (a star
    /// around the router: every state goes through the coordinator's host).
    #[arg(long, value_enum, default_value_t = AgentMode::Peer)]
    pub agent_mode: AgentMode,
    /// Peer mode, launched agents: the first of their consecutive listen ports on
    /// 127.0.0.1 (default: free ports the system hands out).
    #[arg(long)]
    pub peer_base_port: Option<u16>,
    /// Ships on other hosts (with --no-launch): `ID=ADDRESS`, repeatable, e.g.
    /// `--host 1=10.0.0.11`. The coordinator prints each ship's exact agent command for a
    /// peer mesh in which ship ID listens on tcp/ADDRESS:<--peer-port>.
    #[arg(long = "host", value_name = "ID=ADDRESS")]
    pub hosts: Vec<String>,
    /// Peer mode across hosts: the port every ship listens on (see --host).
    #[arg(long, default_value_t = 7448)]
    pub peer_port: u16,
    /// Mutual TLS with access control: make a run CA and a certificate, key and zenoh
    /// configuration per ship and for the coordinator under DIR/secrets/ (0700), and run
    /// every link over tls/ with client certificates; each ship may publish only its own
    /// keys and hear only its in-neighbours (see docs/security.md).
    #[arg(long)]
    pub secure: bool,
    /// A secure run with the material made ahead of time by `coordinator secrets` (for
    /// ships on other hosts); implies --secure.
    #[arg(long, value_name = "DIR")]
    pub secrets: Option<PathBuf>,
    /// Do not draw the plots at the end.
    #[arg(long)]
    pub no_plots: bool,
    /// Serve the live view of the run at this address (default 127.0.0.1:8080 when given
    /// without one): open http://ADDRESS/ in a browser.
    #[arg(long, value_name = "ADDRESS", num_args = 0..=1, default_missing_value = shoal_view::web::DEFAULT_ADDR, value_parser = shoal_view::web::parse_addr)]
    pub serve: Option<std::net::SocketAddr>,
    /// With --serve: once the run has ended, go on serving it at the same address as a
    /// replay (what `coordinator view OUT --serve ADDRESS` serves) until Ctrl-C, then exit
    /// 0. Without it the run exits at its end, and open pages keep the last picture.
    #[arg(long, requires = "serve")]
    pub keep_serving: bool,
    #[command(flatten)]
    pub faults: FaultArgs,
}

/// A live fault command from the words of the command line (`cut 5->3`), as
/// [`FaultCommand::parse`](shared::control::faults::FaultCommand::parse) reads it.
pub fn parse_fault(words: &[String]) -> anyhow::Result<shared::control::faults::FaultCommand> {
    let words: Vec<&str> = words.iter().map(String::as_str).collect();
    Ok(shared::control::faults::FaultCommand::parse(&words)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::control::faults::FaultCommand;

    fn p(s: &str) -> anyhow::Result<FaultCommand> {
        parse_fault(&s.split_whitespace().map(String::from).collect::<Vec<_>>())
    }

    #[test]
    fn fault_commands_parse_as_documented() {
        assert_eq!(p("cut 5->3").unwrap(), FaultCommand::Cut { from: 5, to: 3 });
        assert_eq!(
            p("restore 5->3").unwrap(),
            FaultCommand::Restore { from: 5, to: 3 }
        );
        assert_eq!(
            p("kill-link-of 2").unwrap(),
            FaultCommand::Isolate { ship: 2 }
        );
        assert_eq!(
            p("drop 0.2").unwrap(),
            FaultCommand::Drop {
                probability: Some(0.2)
            }
        );
        assert_eq!(
            p("drop off").unwrap(),
            FaultCommand::Drop { probability: None }
        );
        assert_eq!(p("restore-all").unwrap(), FaultCommand::RestoreAll);
        for bad in [
            "cut 5-3",
            "cut x->3",
            "drop 2",
            "explode 3",
            "cut 5->3 now",
            "kill-link-of",
        ] {
            assert!(p(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn keep_serving_needs_serve() {
        let run = |extra: &[&str]| {
            let mut argv = vec!["coordinator", "run", "x.toml", "--out", "o"];
            argv.extend_from_slice(extra);
            Cli::try_parse_from(argv)
        };
        let err = run(&["--keep-serving"]).expect_err("--keep-serving alone");
        assert!(err.to_string().contains("--serve"), "{err}");
        let Command::Run(args) = run(&["--serve", "--keep-serving"]).unwrap().command else {
            panic!("not a run");
        };
        assert!(args.keep_serving && args.serve.is_some());
        let Command::Run(args) = run(&["--serve"]).unwrap().command else {
            panic!("not a run");
        };
        assert!(!args.keep_serving);
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AgentMode {
    Client,
    Peer,
}

#[cfg(test)]
#[path = "../../tests/src/doc_commands.rs"]
mod doc_commands;

/// Every `coordinator ...` line the documents show is one this parser takes (a flag of
/// another subcommand, a missing argument or a bad fault command fails here).
#[cfg(test)]
mod documented {
    use clap::Parser;

    use super::doc_commands::commands;
    use super::{parse_fault, Cli, Command};

    #[test]
    fn every_coordinator_command_line_in_the_documents_parses() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let lines = commands(&root, "coordinator");
        assert!(
            lines.len() >= 20,
            "only {} coordinator command lines found in the documents",
            lines.len()
        );
        let mut bad = Vec::new();
        for c in &lines {
            match Cli::try_parse_from(&c.argv) {
                Ok(Cli {
                    command: Command::Fault { command, .. },
                    ..
                }) => {
                    if let Err(e) = parse_fault(&command) {
                        bad.push(format!("{}: {}\n  {e}", c.at, c.argv.join(" ")));
                    }
                }
                Ok(_) => {}
                Err(e) => bad.push(format!("{}: {}\n  {}", c.at, c.argv.join(" "), e.render())),
            }
        }
        assert!(bad.is_empty(), "{}", bad.join("\n"));
    }
}
