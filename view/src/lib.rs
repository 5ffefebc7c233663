//! What reads a run and shows it: the plots, the MCAP log for Foxglove, the scene, the
//! fleet picture (the board) and the live and replay web views. `coordinator run` and
//! `merge` make the products from the run's directory after it ended ([`write()`]);
//! `coordinator simulate` streams the same log as it goes ([`mcap::Stream`]) and draws the
//! same plots from the rows it kept. The coordinator keeps the command line, the run and
//! the network; nothing here opens a zenoh session.

pub mod board;
pub mod cdr;
pub mod data;
pub mod mcap;
pub mod overview;
pub mod plots;
pub mod scene;
pub mod table;
pub mod web;

use std::path::{Path, PathBuf};

use anyhow::Result;
use shared::run::scenario::Scenario;
use shared::run::world::World;

use data::RunData;

/// Write the products of the run in `out` (the plots unless `plots` is false); the files
/// written, and the run's data as read from them, for anything else made of it.
pub fn write(
    out: &Path,
    s: &Scenario,
    world: &World,
    plots: bool,
) -> Result<(Vec<PathBuf>, RunData)> {
    let data = RunData::load(out, s.ships())?;
    let mut written = vec![mcap::write(out, s, world, &data)?];
    if plots {
        written.extend(plots::write_all(out, s, world, &data)?);
    }
    Ok((written, data))
}
