//! `coordinator`: runs a shoal fleet scenario in-process (`simulate`), plans and exports
//! the leader's path and fields (`plan`), or validates a scenario (`check`).

mod cli;
mod files;
mod launch;
mod net;
mod offline;
mod online;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    init_tracing();
    let result = match cli.command {
        cli::Command::Run(args) => run_online(args),
        cli::Command::Fault {
            run,
            prefix,
            connect,
            command,
        } => cli::parse_fault(&command).and_then(|cmd| {
            let keys = shared::keys::Keys::new(&prefix, &run)?;
            let rt = runtime()?;
            rt.block_on(async { net::send_fault(&connect, &keys, &run, cmd).await })?;
            rt.shutdown_timeout(std::time::Duration::from_millis(500));
            eprintln!("coordinator: sent {cmd:?} to run {run:?}");
            Ok(ExitCode::SUCCESS)
        }),
        cli::Command::Router { listen, lease_ms } => runtime().and_then(|rt| {
            rt.block_on(async { net::router(&listen, lease_ms, online::shutdown_signal()).await })?;
            rt.shutdown_timeout(std::time::Duration::from_millis(500));
            Ok(ExitCode::SUCCESS)
        }),
        command => offline::run(cli::Cli { command }).map(|()| ExitCode::SUCCESS),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| anyhow::anyhow!("cannot start the async runtime: {e}"))
}

fn run_online(args: cli::RunArgs) -> anyhow::Result<ExitCode> {
    let runtime = runtime()?;
    let end = runtime.block_on(async { online::run(args, online::shutdown_signal()).await })?;
    // Leave no zenoh task behind.
    runtime.shutdown_timeout(std::time::Duration::from_millis(500));
    Ok(match end {
        online::End::Interrupted => ExitCode::from(130),
        _ => ExitCode::SUCCESS,
    })
}

fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
}
