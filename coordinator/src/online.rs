//! `coordinator run`: one run over zenoh. Serve the map, launch or await the agents, start
//! the clock, record every ship's states into telemetry, stop the fleet, report.

use std::future::Future;
use std::io::IsTerminal;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context, Result};
use serde::Serialize;
use shared::assemble::{Assembler, Pushed};
use shared::events::{Kind, Record};
use shared::keys::Keys;
use shared::metrics::{Monitor, ShipNetwork, Summary};
use shared::sim::World;
use shared::telemetry;
use shared::wire::{Clock, ControlMsg, EventMsg, ShipCounters, WINDOW};
use tokio::sync::mpsc::UnboundedReceiver;

use crate::cli::{AgentMode, ClockArg, RunArgs};
use crate::files::{self, Output};
use crate::launch::{self, Launched};
use crate::net::{self, Heard, Net, StatusBoard};

/// The coordinator publishes its recorded frontier every this many steps.
const FRONTIER_EVERY: u64 = 32;

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum End {
    /// Leader arrived and followers settled.
    Settled,
    MaxSteps,
    /// Every ship stopped on a stop command from someone else (e.g. examples/watch.py).
    StoppedExternally,
    /// Every follower left is in a safe stop: it lost its path to the leader (the leader
    /// died or was cut off) for longer than `hold_time`.
    SafeStop,
    /// No ship is left to record: every one died or fell silent.
    FleetLost,
    Interrupted,
}

/// Per-agent figures in `summary.json`.
#[derive(Debug, Serialize)]
struct AgentReport {
    ship: u32,
    #[serde(flatten)]
    counters: Option<ShipCounters>,
    exit: String,
}

#[derive(Debug, Serialize)]
struct RunSummary {
    #[serde(flatten)]
    base: Summary,
    run: String,
    clock: &'static str,
    time_warp: f64,
    end: End,
    /// Wall time from the start command to the last recorded step, in seconds.
    run_phase_s: f64,
    /// Recorded fleet steps (steps + 1) per second of `run_phase_s`.
    fleet_steps_per_s: f64,
    /// State messages published by all ships (their own counts).
    messages_sent: u64,
    /// State messages received by the coordinator (those after the final step are not
    /// written to the telemetry). Equal to `messages_sent` when nothing was lost.
    messages_received: u64,
    /// Malformed messages seen by the coordinator and the agents.
    decode_errors: u64,
    /// Well-formed messages of another run, or whose sender did not match the key.
    foreign_messages: u64,
    /// Ships that died (liveliness lost or process exited) during the run, with the step.
    dead_ships: Vec<(u32, u64)>,
    /// Lines written to events.jsonl.
    events: u64,
    agents: Vec<AgentReport>,
}

#[derive(Debug, Default)]
struct Counts {
    received: u64,
    decode_errors: u64,
    foreign: u64,
}

impl Counts {
    fn refused(&mut self, key: &str, error: &shared::wire::WireError) {
        if error.is_foreign() {
            self.foreign += 1;
        } else {
            self.decode_errors += 1;
        }
        if self.decode_errors + self.foreign <= 10 {
            tracing::warn!("refused a message on {key}: {error}");
        }
    }
}

/// Endpoints for agents to connect to: the routers joined, or our own listen endpoints
/// with wildcard addresses replaced by loopback.
fn agent_endpoints(args: &RunArgs) -> Vec<String> {
    if !args.connect.is_empty() {
        return args.connect.clone();
    }
    args.listen
        .iter()
        .map(|e| {
            e.replace("0.0.0.0", "127.0.0.1")
                .replace("[::]", "127.0.0.1")
        })
        .collect()
}

fn unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

