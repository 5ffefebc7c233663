//! `coordinator run`: one run over zenoh. Validate ([`setup`]), serve the map, launch or
//! await the agents, then drive the run's [`book`] (a sans-IO state machine) with what the
//! session hears and the passing of time, carrying out what it asks: control messages,
//! telemetry and event lines, messages to the user. Stop the fleet, reap, report.

pub mod book;
mod progress;
mod report;
pub mod setup;

use std::future::Future;
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use shared::control::graph::ShipId;
use shared::control::ship::ShipState;
use shared::protocol::telemetry;
use shared::protocol::wire::ControlMsg;
use shared::run::metrics::Summary;
use shoal_io::clock::unix_ns;
use tokio::sync::mpsc::UnboundedReceiver;

pub use report::End;

use crate::cli::RunArgs;
use crate::files::{self, Output};

use crate::launch::{self, Launched};
use crate::merge;
use crate::net::{self, Heard, Net};
use book::{Action, Book, Input, Now};
use progress::Progress;
use report::RunSummary;
use setup::Setup;
use shoal_view::table::{self, RunFigures};
use shoal_view::web::live::Live;

fn now() -> Now {
    Now {
        at: Instant::now(),
        unix_ns: unix_ns(),
    }
}

pub async fn run(args: RunArgs, shutdown: impl Future<Output = ()>) -> Result<End> {
    let started = Instant::now();
    // Everything that can be wrong with the input is checked before any process starts.
    let mut setup = Setup::from_args(&args)?;
    if setup.connect.is_empty() {
        net::check_listen(&setup.listen, net::Role::Run)?;
    }
    // Until an agent is launched, a failure removes what the run wrote in --out.
    let mut out = files::OutDir::create(&args.out)?;
    out.track("path.csv");
    files::write_path_csv(&args.out, &setup.s, &setup.world)?;
    // The page is served before any process starts, so that a taken port is an error
    // without a fleet to stop.
    let live = serve(&args, &setup).await?;
    setup.secure(&args, &mut out)?;
    let (net, mut rx) = open_net(&setup, &args).await?;
    // Opened before the launch: the summary's launch_to_start_s counts from here.
    let mut book = Book::new(setup.s.clone(), setup.world.clone(), setup.settings, now());
    let launched_at = std::time::SystemTime::now();
    let mut agents = match launch_agents(&setup, &args, &mut out).await {
        Ok(agents) => agents,
        Err(e) => {
            net.close().await;
            return Err(e);
        }
    };
    // Fused: a Ctrl-C during the run is not awaited again by a --keep-serving replay.
    let shutdown = futures_util::FutureExt::fuse(shutdown);
    tokio::pin!(shutdown);
    let s = &setup.s;
    let expected = ((setup.world.path.timed.duration() + 10.0) / s.dt).ceil() as u64;
    let mut sinks = Sinks {
        rec: Records::new(&args.out, s.kinetic(), s.map.georef()),
        live,
        progress: Progress::new(expected, s.max_steps, s.ships()),
    };
    let result = drive(
        &mut book,
        &net,
        &mut rx,
        &mut agents,
        &mut shutdown,
        &mut sinks,
    )
    .await;
    let exits = wind_down(net, &mut agents, &mut sinks, &result).await;
    let end = result?;
    if setup.launch.is_some() && book.started() {
        finals_from_records(&mut book, &args.out, launched_at);
    }
    let mut report = final_report(&book, &setup, &args.out, end, &exits)?;
    report.base.wall_time_s = started.elapsed().as_secs_f64();
    report.coordinator_peak_rss_kib = shoal_io::process::peak_rss_kib();
    files::write_json(args.out.join("summary.json"), &report)?;
    let written = if book.started() {
        shoal_view::data::write_links(&args.out.join("links.csv"), book.link_samples())?;
        let (mut written, data) = shoal_view::write(&args.out, s, &setup.world, !args.no_plots)?;
        written.extend(crate::geo::write_run(&args.out, s, &setup.world, &data)?);
        written
    } else {
        Vec::new()
    };
    tell_the_end(&setup, &report, &args.out, &written);
    if let Some(live) = sinks.live.take() {
        keep_serving(live, &args.out, book.started(), shutdown).await?;
    }
    Ok(end)
}

