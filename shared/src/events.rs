//! Run events (`events.jsonl`): one JSON object per line with `step`, `t`, `ship` and
//! `event`, written by the simulator and the coordinator alike.

use serde_json::{json, Value};

use crate::faults::FaultCommand;
use crate::graph::ShipId;
use crate::ship::{EventAt, ShipEvent};

/// Something that happened during a run.
#[derive(Debug, Clone, PartialEq)]
pub enum Kind {
    /// Reported by a ship about itself.
    Ship(ShipEvent),
    /// The coordinator saw the ship's liveliness token go away.
    Dead,
    /// The coordinator has heard nothing from the ship for longer than max_age.
    Silent,
    /// A ship that was dead or silent is heard again.
    Rejoined,
    /// A live fault command was sent to the fleet.
    Fault(FaultCommand),
}

/// One line of `events.jsonl`.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    pub step: u64,
    pub t: f64,
    /// The ship concerned (none for fleet-wide commands).
    pub ship: Option<ShipId>,
    pub kind: Kind,
}

impl From<EventAt> for Record {
    fn from(e: EventAt) -> Self {
        Self {
            step: e.step,
            t: e.t,
            ship: Some(e.ship),
            kind: Kind::Ship(e.event),
        }
    }
}

impl Record {
    /// The JSON line (without newline).
    pub fn to_json(&self) -> String {
        let mut v = json!({ "step": self.step, "t": self.t, "ship": self.ship });
        let extra: Value = match &self.kind {
            Kind::Ship(ShipEvent::LinkLost { from }) => {
                json!({ "event": "link_lost", "from": from })
            }
            Kind::Ship(ShipEvent::LinkRestored { from }) => {
                json!({ "event": "link_restored", "from": from })
            }
            Kind::Ship(ShipEvent::LeaderPathLost) => json!({ "event": "leader_path_lost" }),
            Kind::Ship(ShipEvent::LeaderPathRegained) => json!({ "event": "leader_path_regained" }),
            Kind::Ship(ShipEvent::SafeStop) => json!({ "event": "safe_stop" }),
            Kind::Dead => json!({ "event": "ship_dead" }),
            Kind::Silent => json!({ "event": "ship_silent" }),
            Kind::Rejoined => json!({ "event": "ship_rejoined" }),
            Kind::Fault(cmd) => json!({ "event": "fault_command", "command": fault_json(cmd) }),
        };
        if let (Some(obj), Value::Object(more)) = (v.as_object_mut(), extra) {
            obj.extend(more);
        }
        v.to_string()
    }
}

fn fault_json(cmd: &FaultCommand) -> Value {
    match *cmd {
        FaultCommand::Cut { from, to } => json!({ "cut": [from, to] }),
        FaultCommand::Restore { from, to } => json!({ "restore": [from, to] }),
        FaultCommand::Isolate { ship } => json!({ "isolate": ship }),
        FaultCommand::Drop { probability } => json!({ "drop": probability }),
        FaultCommand::RestoreAll => json!("restore_all"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_are_one_json_object_with_step_time_ship_and_event() {
        let r = Record::from(EventAt {
            step: 12,
            t: 0.6,
            ship: 3,
            event: ShipEvent::LinkLost { from: 5 },
        });
        let v: Value = serde_json::from_str(&r.to_json()).unwrap();
        assert_eq!(
            v,
            json!({ "step": 12, "t": 0.6, "ship": 3, "event": "link_lost", "from": 5 })
        );
        let f = Record {
            step: 0,
            t: 0.0,
            ship: None,
            kind: Kind::Fault(FaultCommand::Cut { from: 5, to: 3 }),
        };
        assert!(
            f.to_json().contains(r#""command":{"cut":[5,3]}"#),
            "{}",
            f.to_json()
        );
    }
}