pub async fn run(args: RunArgs, shutdown: impl Future<Output = ()>) -> Result<End> {
    let started = Instant::now();
    // Everything that can be wrong with the input is checked before any process starts.
    let mut loaded = files::load(&args.scenario)?;
    args.faults.apply(&mut loaded.scenario)?;
    let s = loaded.scenario;
    let world = World::prepare(&s, loaded.map)
        .with_context(|| format!("scenario {}", args.scenario.display()))?;
    if !(args.time_warp.is_finite() && args.time_warp > 0.0 && s.dt / args.time_warp >= 1e-6) {
        bail!(
            "--time-warp must be positive and keep a tick period dt / warp of at least 1 us, got {}",
            args.time_warp
        );
    }
    if let Some(t) = args.ready_timeout {
        if !(t.is_finite() && t > 0.0 && t <= 1e6) {
            bail!("--ready-timeout must be a positive number of seconds, got {t}");
        }
    }
    let run_id = args.run.clone().unwrap_or_else(|| s.name.clone());
    let keys = Keys::new(&args.prefix, &run_id)
        .context("--run / --prefix (the run id defaults to the scenario name)")?;
    let agent_bin = if args.no_launch {
        None
    } else {
        Some(launch::agent_binary(args.agent_bin.as_deref())?)
    };
    for e in args.listen.iter().chain(&args.connect) {
        if e.ends_with(":0") && agent_bin.is_some() {
            bail!("endpoint {e}: launched agents need an explicit port");
        }
    }
    files::out_dir(&args.out)?;
    crate::offline::write_path_csv(&args.out, &s, &world)?;
    let scenario_path = std::fs::canonicalize(&args.scenario)
        .with_context(|| format!("cannot resolve {}", args.scenario.display()))?;

    let endpoints = agent_endpoints(&args);
    let peer_base = match args.agent_mode {
        AgentMode::Client => None,
        AgentMode::Peer => {
            let router_port = endpoints
                .first()
                .and_then(|e| e.rsplit(':').next())
                .and_then(|p| p.parse::<u16>().ok());
            match args
                .peer_base_port
                .or(router_port.map(|p| p.saturating_add(1)))
            {
                Some(p) if (p as usize) + s.ships() <= u16::MAX as usize => Some(p),
                _ => bail!(
                    "--agent-mode peer needs --peer-base-port (or a router port to count from)"
                ),
            }
        }
    };
    let config = net::config(&args.listen, &args.connect, args.lease_ms)?;
    let board = Arc::new(Mutex::new(StatusBoard {
        last: vec![None; s.ships()],
        ..Default::default()
    }));
    let (net, mut rx) = Net::open(
        config,
        keys,
        run_id.clone(),
        &world.map,
        board.clone(),
        s.ships() as u32,
    )
    .await?;
    eprintln!(
        "coordinator: run {run_id:?}, {} ships, {} clock, zenoh {} {}",
        s.ships(),
        match args.clock {
            ClockArg::Lockstep => "lockstep",
            ClockArg::Realtime => "realtime",
        },
        if args.connect.is_empty() {
            "router on"
        } else {
            "client of"
        },
        endpoints.join(", ")
    );

    let mut agents = Vec::new();
    if let Some(bin) = &agent_bin {
        for id in 1..=s.ships() as u32 {
            let mut a = vec![
                "--scenario".to_string(),
                scenario_path.display().to_string(),
                "--ship".into(),
                id.to_string(),
                "--run".into(),
                run_id.clone(),
                "--prefix".into(),
                args.prefix.clone(),
                "--lease-ms".into(),
                args.lease_ms.to_string(),
                // The agents inject faults themselves: they need the same plan.
                "--seed".into(),
                s.seed.to_string(),
            ];
            if let Some(drop) = args.faults.drop {
                a.extend(["--drop".into(), drop.to_string()]);
            }
            for e in &endpoints {
                a.push("--connect".into());
                a.push(e.clone());
            }
            if let Some(base) = peer_base {
                a.extend(["--mode".into(), "peer".into(), "--listen".into()]);
                a.push(format!("tcp/127.0.0.1:{}", base + id as u16 - 1));
                // A clique: each agent dials those with lower ids; links are two-way.
                for other in 1..id {
                    a.push("--connect".into());
                    a.push(format!("tcp/127.0.0.1:{}", base + other as u16 - 1));
                }
            }
            match launch::spawn(bin, &a, id, args.out.join(format!("agent-{id}.log"))) {
                Ok(agent) => agents.push(agent),
                Err(e) => {
                    // Leave nothing behind: the agents already started, and the session.
                    launch::reap(&mut agents, Duration::ZERO).await;
                    net.close().await;
                    return Err(e);
                }
            }
        }
    } else {
        eprintln!(
            "coordinator: waiting for {} ships started by hand, e.g.\n  agent --scenario {} --ship 1 --run {run_id} --connect {}",
            s.ships(),
            args.scenario.display(),
            endpoints.first().map(String::as_str).unwrap_or("tcp/127.0.0.1:7447")
        );
    }

    tokio::pin!(shutdown);
    let mut session = Session {
        args: &args,
        s: &s,
        world: &world,
        run_id: &run_id,
        net: &net,
        agents: &mut agents,
        counts: Counts::default(),
        finished: vec![None; s.ships()],
        alive: vec![false; s.ships()],
        board,
        events: None,
        event_lines: 0,
        dead: Vec::new(),
        deaths: Vec::new(),
        next_step: 0,
        started: false,
        pending_events: Vec::new(),
    };
    let result = session.drive(&mut rx, &mut shutdown, started).await;
    // Whatever happened, stop the fleet and reap what we launched.
    let _ = net.control(ControlMsg::Stop { at_step: u64::MAX }).await;
    let exits = launch::reap(&mut agents, Duration::from_secs(3)).await;
    for (ship, status) in &exits {
        match status {
            None => eprintln!(
                "coordinator: agent of ship {ship} did not exit within 3 s and was killed"
            ),
            Some(st) if !st.success() && result.is_ok() => {
                eprintln!("coordinator: agent of ship {ship} exited with {st}")
            }
            _ => {}
        }
    }
    net.close().await;
    let (end, mut report) = result?;
    for a in &mut report.agents {
        if let Some((_, st)) = exits.iter().find(|(ship, _)| *ship == a.ship) {
            a.exit = st.map(|s| s.to_string()).unwrap_or_else(|| "killed".into());
        }
    }
    report.base.wall_time_s = started.elapsed().as_secs_f64();
    files::write_json(args.out.join("summary.json"), &report)?;
    if let Some((_, step)) = report
        .dead_ships
        .iter()
        .find(|(id, _)| *id == s.leader_id())
    {
        eprintln!(
            "coordinator: the leader (ship {}) died at step {step}; {}",
            s.leader_id(),
            if end == End::SafeStop {
                "every follower reached a safe stop".to_string()
            } else {
                format!("the run ended by {end:?}")
            }
        );
    }
    let b = &report.base;
    eprintln!(
        "{}: {:?} after {} steps, {:.1} s simulated in {:.1} s; reached goal: {}; obstacle collisions: {}; ship collisions: {}; final formation error {:.3} m; {} state messages sent, {} received, {} decode errors, {} foreign -> {}",
        s.name,
        end,
        b.steps,
        b.sim_time_s,
        b.wall_time_s,
        b.reached_goal,
        b.obstacle_collisions,
        b.ship_collisions,
        b.final_formation_error_m,
        report.messages_sent,
        report.messages_received,
        report.decode_errors,
        report.foreign_messages,
        args.out.display()
    );
    Ok(end)
}

