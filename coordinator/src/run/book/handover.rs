//! What the coordinator missed, taken over from the ships' own records: holes noticed
//! while recording, the gap of a ship heard again, and at the end every ship's remaining
//! rows, its events and its counters. Then the run's end and its report.

use std::time::{Duration, Instant};

use shared::control::graph::ShipId;
use shared::control::ship::ShipState;
use shared::protocol::events::Record;
use shared::protocol::telemetry::LinkSample;
use shared::protocol::wire::{ControlMsg, RecordMsg, RecordQuery, ShipCounters};
use shared::run::metrics::ShipNetwork;

use super::super::report::{AgentReport, End, RunSummary};
use super::{Action, Book, Handover, Phase, COLLECT};

/// A step incomplete for this long, with its missing ships heard at later steps, is
/// fetched from their records (a state lost on the way).
const HOLE: Duration = Duration::from_millis(50);

impl Book {
    /// Ships whose final handover never came (a transport closed at the end, say).
    pub fn without_final_counters(&self) -> Vec<ShipId> {
        (self.ships.iter().enumerate())
            .filter(|(_, b)| b.counters.is_none())
            .map(|(i, _)| i as ShipId + 1)
            .collect()
    }

    /// The final counters and in-link samples of `ship`, read from its own record on
    /// this host instead of its handover.
    pub fn final_from_record(
        &mut self,
        ship: ShipId,
        counters: ShipCounters,
        links: Vec<LinkSample>,
    ) {
        if let Some(b) = self.ships.get_mut(ship as usize - 1) {
            if b.counters.is_none() {
                b.counters = Some(counters);
                b.links = links;
            }
        }
    }

    /// Fetch ship `id`'s rows missing from the telemetry up to step `to`.
    pub(super) fn fetch_gaps(&mut self, id: ShipId, to: u64) {
        let Some(b) = self.ship(id) else { return };
        let from = b.have.first().unwrap_or(0);
        let gaps = b.have.gaps(from.min(to), to);
        b.fetching += gaps.len();
        for (from, to) in gaps {
            let query = RecordQuery::Steps { from, to };
            self.actions.push_back(Action::Fetch { ship: id, query });
        }
    }

    /// A step stuck for want of ships already heard at later steps: their states of it
    /// were lost on the way; take them from their records.
    pub(super) fn fetch_holes(&mut self, now: Instant) {
        if self.stalled_since.is_none_or(|t| now < t + HOLE) {
            return;
        }
        let next = self.assembler.next_step();
        for i in 0..self.ships.len() {
            let id = i as ShipId + 1;
            let b = &self.ships[i];
            let later = b.last_step_heard.is_some_and(|h| h > next);
            if later
                && b.fetching == 0
                && self.assembler.requires(id)
                && !self.assembler.holds(id, next)
            {
                let to = b.last_step_heard.unwrap_or(next) - 1;
                self.ships[i].fetching += 1;
                let query = RecordQuery::Steps { from: next, to };
                self.actions.push_back(Action::Fetch { ship: id, query });
            }
        }
        self.stalled_since = Some(now);
    }

    /// A state for a step already written without it (the ship was released).
    pub(super) fn late_row(&mut self, st: ShipState) {
        let b = &mut self.ships[st.ship as usize - 1];
        if b.have.insert(st.step) {
            self.backfill.insert((st.step, st.ship), st);
        }
    }

    /// Take a state from a ship's record: into the assembly if its step is still open,
    /// else into the backfill.
    fn handed_row(&mut self, st: ShipState) {
        if self.ships[st.ship as usize - 1].have.contains(st.step) {
            return;
        }
        if st.step >= self.assembler.next_step() {
            if self.assembler.requires(st.ship) {
                let _ = self.assembler.push(st);
            } else {
                // Not required there: the step will go without it; keep it apart.
                self.late_row(st);
            }
        } else {
            self.late_row(st);
        }
    }

    pub(super) fn took_record(
        &mut self,
        id: ShipId,
        query: RecordQuery,
        msg: RecordMsg,
        bytes: usize,
    ) {
        self.handover_bytes += bytes as u64;
        let Some(b) = self.ship(id) else { return };
        let states = msg
            .states
            .iter()
            .filter_map(|r| r.state.to_state(id, r.step, r.t).ok());
        let states: Vec<ShipState> = states.collect();
        let events: Vec<Record> = (msg.events.iter())
            .map(|e| Record {
                kind: e.event.into(),
                ship: Some(id),
                step: e.step,
                t: e.t,
            })
            .collect();
        match query {
            RecordQuery::Steps { .. } => {
                for e in events {
                    if !b.events.contains(&e) {
                        b.events.push(e);
                    }
                }
                if !msg.more {
                    b.fetching = b.fetching.saturating_sub(1);
                }
            }
            RecordQuery::Final { .. } => {
                // The ship's own list is complete and in its order.
                b.events = events;
                b.counters = msg.counters;
                b.links = msg.links;
                b.handover = Handover::Done;
            }
        }
        for st in states {
            self.handed_row(st);
        }
    }

    pub(super) fn record_failed(&mut self, id: ShipId, query: RecordQuery) {
        let Some(b) = self.ship(id) else { return };
        match query {
            RecordQuery::Steps { .. } => b.fetching = b.fetching.saturating_sub(1),
            RecordQuery::Final { .. } => b.handover = Handover::Failed,
        }
    }

    /// A ship gone before it handed over: nothing more will come from it.
    pub(super) fn gone_before_handover(&mut self, id: ShipId) {
        if let Some(b) = self.ship(id) {
            if b.handover != Handover::Done {
                b.handover = Handover::Failed;
                b.fetching = 0;
            }
        }
    }

