//! How the core steps the ship: the start, the lockstep loop with its patience and the
//! flow-control window, realtime ticks, and the end of a run without its coordinator.

use std::time::Duration;

use shared::protocol::telemetry::LinkSample;
use shared::protocol::wire::Clock;
use tokio::time::Instant;

use super::{Core, Effect, Outcome, Phase, Shore, Start, WINDOW};

impl Core {
    /// Publish (and record) the current state and the events of the step that made it.
    fn publish(&mut self) {
        let s = *self.ship.state();
        self.record.push(s);
        self.counters.sent += 1;
        self.out.push_back(Effect::State(s));
        let events = self.ship.take_events();
        self.record.push_events(&events);
        self.out.extend(events.into_iter().map(Effect::Event));
        if s.step.is_multiple_of(self.plan.sample_every()) && self.ship.in_degree() > 0 {
            let sample = LinkSample {
                step: s.step,
                t: s.t,
                links: self.ship.link_stats(),
            };
            self.record.push_links(sample.clone());
            self.out.push_back(Effect::Links(sample));
        }
    }

    /// The run starts with the coordinator's clock.
    pub(super) fn begin(&mut self, start: Start) {
        self.out.push_back(Effect::Clock(start.clock));
        match start.clock {
            Clock::Lockstep => {
                self.phase = Phase::Lockstep;
                self.publish();
            }
            Clock::Realtime => {
                let period = Duration::from_secs_f64(self.plan.dt / start.time_warp);
                self.out.push_back(Effect::Ticks {
                    t0_unix_ns: start.t0_unix_ns,
                    period,
                    step: self.ship.state().step,
                });
                self.phase = Phase::Realtime { ticked: false };
            }
        }
        self.say(format!("started ({:?} clock)", start.clock));
    }

    /// Move on after messages or a timer: open the gate once every in-neighbour is alive,
    /// and in lockstep compute every step whose inputs are in.
    pub fn advance(&mut self, now: Instant) {
        if let Phase::Gate { start, deadline } = self.phase {
            // Data can outrun subscription propagation at start-up: step 0 waits until
            // every in-neighbour's liveliness token (declared after its subscriptions) is
            // seen.
            let all = self.ship.in_neighbours().all(|j| self.alive.contains(&j));
            if all || now >= deadline {
                self.begin(start);
            }
        }
        if self.phase != Phase::Lockstep {
            return;
        }
        let max = self.plan.max_steps;
        while self.ship.state().step < max
            && self.ship.state().step < self.frontier.saturating_add(WINDOW)
            && self.ship.step().is_some()
        {
            self.publish();
        }
        let step = self.ship.state().step;
        // The patience runs only while the ship waits for its neighbours (not for the
        // coordinator's frontier).
        let blocked = step < max && step < self.frontier.saturating_add(WINDOW);
        self.waiting_since = match self.waiting_since {
            Some((k, since)) if k == step && blocked => Some((k, since)),
            _ => blocked.then_some((step, now)),
        };
    }

    pub(super) fn lockstep_timer(&mut self, now: Instant) {
        if let Some((step, since)) = self.waiting_since {
            if now >= since + self.plan.patience {
                // A message that has not come within the patience is lost (a cut link, a
                // frozen neighbour): step without it.
                self.ship.give_up_waiting();
                self.waiting_since = Some((step, now));
            }
        }
        if let Shore::Gone(since) = self.shore {
            if now >= since + self.plan.orphan_timeout {
                let why = format!(
                    "the coordinator has been gone for {:.0} s: a lockstep run cannot go on without its flow control (stopped at step {})",
                    self.plan.orphan_timeout.as_secs_f64(),
                    self.ship.state().step
                );
                self.done(Outcome::Failed(why));
            }
        }
    }

    /// A realtime tick, `late` periods after its time (0 when on time): the first publishes
    /// the starting state, each later one a step. A ship whose coordinator is gone ends at
    /// the orphan end step.
    pub fn tick(&mut self, late: f64) {
        let Phase::Realtime { ticked } = self.phase else {
            return;
        };
        if !ticked {
            self.phase = Phase::Realtime { ticked: true };
            self.publish();
            return;
        }
        let step = self.ship.state().step;
        if matches!(self.shore, Shore::Gone(_)) && step >= self.plan.orphan_end {
            self.say(format!(
                "the run is over without the coordinator: stopped at step {step}, the end step of a ship on its own"
            ));
            return self.done(Outcome::CompletedAlone);
        }
        if step < self.plan.max_steps {
            self.behind = catch_up(self.behind, late, self.plan.dt);
            self.ship.step_latest_catching_up(self.behind);
            self.publish();
        }
    }
}

/// Simulated seconds a ship catching its clock up allows its neighbours' states beyond
/// `max_age`: the largest lateness of the current burst of late ticks (a tick a whole period behind or more), then a step less at each tick on
/// time, so that the neighbours' own catch-up states have time to come after a stall of
/// the whole machine. On time, nothing.
pub fn catch_up(allowed: f64, late_ticks: f64, dt: f64) -> f64 {
    if late_ticks >= 1.0 {
        allowed.max(late_ticks * dt)
    } else {
        (allowed - dt).max(0.0)
    }
}
