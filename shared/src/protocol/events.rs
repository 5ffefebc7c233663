//! Run events (`events.jsonl`): one JSON object per line with `event`, its fields, `ship`,
//! `step` and `t`, written by the simulator and the coordinator alike.

use serde::{Deserialize, Serialize};

use crate::control::faults::FaultCommand;
use crate::control::graph::ShipId;
use crate::control::ship::{EventAt, ShipEvent};

/// Something that happened during a run; `event` in the JSON line.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Kind {
    /// Reported by a ship: it stopped using an in-link (silent longer than max_age).
    LinkLost { from: ShipId },
    /// Reported by a ship: an in-link it had lost is back.
    LinkRestored { from: ShipId },
    /// Reported by a ship: its live links no longer reach the leader (it holds).
    LeaderPathLost,
    /// Reported by a ship: its live links reach the leader again.
    LeaderPathRegained,
    /// Reported by a ship: it held for `hold_time` without a path and stopped.
    SafeStop,
    /// Reported by a ship: its safety filter changed the law's command (after a second or
    /// more without).
    SafetyEngaged,
    /// Reported by a ship: its safety filter left the commands untouched for a second;
    /// the largest correction of the episode (m/s).
    SafetyReleased { max_correction: f64 },
    /// Reported by a ship: no velocity kept every barrier; it kept clear of land and broke
    /// the ships' barriers least, or stood still.
    SafetyInfeasible,
    /// Reported by a ship: it fell in behind the leader along its wake (`trailing`), or
    /// rejoined the formation.
    FormationTrail { trailing: bool },
    /// The coordinator saw the ship's liveliness token go away.
    ShipDead,
    /// The coordinator has heard nothing from the ship for longer than its silence limit.
    ShipSilent,
    /// A ship that was dead or silent is heard again.
    ShipRejoined,
    /// A live fault command was sent to the fleet.
    FaultCommand { command: FaultCommand },
}

impl From<ShipEvent> for Kind {
    fn from(e: ShipEvent) -> Self {
        match e {
            ShipEvent::LinkLost { from } => Kind::LinkLost { from },
            ShipEvent::LinkRestored { from } => Kind::LinkRestored { from },
            ShipEvent::LeaderPathLost => Kind::LeaderPathLost,
            ShipEvent::LeaderPathRegained => Kind::LeaderPathRegained,
            ShipEvent::SafeStop => Kind::SafeStop,
            ShipEvent::SafetyEngaged => Kind::SafetyEngaged,
            ShipEvent::SafetyReleased { max_correction } => Kind::SafetyReleased { max_correction },
            ShipEvent::SafetyInfeasible => Kind::SafetyInfeasible,
            ShipEvent::FormationTrail { trailing } => Kind::FormationTrail { trailing },
        }
    }
}

/// One line of `events.jsonl`. The fields are declared in the order they are written.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Record {
    #[serde(flatten)]
    pub kind: Kind,
    /// The ship concerned (none for fleet-wide commands).
    pub ship: Option<ShipId>,
    pub step: u64,
    pub t: f64,
}

impl From<EventAt> for Record {
    fn from(e: EventAt) -> Self {
        Self {
            kind: e.event.into(),
            ship: Some(e.ship),
            step: e.step,
            t: e.t,
        }
    }
}

impl Record {
    /// The JSON line (without newline).
    pub fn to_json(&self) -> String {
        // A struct of numbers and enums always serialises.
        serde_json::to_string(self).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::{json, Value};

    #[test]
    fn records_are_one_json_object_with_event_fields_ship_step_and_time() {
        let r = Record::from(EventAt {
            step: 12,
            t: 0.6,
            ship: 3,
            event: ShipEvent::LinkLost { from: 5 },
        });
        assert_eq!(
            r.to_json(),
            r#"{"event":"link_lost","from":5,"ship":3,"step":12,"t":0.6}"#
        );
        let f = Record {
            kind: Kind::FaultCommand {
                command: FaultCommand::Cut { from: 5, to: 3 },
            },
            ship: None,
            step: 0,
            t: 0.0,
        };
        let v: Value = serde_json::from_str(&f.to_json()).unwrap();
        assert_eq!(
            v,
            json!({ "event": "fault_command", "command": { "cut": { "from": 5, "to": 3 } },
                    "ship": null, "step": 0, "t": 0.0 })
        );
        let back: Record = serde_json::from_str(&f.to_json()).unwrap();
        assert_eq!(back, f);
    }
}
