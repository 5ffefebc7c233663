//! The agent's life, as a thin driver around its [`Core`]: load its parameters, join the
//! fleet, set the ship up, then carry the core's decisions out (publish, record, tick)
//! until the run ends, and leave its record behind.

use std::future::Future;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use shared::control::graph::ShipId;
use shared::protocol::keys::Keys;
use shared::protocol::wire::EventMsg;
use shared::run::scenario::Scenario;
use shared::run::world::World;
use shoal_io::clock::unix_ns;
use shoal_io::process::peak_rss_kib;
use tokio::sync::mpsc::UnboundedReceiver;
use tokio::time::{Instant, Interval, MissedTickBehavior};

use crate::cli::Args;
use crate::core::{Core, Effect, Measured, Outcome, Plan};
use crate::lateness::Lateness;
use crate::logbook::{Logbook, Meta};
use crate::lookahead::Lookahead;
use crate::net::{self, Heard, Net};

/// The scenario as this ship runs it, parsed with the command line's overrides, and its
/// text (kept in the ship's record).
fn load(args: &Args) -> Result<(Scenario, String)> {
    let text = std::fs::read_to_string(&args.scenario)
        .with_context(|| format!("cannot read scenario file {}", args.scenario.display()))?;
    let mut scenario = Scenario::parse(&text)
        .with_context(|| format!("invalid scenario {}", args.scenario.display()))?;
    // Every process reads the current grid from beside its own scenario file, as it
    // reads the scenario itself.
    if let Some(rel) = scenario.current_file.clone() {
        let full = args.scenario.parent().unwrap_or(Path::new(".")).join(rel);
        let csv = std::fs::read_to_string(&full)
            .with_context(|| format!("environment.current_file: cannot read {}", full.display()))?;
        scenario.set_current_csv(&csv).with_context(|| {
            format!(
                "invalid scenario {} ({})",
                args.scenario.display(),
                full.display()
            )
        })?;
    }
    if let Some(seed) = args.seed {
        scenario.set_seed(seed);
    }
    if let Some(drop) = args.drop {
        scenario.set_drop(drop)?;
    }
    let n = scenario.ships() as ShipId;
    if args.ship == 0 || args.ship > n {
        bail!(
            "--ship {}: the scenario has ships 1..={n} (followers 1..={}, leader {n})",
            args.ship,
            n - 1
        );
    }
    if !(args.orphan_timeout_s.is_finite()
        && args.orphan_timeout_s > 0.0
        && args.orphan_timeout_s <= 1e6)
    {
        bail!(
            "--orphan-timeout-s must be a positive number of seconds, got {}",
            args.orphan_timeout_s
        );
    }
    Ok((scenario, text))
}

/// Resolves after `--wait-s` seconds, or never with 0.
async fn patience(wait_s: u64) {
    if wait_s == 0 {
        std::future::pending::<()>().await
    } else {
        tokio::time::sleep(Duration::from_secs(wait_s)).await
    }
}

fn plan(s: &Scenario, world: &World, args: &Args) -> Plan {
    Plan {
        dt: s.dt,
        max_steps: s.max_steps,
        patience: Duration::from_secs_f64(s.comms.lockstep_timeout),
        orphan_timeout: Duration::from_secs_f64(args.orphan_timeout_s),
        orphan_end: world.orphan_end(s),
    }
}

