//! Launching and reaping agent processes.

use std::path::{Path, PathBuf};
use std::process::{ExitStatus, Stdio};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use shared::control::graph::ShipId;
use tokio::process::{Child, Command};

/// The agent binary: `--agent-bin`, else `agent` next to this executable.
pub fn agent_binary(explicit: Option<&Path>) -> Result<PathBuf> {
    let path = match explicit {
        Some(p) => p.to_path_buf(),
        None => std::env::current_exe()
            .context("cannot locate the coordinator executable")?
            .with_file_name(format!("agent{}", std::env::consts::EXE_SUFFIX)),
    };
    if !path.is_file() {
        bail!(
            "agent binary {} not found: build it (`cargo build --release -p agent`) or pass --agent-bin",
            path.display()
        );
    }
    Ok(path)
}

/// A launched agent.
pub struct Launched {
    pub ship: ShipId,
    pub child: Child,
    pub log: PathBuf,
}

/// Start one agent with its output in `log`.
pub fn spawn(bin: &Path, args: &[String], ship: ShipId, log: PathBuf) -> Result<Launched> {
    let out =
        std::fs::File::create(&log).with_context(|| format!("cannot create {}", log.display()))?;
    let err = out
        .try_clone()
        .with_context(|| format!("cannot create {}", log.display()))?;
    let child = Command::new(bin)
        .args(args)
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err)
        .kill_on_drop(true)
        .spawn()
        .with_context(|| format!("cannot start {} for ship {ship}", bin.display()))?;
    Ok(Launched { ship, child, log })
}

/// The last lines of an agent's log, for error messages.
pub fn log_tail(log: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

/// Wait up to `grace` for every agent to exit, then kill the rest. Returns each ship's
/// exit status (None if it had to be killed).
pub async fn reap(agents: &mut [Launched], grace: Duration) -> Vec<(ShipId, Option<ExitStatus>)> {
    let deadline = tokio::time::Instant::now() + grace;
    let mut out = Vec::new();
    for a in agents.iter_mut() {
        let status = match tokio::time::timeout_at(deadline, a.child.wait()).await {
            Ok(Ok(s)) => Some(s),
            _ => {
                let _ = a.child.kill().await;
                None
            }
        };
        out.push((a.ship, status));
    }
    out
}
