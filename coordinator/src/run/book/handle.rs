//! How the book takes what was heard and the passing of time, phase by phase: the ready
//! gate, the start, recording (silence, death, rejoining, flow control, the end rule), and
//! the stop (collecting the final counters).

use std::time::{Duration, Instant};

use shared::events::{Kind, Record};
use shared::graph::ShipId;
use shared::metrics::ShipNetwork;
use shared::ship::ShipState;
use shared::wire::{Clock, ControlMsg, EventMsg, StateMsg, StatusMsg, WINDOW};

use super::super::report::{AgentReport, Death, End, RunSummary};
use super::{
    Action, Book, Input, Now, Phase, Pushed, StartInfo, COLLECT, COLLECT_GRACE, FRONTIER_EVERY,
    START_DELAY,
};

impl Book {
    /// Take one input.
    pub fn handle(&mut self, input: Input, now: Now) {
        let Some(input) = self.common(input) else {
            return self.after(now);
        };
        match (&self.phase, input) {
            (Phase::Done(_), _) => {}
            (_, Input::Interrupt) if !self.started() => {
                self.phase = Phase::Done(Ok(End::Interrupted))
            }
            (
                Phase::Ready { .. },
                Input::Event {
                    ship,
                    msg: EventMsg::Ready,
                    ..
                },
            ) => {
                if let Some(b) = self.ship(ship) {
                    b.ready = true;
                }
            }
            (Phase::Ready { .. }, Input::Exited { ship, status }) => self.fail(format!(
                "the agent of ship {ship} exited with {status} before the run started"
            )),
            (Phase::Ready { .. }, _) => {}
            (Phase::Recording, input) => self.record(input, now),
            (Phase::Stopping { .. }, Input::State(_)) => {
                // Sent before the ships saw the stop: received, not recorded.
                self.counts.received += 1;
            }
            (Phase::Stopping { .. }, _) => {}
        }
        self.after(now);
    }

    /// Let time pass: the ready deadline, silence, the stop phase's deadline.
    pub fn tick(&mut self, now: Now) {
        match self.phase {
            Phase::Ready { deadline } if now.at >= deadline => {
                let missing: Vec<String> = (self.ships.iter().enumerate())
                    .filter(|(_, b)| !(b.ready && b.alive))
                    .map(|(i, b)| {
                        let why = if b.alive {
                            " (alive, no map yet)"
                        } else {
                            " (not alive)"
                        };
                        format!("{}{why}", i + 1)
                    })
                    .collect();
                let timeout = self.settings.ready_timeout.as_secs_f64();
                self.fail(format!(
                    "ships not ready after {timeout} s: {}",
                    missing.join(", ")
                ));
            }
            Phase::Recording => self.notice_silence(now.at),
            _ => {}
        }
        self.after(now);
    }

    /// What every phase handles alike; returns the input if it needs more.
    fn common(&mut self, input: Input) -> Option<Input> {
        match input {
            Input::Alive { ship, up } => {
                let b = self.ship(ship)?;
                b.alive = up;
                Some(Input::Alive { ship, up })
            }
            Input::Refused { key, error } => {
                if self.counts.refused(&error) {
                    self.actions
                        .push_back(Action::Warn(format!("refused a message on {key}: {error}")));
                }
                None
            }
            Input::Event {
                ship,
                msg: EventMsg::Failed { message },
                ..
            } => {
                if !self.started() {
                    self.fail(format!("ship {ship} failed: {message}"));
                    return None;
                }
                // During the run a failing ship is a lost ship, not the end of the run.
                self.say(format!("coordinator: ship {ship} failed: {message}"));
                Some(Input::Alive { ship, up: false })
            }
            Input::Event {
                ship,
                step,
                t,
                msg: EventMsg::Finished(c),
            } => {
                self.ship(ship)?.finished = Some(c.clone());
                Some(Input::Event {
                    ship,
                    step,
                    t,
                    msg: EventMsg::Finished(c),
                })
            }
            Input::Event {
                ship,
                step,
                t,
                msg: EventMsg::Ship(event),
            } => {
                self.pending_events.push(Record {
                    kind: event.into(),
                    ship: Some(ship),
                    step,
                    t,
                });
                None
            }
            Input::Fault(command) => {
                self.coordinator_event(None, Kind::FaultCommand { command });
                None
            }
            other => Some(other),
        }
    }

    /// Move on after an input or a tick: start once ready, record what is complete, end.
    fn after(&mut self, now: Now) {
        match self.phase {
            Phase::Ready { .. } if self.ships.iter().all(|b| b.ready && b.alive) => self.begin(now),
            Phase::Recording => self.assemble(now.at),
            Phase::Stopping {
                end,
                deadline,
                graced,
            } => self.collect(end, deadline, graced, now.at),
            _ => {}
        }
    }

