//! How the book takes what was heard and the passing of time, phase by phase: the ready
//! gate, the start, recording (silence, death, rejoining, flow control, the end rule), and
//! the stop.

use std::time::{Duration, Instant};

use shared::control::graph::ShipId;
use shared::control::ship::{plausible_move, plausible_time, ShipState};
use shared::protocol::events::{Kind, Record};
use shared::protocol::telemetry::LinkSample;
use shared::protocol::wire::{Clock, ControlMsg, EventMsg, StateMsg, StatusMsg, WINDOW};

use super::super::report::{Death, End};
use super::{
    Action, Book, Handover, Input, Now, Phase, Pushed, StartInfo, FRONTIER_EVERY, REPEAT,
    START_DELAY, START_REPEAT_FOR,
};

impl Book {
    /// Take one input, and advance what it allows.
    pub fn handle(&mut self, input: Input, now: Now) {
        let Some(input) = self.common(input) else {
            return self.after(now);
        };
        match (&self.phase, input) {
            (Phase::Done(_), _) => {}
            (Phase::Ready { .. }, Input::Interrupt) => {
                self.phase = Phase::Done(Ok(End::Interrupted))
            }
            (Phase::Ready { .. }, Input::Stop) => {
                self.phase = Phase::Done(Ok(End::StoppedExternally))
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
            (
                Phase::Stopping { .. },
                Input::Alive { ship, up: false } | Input::Exited { ship, .. },
            ) => self.gone_before_handover(ship),
            (Phase::Stopping { .. }, _) => {}
        }
        self.after(now);
    }

    /// Let time pass: the ready deadline, silence, repeated control messages, the stop's
    /// deadline; then advance what that allows.
    pub fn handle_timeout(&mut self, now: Now) {
        match self.phase {
            Phase::Ready { deadline } if now.at >= deadline => self.not_ready(),
            Phase::Recording => {
                self.notice_silence(now.at);
                self.fetch_holes(now.at);
                self.repeat_recording(now.at);
            }
            Phase::Stopping { end, deadline } => {
                if now.at >= deadline {
                    return self.finish(end);
                }
                if self.due(now.at) {
                    let at_step = self.last_step.unwrap_or(0);
                    self.actions
                        .push_back(Action::Publish(ControlMsg::Stop { at_step }));
                }
            }
            _ => {}
        }
        self.after(now);
    }

    fn not_ready(&mut self) {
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

    /// Whether a repeated message is due, and if so mark it sent now.
    pub(super) fn due(&mut self, now: Instant) -> bool {
        let due = self.repeated_at.is_none_or(|t| now >= t + REPEAT);
        if due {
            self.repeated_at = Some(now);
        }
        due
    }

    /// Repeat `Start` for ships not heard yet, and the lockstep frontier.
    fn repeat_recording(&mut self, now: Instant) {
        if !self.due(now) {
            return;
        }
        let unheard = self
            .ships
            .iter()
            .any(|b| b.last_step_heard.is_none() && b.have.first().is_none());
        let early = self.started_at.is_some_and(|t| now < t + START_REPEAT_FOR);
        if let (true, true, Some(start)) = (unheard, early, self.start) {
            self.actions.push_back(Action::Publish(ControlMsg::Start {
                clock: start.clock,
                time_warp: start.time_warp,
                t0_unix_ns: start.t0_unix_ns,
            }));
        }
        if self.settings.clock == Clock::Lockstep {
            let step = self.last_frontier.saturating_sub(1);
            self.actions
                .push_back(Action::Publish(ControlMsg::Frontier { step }));
        }
    }

    /// What every phase handles alike; returns the input if it needs more.
    fn common(&mut self, input: Input) -> Option<Input> {
        match input {
            Input::Alive { ship, up } => {
                self.ship(ship)?.alive = up;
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
            // Live counters are for live views; the handover brings them all.
            Input::Event {
                ship,
                step,
                t,
                msg: EventMsg::Links(links),
            } => {
                if self.started() {
                    let sample = LinkSample { step, t, links };
                    self.actions.push_back(Action::Links { ship, sample });
                }
                None
            }
            Input::Record {
                ship,
                query,
                msg,
                bytes,
            } => {
                self.took_record(ship, query, *msg, bytes);
                None
            }
            Input::RecordFailed { ship, query } => {
                self.record_failed(ship, query);
                None
            }
            other => Some(other),
        }
    }

    /// Move on after an input or a timeout: start once ready, record what is complete, end.
    fn after(&mut self, now: Now) {
        match self.phase {
            Phase::Ready { .. } if self.ships.iter().all(|b| b.ready && b.alive) => self.begin(now),
            Phase::Recording => self.assemble(now.at),
            Phase::Stopping { end, .. } => {
                let settled = |b: &super::ShipBook| {
                    b.fetching == 0 && matches!(b.handover, Handover::Done | Handover::Failed)
                };
                if self.ships.iter().all(settled) {
                    self.finish(end);
                }
            }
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
        self.repeated_at = Some(now.at);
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
            Input::Exited { ship, .. } => {
                if let Some(b) = self.ship(ship) {
                    b.exited = true;
                }
                self.ship_died(ship)
            }
            // A stop the coordinator did not send (its own are sent when it stops).
            Input::Stop => self.stop(End::StoppedExternally, now.at),
            Input::Interrupt => self.stop(End::Interrupted, now.at),
            _ => {}
        }
    }

    fn state(&mut self, st: ShipState, now: Instant) {
        let (id, step) = (st.ship, st.step);
        let (max_speed, dt) = (self.s.fastest_ship(), self.s.dt);
        let next = self.assembler.next_step();
        let realtime = self.settings.clock == Clock::Realtime;
        // A ship within `max_age` of the front is caught up: its state of a step may come
        // a little after the others' (which release the step without it) every time.
        let slack = (self.s.comms.max_age / dt).ceil() as u64;
        let behind = |step: u64| step.saturating_add(slack) < next;
        let Some(b) = self.ship(id) else {
            self.counts.foreign += 1;
            return;
        };
        // A forged state on a ship's own key (its credentials stolen): a time that is not
        // its step's, a step far past the run's, or a teleport.
        let ahead = (2 * WINDOW).max((120.0 / dt).ceil() as u64);
        let too_far = step > next.saturating_add(ahead);
        let moved = |r: (u64, shared::geometry::map::Vec2)| {
            plausible_move(r, (step, st.pos), max_speed, dt)
        };
        if too_far || !plausible_time(step, st.t, dt) || b.reference.is_some_and(|r| !moved(r)) {
            self.counts.implausible += 1;
            if self.counts.implausible <= 3 {
                self.actions.push_back(Action::Warn(format!(
                    "refused a state of ship {id} at step {step}: its time is not its step's, \
                     its step is far ahead of the run's, or it is a jump faster than any ship \
                     of the scenario"
                )));
            }
            return;
        }
        // Only states near the run's front become the reference: one far ahead (reachable
        // on paper from its step gap) must not vouch for the next forgery.
        if step <= next.saturating_add(WINDOW) && b.reference.is_none_or(|(k, _)| step > k) {
            b.reference = Some((step, st.pos));
        }
        b.last_heard = now;
        b.last_step_heard = b.last_step_heard.max(Some(step));
        if b.silent || b.dead {
            b.silent = false;
            b.dead = false;
            b.last_step_heard = None;
            b.catching_up = realtime && behind(step);
            if !b.catching_up {
                self.assembler.require_ship(id, step);
            }
            self.say(format!(
                "coordinator: ship {id} is heard again at step {step}"
            ));
            self.coordinator_event(Some(id), Kind::ShipRejoined);
            // What it computed while the coordinator did not hear it is in its record.
            self.fetch_gaps(id, step.saturating_sub(1));
        } else if b.catching_up && !behind(step) {
            b.catching_up = false;
            self.assembler.require_ship(id, step);
        }
        self.counts.received += 1;
        match self.assembler.push(st) {
            Pushed::UnknownShip => self.counts.foreign += 1,
            Pushed::Late => self.late_row(st),
            Pushed::Held | Pushed::Duplicate => {}
        }
    }

    /// Ship `id` died during the run: record it, stop waiting for it.
    fn ship_died(&mut self, id: ShipId) {
        let step = self.assembler.next_step();
        let Some(b) = self.ship(id) else { return };
        if b.dead {
            return;
        }
        b.dead = true;
        b.catching_up = false;
        // A restarted ship may come back anywhere.
        b.reference = None;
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
                Duration::from_secs_f64((c.max_age / self.settings.time_warp).max(0.5))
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
            let awaited = self.assembler.requires(id) || b.catching_up;
            if !b.silent && !held_back && awaited && quiet > limit {
                self.ships[i].silent = true;
                self.ships[i].catching_up = false;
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
        for st in self.assembler.skip_unrequired() {
            self.late_row(st);
        }
        if self.assembler.required_count() == 0 {
            if let Some(why) = self.fleet_lost(now) {
                self.say(format!("coordinator: {why}"));
                return self.stop(End::FleetLost, now);
            }
        } else {
            self.quiet_since = None;
        }
        while let Some(states) = self.assembler.pop_complete() {
            self.monitor
                .record(&self.world.map, &self.world.fields, &states);
            let k = states[0].step;
            self.last_step = Some(k);
            self.stalled_since = None;
            for st in &states {
                let b = &mut self.ships[st.ship as usize - 1];
                b.last = Some(*st);
                b.have.insert(k);
            }
            if let Some((width, quiet)) = self.sea {
                let pictures = shared::control::sensing::pictures(&states, width, quiet);
                let t = states[0].t;
                self.actions.push_back(Action::Sea {
                    step: k,
                    t,
                    pictures,
                });
            }
            self.actions.push_back(Action::Record(states));
            self.flush_events(k);
            if let Some(rule) = self.monitor.end() {
                return self.stop(rule.into(), now);
            }
        }
        if self.stalled_since.is_none() {
            self.stalled_since = Some(now);
        }
        let next = self.assembler.next_step();
        if next >= self.last_frontier + FRONTIER_EVERY {
            self.last_frontier = next;
            let step = next.saturating_sub(1);
            self.actions
                .push_back(Action::Publish(ControlMsg::Frontier { step }));
        }
    }

    /// With no ship heard: whether the fleet is lost. It is once every launched process has
    /// exited; otherwise the ships may be sailing on out of reach (the coordinator's own
    /// link may be the one cut), so it waits until they would have ended on their own.
    fn fleet_lost(&mut self, now: Instant) -> Option<String> {
        if self.ships.iter().all(|b| b.exited) {
            return Some("no ship left to record: every agent has exited".into());
        }
        let since = *self.quiet_since.get_or_insert(now);
        let grace = match self.settings.clock {
            Clock::Realtime => {
                let end = self.settings.orphan_end as f64 * self.s.dt / self.settings.time_warp;
                let end = self
                    .started_at
                    .map(|t| t + START_DELAY + Duration::from_secs_f64(end));
                end.map_or(Duration::ZERO, |e| e.saturating_duration_since(since))
                    + Duration::from_secs(5)
            }
            Clock::Lockstep => self.settings.orphan_timeout + Duration::from_secs(5),
        };
        (now >= since + grace).then(|| {
            format!(
                "no ship heard for {:.0} s, past the time they would end on their own: the fleet is lost",
                now.saturating_duration_since(since).as_secs_f64()
            )
        })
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

    /// When the book next needs [`Book::handle_timeout`] at the latest: its phase's
    /// deadline (the ready gate's, the stop's). While recording it has none, but notices
    /// silence and repeats its control messages only when time passes: the driver lets it
    /// pass at least every 100 ms besides.
    pub fn poll_timeout(&self) -> Option<Instant> {
        match self.phase {
            Phase::Ready { deadline } | Phase::Stopping { deadline, .. } => Some(deadline),
            _ => None,
        }
    }
}