/// `--keep-serving`: the finished run at the live view's address, as a replay, until
/// Ctrl-C (none when the run never started, or Ctrl-C came already).
async fn keep_serving(
    live: Live,
    out: &Path,
    started: bool,
    shutdown: std::pin::Pin<&mut futures_util::future::Fuse<impl Future<Output = ()>>>,
) -> Result<()> {
    use futures_util::future::FusedFuture;
    if shutdown.is_terminated() || !started {
        live.stop().await;
        return Ok(());
    }
    let addr = live.addr();
    shoal_io::say!("coordinator: --keep-serving: http://{addr}/ goes on as a replay of this run");
    live.replay(out, shutdown)
        .await
        .with_context(|| format!("the run is complete in {}, but its replay", out.display()))
}

/// The live view, when `--serve` asks for one.
async fn serve(args: &RunArgs, setup: &Setup) -> Result<Option<Live>> {
    let Some(addr) = args.serve else {
        return Ok(None);
    };
    let live = Live::start(addr, &setup.s, &setup.world, args.keep_serving).await?;
    let kept = if args.keep_serving {
        " (kept after the run as its replay: --keep-serving)"
    } else {
        ""
    };
    shoal_io::say!("coordinator: live view at http://{}/{kept}", live.addr());
    Ok(Some(live))
}

/// The coordinator's zenoh session, opened as `setup` says, and told to the user.
async fn open_net(setup: &Setup, args: &RunArgs) -> Result<(Net, UnboundedReceiver<Heard>)> {
    if let Some(secrets) = &setup.secrets {
        shoal_io::say!(
            "coordinator: secure run: mutual TLS and access control, identities in {}",
            secrets.dir.display()
        );
    }
    let config = net::config(
        &setup.listen,
        &setup.connect,
        args.lease_ms,
        setup
            .secrets
            .as_ref()
            .map(|s| s.coordinator.config.as_path()),
    )?;
    let (s, run_id) = (&setup.s, &setup.run_id);
    let listen: &[String] = if setup.connect.is_empty() {
        &setup.listen
    } else {
        &[]
    };
    let opened = Net::open(
        config,
        listen,
        setup.keys.clone(),
        run_id.clone(),
        &setup.world,
        s.ships() as ShipId,
    )
    .await?;
    let clock = match setup.settings.clock {
        shared::protocol::wire::Clock::Lockstep => "lockstep",
        shared::protocol::wire::Clock::Realtime => "realtime",
    };
    let role = if setup.connect.is_empty() {
        "router on"
    } else {
        "client of"
    };
    let (n, endpoints) = (s.ships(), setup.endpoints.join(", "));
    shoal_io::say!(
        "coordinator: run {run_id:?}, {n} ships, {clock} clock, zenoh {role} {endpoints}"
    );
    Ok(opened)
}

/// Whatever happened: tell the live view how the run ended, stop the fleet, reap what we
/// launched and close the session; returns how each agent exited.
async fn wind_down(
    net: Net,
    agents: &mut [Launched],
    sinks: &mut Sinks,
    result: &Result<End>,
) -> Vec<(ShipId, Option<std::process::ExitStatus>)> {
    if let Some(live) = sinks.live.take() {
        let how = match result {
            Ok(end) => end.name(),
            Err(_) => "failed",
        };
        let completed = matches!(result, Ok(end) if *end != End::Interrupted);
        sinks.live = live.end(how, completed).await;
    }
    let _ = net.control(ControlMsg::Stop { at_step: u64::MAX }).await;
    let exits = reap(agents, result.is_ok()).await;
    net.close().await;
    exits
}

/// The run's summary: the book's report, with the figures of the merged telemetry when
/// the ships handed rows over, and how each launched agent exited.
fn final_report(
    book: &Book,
    setup: &Setup,
    out: &Path,
    end: End,
    exits: &[(ShipId, Option<std::process::ExitStatus>)],
) -> Result<RunSummary> {
    let mut report = book.report(end, setup.launch.is_some());
    if book.started() {
        if let Some(merged) = complete_the_records(book, setup, out)? {
            let network = std::mem::take(&mut report.base.links);
            let ships = std::mem::take(&mut report.base.ships);
            report.base = Summary {
                links: network,
                ships: merged_ships(merged.ships, &ships),
                ..merged
            };
        }
    }
    report.run = setup.run_id.clone();
    for a in &mut report.agents {
        if let Some((_, st)) = exits.iter().find(|(ship, _)| *ship == a.ship) {
            a.exit = st.map(|s| s.to_string()).unwrap_or_else(|| "killed".into());
        }
    }
    Ok(report)
}