    /// Every ship alive with the map: start the clock.
    fn begin(&mut self, now: Now) {
        let start = StartInfo {
            clock: self.settings.clock,
            time_warp: self.settings.time_warp,
            t0_unix_ns: now.unix_ns + START_DELAY.as_nanos() as u64,
        };
        self.start = Some(start);
        self.started_at = Some(now.at);
        // Ships are heard from the start instant on.
        for b in &mut self.ships {
            b.last_heard = now.at + START_DELAY;
        }
        self.actions.push_back(Action::Publish(ControlMsg::Start {
            clock: start.clock,
            time_warp: start.time_warp,
            t0_unix_ns: start.t0_unix_ns,
        }));
        self.actions.push_back(Action::Started);
        self.phase = Phase::Recording;
    }

    fn record(&mut self, input: Input, now: Now) {
        match input {
            Input::State(st) => self.state(st, now.at),
            Input::Alive { ship, up: false } => self.ship_died(ship),
            Input::Exited { ship, .. } => self.ship_died(ship),
            Input::Event {
                msg: EventMsg::Finished(_),
                ..
            } if self.ships.iter().all(|b| b.finished.is_some() || b.dead) => {
                self.stop(End::StoppedExternally, now.at)
            }
            Input::Interrupt => self.stop(End::Interrupted, now.at),
            _ => {}
        }
    }

    fn state(&mut self, st: ShipState, now: Instant) {
        let step = st.step;
        let Some(b) = self.ship(st.ship) else {
            self.counts.foreign += 1;
            return;
        };
        b.last_heard = now;
        b.last_step_heard = b.last_step_heard.max(Some(step));
        if b.silent || b.dead {
            b.silent = false;
            b.dead = false;
            b.last_step_heard = None;
            self.assembler.require_ship(st.ship, step);
            self.say(format!(
                "coordinator: ship {} is heard again at step {step}",
                st.ship
            ));
            self.coordinator_event(Some(st.ship), Kind::ShipRejoined);
        }
        match self.assembler.push(st) {
            Pushed::UnknownShip => self.counts.foreign += 1,
            Pushed::Held | Pushed::Late | Pushed::Duplicate => self.counts.received += 1,
        }
    }

    /// Ship `id` died during the run: record it, stop waiting for it.
    fn ship_died(&mut self, id: ShipId) {
        let step = self.assembler.next_step();
        let Some(b) = self.ship(id) else { return };
        if b.dead || b.finished.is_some() {
            return;
        }
        b.dead = true;
        self.deaths.push(Death { ship: id, step });
        self.assembler.release_ship(id);
        let role = if id == self.s.leader_id() {
            "the leader"
        } else {
            "follower"
        };
        self.say(format!(
            "coordinator: ship {id} ({role}) died at step {step}; the run goes on without it"
        ));
        self.coordinator_event(Some(id), Kind::ShipDead);
    }

    /// A ship not heard for this long (wall time) is silent: not waited for.
    fn silence_limit(&self) -> Duration {
        let c = &self.s.comms;
        match self.settings.clock {
            Clock::Lockstep => Duration::from_secs_f64((4.0 * c.lockstep_timeout).max(1.0)),
            Clock::Realtime => {
                Duration::from_secs_f64((c.max_age / self.settings.time_warp).max(0.2))
            }
        }
    }

    fn notice_silence(&mut self, now: Instant) {
        let limit = self.silence_limit();
        // Lockstep: a ship at the frontier's window edge waits for the coordinator.
        let window_edge =
            (self.last_frontier.saturating_sub(1).saturating_add(WINDOW)).saturating_sub(1);
        for i in 0..self.ships.len() {
            let id = i as ShipId + 1;
            let b = &self.ships[i];
            let held_back = self.settings.clock == Clock::Lockstep
                && b.last_step_heard.is_some_and(|h| h >= window_edge);
            let quiet = now.saturating_duration_since(b.last_heard);
            if !b.silent && !held_back && self.assembler.requires(id) && quiet > limit {
                self.ships[i].silent = true;
                self.assembler.release_ship(id);
                self.say(format!(
                    "coordinator: ship {id} silent for {:.1} s; not waiting for it",
                    limit.as_secs_f64()
                ));
                self.coordinator_event(Some(id), Kind::ShipSilent);
            }
        }
    }

