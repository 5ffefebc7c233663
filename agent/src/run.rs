//! The agent's life: load its parameters, join the fleet, wait for start, step the shared
//! ship state machine with the chosen clock, report, leave.

use std::future::Future;
use std::time::Duration;

use anyhow::{anyhow, bail, Context, Result};
use shared::graph::ShipId;
use shared::keys::Keys;
use shared::scenario::Scenario;
use shared::ship::{Receipt, Ship, ShipState};
use shared::wire::{Clock, ControlMsg, EventMsg, ShipCounters, WINDOW};
use shared::world::World;
use shoal_io::clock::unix_ns;
use tokio::sync::mpsc::UnboundedReceiver;
use tokio::time::{Instant, MissedTickBehavior};

use crate::cli::Args;
use crate::net::{self, Incoming, Net};

/// How the agent ended without error.
#[derive(Debug, PartialEq, Eq)]
pub enum Outcome {
    Completed,
    Interrupted,
}

/// The scenario as this ship runs it: parsed, with the command line's overrides.
fn load(args: &Args) -> Result<Scenario> {
    let text = std::fs::read_to_string(&args.scenario)
        .with_context(|| format!("cannot read scenario file {}", args.scenario.display()))?;
    let mut scenario = Scenario::parse(&text)
        .with_context(|| format!("invalid scenario {}", args.scenario.display()))?;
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
    Ok(scenario)
}

/// Resolves after `--wait-s` seconds, or never with 0.
async fn patience(wait_s: u64) {
    if wait_s == 0 {
        std::future::pending::<()>().await
    } else {
        tokio::time::sleep(Duration::from_secs(wait_s)).await
    }
}

