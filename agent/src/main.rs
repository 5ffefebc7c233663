//! `agent`: one ship of a shoal fleet as its own process. It fetches the map from the
//! coordinator over zenoh, hears only its in-neighbours, runs the shared ship step,
//! publishes its state every step and keeps its own record.

mod cli;
mod core;
mod identity;
mod logbook;
mod lookahead;
mod net;
mod run;

use core::Outcome;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Args::parse();
    shoal_io::logging::init("warn,agent=info", args.log_format);
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            shoal_io::say!("error: cannot start the async runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    let outcome =
        runtime.block_on(async { run::run(args, shoal_io::signal::shutdown_signal()).await });
    // Do not wait for zenoh's background tasks.
    runtime.shutdown_timeout(std::time::Duration::from_millis(200));
    match outcome {
        Ok(Outcome::Completed | Outcome::CompletedAlone) => ExitCode::SUCCESS,
        Ok(Outcome::Interrupted) => {
            shoal_io::say!("agent: interrupted, shut down cleanly");
            ExitCode::from(130)
        }
        Ok(Outcome::Failed(why)) => {
            shoal_io::say!("error: {why}");
            ExitCode::FAILURE
        }
        Err(e) => {
            shoal_io::say!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
