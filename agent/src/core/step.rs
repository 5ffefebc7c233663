//! How the core steps the ship: the start, the lockstep loop with its patience and the
//! flow-control window, the realtime schedule, and the end of a run without its
//! coordinator.

use std::time::{Duration, Instant};

use shared::protocol::telemetry::LinkSample;
use shared::protocol::wire::{Clock, Sea};

use shared::control::sensing::{heard_tiles, tile_of, Tile};

use super::{Core, Effect, Now, Outcome, Phase, Shore, Start, WINDOW};

impl Core {
    /// Publish (and record) the current state and the events of the step that made it.
    fn publish(&mut self) {
        let s = *self.ship.state();
        self.record.push(s);
        self.counters.sent += 1;
        if let Some(sea) = self.sea.as_mut() {
            let tiles = heard_tiles(s.pos, sea.width);
            if tiles != sea.watched {
                sea.watched = tiles.clone();
                self.out.push_back(Effect::WatchSea(tiles));
            }
        }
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
    pub(super) fn begin(&mut self, start: Start, now: Now) {
        self.out.push_back(Effect::Clock(start.clock));
        match start.clock {
            Clock::Lockstep => {
                self.phase = Phase::Lockstep;
                self.publish();
            }
            Clock::Realtime => {
                let period = Duration::from_secs_f64(self.plan.dt / start.time_warp);
                let due = first_due(start.t0_unix_ns, period, self.ship.state().step, now);
                self.phase = Phase::Realtime {
                    due,
                    period,
                    published: false,
                };
            }
        }
        self.say(format!("started ({:?} clock)", start.clock));
    }

    /// Move on after an input or a timeout: open the gate once every in-neighbour is
    /// alive, and in lockstep compute every step whose inputs are in.
    pub(super) fn advance(&mut self, now: Now) {
        if let Phase::Gate { start, deadline } = self.phase {
            // Data can outrun subscription propagation at start-up: step 0 waits until
            // every in-neighbour's liveliness token (declared after its subscriptions) is
            // seen.
            let all = self.ship.in_neighbours().all(|j| self.alive.contains(&j));
            if all || now.at >= deadline {
                self.begin(start, now);
            }
        }
        if self.phase != Phase::Lockstep {
            return;
        }
        let max = self.plan.max_steps;
        while self.ship.state().step < max
            && self.ship.state().step < self.frontier.saturating_add(WINDOW)
            && self.sensed_ready()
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
            _ => blocked.then_some((step, now.at)),
        };
    }

    pub(super) fn lockstep_timeout(&mut self, now: Instant) {
        if let Some((step, since)) = self.waiting_since {
            if now >= since + self.plan.patience {
                // A message that has not come within the patience is lost (a cut link, a
                // frozen neighbour): step without it.
                self.ship.give_up_waiting();
                self.waiting_since = Some((step, now));
                if let Some(sea) = self.sea.as_mut().filter(|sea| sea.sensed != Some(step)) {
                    sea.sensed = Some(step);
                    sea.missed += 1;
                    if sea.missed == 1 {
                        self.say(format!(
                            "no sea-area picture of step {step} within the patience: sensing from the last states heard (said once)"
                        ));
                    }
                }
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

    /// A sea-area picture: sensed at once in realtime; in lockstep kept for its step.
    pub(super) fn sea(&mut self, tile: Tile, sea: Sea) {
        let Some(sensing) = self.sea.as_mut() else {
            return;
        };
        self.counters.sea_pictures += 1;
        self.counters.sea_states += sea.states.len() as u64;
        if matches!(self.phase, Phase::Realtime { .. }) {
            for s in sea.states {
                self.ship.sense(s);
            }
            return;
        }
        let k = self.ship.state().step;
        let step = sea.step;
        if step >= k && sensing.sensed.is_none_or(|d| step > d) {
            sensing
                .pending
                .retain(|(t, p)| (p.step, *t) != (step, tile));
            sensing.pending.push((tile, sea));
        }
    }

    /// Lockstep: whether the ship has sensed for its current step, taking its tile's
    /// picture of the step when it has come: the same ships within `sensing_range` as the
    /// simulator hands it, in the same order. A step within a quiet picture's promise
    /// needs none: no ship is near enough to matter to the filter, with or without them.
    fn sensed_ready(&mut self) -> bool {
        let Some(sensing) = self.sea.as_mut() else {
            return true;
        };
        let k = self.ship.state().step;
        if sensing.sensed == Some(k) {
            return true;
        }
        if sensing.quiet_until.is_some_and(|q| k <= q) {
            sensing.sensed = Some(k);
            sensing.pending.retain(|(_, p)| p.step > k);
            self.ship.clear_sensed();
            return true;
        }
        let tile = tile_of(self.ship.state().pos, sensing.width);
        let Some(i) = (sensing.pending.iter()).position(|(t, p)| (p.step, *t) == (k, tile)) else {
            return false;
        };
        let (_, sea) = sensing.pending.swap_remove(i);
        sensing.pending.retain(|(_, p)| p.step > k);
        sensing.sensed = Some(k);
        sensing.quiet_until = Some(k + sea.quiet as u64);
        self.ship.clear_sensed();
        for s in sea.states {
            self.ship.sense(s);
        }
        true
    }

    /// A realtime step's time has come (it is `now`): the first publishes the starting
    /// state, each later one a step. One at a time: a late ship makes its steps up at once,
    /// one timeout each, so that what it hears in between is taken between them. A ship
    /// whose coordinator is gone ends at the orphan end step.
    pub(super) fn realtime_step(&mut self, now: Instant) {
        let Phase::Realtime {
            due,
            period,
            published,
        } = self.phase
        else {
            return;
        };
        let behind = now.saturating_duration_since(due);
        self.late.record(behind);
        self.phase = Phase::Realtime {
            due: due + period,
            period,
            published: true,
        };
        if !published {
            self.publish();
            return;
        }
        // How many periods late it is (0 when on time).
        let late = behind.as_secs_f64() / period.as_secs_f64();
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

/// When a ship at step `step` starts its realtime schedule (publishing that state):
/// `t0_unix_ns + step * period` as an instant of the monotonic clock, or at once if that is
/// past (a ship that joined late starts its schedule then, and that first offset is not
/// counted as lateness).
fn first_due(t0_unix_ns: u64, period: Duration, step: u64, now: Now) -> Instant {
    let first = t0_unix_ns as f64 + step as f64 * period.as_nanos() as f64;
    let now_ns = now.unix_ns as f64;
    if first >= now_ns {
        now.at + Duration::from_nanos((first - now_ns) as u64)
    } else {
        now.at
    }
}

/// Simulated seconds a ship catching its clock up allows its neighbours' states beyond
/// `max_age`: the largest lateness of the current burst of late steps (a step a whole
/// period behind or more), then a step less at each step on time, so that the neighbours'
/// own catch-up states have time to come after a stall of the whole machine. On time,
/// nothing.
pub fn catch_up(allowed: f64, late_periods: f64, dt: f64) -> f64 {
    if late_periods >= 1.0 {
        allowed.max(late_periods * dt)
    } else {
        (allowed - dt).max(0.0)
    }
}
