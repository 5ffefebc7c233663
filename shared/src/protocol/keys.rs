//! The zenoh key space of a run, in one place:
//!
//! | key | what |
//! | --- | --- |
//! | `<prefix>/<run>/ship/<id>/state` | a ship's state every step ([`crate::protocol::wire::StateMsg`]) |
//! | `<prefix>/<run>/ship/<id>/alive` | a ship's liveliness token |
//! | `<prefix>/<run>/ship/<id>/record` | a ship's queryable: its own record ([`crate::protocol::wire::RecordMsg`]) |
//! | `<prefix>/<run>/map` | the coordinator's map queryable ([`crate::protocol::wire::MapMsg`]) |
//! | `<prefix>/<run>/control` | start, stop, flow control ([`crate::protocol::wire::ControlMsg`]) |
//! | `<prefix>/<run>/events/<id>` | a ship's events: ready, failed, link and leader-path changes, link counters ([`crate::protocol::wire::EventMsg`]) |
//! | `<prefix>/<run>/coordinator/alive` | the coordinator's liveliness token |
//! | `<prefix>/<run>/sea/<col>_<row>` | the coordinator's picture of a sea-area tile each recorded step, for sensing ([`crate::protocol::wire::SeaMsg`]) |
//! | `<prefix>/<run>/status/<id>` | the coordinator's status queryable for rejoining ships ([`crate::protocol::wire::StatusMsg`]) |

use crate::control::graph::ShipId;

/// Default key prefix.
pub const DEFAULT_PREFIX: &str = "shoal";

/// Why a prefix or run id cannot be used in a key expression.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KeyError {
    #[error("{what} {value:?} must be 1-64 characters of letters, digits, '-', '_' or '.'")]
    Invalid { what: &'static str, value: String },
}

fn check(what: &'static str, value: &str) -> Result<(), KeyError> {
    let ok = !value.is_empty()
        && value.len() <= 64
        && value
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        && value != "."
        && value != "..";
    if ok {
        Ok(())
    } else {
        Err(KeyError::Invalid {
            what,
            value: value.to_string(),
        })
    }
}

/// Key expressions of one run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    base: String,
}

impl Keys {
    pub fn new(prefix: &str, run: &str) -> Result<Self, KeyError> {
        check("key prefix", prefix)?;
        check("run id", run)?;
        Ok(Self {
            base: format!("{prefix}/{run}"),
        })
    }

    pub fn state(&self, ship: ShipId) -> String {
        format!("{}/ship/{ship}/state", self.base)
    }
    /// Every ship's state (the coordinator's telemetry subscription).
    pub fn all_states(&self) -> String {
        format!("{}/ship/*/state", self.base)
    }
    /// A ship's own record (its queryable, for the coordinator's handover).
    pub fn record(&self, ship: ShipId) -> String {
        format!("{}/ship/{ship}/record", self.base)
    }
    pub fn alive(&self, ship: ShipId) -> String {
        format!("{}/ship/{ship}/alive", self.base)
    }
    pub fn all_alive(&self) -> String {
        format!("{}/ship/*/alive", self.base)
    }
    pub fn map(&self) -> String {
        format!("{}/map", self.base)
    }
    pub fn control(&self) -> String {
        format!("{}/control", self.base)
    }
    /// A ship's events (one key per ship, so that access control can say who may say what).
    pub fn events(&self, ship: ShipId) -> String {
        format!("{}/events/{ship}", self.base)
    }
    /// Every ship's events (the coordinator's subscription).
    pub fn all_events(&self) -> String {
        format!("{}/events/*", self.base)
    }
    /// A sea-area tile's picture (`col`, `row` of `safety.sensing_range`-wide squares).
    pub fn sea(&self, (col, row): (i32, i32)) -> String {
        format!("{}/sea/{col}_{row}", self.base)
    }
    /// Every sea-area tile (for access control rules).
    pub fn all_sea(&self) -> String {
        format!("{}/sea/*", self.base)
    }
    /// Everything of this run (for access control rules).
    pub fn all(&self) -> String {
        format!("{}/**", self.base)
    }
    pub fn coordinator_alive(&self) -> String {
        format!("{}/coordinator/alive", self.base)
    }
    pub fn status(&self, ship: ShipId) -> String {
        format!("{}/status/{ship}", self.base)
    }
    /// Every ship's status key (the coordinator's queryable).
    pub fn all_status(&self) -> String {
        format!("{}/status/*", self.base)
    }
    /// The ship id of a status key of this run.
    pub fn status_ship(&self, key: &str) -> Option<ShipId> {
        key.strip_prefix(&self.base)?
            .strip_prefix("/status/")?
            .parse()
            .ok()
    }

    /// The ship id of an events key of this run.
    pub fn events_ship(&self, key: &str) -> Option<ShipId> {
        key.strip_prefix(&self.base)?
            .strip_prefix("/events/")?
            .parse()
            .ok()
    }

    /// The ship id in a `.../ship/<id>/<leaf>` key of this run.
    pub fn ship_of(&self, key: &str, leaf: &str) -> Option<ShipId> {
        let rest = key.strip_prefix(&self.base)?.strip_prefix("/ship/")?;
        let (id, tail) = rest.split_once('/')?;
        (tail == leaf).then(|| id.parse().ok()).flatten()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_follow_the_documented_layout() {
        let k = Keys::new("shoal", "r1").unwrap();
        assert_eq!(k.state(3), "shoal/r1/ship/3/state");
        assert_eq!(k.all_states(), "shoal/r1/ship/*/state");
        assert_eq!(k.alive(5), "shoal/r1/ship/5/alive");
        assert_eq!(k.record(5), "shoal/r1/ship/5/record");
        assert_eq!(k.map(), "shoal/r1/map");
        assert_eq!(k.control(), "shoal/r1/control");
        assert_eq!(k.events(2), "shoal/r1/events/2");
        assert_eq!(k.all_events(), "shoal/r1/events/*");
        assert_eq!(k.status(4), "shoal/r1/status/4");
        assert_eq!(k.status_ship("shoal/r1/status/4"), Some(4));
        assert_eq!(k.status_ship("shoal/r2/status/4"), None);
        assert_eq!(k.ship_of("shoal/r1/ship/12/state", "state"), Some(12));
        assert_eq!(k.ship_of("shoal/r1/ship/12/alive", "state"), None);
        assert_eq!(k.ship_of("shoal/r2/ship/12/state", "state"), None);
        assert_eq!(k.ship_of("shoal/r1/ship/x/state", "state"), None);
    }

    #[test]
    fn run_ids_that_would_break_key_expressions_are_rejected() {
        for bad in ["", "a/b", "a*", "$x", "a b", "..", &"x".repeat(65)] {
            assert!(Keys::new("shoal", bad).is_err(), "{bad:?}");
        }
        assert!(Keys::new("my-fleet_2.0", "run-7").is_ok());
    }
}