/// Run one agent until the run ends or `shutdown` resolves.
pub async fn run(args: Args, shutdown: impl Future<Output = ()>) -> Result<Outcome> {
    let scenario = load(&args)?;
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
    let (net, mut rx) = tokio::select! {
        r = opening => r.context("the zenoh session task failed")??,
        _ = &mut shutdown => return Ok(Outcome::Interrupted),
        _ = &mut wait => bail!("no coordinator reachable within {} s", args.wait_s),
    };
    tracing::info!(ship = id, run = %run_id, "joined; fetching the map");
    let result = async {
        let map = tokio::select! {
            m = net.fetch_map() => m?,
            _ = &mut shutdown => return Ok(Outcome::Interrupted),
            _ = &mut wait => bail!("the coordinator did not serve the map within {} s", args.wait_s),
        };
        let world = World::prepare(&scenario, map)
            .context("the scenario does not fit the coordinator's map")?;
        let mut agent = Agent {
            net: &net,
            ship: world.ship(&scenario, id),
            scenario: &scenario,
            counters: ShipCounters::default(),
            alive: Vec::new(),
            coordinator_lost: false,
            coordinator_seen: false,
            finished: false,
        };
        let outcome = if args.rejoin {
            agent.rejoin(&mut rx, &mut shutdown).await
        } else {
            agent.live(&mut rx, &mut shutdown).await
        };
        if agent.coordinator_lost {
            bail!("the coordinator went away (its liveliness token is gone): stopped at step {}", agent.ship.state().step);
        }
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

struct Agent<'a> {
    net: &'a Net,
    ship: Ship,
    scenario: &'a Scenario,
    counters: ShipCounters,
    /// In-neighbours whose liveliness token is up.
    alive: Vec<ShipId>,
    /// The coordinator was seen, then its token went away before this ship finished.
    coordinator_lost: bool,
    coordinator_seen: bool,
    /// The final counters have been sent: the coordinator may go away now.
    finished: bool,
}

impl Agent<'_> {
    fn take(&mut self, msg: Incoming) -> Option<ControlMsg> {
        match msg {
            Incoming::State(s) => {
                if self.ship.receive(s) == Receipt::Accepted {
                    self.counters.received += 1;
                }
                None
            }
            Incoming::Coordinator(up) => {
                if up {
                    self.coordinator_seen = true;
                } else if self.coordinator_seen && !self.finished {
                    tracing::warn!(ship = self.ship.id(), "the coordinator went away");
                    self.coordinator_lost = true;
                    // Act as a stop: the run is over for this ship.
                    return Some(ControlMsg::Stop { at_step: u64::MAX });
                }
                None
            }
            Incoming::Control(ControlMsg::Fault(cmd)) => {
                tracing::info!(ship = self.ship.id(), ?cmd, "fault command");
                self.ship.apply_fault(cmd);
                None
            }
            Incoming::Control(c) => Some(c),
            Incoming::Alive(j, up) => {
                self.alive.retain(|&a| a != j);
                if up {
                    self.alive.push(j);
                } else {
                    tracing::warn!(
                        ship = self.ship.id(),
                        neighbour = j,
                        "in-neighbour lost its liveliness"
                    );
                }
                self.ship.set_neighbour_alive(j, up);
                None
            }
            Incoming::Refused(e) => {
                if e.is_foreign() {
                    self.counters.foreign += 1;
                } else {
                    self.counters.decode_errors += 1;
                }
                tracing::debug!("refused a message: {e}");
                None
            }
        }
    }

    /// Publish the current state and whatever the last step changed (events, arrival).
    async fn publish(&mut self) -> Result<()> {
        let s = *self.ship.state();
        self.net.publish_state(&s).await?;
        self.counters.sent += 1;
        for e in self.ship.take_events() {
            self.net
                .publish_event(e.step, e.t, EventMsg::Ship(e.event))
                .await?;
        }
        Ok(())
    }

    async fn finish(&mut self) -> Result<()> {
        self.finished = true;
        self.counters.peak_rss_kib = shoal_io::process::peak_rss_kib();
        self.counters.degraded_s = self.ship.degraded_time();
        self.counters.links = self.ship.link_stats();
        let s = *self.ship.state();
        self.net
            .publish_event(s.step, s.t, EventMsg::Finished(self.counters.clone()))
            .await
    }

    /// After `finish`, wait (at most a second) for the coordinator to confirm it has the
    /// counters, so that closing the session does not drop them.
    async fn await_release(&mut self, rx: &mut UnboundedReceiver<Incoming>) {
        let _ = tokio::time::timeout(Duration::from_secs(1), async {
            while let Some(msg) = rx.recv().await {
                if let Some(ControlMsg::Release) = self.take(msg) {
                    break;
                }
            }
        })
        .await;
    }

    /// Announce readiness until started, then run with the clock the coordinator chose.
    async fn live(
        &mut self,
        rx: &mut UnboundedReceiver<Incoming>,
        shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
    ) -> Result<Outcome> {
        let mut ready = tokio::time::interval(Duration::from_millis(500));
        let start = loop {
            tokio::select! {
                _ = ready.tick() => self.net.publish_event(0, 0.0, EventMsg::Ready).await?,
                msg = rx.recv() => {
                    let msg = msg.ok_or_else(|| anyhow!("zenoh session ended"))?;
                    match self.take(msg) {
                        Some(c @ ControlMsg::Start { .. }) => break c,
                        Some(ControlMsg::Stop { .. }) => {
                            self.finish().await?;
                            self.await_release(rx).await;
                            return Ok(Outcome::Completed);
                        }
                        _ => {}
                    }
                }
                _ = shutdown.as_mut() => return Ok(Outcome::Interrupted),
            }
        };
        let ControlMsg::Start {
            clock,
            time_warp,
            t0_unix_ns,
        } = start
        else {
            unreachable!("matched above")
        };
        // Data can outrun subscription propagation at start-up: step 0 waits until every
        // in-neighbour's liveliness token (declared after its subscriptions) is seen.
        let links: Vec<ShipId> = self.ship.in_neighbours().collect();
        let gate = Instant::now() + Duration::from_secs(10);
        while !links.iter().all(|j| self.alive.contains(j)) {
            tokio::select! {
                _ = tokio::time::sleep_until(gate) => {
                    // A neighbour that never showed up is dead for this ship: not waited for.
                    for &j in links.iter().filter(|j| !self.alive.contains(j)) {
                        tracing::warn!(ship = self.ship.id(), neighbour = j, "in-neighbour never came alive; starting without it");
                        self.ship.set_neighbour_alive(j, false);
                    }
                    break;
                }
                msg = rx.recv() => {
                    let msg = msg.ok_or_else(|| anyhow!("zenoh session ended"))?;
                    if let Some(ControlMsg::Stop { .. }) = self.take(msg) {
                        self.finish().await?;
                        self.await_release(rx).await;
                        return Ok(Outcome::Completed);
                    }
                }
                _ = shutdown.as_mut() => return Ok(Outcome::Interrupted),
            }
        }
        tracing::info!(ship = self.ship.id(), ?clock, "started");
        let outcome = match clock {
            Clock::Lockstep => self.lockstep(rx, shutdown).await?,
            Clock::Realtime => self.realtime(rx, shutdown, time_warp, t0_unix_ns).await?,
        };
        self.finish().await?;
        if outcome == Outcome::Completed {
            self.await_release(rx).await;
        }
        Ok(outcome)
    }

    async fn lockstep(
        &mut self,
        rx: &mut UnboundedReceiver<Incoming>,
        shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
    ) -> Result<Outcome> {
        let max = self.scenario.max_steps;
        let patience = Duration::from_secs_f64(self.scenario.comms.lockstep_timeout);
        let mut frontier = 0u64;
        // When this ship started waiting for its neighbours' messages of the current step.
        let mut waiting_since: Option<(u64, Instant)> = None;
        self.publish().await?;
        loop {
            while self.ship.state().step < max
                && self.ship.state().step < frontier.saturating_add(WINDOW)
                && self.ship.step().is_some()
            {
                self.publish().await?;
            }
            let step = self.ship.state().step;
            let blocked_on_neighbours = step < max && step < frontier.saturating_add(WINDOW);
            // The patience runs only while the ship waits for its neighbours (not for the
            // coordinator's frontier).
            let deadline = match waiting_since {
                Some((k, since)) if k == step && blocked_on_neighbours => since + patience,
                _ => {
                    let now = Instant::now();
                    waiting_since = blocked_on_neighbours.then_some((step, now));
                    now + patience
                }
            };
            tokio::select! {
                msg = rx.recv() => {
                    let msg = msg.ok_or_else(|| anyhow!("zenoh session ended"))?;
                    let mut next = Some(msg);
                    // Take whatever else is already queued before stepping again.
                    while let Some(msg) = next.take().or_else(|| rx.try_recv().ok()) {
                        match self.take(msg) {
                            Some(ControlMsg::Stop { .. }) => return Ok(Outcome::Completed),
                            Some(ControlMsg::Frontier { step }) => frontier = frontier.max(step),
                            _ => {}
                        }
                    }
                }
                _ = tokio::time::sleep_until(deadline), if blocked_on_neighbours => {
                    // A message that has not come within the patience is lost (a cut link,
                    // a frozen neighbour): step without it.
                    tracing::debug!(ship = self.ship.id(), step, "giving up waiting for neighbours");
                    self.ship.give_up_waiting();
                }
                _ = shutdown.as_mut() => return Ok(Outcome::Interrupted),
            }
        }
    }

    async fn realtime(
        &mut self,
        rx: &mut UnboundedReceiver<Incoming>,
        shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
        time_warp: f64,
        t0_unix_ns: u64,
    ) -> Result<Outcome> {
        let period = Duration::try_from_secs_f64(self.scenario.dt / time_warp)
            .ok()
            .filter(|p| *p >= Duration::from_micros(1))
            .ok_or_else(|| {
                anyhow!(
                    "time warp {time_warp} gives no usable tick period for dt {} s",
                    self.scenario.dt
                )
            })?;
        let now_ns = unix_ns();
        // Tick k is at t0 + k * period; a rejoining ship starts at its current step.
        let first = t0_unix_ns as f64 + self.ship.state().step as f64 * period.as_nanos() as f64;
        let start = if first >= now_ns as f64 {
            Instant::now() + Duration::from_nanos((first - now_ns as f64) as u64)
        } else {
            Instant::now()
        };
        let mut ticks = tokio::time::interval_at(start, period);
        ticks.set_missed_tick_behavior(MissedTickBehavior::Burst);
        ticks.tick().await;
        self.publish().await?;
        loop {
            tokio::select! {
                _ = ticks.tick(), if self.ship.state().step < self.scenario.max_steps => {
                    self.ship.step_latest();
                    self.publish().await?;
                }
                msg = rx.recv() => {
                    let msg = msg.ok_or_else(|| anyhow!("zenoh session ended"))?;
                    if let Some(ControlMsg::Stop { .. }) = self.take(msg) {
                        return Ok(Outcome::Completed);
                    }
                }
                _ = shutdown.as_mut() => return Ok(Outcome::Interrupted),
            }
        }
    }

    /// A restarted ship: take the run's clock and this ship's last recorded state from the
    /// coordinator, and continue in realtime from the current step.
    async fn rejoin(
        &mut self,
        rx: &mut UnboundedReceiver<Incoming>,
        shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
    ) -> Result<Outcome> {
        let status = tokio::select! {
            s = self.net.fetch_status() => s?,
            _ = shutdown.as_mut() => return Ok(Outcome::Interrupted),
        };
        if status.clock != Clock::Realtime {
            bail!(
                "--rejoin needs a realtime run (this run is lockstep: a lost ship cannot catch up)"
            );
        }
        let now_ns = unix_ns();
        let dt = self.scenario.dt;
        let elapsed = now_ns.saturating_sub(status.t0_unix_ns) as f64 * 1e-9 * status.time_warp;
        let step = (elapsed / dt).ceil() as u64 + 1;
        let id = self.ship.id();
        let mut state = match &status.last {
            Some(m) => m.to_state(id, step, step as f64 * dt)?,
            None => *self.ship.state(),
        };
        state.step = step;
        state.t = step as f64 * dt;
        state.vel = shared::Vec2::zeros();
        state.dev_rate = shared::Vec2::zeros();
        self.ship.resume(ShipState { ..state });
        tracing::info!(ship = id, step, "rejoining the run");
        let outcome = self
            .realtime(rx, shutdown, status.time_warp, status.t0_unix_ns)
            .await?;
        self.finish().await?;
        if outcome == Outcome::Completed {
            self.await_release(rx).await;
        }
        Ok(outcome)
    }
}
