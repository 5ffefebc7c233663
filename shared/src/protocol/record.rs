//! A ship's own record: every state it computed and every event it reported, in step
//! order, as MOOS-IvP vehicles keep their alog. The agent keeps one and answers the
//! coordinator's handover queries from it; nothing here touches a disk.

use serde::{Deserialize, Serialize};

use crate::control::graph::ShipId;
use crate::control::ship::{EventAt, ShipState};
use crate::protocol::telemetry::LinkSample;
use crate::protocol::wire::{
    RecordMsg, RecordQuery, RecordedEvent, RecordedState, ShipCounters, StateMsg, RECORD_CHUNK,
};

/// `ship.json` of a ship's record directory: whose record it is, and how its run went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShipMeta {
    pub run: String,
    pub ship: ShipId,
    /// The scenario's name.
    pub scenario: String,
    pub clock: Option<crate::protocol::wire::Clock>,
    /// How the agent ended (once it has).
    pub outcome: Option<String>,
    /// Its final counters (once it has ended).
    pub counters: Option<ShipCounters>,
}

/// The states, events and link samples of one ship.
#[derive(Debug, Clone, Default)]
pub struct ShipRecord {
    states: Vec<ShipState>,
    events: Vec<EventAt>,
    links: Vec<LinkSample>,
}

impl ShipRecord {
    /// Add a state; a state not after the last one replaces the tail from its step on (a
    /// ship that resumes at an earlier step), so steps stay increasing.
    pub fn push(&mut self, s: ShipState) {
        if self.states.last().is_some_and(|l| l.step >= s.step) {
            let keep = self.states.partition_point(|x| x.step < s.step);
            self.states.truncate(keep);
        }
        self.states.push(s);
    }

    pub fn push_events(&mut self, events: &[EventAt]) {
        self.events.extend_from_slice(events);
    }

    pub fn push_links(&mut self, sample: LinkSample) {
        self.links.push(sample);
    }

    pub fn states(&self) -> &[ShipState] {
        &self.states
    }

    pub fn events(&self) -> &[EventAt] {
        &self.events
    }

    fn events_in(&self, from: u64, to: u64) -> Vec<RecordedEvent> {
        (self.events.iter())
            .filter(|e| (from..=to).contains(&e.step))
            .map(|e| RecordedEvent {
                step: e.step,
                t: e.t,
                event: e.event,
            })
            .collect()
    }

    /// The answer to a query; `counters` goes with `Final`.
    pub fn answer(&self, q: RecordQuery, counters: impl FnOnce() -> ShipCounters) -> RecordMsg {
        match q {
            RecordQuery::Steps { from, to } => {
                let start = self.states.partition_point(|s| s.step < from);
                let within = self.states[start..].iter().take_while(|s| s.step <= to);
                let states: Vec<RecordedState> = within
                    .take(RECORD_CHUNK)
                    .map(|s| RecordedState {
                        step: s.step,
                        t: s.t,
                        state: StateMsg::from_state(s),
                    })
                    .collect();
                let end = states.last().map_or(to, |s| s.step);
                let more = states.len() == RECORD_CHUNK
                    && self
                        .states
                        .get(start + RECORD_CHUNK)
                        .is_some_and(|s| s.step <= to);
                let end = if more { end } else { to };
                RecordMsg {
                    events: self.events_in(from, end),
                    states,
                    counters: None,
                    links: Vec::new(),
                    more,
                }
            }
            RecordQuery::Final { at_step } => RecordMsg {
                states: Vec::new(),
                events: self.events_in(0, at_step),
                counters: Some(counters()),
                links: (self.links.iter())
                    .filter(|l| l.step <= at_step)
                    .cloned()
                    .collect(),
                more: false,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::ship::ShipEvent;
    use crate::geometry::map::Vec2;

    fn st(step: u64) -> ShipState {
        ShipState {
            step,
            t: step as f64 * 0.1,
            ..ShipState::at_rest(2, Vec2::new(step as f64, 0.0), Vec2::zeros())
        }
    }

    #[test]
    fn steps_come_in_chunks_with_the_events_of_their_range() {
        let mut r = ShipRecord::default();
        for k in 0..5000 {
            r.push(st(k));
        }
        let lost = |step| EventAt {
            step,
            t: 0.0,
            ship: 2,
            event: ShipEvent::LinkLost { from: 1 },
        };
        r.push_events(&[lost(10), lost(2500), lost(4500)]);
        for step in [0, 2000, 4000] {
            r.push_links(LinkSample {
                step,
                t: 0.0,
                links: Vec::new(),
            });
        }
        let a = r.answer(
            RecordQuery::Steps {
                from: 100,
                to: 4999,
            },
            Default::default,
        );
        assert_eq!(a.states.len(), RECORD_CHUNK);
        assert_eq!(
            (a.states[0].step, a.states.last().unwrap().step),
            (100, 2099)
        );
        assert!(a.more);
        assert!(a.events.is_empty(), "no event in 100..=2099");
        let b = r.answer(
            RecordQuery::Steps {
                from: 2100,
                to: 4999,
            },
            Default::default,
        );
        assert_eq!(b.states.len(), 2000);
        assert_eq!(b.events.len(), 1);
        let c = r.answer(
            RecordQuery::Steps {
                from: 4100,
                to: 4999,
            },
            Default::default,
        );
        assert!(!c.more && c.states.len() == 900 && c.events.len() == 1);
        let f = r.answer(RecordQuery::Final { at_step: 3000 }, || ShipCounters {
            sent: 7,
            ..Default::default()
        });
        assert_eq!(f.events.len(), 2);
        assert_eq!(f.counters.unwrap().sent, 7);
        assert_eq!(f.links.len(), 2, "the samples up to the end");
    }

    #[test]
    fn a_state_at_an_earlier_step_replaces_the_tail() {
        let mut r = ShipRecord::default();
        for k in 0..10 {
            r.push(st(k));
        }
        r.push(st(4));
        let steps: Vec<u64> = r.states().iter().map(|s| s.step).collect();
        assert_eq!(steps, vec![0, 1, 2, 3, 4]);
    }
}
