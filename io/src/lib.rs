//! The I/O side that the binaries, the end-to-end tests and the benches share: how a zenoh
//! session is configured (multicast scouting off, loopback by default), the few session
//! helpers every side needs, shutdown signals, the wall clock, logging and process
//! figures. The pure core stays in `shared`; nothing here knows the control law.

pub mod clock;
pub mod logging;
pub mod process;
pub mod session;
pub mod signal;
pub mod zconfig;

pub use zconfig::{config, Mode, Retry, ZenohOpts};
