//! The validation step of `coordinator run`: from the command line to everything the run
//! needs, checked before any session opens or process starts.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use shared::graph::ShipId;
use shared::keys::Keys;
use shared::scenario::Scenario;
use shared::wire::Clock;
use shared::world::World;

use super::book::Settings;
use crate::cli::{AgentMode, RunArgs};
use crate::{files, launch};

/// How launched agents are started.
pub struct LaunchPlan {
    pub bin: PathBuf,
    /// Peer mode: agent i listens on 127.0.0.1:<base + i - 1>.
    pub peer_base: Option<u16>,
}

/// A run, validated.
pub struct Setup {
    pub s: Arc<Scenario>,
    pub world: Arc<World>,
    pub run_id: String,
    pub keys: Keys,
    pub settings: Settings,
    /// Where agents connect to: the routers joined, or our own listen endpoints.
    pub endpoints: Vec<String>,
    /// None with `--no-launch`.
    pub launch: Option<LaunchPlan>,
    pub scenario_path: PathBuf,
}

impl Setup {
    pub fn from_args(args: &RunArgs) -> Result<Self> {
        let mut loaded = files::load(&args.scenario)?;
        args.faults.apply(&mut loaded.scenario)?;
        let s = loaded.scenario;
        let world = World::prepare(&s, loaded.map)
            .with_context(|| format!("invalid scenario {}", args.scenario.display()))?;
        let settings = settings(args, &s)?;
        let run_id = args.run.clone().unwrap_or_else(|| s.name.clone());
        let keys = Keys::new(&args.prefix, &run_id)
            .context("--run / --prefix (the run id defaults to the scenario name)")?;
        let endpoints = agent_endpoints(args);
        let launch = if args.no_launch {
            None
        } else {
            for e in args.listen.iter().chain(&args.connect) {
                if e.ends_with(":0") {
                    bail!("endpoint {e}: launched agents need an explicit port");
                }
            }
            Some(LaunchPlan {
                bin: launch::agent_binary(args.agent_bin.as_deref())?,
                peer_base: peer_base(args, &endpoints, s.ships())?,
            })
        };
        let scenario_path = std::fs::canonicalize(&args.scenario)
            .with_context(|| format!("cannot resolve {}", args.scenario.display()))?;
        Ok(Self {
            s: Arc::new(s),
            world: Arc::new(world),
            run_id,
            keys,
            settings,
            endpoints,
            launch,
            scenario_path,
        })
    }

    /// The command line of the agent of ship `id`.
    pub fn agent_args(&self, args: &RunArgs, id: ShipId) -> Vec<String> {
        let mut a: Vec<String> = vec![
            "--scenario".into(),
            self.scenario_path.display().to_string(),
            "--ship".into(),
            id.to_string(),
            "--run".into(),
            self.run_id.clone(),
            "--prefix".into(),
            args.prefix.clone(),
            "--lease-ms".into(),
            args.lease_ms.to_string(),
            // The agents inject faults themselves: they need the same plan.
            "--seed".into(),
            self.s.seed.to_string(),
        ];
        if let Some(drop) = args.faults.drop {
            a.extend(["--drop".into(), drop.to_string()]);
        }
        for e in &self.endpoints {
            a.extend(["--connect".into(), e.clone()]);
        }
        if let Some(base) = self.launch.as_ref().and_then(|l| l.peer_base) {
            let port = |ship: ShipId| base + ship as u16 - 1;
            a.extend(["--mode".into(), "peer".into(), "--listen".into()]);
            a.push(format!("tcp/127.0.0.1:{}", port(id)));
            // A clique: each agent dials those with lower ids; links are two-way.
            for other in 1..id {
                a.extend(["--connect".into(), format!("tcp/127.0.0.1:{}", port(other))]);
            }
        }
        a
    }
}

fn settings(args: &RunArgs, s: &Scenario) -> Result<Settings> {
    let warp = args.time_warp;
    if !(warp.is_finite() && warp > 0.0 && s.dt / warp >= 1e-6) {
        bail!("--time-warp must be positive and keep a tick period dt / warp of at least 1 us, got {warp}");
    }
    let ready = args
        .ready_timeout
        .unwrap_or(if args.no_launch { 600.0 } else { 30.0 });
    if !(ready.is_finite() && ready > 0.0 && ready <= 1e6) {
        bail!("--ready-timeout must be a positive number of seconds, got {ready}");
    }
    Ok(Settings {
        clock: Clock::from(args.clock),
        time_warp: warp,
        ready_timeout: Duration::from_secs_f64(ready),
    })
}

/// Endpoints for agents to connect to: the routers joined, or our own listen endpoints
/// with wildcard addresses replaced by loopback.
fn agent_endpoints(args: &RunArgs) -> Vec<String> {
    if !args.connect.is_empty() {
        return args.connect.clone();
    }
    (args.listen.iter())
        .map(|e| {
            e.replace("0.0.0.0", "127.0.0.1")
                .replace("[::]", "127.0.0.1")
        })
        .collect()
}

fn peer_base(args: &RunArgs, endpoints: &[String], ships: usize) -> Result<Option<u16>> {
    if args.agent_mode == AgentMode::Client {
        return Ok(None);
    }
    let router_port = (endpoints.first())
        .and_then(|e| e.rsplit(':').next())
        .and_then(|p| p.parse::<u16>().ok());
    match args
        .peer_base_port
        .or(router_port.map(|p| p.saturating_add(1)))
    {
        Some(p) if (p as usize) + ships <= u16::MAX as usize => Ok(Some(p)),
        _ => bail!("--agent-mode peer needs --peer-base-port (or a router port to count from)"),
    }
}