/// Launched ships whose final handover was lost (a transport closed as the run ended)
/// wrote their counters into their own records on this host: take them from there, if
/// this run wrote them (a reused `--out` may hold an earlier run's).
fn finals_from_records(book: &mut Book, out: &Path, launched_at: std::time::SystemTime) {
    for ship in book.without_final_counters() {
        let dir = out.join("ships").join(format!("ship-{ship}"));
        let fresh = std::fs::metadata(dir.join("ship.json"))
            .and_then(|m| m.modified())
            .is_ok_and(|t| t >= launched_at);
        if !fresh {
            shoal_io::say!(
                "coordinator: ship {ship} reported no final counters, and {} has none of this run",
                dir.display()
            );
            continue;
        }
        match merge::final_of_record(&dir) {
            Ok(Some((counters, links))) => {
                shoal_io::say!(
                    "coordinator: ship {ship}'s final handover did not arrive; its counters are from {}",
                    dir.display()
                );
                book.final_from_record(ship, counters, links);
            }
            Ok(None) => shoal_io::say!(
                "coordinator: ship {ship} reported no final counters (its record {} is unfinished)",
                dir.display()
            ),
            Err(e) => shoal_io::say!("coordinator: ship {ship} reported no final counters: {e:#}"),
        }
    }
}

/// Reap the launched agents (3 s grace), saying which had to be killed or failed.
async fn reap(
    agents: &mut [Launched],
    ran: bool,
) -> Vec<(ShipId, Option<std::process::ExitStatus>)> {
    let exits = launch::reap(agents, Duration::from_secs(3)).await;
    for (ship, status) in &exits {
        match status {
            None => shoal_io::say!(
                "coordinator: agent of ship {ship} did not exit within 3 s and was killed"
            ),
            Some(st) if !st.success() && ran => {
                shoal_io::say!("coordinator: agent of ship {ship} exited with {st}")
            }
            _ => {}
        }
    }
    exits
}

/// Launch one agent per ship (unless `--no-launch`); on a failed launch, reap those
/// already started. From the first agent launched (or the wait for ships started by
/// hand) on, `out` keeps what the run wrote.
async fn launch_agents(
    setup: &Setup,
    args: &RunArgs,
    out: &mut files::OutDir,
) -> Result<Vec<Launched>> {
    let mut agents = Vec::new();
    let Some(plan) = &setup.launch else {
        out.keep();
        shoal_io::say!(
            "coordinator: waiting for {} ships started by hand, one per line:",
            setup.s.ships()
        );
        for id in 1..=setup.s.ships() as ShipId {
            let mut line = format!(
                "  agent --scenario {} --ship {id} --run {}",
                args.scenario.display(),
                setup.run_id
            );
            if args.prefix != shared::protocol::keys::DEFAULT_PREFIX {
                line.push_str(&format!(" --prefix {}", args.prefix));
            }
            if let Some(seed) = args.faults.seed {
                line.push_str(&format!(" --seed {seed}"));
            }
            if let Some(drop) = args.faults.drop {
                line.push_str(&format!(" --drop {drop}"));
            }
            for set in &args.faults.set {
                line.push_str(&format!(" --set {}", files::shell(&set.to_string())));
            }
            for a in setup.endpoint_args(id) {
                line.push(' ');
                line.push_str(&a);
            }
            shoal_io::say!("{line}");
        }
        return Ok(agents);
    };
    for id in 1..=setup.s.ships() as ShipId {
        let log = out.track(format!("agent-{id}.log"));
        match launch::spawn(&plan.bin, &setup.agent_args(args, id), id, log) {
            Ok(agent) => {
                out.keep();
                agents.push(agent);
            }
            Err(e) => {
                launch::reap(&mut agents, Duration::ZERO).await;
                return Err(e);
            }
        }
    }
    Ok(agents)
}

/// Where the run's records go as the book produces them; the files are created when the
/// run starts.
struct Records {
    out: std::path::PathBuf,
    files: Option<(Output, Output)>,
    /// The rows since the last flush.
    rows: telemetry::Writer,
    last_flush: Instant,
}

impl Records {
    fn new(out: &Path, kinetic: bool, georef: Option<shared::geometry::chart::Georef>) -> Self {
        Self {
            out: out.to_path_buf(),
            files: None,
            rows: telemetry::Writer::with_capacity(kinetic, 1 << 16).with_georef(georef),
            last_flush: Instant::now(),
        }
    }

