//! The agent's life, as a thin driver around its [`Core`]: load its parameters, join the
//! fleet (saying what it waits for while it waits), set the ship up, then turn what the
//! session hears into the core's inputs, let its time pass and carry its decisions out
//! (publish, record) until the run ends, and leave its record behind.

use std::future::Future;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use shared::control::graph::ShipId;
use shared::geometry::map::GridMap;
use shared::planning::planner::PlannedPath;
use shared::protocol::keys::Keys;
use shared::protocol::wire::EventMsg;
use shared::run::scenario::Scenario;
use shared::run::world::World;
use shoal_io::clock::unix_ns;
use shoal_io::process::peak_rss_kib;
use tokio::sync::mpsc::UnboundedReceiver;

use crate::cli::Args;
use crate::core::{Core, Effect, Input, Measured, Now, Outcome, Plan, Reminder};
use crate::logbook::{Logbook, Meta};
use crate::lookahead::Lookahead;
use crate::net::{self, Heard, Net};

/// The scenario as this ship runs it, parsed with the command line's overrides, and its
/// text (kept in the ship's record).
fn load(args: &Args) -> Result<(Scenario, String)> {
    let text = std::fs::read_to_string(&args.scenario)
        .with_context(|| format!("cannot read scenario file {}", args.scenario.display()))?;
    let text = shared::run::scenario::overrides::apply(&text, &args.set)
        .with_context(|| format!("invalid scenario {}", args.scenario.display()))?;
    let mut scenario = Scenario::parse(&text).with_context(|| {
        let sets: Vec<String> = args.set.iter().map(|s| format!(" --set {s}")).collect();
        format!(
            "invalid scenario {}{}",
            args.scenario.display(),
            sets.concat()
        )
    })?;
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
    let graph = &s.formation.graph;
    let mut neighbours: Vec<ShipId> = (graph.in_links(args.ship).iter().map(|(j, _)| *j))
        .chain(graph.out_links(args.ship))
        .collect();
    neighbours.sort_unstable();
    neighbours.dedup();
    Plan {
        dt: s.dt,
        max_steps: s.max_steps,
        patience: Duration::from_secs_f64(s.comms.lockstep_timeout),
        orphan_timeout: Duration::from_secs_f64(args.orphan_timeout_s),
        orphan_end: world.orphan_end(s),
        peers: args.peers,
        neighbours,
    }
}

/// The time now, as the core takes it.
fn now() -> Now {
    Now {
        at: Instant::now(),
        unix_ns: unix_ns(),
    }
}

/// How often a waiting driver looks whether to say again what it waits for.
const LOOK_EVERY: Duration = Duration::from_millis(250);

