//! The ground floor: the map, its land mask, the exact distance to land and the potential
//! fields the leader plans on and the followers feel. Nothing here knows of ships.

pub mod chart;
pub mod edt;
pub mod field;
pub mod map;
pub mod mask;
pub mod tiled;