    /// The run is over: stop the fleet, and take over from every live ship what the
    /// telemetry lacks, its events and its counters.
    pub(super) fn stop(&mut self, end: End, now: Instant) {
        self.recorded_at = Some(now);
        let at_step = self.last_step.unwrap_or(0);
        self.actions
            .push_back(Action::Publish(ControlMsg::Stop { at_step }));
        self.repeated_at = Some(now);
        self.phase = Phase::Stopping {
            end,
            deadline: now + COLLECT,
        };
        for i in 0..self.ships.len() {
            let id = i as ShipId + 1;
            if !self.ships[i].alive {
                self.ships[i].handover = Handover::Failed;
                continue;
            }
            self.fetch_gaps(id, at_step);
            self.ships[i].handover = Handover::Asked;
            let query = RecordQuery::Final { at_step };
            self.actions.push_back(Action::Fetch { ship: id, query });
        }
    }

    /// Release the fleet, write the events of recorded steps, and be done.
    pub(super) fn finish(&mut self, end: End) {
        self.actions.push_back(Action::Publish(ControlMsg::Release));
        // Events of steps after the last recorded one are not part of this run.
        self.flush_events(self.last_step.unwrap_or(0));
        self.pending_events.clear();
        self.phase = Phase::Done(Ok(end));
    }

    /// Rows handed over for steps written without them, in (step, ship) order, up to the
    /// last recorded step.
    pub fn backfill(&self) -> impl Iterator<Item = &ShipState> + '_ {
        let last = self.last_step.unwrap_or(0);
        self.backfill.range(..=(last, ShipId::MAX)).map(|(_, s)| s)
    }

    /// Every event line of the run up to its last recorded step, sorted by step, then
    /// fleet-wide lines, then ship by ship in each ship's order; the coordinator's own
    /// lines of a step after the ships' (as `simulate` writes them, for a lockstep run).
    pub fn events(&self) -> Vec<Record> {
        let last = self.last_step.unwrap_or(0);
        let mut all: Vec<(u8, Record)> = (self.ships.iter())
            .flat_map(|b| b.events.iter().map(|r| (0, *r)))
            .chain(self.own_events.iter().map(|r| (1, *r)))
            .filter(|(_, r)| r.step <= last)
            .collect();
        all.sort_by_key(|(own, r)| (r.step, *own, r.ship.unwrap_or(0)));
        all.into_iter().map(|(_, r)| r).collect()
    }

    /// Every ship's in-link counters once per simulated second, as `(ship, sample)` in
    /// step order, up to the last recorded step.
    pub fn link_samples(&self) -> Vec<(ShipId, &LinkSample)> {
        let last = self.last_step.unwrap_or(0);
        let mut all: Vec<(ShipId, &LinkSample)> = (self.ships.iter().enumerate())
            .flat_map(|(i, b)| b.links.iter().map(move |l| (i as ShipId + 1, l)))
            .filter(|(_, l)| l.step <= last)
            .collect();
        all.sort_by_key(|(ship, l)| (l.step, *ship));
        all
    }

    /// The run's summary as far as the book knows it (the driver adds wall time, agents'
    /// exit statuses, and a summary of the merged telemetry when rows were handed over).
    pub fn report(&self, end: End, launched: bool) -> RunSummary {
        let mut base = self.monitor.summary(0.0);
        base.planner = self.world.path.report();
        let network: Vec<ShipNetwork> = (self.ships.iter().enumerate())
            .filter_map(|(i, b)| {
                b.counters.as_ref().map(|c| ShipNetwork {
                    ship: i as ShipId + 1,
                    sent: c.sent,
                    links: c.links.clone(),
                    degraded_s: c.degraded_s,
                })
            })
            .collect();
        base.add_network(&network);
        base.add_safety(&self.events());
        let agents = (self.ships.iter().enumerate())
            .map(|(i, b)| AgentReport {
                ship: i as ShipId + 1,
                counters: b.counters.clone(),
                exit: if launched { "running" } else { "not launched" }.into(),
            })
            .collect();
        let sum = |f: fn(&ShipCounters) -> u64| {
            self.ships
                .iter()
                .filter_map(|b| b.counters.as_ref())
                .map(f)
                .sum::<u64>()
        };
        let run_phase = match (self.started_at, self.recorded_at) {
            (Some(a), Some(b)) => b.saturating_duration_since(a).as_secs_f64(),
            _ => 0.0,
        };
        let launch_to_start = (self.started_at).map_or(0.0, |a| {
            a.saturating_duration_since(self.created_at).as_secs_f64()
        });
        RunSummary {
            base,
            run: String::new(),
            clock: self.settings.clock,
            time_warp: self.settings.time_warp,
            end,
            launch_to_start_s: launch_to_start,
            run_phase_s: run_phase,
            fleet_steps_per_s: self
                .last_step
                .map_or(0.0, |k| (k + 1) as f64 / run_phase.max(1e-9)),
            messages_sent: sum(|c| c.sent),
            messages_received: self.counts.received,
            decode_errors: self.counts.decode_errors + sum(|c| c.decode_errors),
            foreign_messages: self.counts.foreign + sum(|c| c.foreign),
            implausible_states: self.counts.implausible
                + sum(|c| c.links.iter().map(|l| l.implausible).sum()),
            dead_ships: self.deaths.clone(),
            events: self.events().len() as u64,
            late_rows: self.backfill().count() as u64,
            handover_bytes: self.handover_bytes,
            // Filled in by the driver, which may read the process.
            coordinator_peak_rss_kib: 0,
            agents,
        }
    }
}