/// Ask the coordinator for the map until it answers, saying now and then that it waits.
async fn fetch_map(net: &Net, ship: ShipId, at: &str) -> Result<(GridMap, PlannedPath)> {
    let mut waiting = Reminder::new(Instant::now());
    loop {
        if let Some(found) = net.map().await? {
            return Ok(found);
        }
        if waiting.due(Instant::now()) {
            tracing::info!(
                ship,
                "waiting for the coordinator's map on {} (the coordinator at {at})",
                net.map_key()
            );
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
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

    let at = net::coordinator_at(&args);
    // zenoh::open may block its task while it retries the connection, so it runs in a
    // task of its own and this one stays free to notice a signal and to say it waits.
    let mut opening = tokio::spawn(Net::open(config, keys, run_id.clone(), id, in_neighbours));
    let mut waiting = Reminder::new(Instant::now());
    let mut look = tokio::time::interval(LOOK_EVERY);
    let (mut net, mut rx) = loop {
        tokio::select! {
            r = &mut opening => break r.context("the zenoh session task failed")??,
            _ = &mut shutdown => return Ok(Outcome::Interrupted),
            _ = &mut wait => bail!("no coordinator reachable within {} s", args.wait_s),
            _ = look.tick() => if waiting.due(Instant::now()) {
                tracing::info!(ship = id, "waiting for the coordinator at {at}: no zenoh router answers there yet");
            },
        }
    };
    tracing::info!(ship = id, run = %run_id, "joined; fetching the map");
    let result = async {
        let (map, path) = tokio::select! {
            m = fetch_map(&net, id, &at) => m?,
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
        let mut core = Core::new(world.ship(&scenario, id), plan(&scenario, &world, &args), now());
        if args.rejoin {
            let status = tokio::select! {
                s = net.fetch_status() => s?,
                _ = &mut shutdown => return Ok(Outcome::Interrupted),
            };
            core.rejoin(&status, now()).map_err(anyhow::Error::msg)?;
        }
        let hands = Hands { net: &mut net, book: &mut book, ahead: &ahead };
        let outcome = drive(&mut core, hands, &mut rx, &mut shutdown).await;
        finish(book, &core, &outcome)?;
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
    let book = Logbook::create(
        &dir,
        meta,
        text,
        &world.map,
        args.rejoin,
        kinetic,
        scenario.map.georef(),
    )?;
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
fn finish(book: Logbook, core: &Core, outcome: &Result<Outcome>) -> Result<()> {
    let ended = match outcome {
        Ok(o) => format!("{o:?}"),
        Err(e) => format!("error: {e:#}"),
    };
    book.finish(&ended, core.counters_with(measured()))
}

/// What the driver measures of the process: its peak RSS so far.
fn measured() -> Measured {
    Measured {
        peak_rss_kib: peak_rss_kib(),
    }
}

/// Feed the core until it is done, and carry out what it asks. Its realtime steps are
/// among its timeouts: a late one is due at once, so a frozen process catches its clock up
/// by itself, one step per turn of this loop.
///
/// One timer serves every deadline, reset only when the deadline moves, as the tokio
/// interval of the realtime steps was before: the loop turns for every state heard, and
/// with a timer made anew at every turn the steps of a loaded 5-ship mesh came much later
/// (the partition test of `real_networks.rs` failed in 4 of 5 runs, p99 lateness up to
/// 440 ms).
async fn drive(
    core: &mut Core,
    mut hands: Hands<'_>,
    rx: &mut UnboundedReceiver<Heard>,
    shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
) -> Result<Outcome> {
    let timer = tokio::time::sleep(Duration::ZERO);
    tokio::pin!(timer);
    let mut set_for = None;
    loop {
        let deadline = core.poll_timeout();
        if deadline != set_for {
            if let Some(at) = deadline {
                timer.as_mut().reset(tokio::time::Instant::from_std(at));
            }
            set_for = deadline;
        }
        tokio::select! {
            heard = rx.recv() => {
                let Some(heard) = heard else { bail!("zenoh session ended") };
                take_all(core, rx, heard);
            }
            _ = &mut timer, if set_for.is_some() => core.handle_timeout(now()),
            _ = shutdown.as_mut() => core.handle(Input::Interrupt, now()),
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

/// Hand the core `heard` and whatever else is already queued (each input advances it).
fn take_all(core: &mut Core, rx: &mut UnboundedReceiver<Heard>, heard: Heard) {
    let mut next = Some(heard);
    while let Some(heard) = next.take().or_else(|| rx.try_recv().ok()) {
        let input = match heard {
            Heard::State(s) => Input::State(s),
            Heard::Control(c) => Input::Control(c),
            Heard::Alive(j, up) => Input::Alive(j, up),
            Heard::Coordinator(up) => Input::Coordinator(up),
            Heard::Refused(e) => Input::Refused(e),
            Heard::Sea { tile, sea } => Input::Sea { tile, sea },
            Heard::Record { query, reply } => {
                let _ = reply.send(core.answer(query, measured(), now()));
                continue;
            }
        };
        core.handle(input, now());
    }
}

/// What carries out the core's effects: the session, the ship's record, and the fields
/// computed ahead of the ship.
struct Hands<'a> {
    net: &'a mut Net,
    book: &'a mut Logbook,
    /// The fields computed ahead of the ship, told where it is.
    ahead: &'a Lookahead,
}

impl Hands<'_> {
    /// Carry out one of the core's effects.
    async fn carry_out(&mut self, core: &mut Core, effect: Effect) -> Result<()> {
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
            Effect::Ready => net.publish_event(0, 0.0, EventMsg::Ready).await?,
            Effect::CountPeers => core.handle(Input::Peers(net.direct_peers().await), now()),
            Effect::Clock(c) => {
                net.set_clock(c).await?;
                book.set_clock(c)?;
            }
            Effect::WatchSea(tiles) => net.watch_sea(tiles).await?,
            Effect::Say(line) => tracing::info!(ship = core.ship().id(), "{line}"),
        }
        Ok(())
    }
}
