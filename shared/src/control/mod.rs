//! The law and the ship: the communication graph, the formation shapes and their
//! adaptation, the consensus law, the motion models, the faults judged at a receiver, the
//! safety filter between the law and the model, and the ship as a sans-IO state machine that puts them together.

pub mod consensus;
pub mod corridor;
pub mod dynamics;
pub mod faults;
pub mod formation;
pub mod graph;
pub mod safety;
pub mod sensing;
pub mod ship;
