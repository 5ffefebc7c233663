//! The validation step of `coordinator run`: from the command line to everything the run
//! needs, checked before any session opens or process starts.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use shared::control::graph::{Graph, ShipId};
use shared::protocol::keys::Keys;
use shared::protocol::wire::Clock;
use shared::run::scenario::Scenario;
use shared::run::world::World;

use super::book::Settings;
use crate::cli::{AgentMode, RunArgs};
use crate::secure::{self, Secrets};
use crate::{files, launch};

/// How launched agents are started.
pub struct LaunchPlan {
    pub bin: PathBuf,
}

/// Where one agent listens and what it connects to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AgentEndpoints {
    /// Peer mode: its own endpoint, which its neighbours after it connect to.
    pub listen: Option<String>,
    pub connect: Vec<String>,
    /// Peer mode: how many ships it links to directly (its neighbours either way).
    pub peers: usize,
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
    /// Per ship (index id - 1).
    pub agents: Vec<AgentEndpoints>,
    pub scenario_path: PathBuf,
    /// The coordinator's own endpoints (tls/ in a secure run).
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    /// A secure run's material, once made by [`Setup::secure`].
    pub secrets: Option<Secrets>,
}

impl Setup {
    pub fn from_args(args: &RunArgs) -> Result<Self> {
        let mut loaded = files::load_with(&args.scenario, &args.faults.set)?;
        args.faults.apply(&mut loaded.scenario)?;
        let s = loaded.scenario;
        let world = World::prepare(&s, loaded.map)
            .with_context(|| format!("invalid scenario {}", args.scenario.display()))?;
        files::say_plan(&world);
        let mut settings = settings(args, &s)?;
        settings.orphan_end = world.orphan_end(&s);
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
            })
        };
        let mut agents = agent_endpoints_of(args, &endpoints, &s.formation.graph)?;
        let scenario_path = std::fs::canonicalize(&args.scenario)
            .with_context(|| format!("cannot resolve {}", args.scenario.display()))?;
        let (mut listen, mut connect, mut endpoints) =
            (args.listen.clone(), args.connect.clone(), endpoints);
        if args.secure || args.secrets.is_some() {
            // Every link of a secure run is TLS.
            listen = secure::as_tls(&listen)?;
            connect = secure::as_tls(&connect)?;
            endpoints = secure::as_tls(&endpoints)?;
            for a in &mut agents {
                if let Some(l) = &a.listen {
                    a.listen = secure::as_tls(std::slice::from_ref(l))?.pop();
                }
                a.connect = secure::as_tls(&a.connect)?;
            }
        }
        Ok(Self {
            s: Arc::new(s),
            world: Arc::new(world),
            run_id,
            keys,
            settings,
            endpoints,
            launch,
            agents,
            scenario_path,
            listen,
            connect,
            secrets: None,
        })
    }

    /// A secure run: make the material under `<out>/secrets/` (or take it from
    /// `--secrets`); a run that fails before its launch removes it if it was new. The
    /// certificates name every address the coordinator and the ships are dialled at.
    /// Nothing to do for a plain run.
    pub fn secure(&mut self, args: &RunArgs, out: &mut files::OutDir) -> Result<()> {
        if (args.secure || args.secrets.is_some()) && !args.connect.is_empty() {
            bail!(
                "--secure with --connect: a secure run is its own router (its access control \
                 and certificates are the run's); drop --connect"
            );
        }
        if let Some(dir) = &args.secrets {
            self.secrets = Some(Secrets::existing(dir, self.s.ships(), &self.keys)?);
            return Ok(());
        }
        if !args.secure {
            return Ok(());
        }
        let mut hosts: Vec<String> = (self.listen.iter())
            .chain(&self.connect)
            .chain(&self.endpoints)
            .chain(self.agents.iter().filter_map(|a| a.listen.as_ref()))
            .filter_map(|e| secure::host_of(e))
            .filter(|h| !["0.0.0.0", "::"].contains(&h.as_str()))
            .collect();
        hosts.sort();
        hosts.dedup();
        let req = secure::Request {
            s: &self.s,
            keys: &self.keys,
            hosts: &hosts,
            coordinator: &self.endpoints,
        };
        let dir = out.track("secrets");
        self.secrets = Some(secure::write(&dir, &req)?);
        Ok(())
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
        for set in &args.faults.set {
            a.extend(["--set".into(), set.to_string()]);
        }
        // Each ship keeps its own record next to the run's.
        let record = args.out.join("ships").join(format!("ship-{id}"));
        a.extend(["--record".into(), record.display().to_string()]);
        a.extend(self.endpoint_args(id));
        a
    }

    /// The endpoint arguments of ship `id`'s agent.
    pub fn endpoint_args(&self, id: ShipId) -> Vec<String> {
        let e = &self.agents[id as usize - 1];
        let mut a = Vec::new();
        if let Some(listen) = &e.listen {
            a.extend([
                "--mode".into(),
                "peer".into(),
                "--listen".into(),
                listen.clone(),
            ]);
            // Ready only once every direct link of this ship is up.
            a.extend(["--peers".into(), e.peers.to_string()]);
        }
        for c in &e.connect {
            a.extend(["--connect".into(), c.clone()]);
        }
        if let Some(secrets) = &self.secrets {
            a.extend([
                "--zenoh-config".into(),
                secrets.ship(id).config.display().to_string(),
            ]);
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
        // Launched on this host, every agent builds its fields and plans on the same
        // cores, so the wait grows with the fleet: 200 agents on a 9.5 x 2.2 km map were
        // all ready after 68 s on two cores.
        .unwrap_or(if args.no_launch {
            600.0
        } else {
            30.0 + s.ships() as f64
        });
    if !(ready.is_finite() && ready > 0.0 && ready <= 1e6) {
        bail!("--ready-timeout must be a positive number of seconds, got {ready}");
    }
    Ok(Settings {
        clock: Clock::from(args.clock),
        time_warp: warp,
        ready_timeout: Duration::from_secs_f64(ready),
        orphan_end: s.max_steps,
        orphan_timeout: Duration::from_secs_f64(shared::protocol::wire::LOCKSTEP_ORPHAN_S),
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

/// Every agent's endpoints. Client mode: the router only. Peer mode: a mesh along the
/// communication graph, in which each agent listens on its own endpoint and dials the
/// router and those of its neighbours (either way of the adjacency) numbered before it
/// (links are two-way): on 127.0.0.1 for launched agents, on each `--host` address
/// otherwise. A ship hears only its in-neighbours, so no other link would carry a state;
/// a clique costs n(n-1)/2 transports, 1,275 for 51 ships, and each one its buffers,
/// keep-alives and handshake at launch.
fn agent_endpoints_of(
    args: &RunArgs,
    router: &[String],
    graph: &Graph,
) -> Result<Vec<AgentEndpoints>> {
    let ships = graph.ships();
    if args.agent_mode == AgentMode::Client {
        if !args.hosts.is_empty() {
            bail!("--host lays out a peer mesh: it goes with --agent-mode peer");
        }
        let e = AgentEndpoints {
            listen: None,
            connect: router.to_vec(),
            peers: 0,
        };
        return Ok(vec![e; ships]);
    }
    // The router's own ports: a peer picked from the system must not get one of them.
    let router_ports: Vec<u16> = (router.iter())
        .filter_map(|e| e.rsplit(':').next()?.parse().ok())
        .collect();
    let listen: Vec<String> = if !args.hosts.is_empty() {
        hosts(&args.hosts, ships)?
            .into_iter()
            .map(|addr| format!("tcp/{addr}:{}", args.peer_port))
            .collect()
    } else if args.no_launch {
        // Ships started by hand on this host: consecutive ports after the router's.
        let router_port = router_ports.first().copied();
        let base = args
            .peer_base_port
            .or(router_port.map(|p| p.saturating_add(1)));
        let Some(base) = base else {
            bail!("--agent-mode peer with ships started by hand needs --peer-base-port or --host");
        };
        local_ports(Some(base), ships, &router_ports)?
            .into_iter()
            .map(|p| format!("tcp/127.0.0.1:{p}"))
            .collect()
    } else {
        local_ports(args.peer_base_port, ships, &router_ports)?
            .into_iter()
            .map(|p| format!("tcp/127.0.0.1:{p}"))
            .collect()
    };
    Ok(mesh(&listen, router, graph))
}

/// The peer mesh along `graph`: ship i listens on `listen[i - 1]` and dials the router and
/// its neighbours numbered before it.
fn mesh(listen: &[String], router: &[String], graph: &Graph) -> Vec<AgentEndpoints> {
    (0..graph.ships())
        .map(|i| {
            let neighbours = neighbours(graph, i as ShipId + 1);
            let before = (neighbours.iter()).filter(|&&j| (j as usize) <= i);
            AgentEndpoints {
                listen: Some(listen[i].clone()),
                connect: (router.iter().cloned())
                    .chain(before.map(|&j| listen[j as usize - 1].clone()))
                    .collect(),
                peers: neighbours.len(),
            }
        })
        .collect()
}

/// The ships `ship` hears or is heard by, in order.
fn neighbours(graph: &Graph, ship: ShipId) -> Vec<ShipId> {
    let mut n: Vec<ShipId> = (graph.in_links(ship).iter().map(|(j, _)| *j))
        .chain(graph.out_links(ship))
        .collect();
    n.sort_unstable();
    n.dedup();
    n
}

/// `--host ID=ADDRESS` for every ship, in ship order.
fn hosts(given: &[String], ships: usize) -> Result<Vec<String>> {
    let mut out = vec![None; ships];
    for h in given {
        let (id, addr) = h.split_once('=').ok_or_else(|| {
            anyhow::anyhow!("--host {h:?}: expected ID=ADDRESS, e.g. 1=10.0.0.11")
        })?;
        let id: usize = id
            .trim()
            .parse()
            .map_err(|_| anyhow::anyhow!("--host {h:?}: {id:?} is not a ship id"))?;
        let addr = addr.trim();
        if id == 0 || id > ships {
            bail!("--host {h:?}: the scenario has ships 1..={ships}");
        }
        if addr.is_empty() || addr.contains('/') || addr == "0.0.0.0" {
            bail!("--host {h:?}: give the address other hosts reach the ship at");
        }
        out[id - 1] = Some(addr.to_string());
    }
    let missing: Vec<String> = (1..=ships)
        .filter(|i| out[i - 1].is_none())
        .map(|i| i.to_string())
        .collect();
    if !missing.is_empty() {
        bail!(
            "--host is missing ships {}: a peer mesh needs every ship's address",
            missing.join(", ")
        );
    }
    Ok(out.into_iter().flatten().collect())
}

/// Listen ports for launched peers: consecutive from `base`, or free ones from the system
/// other than the router's (`avoid`: the router may bind its port after the peers' are
/// picked, and the system may just have handed that port out and taken it back).
fn local_ports(base: Option<u16>, ships: usize, avoid: &[u16]) -> Result<Vec<u16>> {
    if let Some(b) = base {
        if b as usize + ships > u16::MAX as usize {
            bail!("--peer-base-port {b}: {ships} ports from it do not fit below 65536");
        }
        return Ok((0..ships as u16).map(|i| b + i).collect());
    }
    free_ports(|| std::net::TcpListener::bind("127.0.0.1:0"), ships, avoid)
        .context("cannot find free loopback ports for the peer agents")
}

/// `ships` distinct ports from `bind`, none in `avoid`: every listener is held until all
/// are picked, so no two ships get the same port and an avoided one is not handed out
/// again.
fn free_ports(
    mut bind: impl FnMut() -> std::io::Result<std::net::TcpListener>,
    ships: usize,
    avoid: &[u16],
) -> std::io::Result<Vec<u16>> {
    let (mut held, mut spare) = (Vec::new(), Vec::new());
    while held.len() < ships {
        let l = bind()?;
        let port = l.local_addr()?.port();
        if avoid.contains(&port) {
            spare.push(l);
            if spare.len() > avoid.len() {
                return Err(std::io::Error::other(
                    "the system keeps handing out the router's port",
                ));
            }
        } else {
            held.push((l, port));
        }
    }
    Ok(held.into_iter().map(|(_, p)| p).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peers_picked_from_the_system_never_get_the_routers_port() {
        // Four listeners the "system" hands out in turn; the first is the router's port.
        let mut given: Vec<_> = (0..4)
            .map(|_| std::net::TcpListener::bind("127.0.0.1:0").unwrap())
            .collect();
        let ports: Vec<u16> = given
            .iter()
            .map(|l| l.local_addr().unwrap().port())
            .collect();
        given.reverse();
        let picked = free_ports(|| Ok(given.pop().unwrap()), 3, &ports[..1]).unwrap();
        assert_eq!(picked, ports[1..]);
        // Without the router's port among them, the first three.
        let again: Vec<_> = (0..3)
            .map(|_| std::net::TcpListener::bind("127.0.0.1:0").unwrap())
            .collect();
        let expect: Vec<u16> = again
            .iter()
            .map(|l| l.local_addr().unwrap().port())
            .collect();
        let mut again = again;
        again.reverse();
        assert_eq!(
            free_ports(|| Ok(again.pop().unwrap()), 3, &[]).unwrap(),
            expect
        );
    }

    #[test]
    fn the_peer_mesh_links_each_pair_of_neighbours_once_and_no_other_ships() {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../configs/thesis-4-case1.toml"
        ))
        .unwrap();
        let s = Scenario::parse(&text).unwrap();
        let g = &s.formation.graph;
        let listen: Vec<String> = (1..=5)
            .map(|i| format!("tcp/127.0.0.1:{}", 7500 + i))
            .collect();
        let router = vec!["tcp/127.0.0.1:7447".to_string()];
        let mesh = mesh(&listen, &router, g);
        let mut dialled = Vec::new();
        for (i, e) in mesh.iter().enumerate() {
            let ship = i as ShipId + 1;
            assert_eq!(e.connect[0], router[0], "every ship dials the router");
            assert_eq!(e.listen.as_deref(), Some(listen[i].as_str()));
            for c in &e.connect[1..] {
                let j = listen.iter().position(|l| l == c).unwrap() as ShipId + 1;
                assert!(j < ship, "ship {ship} dials {j}, numbered after it");
                dialled.push((j, ship));
            }
            assert_eq!(e.peers, neighbours(g, ship).len());
        }
        // Exactly the graph's edges, either way, each dialled once.
        let mut edges: Vec<(ShipId, ShipId)> = (1..=5)
            .flat_map(|i| {
                g.in_links(i)
                    .iter()
                    .map(move |(j, _)| (i.min(*j), i.max(*j)))
            })
            .collect();
        edges.sort_unstable();
        edges.dedup();
        dialled.sort_unstable();
        assert_eq!(dialled, edges);
        assert!(edges.len() < 10, "case 1 is not a clique");
    }
}
