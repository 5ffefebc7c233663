//! A run: the scenario file validated, the world set up from it, the fleet's steps
//! reassembled from the ships' states, the metrics and the end rule, and the in-process
//! simulator; and the bodies of the fuzz targets, which feed every decoder of outside
//! input arbitrary bytes.

pub mod assemble;
pub mod fuzz;
pub mod metrics;
pub mod scenario;
pub mod sim;
pub mod world;
