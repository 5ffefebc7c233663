//! `agent`: one ship of a shoal fleet as its own process. It fetches the map from the
//! coordinator over zenoh, hears only its in-neighbours, runs the shared ship step and
//! publishes its state every step.

mod cli;
mod net;
mod run;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Args::parse();
    shoal_io::logging::init("warn,agent=info");
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    let outcome =
        runtime.block_on(async { run::run(args, shoal_io::signal::shutdown_signal()).await });
    // Do not wait for zenoh's background tasks.
    runtime.shutdown_timeout(std::time::Duration::from_millis(200));
    match outcome {
        Ok(run::Outcome::Completed) => ExitCode::SUCCESS,
        Ok(run::Outcome::Interrupted) => {
            eprintln!("agent: interrupted, shut down cleanly");
            ExitCode::from(130)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
