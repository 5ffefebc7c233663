//! `coordinator`: everything about a shoal fleet scenario but being a ship. `simulate` runs
//! it in one process, `plan` exports the leader's path and fields, `check` validates it,
//! `run` runs it over zenoh with one `agent` process per ship, `router` is a bare zenoh
//! router for fleets that share one, `fault` sends a live fault command to a running
//! fleet, `merge` rebuilds a run from the ships' records, `view` replays a finished run
//! in the browser, `sweep` runs a study of many in-process runs and `chart` crops and
//! rasterises a land chart in lon/lat.

mod chart;
mod cli;
mod compose;
mod files;
mod generate;
mod geo;
mod landfile;
mod launch;
mod merge;
mod net;
mod offline;
mod run;
mod secure;
mod sink;
mod sweep;

use std::process::ExitCode;
use std::time::Duration;

use anyhow::{anyhow, Result};
use clap::Parser;
use shoal_io::signal::shutdown_signal;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    shoal_io::logging::init("warn", cli.log_format);
    let result = match cli.command {
        cli::Command::Run(args) => on_runtime(|| async {
            Ok(match run::run(*args, shutdown_signal()).await? {
                run::End::Interrupted => ExitCode::from(130),
                _ => ExitCode::SUCCESS,
            })
        }),
        cli::Command::Fault {
            run,
            prefix,
            connect,
            zenoh_config,
            command,
        } => cli::parse_fault(&command).and_then(|cmd| {
            let keys = shared::protocol::keys::Keys::new(&prefix, &run)?;
            on_runtime(|| async {
                net::send_fault(&connect, &keys, &run, cmd, zenoh_config.as_deref()).await?;
                shoal_io::say!("coordinator: sent {cmd:?} to run {run:?}");
                Ok(ExitCode::SUCCESS)
            })
        }),
        cli::Command::Router {
            listen,
            lease_ms,
            block_ms,
        } => on_runtime(|| async {
            net::router(&listen, lease_ms, block_ms, shutdown_signal()).await?;
            Ok(ExitCode::SUCCESS)
        }),
        cli::Command::View { dir, serve } => on_runtime(|| async {
            shoal_view::web::replay::view(&dir, serve, shutdown_signal()).await?;
            Ok(ExitCode::SUCCESS)
        }),
        cli::Command::Sweep(args) => sweep::run(*args),
        command => offline::run(command).map(|()| ExitCode::SUCCESS),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            shoal_io::say!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Run `f` on a multi-threaded runtime, then leave no zenoh task behind.
fn on_runtime<F, Fut>(f: F) -> Result<ExitCode>
where
    F: FnOnce() -> Fut,
    Fut: std::future::Future<Output = Result<ExitCode>>,
{
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| anyhow!("cannot start the async runtime: {e}"))?;
    let result = runtime.block_on(f());
    runtime.shutdown_timeout(Duration::from_millis(500));
    result
}