    /// Record every complete step, end the run by the end rule, keep the frontier.
    fn assemble(&mut self, now: Instant) {
        if self.assembler.required_count() == 0 {
            self.say("coordinator: no ship left to record".into());
            return self.stop(End::FleetLost, now);
        }
        while let Some(states) = self.assembler.pop_complete() {
            self.monitor
                .record(&self.world.map, &self.world.fields, &states);
            let k = states[0].step;
            self.last_step = Some(k);
            for st in &states {
                self.ships[st.ship as usize - 1].last = Some(*st);
            }
            self.actions.push_back(Action::Record(states));
            self.flush_events(k);
            if let Some(rule) = self.monitor.end() {
                return self.stop(rule.into(), now);
            }
        }
        let next = self.assembler.next_step();
        if next >= self.last_frontier + FRONTIER_EVERY {
            self.last_frontier = next;
            let step = next.saturating_sub(1);
            self.actions
                .push_back(Action::Publish(ControlMsg::Frontier { step }));
        }
    }

    /// The run is over: stop the fleet and collect the ships' counters.
    fn stop(&mut self, end: End, now: Instant) {
        self.recorded_at = Some(now);
        let at_step = self.last_step.unwrap_or(0);
        self.actions
            .push_back(Action::Publish(ControlMsg::Stop { at_step }));
        self.phase = Phase::Stopping {
            end,
            deadline: now + COLLECT,
            graced: false,
        };
    }

    /// Counters come in `Finished` events; a ship's liveliness may drop before its last
    /// event is delivered, so dead ships get a short grace rather than none.
    fn collect(&mut self, end: End, deadline: Instant, graced: bool, now: Instant) {
        let missing = |b: &&super::ShipBook| b.finished.is_none();
        let all_in = !self.ships.iter().any(|b| missing(&b));
        let live_missing = self.ships.iter().filter(missing).any(|b| b.alive);
        if all_in || now >= deadline {
            self.actions.push_back(Action::Publish(ControlMsg::Release));
            // Events of steps after the last recorded one are not part of this run.
            self.flush_events(self.last_step.unwrap_or(0));
            self.pending_events.clear();
            self.phase = Phase::Done(Ok(end));
        } else if !live_missing && !graced {
            let deadline = deadline.min(now + COLLECT_GRACE);
            self.phase = Phase::Stopping {
                end,
                deadline,
                graced: true,
            };
        }
    }

    /// When the book next needs a tick at the latest (its current deadline).
    pub fn deadline(&self) -> Option<Instant> {
        match self.phase {
            Phase::Ready { deadline } | Phase::Stopping { deadline, .. } => Some(deadline),
            _ => None,
        }
    }

    /// The reply to a rejoining ship's status query.
    pub fn status(&self, ship: ShipId) -> Result<StatusMsg, String> {
        let start = self.start.ok_or("the run has not started")?;
        let b = (ship as usize)
            .checked_sub(1)
            .and_then(|i| self.ships.get(i));
        let b = b.ok_or_else(|| format!("ship {ship} is not part of this run"))?;
        Ok(StatusMsg {
            clock: start.clock,
            time_warp: start.time_warp,
            t0_unix_ns: start.t0_unix_ns,
            last: b.last.map(|s| StateMsg::from_state(&s)),
            last_step: self.last_step.unwrap_or(0),
        })
    }

    /// The run's summary as far as the book knows it (the driver adds wall time and
    /// agents' exit statuses).
    pub fn report(&self, end: End, launched: bool) -> RunSummary {
        let mut base = self.monitor.summary(0.0);
        let network: Vec<ShipNetwork> = (self.ships.iter().enumerate())
            .filter_map(|(i, b)| {
                b.finished.as_ref().map(|c| ShipNetwork {
                    ship: i as ShipId + 1,
                    sent: c.sent,
                    links: c.links.clone(),
                    degraded_s: c.degraded_s,
                })
            })
            .collect();
        base.add_network(&network);
        let agents = (self.ships.iter().enumerate())
            .map(|(i, b)| AgentReport {
                ship: i as ShipId + 1,
                counters: b.finished.clone(),
                exit: if launched { "running" } else { "not launched" }.into(),
            })
            .collect();
        let sum = |f: fn(&shared::wire::ShipCounters) -> u64| {
            self.ships
                .iter()
                .filter_map(|b| b.finished.as_ref())
                .map(f)
                .sum::<u64>()
        };
        let run_phase = match (self.started_at, self.recorded_at) {
            (Some(a), Some(b)) => b.saturating_duration_since(a).as_secs_f64(),
            _ => 0.0,
        };
        RunSummary {
            base,
            run: String::new(),
            clock: self.settings.clock,
            time_warp: self.settings.time_warp,
            end,
            run_phase_s: run_phase,
            fleet_steps_per_s: self
                .last_step
                .map_or(0.0, |k| (k + 1) as f64 / run_phase.max(1e-9)),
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
