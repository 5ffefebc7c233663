//! Pure core of the shoal fleet: maps, distance transform, potential fields, the leader's
//! planner, the communication graph, formation shapes, the consensus law, the ship's
//! control step, the wire format, scenario files, the set-up of a run, metrics and the
//! in-process simulator.
//!
//! Architecture invariant: nothing here does I/O, spawns tasks, reads clocks or depends on
//! an async runtime or zenoh. Time and randomness come in as arguments.
//!
//! # Layout
//!
//! Five layers, from the ground up; a module uses only its own layer and those below it
//! (`tests/tests/layout.rs` reads every `use crate::` and rejects an edge back up):
//!
//! 1. [`geometry`] — the grid map and its land mask ([`geometry::map`],
//!    [`geometry::mask`]), the exact distance transform ([`geometry::edt`]) and the
//!    potential fields in tiles ([`geometry::field`], [`geometry::tiled`]).
//! 2. [`planning`] — the leader's path: descent on the potential
//!    ([`planning::planner`]), the wavefront fallback ([`planning::navigation`]), PCHIP
//!    ([`planning::pchip`]).
//! 3. [`control`] — the law and the ship: the graph ([`control::graph`]), the shapes and
//!    the adaptive deviation ([`control::formation`]), eq. 3.10
//!    ([`control::consensus`]), the motion models ([`control::dynamics`]), the faults
//!    judged at a receiver ([`control::faults`]) and the sans-IO ship
//!    ([`control::ship`]).
//! 4. [`protocol`] — what crosses a process boundary: keys, messages and their codec,
//!    a ship's record, the telemetry and event formats.
//! 5. [`run`] — the scenario file, the world set up from it, the fleet's steps
//!    reassembled, the metrics and the end rule, and the simulator.
//!
//! The order is also stated as data, [`LAYERS`], which the layout test reads.

pub mod control;
pub mod geometry;
pub mod planning;
pub mod protocol;
pub mod run;

pub use geometry::map::Vec2;

/// The layers from the ground up (see the Layout section above).
pub const LAYERS: [&str; 5] = ["geometry", "planning", "control", "protocol", "run"];
