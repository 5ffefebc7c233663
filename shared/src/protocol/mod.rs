//! What crosses a process boundary: the zenoh key space, the messages and their codec,
//! a ship's own record and its answers, the telemetry and event files' formats.

pub mod decimal;
pub mod events;
pub mod keys;
pub mod record;
pub mod telemetry;
pub mod wire;