struct Session<'a> {
    args: &'a RunArgs,
    s: &'a shared::scenario::Scenario,
    world: &'a World,
    run_id: &'a str,
    net: &'a Net,
    agents: &'a mut Vec<Launched>,
    counts: Counts,
    finished: Vec<Option<ShipCounters>>,
    alive: Vec<bool>,
    board: Arc<Mutex<StatusBoard>>,
    /// events.jsonl, once the run has started.
    events: Option<Output>,
    event_lines: u64,
    /// Ships dead now (a rejoined ship leaves this list) ...
    dead: Vec<(u32, u64)>,
    /// ... and every death of the run, with its step (for the summary).
    deaths: Vec<(u32, u64)>,
    /// The step being assembled (for event stamps).
    next_step: u64,
    started: bool,
    /// Ship events for steps not recorded yet: ships run ahead of the recording, and
    /// events past the last recorded step are not part of the run.
    pending_events: Vec<Record>,
}

impl Session<'_> {
    /// Write the held ship events up to step `upto` (all of them with `None`... never:
    /// events past the last recorded step are dropped by the caller).
    fn flush_events(&mut self, upto: u64) -> Result<()> {
        let (now, later): (Vec<Record>, Vec<Record>) = std::mem::take(&mut self.pending_events)
            .into_iter()
            .partition(|r| r.step <= upto);
        self.pending_events = later;
        for r in now {
            self.event(r)?;
        }
        Ok(())
    }

    fn event(&mut self, r: Record) -> Result<()> {
        if let Some(out) = &mut self.events {
            out.write(&r.to_json())?;
            out.write("\n")?;
            self.event_lines += 1;
        }
        Ok(())
    }

    fn coordinator_event(&mut self, ship: Option<u32>, kind: Kind) -> Result<()> {
        let step = self.next_step;
        self.event(Record {
            step,
            t: step as f64 * self.s.dt,
            ship,
            kind,
        })
    }

    /// Agent processes that exited before finishing: before the start that is an error;
    /// during the run the ship is dead (returned) and the run goes on.
    fn exited_children(&mut self, started: bool) -> Result<Vec<u32>> {
        let mut gone = Vec::new();
        for a in self.agents.iter_mut() {
            if let Ok(Some(status)) = a.child.try_wait() {
                if self.finished[a.ship as usize - 1].is_none()
                    && !self.dead.iter().any(|(d, _)| *d == a.ship)
                {
                    if !started {
                        bail!(
                            "the agent of ship {} exited with {status} before the run started; last lines of {}:\n{}",
                            a.ship,
                            a.log.display(),
                            launch::log_tail(&a.log, 15)
                        );
                    }
                    gone.push(a.ship);
                }
            }
        }
        Ok(gone)
    }

    /// Ship `id` died during the run: record it, stop waiting for it.
    fn ship_died(&mut self, id: u32, assembler: &mut Assembler) -> Result<()> {
        if self.dead.iter().any(|(d, _)| *d == id) || self.finished[id as usize - 1].is_some() {
            return Ok(());
        }
        let step = assembler.next_step();
        self.dead.push((id, step));
        self.deaths.push((id, step));
        assembler.release_ship(id);
        let role = if id == self.s.leader_id() {
            "the leader"
        } else {
            "follower"
        };
        eprintln!(
            "coordinator: ship {id} ({role}) died at step {step}; the run goes on without it"
        );
        self.coordinator_event(Some(id), Kind::Dead)
    }

    /// Handle what every phase handles alike; returns the message if it needs more.
    fn common(&mut self, heard: Heard) -> Result<Option<Heard>> {
        match heard {
            Heard::Alive(id, up) => {
                if let Some(a) = self.alive.get_mut(id as usize - 1) {
                    *a = up;
                    tracing::info!(ship = id, up, "liveliness");
                }
                Ok(Some(Heard::Alive(id, up)))
            }
            Heard::Refused { key, error } => {
                self.counts.refused(&key, &error);
                Ok(None)
            }
            Heard::Event(id, _, _, EventMsg::Failed { message }) => {
                if !self.started {
                    bail!("ship {id} failed: {message}");
                }
                // During the run a failing ship is a lost ship, not the end of the run.
                eprintln!("coordinator: ship {id} failed: {message}");
                Ok(Some(Heard::Alive(id, false)))
            }
            Heard::Event(id, step, t, EventMsg::Finished(c)) => {
                if let Some(slot) = self.finished.get_mut(id as usize - 1) {
                    *slot = Some(c.clone());
                }
                Ok(Some(Heard::Event(id, step, t, EventMsg::Finished(c))))
            }
            Heard::Event(id, step, t, EventMsg::Ship(event)) => {
                self.pending_events.push(Record {
                    step,
                    t,
                    ship: Some(id),
                    kind: Kind::Ship(event),
                });
                Ok(None)
            }
            Heard::Fault(cmd) => {
                tracing::info!(?cmd, "fault command");
                self.coordinator_event(None, Kind::Fault(cmd))?;
                Ok(None)
            }
            other => Ok(Some(other)),
        }
    }

    async fn drive(
        &mut self,
        rx: &mut UnboundedReceiver<Heard>,
        shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
        started: Instant,
    ) -> Result<(End, RunSummary)> {
        let n = self.s.ships();
        // Phase 1: every ship alive and holding the map.
        let timeout =
            self.args
                .ready_timeout
                .unwrap_or(if self.args.no_launch { 600.0 } else { 30.0 });
        let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(timeout);
        let mut ready = vec![false; n];
        let mut tick = tokio::time::interval(Duration::from_millis(100));
        while !(ready.iter().all(|r| *r) && self.alive.iter().all(|a| *a)) {
            tokio::select! {
                heard = rx.recv() => {
                    let Some(heard) = heard else { bail!("zenoh session ended") };
                    if let Some(Heard::Event(id, _, _, EventMsg::Ready)) = self.common(heard)? {
                        if let Some(r) = ready.get_mut(id as usize - 1) {
                            *r = true;
                        }
                    }
                }
                _ = tick.tick() => {
                    self.exited_children(false)?;
                }
                _ = tokio::time::sleep_until(deadline) => {
                    let missing: Vec<String> = (0..n)
                        .filter(|&i| !(ready[i] && self.alive[i]))
                        .map(|i| format!("{}{}", i + 1, if self.alive[i] { " (alive, no map yet)" } else { " (not alive)" }))
                        .collect();
                    bail!("ships not ready after {timeout} s: {}", missing.join(", "));
                }
                _ = shutdown.as_mut() => {
                    return Ok((End::Interrupted, self.report(Monitor::new(self.s).summary(0.0), End::Interrupted)));
                }
            }
        }
        // Phase 2: start.
        let clock = match self.args.clock {
            ClockArg::Lockstep => Clock::Lockstep,
            ClockArg::Realtime => Clock::Realtime,
        };
        let t0_unix_ns = unix_ns() + 300_000_000;
        self.board.lock().unwrap_or_else(|e| e.into_inner()).start =
            Some((clock, self.args.time_warp, t0_unix_ns));
        self.net
            .control(ControlMsg::Start {
                clock,
                time_warp: self.args.time_warp,
                t0_unix_ns,
            })
            .await?;
        self.events = Some(Output::create(self.args.out.join("events.jsonl"))?);
        self.started = true;
        tracing::info!("started after {:.2} s", started.elapsed().as_secs_f64());

        // Phase 3: record.
        let mut csv = Output::create(self.args.out.join("telemetry.csv"))?;
        csv.write(telemetry::HEADER)?;
        csv.write("\n")?;
        let mut buf = String::with_capacity(1 << 16);
        let mut last_flush = Instant::now();
        let mut assembler = Assembler::new(n);
        let mut monitor = Monitor::new(self.s);
        let mut last_frontier = 0u64;
        let progress = std::io::stderr().is_terminal();
        let mut last_step = None;
        let run_started = Instant::now();
        // A ship not heard for this long (wall time) is silent: not waited for.
        let silence = match clock {
            Clock::Lockstep => {
                Duration::from_secs_f64((4.0 * self.s.comms.lockstep_timeout).max(1.0))
            }
            Clock::Realtime => {
                Duration::from_secs_f64((self.s.comms.max_age / self.args.time_warp).max(0.2))
            }
        };
        // Ships are heard from the start instant on (realtime ticks begin 300 ms after
        // the start command).
        let mut last_heard = vec![Instant::now() + Duration::from_millis(300); n];
        // The newest step heard from each ship (lockstep: a ship at the frontier's window
        // edge is waiting for the coordinator, not silent).
        let mut last_step_heard: Vec<Option<u64>> = vec![None; n];
        let mut silent = vec![false; n];
        let end = 'record: loop {
            tokio::select! {
                heard = rx.recv() => {
                    let Some(heard) = heard else { bail!("zenoh session ended") };
                    match self.common(heard)? {
                        Some(Heard::State(st)) => {
                            let i = st.ship as usize - 1;
                            if i < n {
                                last_heard[i] = Instant::now();
                                last_step_heard[i] = last_step_heard[i].max(Some(st.step));
                                if silent[i] || self.dead.iter().any(|(d, _)| *d == st.ship) {
                                    silent[i] = false;
                                    self.dead.retain(|(d, _)| *d != st.ship);
                                    last_step_heard[i] = None;
                                    assembler.require_ship(st.ship, st.step);
                                    eprintln!("coordinator: ship {} is heard again at step {}", st.ship, st.step);
                                    self.coordinator_event(Some(st.ship), Kind::Rejoined)?;
                                }
                            }
                            match assembler.push(st) {
                                Pushed::Held => self.counts.received += 1,
                                Pushed::UnknownShip => self.counts.foreign += 1,
                                Pushed::Late | Pushed::Duplicate => self.counts.received += 1,
                            }
                        }
                        Some(Heard::Alive(id, false)) => self.ship_died(id, &mut assembler)?,
                        Some(Heard::Event(_, _, _, EventMsg::Finished(_)))
                            if (0..n).all(|i| self.finished[i].is_some() || self.dead.iter().any(|(d, _)| *d as usize == i + 1)) =>
                        {
                            break 'record End::StoppedExternally;
                        }
                        _ => {}
                    }
                }
                _ = tick.tick() => {
                    for id in self.exited_children(true)? {
                        self.ship_died(id, &mut assembler)?;
                    }
                    for i in 0..n {
                        let id = i as u32 + 1;
                        let quiet = Instant::now().saturating_duration_since(last_heard[i]);
                        let window_edge = last_frontier.saturating_sub(1).saturating_add(WINDOW).saturating_sub(1);
                        let held_back = clock == Clock::Lockstep && last_step_heard[i].is_some_and(|h| h >= window_edge);
                        if !silent[i] && !held_back && assembler.requires(id) && quiet > silence {
                            silent[i] = true;
                            assembler.release_ship(id);
                            eprintln!("coordinator: ship {id} silent for {:.1} s; not waiting for it", silence.as_secs_f64());
                            self.coordinator_event(Some(id), Kind::Silent)?;
                        }
                    }
                    if last_flush.elapsed() > Duration::from_secs(1) {
                        csv.write(&buf)?;
                        csv.flush()?;
                        if let Some(e) = &mut self.events {
                            e.flush()?;
                        }
                        buf.clear();
                        last_flush = Instant::now();
                    }
                    if progress {
                        let alive = self.alive.iter().filter(|a| **a).count();
                        eprint!(
                            "\r  step {:>7}/{}  t = {:>8.2} s  ships alive {alive}/{n}  ({:.0} steps/s)   ",
                            assembler.next_step(),
                            self.s.max_steps,
                            assembler.next_step() as f64 * self.s.dt,
                            assembler.next_step() as f64 / run_started.elapsed().as_secs_f64().max(1e-9)
                        );
                    }
                }
                _ = shutdown.as_mut() => break 'record End::Interrupted,
            }
            if assembler.required_count() == 0 {
                eprintln!("coordinator: no ship left to record");
                break 'record End::FleetLost;
            }
            while let Some(states) = assembler.pop_complete() {
                monitor.record(&self.world.map, &self.world.fields, &states);
                for st in &states {
                    telemetry::push_row(&mut buf, st);
                }
                let k = states[0].step;
                last_step = Some(k);
                self.next_step = k + 1;
                self.flush_events(k)?;
                {
                    let mut b = self.board.lock().unwrap_or_else(|e| e.into_inner());
                    b.last_step = k;
                    for st in &states {
                        b.last[st.ship as usize - 1] = Some(*st);
                    }
                }
                if monitor.finished() || k >= self.s.max_steps {
                    break 'record if monitor.finished() {
                        if monitor.all_stopped() {
                            End::SafeStop
                        } else {
                            End::Settled
                        }
                    } else {
                        End::MaxSteps
                    };
                }
            }
            let next = assembler.next_step();
            if next >= last_frontier + FRONTIER_EVERY {
                last_frontier = next;
                self.net
                    .control(ControlMsg::Frontier {
                        step: next.saturating_sub(1),
                    })
                    .await?;
            }
        };
        let run_phase = run_started.elapsed().as_secs_f64();
        if progress {
            eprintln!();
        }
        csv.write(&buf)?;
        csv.flush()?;
        if let Some(e) = &mut self.events {
            e.flush()?;
        }
        // Phase 4: stop and collect the ships' counters.
        self.net
            .control(ControlMsg::Stop {
                at_step: last_step.unwrap_or(0),
            })
            .await?;
        // Counters come in `Finished` events; a ship's liveliness may drop before its last
        // event is delivered, so dead ships get a short grace rather than none.
        let mut deadline = tokio::time::Instant::now() + Duration::from_secs(3);
        let mut graced = false;
        while self.finished.iter().any(Option::is_none) {
            let waiting_on_live = self
                .finished
                .iter()
                .zip(&self.alive)
                .any(|(f, a)| f.is_none() && *a);
            if !waiting_on_live && !graced {
                graced = true;
                deadline = deadline.min(tokio::time::Instant::now() + Duration::from_millis(300));
            }
            tokio::select! {
                heard = rx.recv() => {
                    let Some(heard) = heard else { break };
                    match self.common(heard) {
                        // States the ships sent before they saw the stop: received, not recorded.
                        Ok(Some(Heard::State(_))) => self.counts.received += 1,
                        Ok(_) => {}
                        Err(e) => tracing::warn!("after stop: {e:#}"),
                    }
                }
                _ = tokio::time::sleep_until(deadline) => break,
            }
        }
        self.net.control(ControlMsg::Release).await?;
        // Events of steps after the last recorded one are not part of this run.
        self.flush_events(last_step.unwrap_or(0))?;
        self.pending_events.clear();
        if let Some(e) = &mut self.events {
            e.flush()?;
        }
        let mut base = monitor.summary(0.0);
        let network: Vec<ShipNetwork> = self
            .finished
            .iter()
            .enumerate()
            .filter_map(|(i, c)| {
                c.as_ref().map(|c| ShipNetwork {
                    ship: i as u32 + 1,
                    sent: c.sent,
                    links: c.links.clone(),
                    degraded_s: c.degraded_s,
                })
            })
            .collect();
        base.add_network(&network);
        let mut report = self.report(base, end);
        report.run_phase_s = run_phase;
        report.fleet_steps_per_s = last_step.map_or(0.0, |k| (k + 1) as f64 / run_phase.max(1e-9));
        Ok((end, report))
    }

    fn report(&self, base: Summary, end: End) -> RunSummary {
        let agents: Vec<AgentReport> = (1..=self.s.ships() as u32)
            .map(|ship| AgentReport {
                ship,
                counters: self.finished[ship as usize - 1].clone(),
                exit: if self.args.no_launch {
                    "not launched".into()
                } else {
                    "running".into()
                },
            })
            .collect();
        let sum = |f: fn(&ShipCounters) -> u64| self.finished.iter().flatten().map(f).sum::<u64>();
        RunSummary {
            base,
            run: self.run_id.to_string(),
            clock: match self.args.clock {
                ClockArg::Lockstep => "lockstep",
                ClockArg::Realtime => "realtime",
            },
            time_warp: self.args.time_warp,
            end,
            run_phase_s: 0.0,
            fleet_steps_per_s: 0.0,
            messages_sent: sum(|c| c.sent),
            messages_received: self.counts.received,
            decode_errors: self.counts.decode_errors + sum(|c| c.decode_errors),
            foreign_messages: self.counts.foreign + sum(|c| c.foreign),
            dead_ships: self.deaths.clone(),
            events: self.event_lines,
            agents,
        }
    }
}

/// Resolves on SIGINT or SIGTERM; the handlers are installed at the call.
pub fn shutdown_signal() -> impl Future<Output = ()> {
    #[cfg(unix)]
    let streams = {
        use tokio::signal::unix::{signal, SignalKind};
        (
            signal(SignalKind::interrupt()),
            signal(SignalKind::terminate()),
        )
    };
    async move {
        #[cfg(unix)]
        if let (Ok(mut int), Ok(mut term)) = streams {
            tokio::select! {
                _ = int.recv() => {}
                _ = term.recv() => {}
            }
            return;
        }
        let _ = tokio::signal::ctrl_c().await;
    }
}
