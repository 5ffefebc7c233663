//! The leader's planning on the geometry: gradient descent on the potential, the
//! wavefront fallback, PCHIP smoothing and the timed path the leader sails.

pub mod navigation;
pub mod pchip;
pub mod planner;