/// Run one agent until the run ends or `shutdown` resolves.
pub async fn run(args: Args, shutdown: impl Future<Output = ()>) -> Result<Outcome> {
    let (scenario, text) = load(&args)?;
    let run_id = args.run.clone().unwrap_or_else(|| scenario.name.clone());
    let keys = Keys::new(&args.prefix, &run_id).context("--run / --prefix")?;
    let config = net::config(&args)?;
    let id = args.ship;
    let in_neighbours: Vec<ShipId> = (scenario.formation.graph.in_links(id).iter())
        .map(|(j, _)| *j)
        .collect();
    tokio::pin!(shutdown);
    let wait = patience(args.wait_s);
    tokio::pin!(wait);

    // zenoh::open may block its task while it retries the connection, so it runs in a
    // task of its own and this one stays free to notice a signal.
    let opening = tokio::spawn(Net::open(config, keys, run_id.clone(), id, in_neighbours));
    let (mut net, mut rx) = tokio::select! {
        r = opening => r.context("the zenoh session task failed")??,
        _ = &mut shutdown => return Ok(Outcome::Interrupted),
        _ = &mut wait => bail!("no coordinator reachable within {} s", args.wait_s),
    };
    tracing::info!(ship = id, run = %run_id, "joined; fetching the map");
    let result = async {
        let (map, path) = tokio::select! {
            m = net.fetch_map() => m?,
            _ = &mut shutdown => return Ok(Outcome::Interrupted),
            _ = &mut wait => bail!("the coordinator did not serve the map within {} s", args.wait_s),
        };
        tracing::debug!(ship = id, "map received");
        let world = World::with_plan(&scenario, map, path)
            .context("the scenario does not fit the coordinator's map")?;
        let ahead = Lookahead::start(&world, &scenario, id);
        tracing::debug!(ship = id, "world ready");
        if let Some(why) = &world.path.fallback {
            tracing::info!(ship = id, "planned with the wavefront: the potential field could not ({why})");
        }
        let (mut book, dir) = open_logbook(&args, &scenario, &text, &world, &run_id)?;
        let mut core = Core::new(world.ship(&scenario, id), plan(&scenario, &world, &args), Instant::now());
        if args.rejoin {
            let status = tokio::select! {
                s = net.fetch_status() => s?,
                _ = &mut shutdown => return Ok(Outcome::Interrupted),
            };
            core.rejoin(&status, unix_ns()).map_err(anyhow::Error::msg)?;
        }
        let mut late = Lateness::default();
        let hands = Hands::new(&mut net, &mut book, args.peers, &ahead);
        let outcome = drive(&mut core, hands, &mut rx, &mut shutdown, &mut late).await;
        finish(book, &core, &late, &outcome)?;
        tracing::info!(ship = id, record = %dir.display(), "record written");
        outcome
    }
    .await;
    if let Err(e) = &result {
        let failed = EventMsg::Failed {
            message: format!("{e:#}"),
        };
        let _ = net.publish_event(0, 0.0, failed).await;
    }
    net.close().await;
    result
}

/// The ship's record, in `--record` or `records/<run>/ship-<id>`, and where it is.
fn open_logbook(
    args: &Args,
    scenario: &Scenario,
    text: &str,
    world: &World,
    run_id: &str,
) -> Result<(Logbook, PathBuf)> {
    let id = args.ship;
    let dir = (args.record.clone()).unwrap_or_else(|| {
        PathBuf::from("records")
            .join(run_id)
            .join(format!("ship-{id}"))
    });
    let meta = Meta {
        run: run_id.to_string(),
        ship: id,
        scenario: scenario.name.clone(),
        clock: None,
        outcome: None,
        counters: None,
    };
    let kinetic = scenario.kinetic();
    let book = Logbook::create(&dir, meta, text, &world.map, args.rejoin, kinetic)?;
    // The record keeps the current grid beside its scenario, as the run used it.
    if let Some(rel) = &scenario.current_file {
        let from = args.scenario.parent().unwrap_or(Path::new(".")).join(rel);
        let to = dir.join("current.csv");
        std::fs::copy(&from, &to)
            .with_context(|| format!("cannot copy {} to {}", from.display(), to.display()))?;
    }
    Ok((book, dir))
}

/// Close the ship's record with how the run ended for it and the core's counters.
fn finish(book: Logbook, core: &Core, late: &Lateness, outcome: &Result<Outcome>) -> Result<()> {
    let ended = match outcome {
        Ok(o) => format!("{o:?}"),
        Err(e) => format!("error: {e:#}"),
    };
    book.finish(&ended, core.counters_with(measured(late)))
}

/// The process's peak RSS and the clock's lateness so far.
fn measured(late: &Lateness) -> Measured {
    Measured {
        peak_rss_kib: peak_rss_kib(),
        tick_late_us: [late.quantile_us(0.5), late.quantile_us(0.99), late.max_us()],
    }
}

/// Realtime ticks: the tick of step k is at t0 + k * period (a late tick is made up at
/// once, so a frozen process catches its clock up by itself).
fn ticks(t0_unix_ns: u64, period: Duration, step: u64) -> Interval {
    let first = t0_unix_ns as f64 + step as f64 * period.as_nanos() as f64;
    let now_ns = unix_ns() as f64;
    let start = if first >= now_ns {
        Instant::now() + Duration::from_nanos((first - now_ns) as u64)
    } else {
        Instant::now()
    };
    let mut ticks = tokio::time::interval_at(start, period);
    ticks.set_missed_tick_behavior(MissedTickBehavior::Burst);
    ticks
}

