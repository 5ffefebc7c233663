//! What a run leaves besides its telemetry, events and summary: plots, one MCAP log, and
//! the fleet picture the live and replay views share. `run` and `merge` make them from the
//! run's directory after it ended ([`write`]); `simulate` streams the same log as it goes
//! and draws the same plots from the rows it kept (`crate::sink`).

pub mod board;
pub mod cdr;
pub mod data;
pub mod mcap;
pub mod overview;
pub mod plots;
pub mod scene;
pub mod scene_json;
pub mod table;

use std::path::{Path, PathBuf};

use anyhow::Result;
use shared::run::scenario::Scenario;
use shared::run::world::World;

use data::RunData;

/// Write the products of the run in `out` (the plots unless `plots` is false); the files
/// written.
pub fn write(out: &Path, s: &Scenario, world: &World, plots: bool) -> Result<Vec<PathBuf>> {
    let data = RunData::load(out, s.ships())?;
    let mut written = vec![mcap::write(out, s, world, &data)?];
    if plots {
        written.extend(plots::write_all(out, s, world, &data)?);
    }
    Ok(written)
}