    fn open(&mut self) -> Result<()> {
        let mut csv = Output::create(self.out.join("telemetry.csv"))?;
        csv.write(self.rows.header_line())?;
        self.files = Some((csv, Output::create(self.out.join("events.jsonl"))?));
        Ok(())
    }

    fn event(&mut self, line: &str) -> Result<()> {
        if let Some((_, events)) = &mut self.files {
            events.write(line)?;
            events.write("\n")?;
        }
        Ok(())
    }

    /// Write what is buffered (every second while running, and at the end).
    fn flush(&mut self) -> Result<()> {
        if let Some((csv, events)) = &mut self.files {
            csv.write(self.rows.text())?;
            csv.flush()?;
            events.flush()?;
        }
        self.rows.clear();
        self.last_flush = Instant::now();
        Ok(())
    }
}

/// Where what the book produces goes: the run's files, the live view, the terminal.
struct Sinks {
    rec: Records,
    live: Option<Live>,
    progress: Progress,
}

/// Carry out what the book asks for.
async fn act(book: &mut Book, net: &Net, sinks: &mut Sinks) -> Result<()> {
    let Sinks {
        rec,
        live,
        progress,
    } = sinks;
    while let Some(action) = book.poll() {
        match action {
            Action::Publish(msg) => net.control(msg).await?,
            Action::Started => rec.open()?,
            Action::Sea { step, t, pictures } => net.sea(step, t, &pictures, book.clock()).await?,
            Action::Record(states) => {
                rec.rows.rows(states.iter());
                if let Some(live) = live {
                    live.record(&states);
                }
            }
            Action::Event(r) => {
                rec.event(&r.to_json())?;
                if let Some(live) = live {
                    live.event(&r);
                }
            }
            Action::Links { ship, sample } => {
                progress.links(ship, &sample);
                if let Some(live) = live {
                    live.sample(ship, &sample);
                }
            }
            Action::Fetch { ship, query } => net.fetch(ship, query),
            Action::Say(line) => progress.say(&line),
            Action::Warn(line) => tracing::warn!("{line}"),
        }
    }
    Ok(())
}

/// What the network heard as the book's input (`None`: nothing for the book).
fn input(heard: Heard) -> Option<Input> {
    Some(match heard {
        Heard::State(s) => Input::State(s),
        Heard::Event { ship, step, t, msg } => Input::Event { ship, step, t, msg },
        Heard::Alive { ship, up } => Input::Alive { ship, up },
        Heard::Control(ControlMsg::Fault(cmd)) => Input::Fault(cmd),
        Heard::Control(ControlMsg::Stop { .. }) => Input::Stop,
        Heard::Control(_) | Heard::Status { .. } => return None,
        Heard::Refused { key, error } => Input::Refused { key, error },
        Heard::Record {
            ship,
            query,
            msg,
            bytes,
        } => Input::Record {
            ship,
            query,
            msg,
            bytes,
        },
        Heard::RecordFailed { ship, query } => Input::RecordFailed { ship, query },
    })
}

/// Feed the book until the run is over.
async fn drive(
    book: &mut Book,
    net: &Net,
    rx: &mut UnboundedReceiver<Heard>,
    agents: &mut [Launched],
    shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
    sinks: &mut Sinks,
) -> Result<End> {
    // Frames for a live view go out at most 20 times per second.
    let mut frame_tick =
        tokio::time::interval(Duration::from_secs_f64(1.0 / shoal_view::web::MAX_HZ));
    frame_tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut tick = tokio::time::interval(Duration::from_millis(100));
    let mut interrupted = false;
    let dt = book.dt();
    while book.outcome().is_none() {
        let deadline = book.poll_timeout().map(tokio::time::Instant::from_std);
        tokio::select! {
            heard = rx.recv() => match heard.ok_or_else(|| anyhow!("zenoh session ended"))? {
                Heard::Status { ship, reply } => {
                    let _ = reply.send(book.status(ship));
                }
                heard => if let Some(input) = input(heard) {
                    book.handle(input, now());
                },
            },
            _ = tick.tick() => {
                exited(book, agents)?;
                book.handle_timeout(now());
                if sinks.rec.last_flush.elapsed() > Duration::from_secs(1) {
                    sinks.rec.flush()?;
                }
                if book.started() {
                    let (step, alive) = book.progress();
                    sinks.progress.update(step, step as f64 * dt, alive);
                }
            }
            _ = async { tokio::time::sleep_until(deadline.unwrap_or_else(tokio::time::Instant::now)).await }, if deadline.is_some() => book.handle_timeout(now()),
            _ = shutdown.as_mut(), if !interrupted => {
                interrupted = true;
                book.handle(Input::Interrupt, now());
            }
            _ = frame_tick.tick(), if sinks.live.is_some() => {
                if let Some(live) = &mut sinks.live {
                    live.publish();
                }
            }
        }
        act(book, net, sinks).await?;
    }
    sinks.progress.finish();
    sinks.rec.flush()?;
    match book.outcome() {
        Some(Ok(end)) => Ok(*end),
        Some(Err(why)) => Err(anyhow!("{why}")),
        None => unreachable!("the loop ends with an outcome"),
    }
}