/// Feed the core until it is done, and carry out what it asks.
async fn drive(
    core: &mut Core,
    mut hands: Hands<'_>,
    rx: &mut UnboundedReceiver<Heard>,
    shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
    late: &mut Lateness,
) -> Result<Outcome> {
    loop {
        let deadline = core.deadline();
        let clock = &mut hands.clock;
        tokio::select! {
            heard = rx.recv() => {
                let Some(heard) = heard else { bail!("zenoh session ended") };
                take_all(core, rx, heard, late);
            }
            at = async { clock.as_mut().expect("guarded").tick().await }, if clock.is_some() => {
                let behind = at.elapsed();
                late.record(behind);
                let period = hands.clock.as_ref().map_or(Duration::MAX, |c| c.period());
                core.tick(behind.as_secs_f64() / period.as_secs_f64());
            }
            _ = async { tokio::time::sleep_until(deadline.expect("guarded")).await }, if deadline.is_some() => {
                core.timer(Instant::now());
            }
            _ = shutdown.as_mut() => core.interrupt(),
        }
        while let Some(effect) = core.poll() {
            hands.carry_out(core, effect).await?;
        }
        if let Some(outcome) = core.outcome() {
            return match outcome.clone() {
                Outcome::Failed(why) => Err(anyhow::Error::msg(why)),
                other => Ok(other),
            };
        }
    }
}

/// Hand the core `heard` and whatever else is already queued, then let it step.
fn take_all(core: &mut Core, rx: &mut UnboundedReceiver<Heard>, heard: Heard, late: &Lateness) {
    let mut next = Some(heard);
    // Take whatever else is already queued before stepping again.
    while let Some(heard) = next.take().or_else(|| rx.try_recv().ok()) {
        match heard {
            Heard::Core(msg) => core.take(msg, Instant::now()),
            Heard::Record { query, reply } => {
                let _ = reply.send(core.answer(query, measured(late), Instant::now()));
            }
        }
    }
    core.advance(Instant::now());
}

/// What carries out the core's effects: the session, the ship's record, the realtime
/// clock, and the wait for the mesh.
struct Hands<'a> {
    net: &'a mut Net,
    book: &'a mut Logbook,
    /// Realtime ticks, once the core has asked for them.
    clock: Option<Interval>,
    /// Peers that must be directly connected before the ship is ready.
    peers: usize,
    /// When the wait for them was last logged.
    mesh_logged: Instant,
    /// The fields computed ahead of the ship, told where it is.
    ahead: &'a Lookahead,
}

impl<'a> Hands<'a> {
    fn new(net: &'a mut Net, book: &'a mut Logbook, peers: usize, ahead: &'a Lookahead) -> Self {
        Self {
            net,
            book,
            clock: None,
            peers,
            mesh_logged: Instant::now(),
            ahead,
        }
    }

    /// Carry out one of the core's effects.
    async fn carry_out(&mut self, core: &Core, effect: Effect) -> Result<()> {
        let (net, book) = (&mut *self.net, &mut *self.book);
        match effect {
            Effect::State(s) => {
                net.publish_state(&s).await?;
                book.state(&s)?;
                self.ahead.at(s.pos);
            }
            Effect::Event(e) => {
                net.publish_event(e.step, e.t, EventMsg::Ship(e.event))
                    .await?;
                book.event(&e)?;
            }
            Effect::Links(sample) => {
                let links = EventMsg::Links(sample.links.clone());
                net.publish_event(sample.step, sample.t, links).await?;
                book.links(&sample)?;
            }
            Effect::Ready => self.ready(core).await?,
            Effect::Clock(c) => {
                net.set_clock(c).await?;
                book.set_clock(c)?;
            }
            Effect::Ticks {
                t0_unix_ns,
                period,
                step,
            } => self.clock = Some(ticks(t0_unix_ns, period, step)),
            Effect::Say(line) => tracing::info!(ship = core.ship().id(), "{line}"),
        }
        Ok(())
    }

    /// Announce readiness, once every direct link of a mesh is up: a state published
    /// before the direct link to a neighbour is up is lost for it.
    async fn ready(&mut self, core: &Core) -> Result<()> {
        let (up, peers) = (self.net.direct_peers().await, self.peers);
        if up >= peers {
            tracing::debug!(ship = core.ship().id(), "mesh up: ready");
            self.net.publish_event(0, 0.0, EventMsg::Ready).await?;
        } else if self.mesh_logged.elapsed() > Duration::from_secs(5) {
            tracing::info!(
                ship = core.ship().id(),
                "waiting for the mesh: {up} of {peers} peers connected"
            );
            self.mesh_logged = Instant::now();
        }
        Ok(())
    }
}
