//! A run: the scenario file validated, the world set up from it, the fleet's steps
//! reassembled from the ships' states, the metrics and the end rule, and the in-process
//! simulator.

pub mod assemble;
pub mod metrics;
pub mod scenario;
pub mod sim;
pub mod world;
