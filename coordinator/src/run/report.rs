//! What a run over zenoh reports: how it ended, and `summary.json` (the simulator's
//! summary plus the network's figures and each agent's).

use serde::Serialize;
use shared::control::graph::ShipId;
use shared::protocol::wire::{Clock, ShipCounters, WireError};
use shared::run::metrics::{EndRule, Summary};

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum End {
    /// Leader arrived and followers settled.
    Settled,
    MaxSteps,
    /// Every ship stopped on a stop command from someone else (e.g. examples/watch.py).
    StoppedExternally,
    /// Every follower left is in a safe stop: it lost its path to the leader (the leader
    /// died or was cut off) for longer than `hold_time`.
    SafeStop,
    /// No ship is left to record: every one died or fell silent.
    FleetLost,
    Interrupted,
}

impl End {
    /// The name `summary.json` gives it (`settled`, `safe_stop`, ...).
    pub fn name(self) -> &'static str {
        match self {
            End::Settled => "settled",
            End::MaxSteps => "max_steps",
            End::StoppedExternally => "stopped_externally",
            End::SafeStop => "safe_stop",
            End::FleetLost => "fleet_lost",
            End::Interrupted => "interrupted",
        }
    }
}

impl From<EndRule> for End {
    fn from(r: EndRule) -> Self {
        match r {
            EndRule::Settled => End::Settled,
            EndRule::SafeStop => End::SafeStop,
            EndRule::MaxSteps => End::MaxSteps,
        }
    }
}

/// A ship that died during the run, and the step it died at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Death {
    pub ship: ShipId,
    pub step: u64,
}

/// Per-agent figures in `summary.json`.
#[derive(Debug, Serialize)]
pub struct AgentReport {
    pub ship: ShipId,
    #[serde(flatten)]
    pub counters: Option<ShipCounters>,
    /// How the process ended ("running" until it is reaped, "not launched" for ships
    /// started by hand).
    pub exit: String,
}

#[derive(Debug, Serialize)]
pub struct RunSummary {
    #[serde(flatten)]
    pub base: Summary,
    pub run: String,
    pub clock: Clock,
    pub time_warp: f64,
    pub end: End,
    /// Wall time from launching the agents (or from waiting for ships started by hand)
    /// until every ship was alive with the map and the start was sent, in seconds.
    pub launch_to_start_s: f64,
    /// Wall time from the start command to the last recorded step, in seconds.
    pub run_phase_s: f64,
    /// Recorded fleet steps (steps + 1) per second of `run_phase_s`.
    pub fleet_steps_per_s: f64,
    /// State messages published by all ships (their own counts).
    pub messages_sent: u64,
    /// State messages received by the coordinator (those after the final step are not
    /// written to the telemetry). Equal to `messages_sent` when nothing was lost.
    pub messages_received: u64,
    /// Malformed messages seen by the coordinator and the agents.
    pub decode_errors: u64,
    /// Well-formed messages of another run, or whose sender did not match the key.
    pub foreign_messages: u64,
    /// States refused, by the coordinator and by the ships, for implying a jump faster
    /// than any ship of the scenario can move (forgeries).
    pub implausible_states: u64,
    /// Ships that died (liveliness lost, process exited or failed) during the run.
    pub dead_ships: Vec<Death>,
    /// Lines written to events.jsonl.
    pub events: u64,
    /// Telemetry rows that came after their step had been written without them (a cut
    /// link, a frozen ship, a lost state): heard late, or handed over from the ships' own
    /// records; merged into `telemetry.csv` at the end.
    pub late_rows: u64,
    /// Bytes of the ships' record replies (the handover at the end included).
    pub handover_bytes: u64,
    /// The coordinator's own peak resident set size in KiB (0 where unknown).
    pub coordinator_peak_rss_kib: u64,
    pub agents: Vec<AgentReport>,
}

/// The coordinator's own message counters.
#[derive(Debug, Default)]
pub struct Counts {
    pub received: u64,
    pub decode_errors: u64,
    pub foreign: u64,
    pub implausible: u64,
}

impl Counts {
    /// Count a refused message; true for the first few, which are worth a warning.
    pub fn refused(&mut self, error: &WireError) -> bool {
        if error.is_foreign() {
            self.foreign += 1;
        } else {
            self.decode_errors += 1;
        }
        self.decode_errors + self.foreign <= 10
    }
}

#[cfg(test)]
mod tests {
    use super::End;

    #[test]
    fn each_end_is_named_as_summary_json_names_it() {
        for end in [
            End::Settled,
            End::MaxSteps,
            End::StoppedExternally,
            End::SafeStop,
            End::FleetLost,
            End::Interrupted,
        ] {
            assert_eq!(serde_json::to_value(end).unwrap(), end.name());
        }
    }
}