/// Agent processes that exited: before the start that is an error naming the agent's log;
/// during the run the ship is dead and the run goes on.
fn exited(book: &mut Book, agents: &mut [Launched]) -> Result<()> {
    for a in agents.iter_mut() {
        if let Ok(Some(status)) = a.child.try_wait() {
            if !book.started() {
                return Err(anyhow!(
                    "the agent of ship {} exited with {status} before the run started; last lines of {}:\n{}",
                    a.ship,
                    a.log.display(),
                    launch::log_tail(&a.log, 15)
                ));
            }
            book.handle(
                Input::Exited {
                    ship: a.ship,
                    status: status.to_string(),
                },
                now(),
            );
        }
    }
    Ok(())
}

/// The records as the ships computed them: `events.jsonl` rewritten in step order with
/// each ship's own list, and when rows were taken over from the ships, `telemetry.csv`
/// merged with them and its metrics recomputed (returned).
fn complete_the_records(book: &Book, setup: &Setup, out: &Path) -> Result<Option<Summary>> {
    let mut events = String::new();
    for r in book.events() {
        events.push_str(&r.to_json());
        events.push('\n');
    }
    let path = out.join("events.jsonl");
    std::fs::write(&path, events).with_context(|| format!("cannot write {}", path.display()))?;
    let backfill: Vec<ShipState> = book.backfill().copied().collect();
    if backfill.is_empty() {
        return Ok(None);
    }
    let path = out.join("telemetry.csv");
    let live = shoal_view::data::read_rows(&path)?;
    let handed: shoal_view::data::Rows = Box::new(backfill.into_iter().map(Ok));
    let rows = merge::merge_sorted(vec![live, handed]);
    let (summary, _, _) = merge::write_telemetry(path, rows, &setup.s, &setup.world, false)?;
    Ok(Some(summary))
}

/// Per-ship figures of the merged telemetry, with the time degraded and the safety
/// filter's figures the ships reported.
fn merged_ships(
    merged: Vec<shared::run::metrics::ShipSummary>,
    reported: &[shared::run::metrics::ShipSummary],
) -> Vec<shared::run::metrics::ShipSummary> {
    (merged.into_iter())
        .map(|m| match reported.iter().find(|r| r.ship == m.ship) {
            Some(r) => shared::run::metrics::ShipSummary {
                degraded_s: r.degraded_s,
                safety_s: r.safety_s,
                safety_max_correction_m_s: r.safety_max_correction_m_s,
                ..m
            },
            None => m,
        })
        .collect()
}

/// The last lines: what happened to the leader, and the outcome.
fn tell_the_end(setup: &Setup, report: &RunSummary, out: &Path, written: &[std::path::PathBuf]) {
    let (s, end) = (&setup.s, report.end);
    if let Some(d) = report.dead_ships.iter().find(|d| d.ship == s.leader_id()) {
        let how = if end == End::SafeStop {
            "every follower reached a safe stop".to_string()
        } else {
            format!("the run ended by {end:?}")
        };
        shoal_io::say!(
            "coordinator: the leader (ship {}) died at step {}; {how}",
            d.ship,
            d.step
        );
    }
    let figures = RunFigures {
        end: end.name().to_string(),
        sent: report.messages_sent,
        lost: report
            .messages_sent
            .saturating_sub(report.messages_received),
        late_rows: report.late_rows,
    };
    for line in table::summary(&s.name, &report.base, Some(&figures), out, written).lines() {
        shoal_io::logging::say(line);
    }
}
