//! Pure core of the shoal fleet: maps, distance transform, potential fields, the leader's
//! planner, the communication graph, formation shapes, the consensus law, the ship's
//! control step, scenario files, the set-up of a run, metrics and the in-process simulator.
//!
//! Architecture invariant: nothing here does I/O, spawns tasks, reads clocks or depends on
//! an async runtime or zenoh. Time and randomness come in as arguments.

pub mod assemble;
pub mod consensus;
pub mod decimal;
pub mod dynamics;
pub mod edt;
pub mod events;
pub mod faults;
pub mod field;
pub mod formation;
pub mod graph;
pub mod keys;
pub mod map;
pub mod mask;
pub mod metrics;
pub mod navigation;
pub mod pchip;
pub mod planner;
mod raster;
pub mod record;
pub mod scenario;
pub mod ship;
pub mod sim;
pub mod telemetry;
pub mod tiled;
pub mod wire;
pub mod world;

pub use map::Vec2;
