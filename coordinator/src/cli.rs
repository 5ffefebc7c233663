//! Command-line interface of the coordinator.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

/// Coordinated path planning for a fleet of unmanned surface ships (potential-field leader
/// path, consensus formation tracking with adaptive deviations).
#[derive(Debug, Parser)]
#[command(name = "coordinator", version)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a scenario in one process (every ship's step over an in-memory bus).
    ///
    /// Writes DIR/telemetry.csv (one row per ship per step: step,t,ship,x,y,vx,vy,dx,dy,
    /// ddx,ddy; ships 1..n are followers, n+1 the leader), DIR/summary.json (outcome,
    /// clearances, collisions, separations, formation error, per-ship figures) and
    /// DIR/path.csv (the leader's timed path). Exits 0 when the run completed, whatever
    /// its outcome; non-zero on bad input.
    Simulate {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
    },
    /// Plan the leader's path and export the fields.
    ///
    /// Writes DIR/path.csv (t,x,y,vx,vy at every dt), DIR/raw_path.csv (the gradient-descent
    /// points), DIR/waypoints.csv, DIR/distance.npy (float32 [rows, cols], image row order,
    /// metres to the nearest land, inf when the map has no land) and DIR/potential.npy (the
    /// total potential, same layout).
    Plan {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
    },
    /// Validate a scenario and print what it contains (ships, graph, shapes, map).
    Check {
        /// Scenario file (TOML).
        scenario: PathBuf,
    },
}
