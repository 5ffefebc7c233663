//! `coordinator compose`: a docker-compose file for any scenario. One coordinator service
//! (router, recorder, live view, the telemetry volume) and one service per ship running
//! `agent` with its id and explicit endpoints, laid out by the same code as `run
//! --no-launch --host ...`, on a user-defined network. With `--secure`, each service
//! mounts its own identity only.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{bail, Context, Result};
use clap::Parser;
use shared::control::graph::ShipId;

use crate::cli::{Cli, Command};
use crate::run::setup::Setup;
use crate::secure::{self, Secrets};

/// Where the scenario's directory, the secrets and the outputs are inside the containers.
const SCENARIO_DIR: &str = "/shoal/scenario";
const SECRETS_DIR: &str = "/secrets";
const RUNS_DIR: &str = "/runs";
const RECORD_DIR: &str = "/records";
const ROUTER_PORT: u16 = 7447;
const PEER_PORT: u16 = 7448;
const WEB_PORT: u16 = 8080;

/// What `coordinator compose` was asked for.
pub struct Request<'a> {
    pub scenario: &'a Path,
    /// The image both binaries are in; built from the repository's Dockerfile unless
    /// given.
    pub image: Option<&'a str>,
    pub secure: bool,
    /// The secrets directory on the host, relative to the compose file.
    pub secrets: &'a str,
    /// `run`'s clock arguments.
    pub clock: &'a [String],
}

/// A YAML scalar: JSON's string quoting is valid YAML.
fn q(s: &str) -> String {
    serde_json::to_string(s).unwrap_or_default()
}

fn list(words: &[String]) -> String {
    let quoted: Vec<String> = words.iter().map(|w| q(w)).collect();
    format!("[{}]", quoted.join(", "))
}

/// The compose file for `req`.
pub fn compose(req: &Request) -> Result<String> {
    let (file, dir) = scenario_place(req.scenario)?;
    let inside = format!("{SCENARIO_DIR}/{file}");
    // The coordinator's command, parsed by `run` itself so that the ships' endpoints are
    // laid out exactly as `run --no-launch --host` lays them out.
    let mut loaded = crate::files::load(req.scenario)?;
    let ships = loaded.scenario.ships();
    let run_id = std::mem::take(&mut loaded.scenario.name);
    let words = run_words(req, &inside, &run_id, ships);
    let setup = host_setup(req, &words, ships)?;
    let services = Services {
        req,
        dir,
        inside,
        run_id,
    };
    let mut y = String::new();
    push_header(&mut y, req, ships);
    services.coordinator(&mut y, words);
    for id in 1..=ships as ShipId {
        services.ship(&mut y, &setup, id);
    }
    push_footer(&mut y, ships);
    Ok(y)
}

/// The scenario's file name, and its directory as a relative or absolute path on the host
/// (`.` when it has none).
fn scenario_place(scenario: &Path) -> Result<(&str, String)> {
    let file = scenario
        .file_name()
        .and_then(|f| f.to_str())
        .context("the scenario path has no file name")?;
    let dir = match scenario.parent().and_then(|p| p.to_str()) {
        Some("") | None => ".".to_string(),
        Some(d) if d.starts_with('/') || d.starts_with('.') => d.to_string(),
        Some(d) => format!("./{d}"),
    };
    Ok((file, dir))
}

/// The arguments of the coordinator's `run` inside its container.
fn run_words(req: &Request, inside: &str, run_id: &str, ships: usize) -> Vec<String> {
    let scheme = if req.secure { "tls" } else { "tcp" };
    let mut words: Vec<String> = ["run", inside, "--out", &format!("{RUNS_DIR}/{run_id}")]
        .map(String::from)
        .to_vec();
    words.extend(
        [
            "--no-launch",
            "--agent-mode",
            "peer",
            "--listen",
            &format!("{scheme}/coordinator:{ROUTER_PORT}"),
            "--peer-port",
            &PEER_PORT.to_string(),
            "--serve",
            &format!("coordinator:{WEB_PORT}"),
        ]
        .map(String::from),
    );
    for id in 1..=ships {
        words.extend(["--host".into(), format!("{id}=ship-{id}")]);
    }
    words.extend(req.clock.iter().cloned());
    if req.secure {
        words.extend(["--secrets".into(), SECRETS_DIR.into()]);
    }
    words
}

/// `run`'s setup of `words`, parsed as given on the host (the scenario is read here, not
/// in a container; the live view's address is a name only the containers resolve).
fn host_setup(req: &Request, words: &[String], ships: usize) -> Result<Setup> {
    let mut host_words = words.to_vec();
    host_words[1] = req.scenario.display().to_string();
    if let Some(i) = host_words.iter().position(|w| w == "--serve") {
        host_words.drain(i..i + 2);
    }
    let cli = Cli::try_parse_from(std::iter::once("coordinator".to_string()).chain(host_words))
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let Command::Run(args) = cli.command else {
        bail!("compose built a command that is not `run`");
    };
    let mut setup = Setup::from_args(&args)?;
    if req.secure {
        setup.secrets = Some(Secrets::at(Path::new(SECRETS_DIR), ships));
    }
    Ok(setup)
}

/// The comment at the top of the file and the start of its `services`.
fn push_header(y: &mut String, req: &Request, ships: usize) {
    let cmd = format!(
        "coordinator compose {}{}",
        req.scenario.display(),
        if req.secure { " --secure" } else { "" }
    );
    let _ = writeln!(y, "# Generated by `{cmd}`: do not edit, generate it again.");
    let _ = writeln!(
        y,
        "# One coordinator (zenoh router, recorder, live view on http://127.0.0.1:{WEB_PORT}/) and one\n\
         # service per ship, each its own `agent` process, on the network `fleet`. Zenoh's\n\
         # multicast and gossip scouting are off in every process: every endpoint is explicit."
    );
    if req.secure {
        let mut hosts = String::from("--host coordinator");
        for id in 1..=ships {
            let _ = write!(hosts, " --host ship-{id}");
        }
        let _ = writeln!(
            y,
            "# Secure: make the identities first, next to this file:\n\
             #   coordinator secrets {} --out {} {hosts} --coordinator tls/coordinator:{ROUTER_PORT}\n\
             # Each service mounts its own identity only.",
            req.scenario.display(),
            req.secrets
        );
    }
    let _ = writeln!(y, "version: \"3.8\"\n\nservices:");
}

/// The networks and named volumes at the end of the file.
fn push_footer(y: &mut String, ships: usize) {
    let _ = writeln!(y, "\nnetworks:\n  fleet:\n    driver: bridge\n\nvolumes:");
    let _ = writeln!(y, "  telemetry: {{}}");
    for id in 1..=ships {
        let _ = writeln!(y, "  ship-{id}-record: {{}}");
    }
}

/// What every service of the file shares: the image, the scenario's directory and the run.
struct Services<'a> {
    req: &'a Request<'a>,
    /// The scenario's directory on the host, and the scenario's path inside.
    dir: String,
    inside: String,
    run_id: String,
}

impl Services<'_> {
    /// The lines every service starts with: its name, image and network.
    fn service(&self, y: &mut String, name: &str) {
        let _ = writeln!(
            y,
            "  {name}:\n    image: {}",
            q(self.req.image.unwrap_or("shoal:latest"))
        );
        if self.req.image.is_none() {
            let _ = writeln!(y, "    build: .");
        }
        let _ = writeln!(y, "    networks: [fleet]");
    }

    /// A read-only mount of `f` from the secrets directory.
    fn secret(&self, y: &mut String, f: &str) {
        let _ = writeln!(
            y,
            "      - {}",
            q(&format!("{}/{f}:{SECRETS_DIR}/{f}:ro", self.req.secrets))
        );
    }

    /// The coordinator's service, running `coordinator` with `words`.
    fn coordinator(&self, y: &mut String, words: Vec<String>) {
        self.service(y, "coordinator");
        let mut cmd = vec!["coordinator".to_string()];
        cmd.extend(words);
        let _ = writeln!(y, "    command: {}", list(&cmd));
        let _ = writeln!(
            y,
            "    ports: [{}]",
            q(&format!("127.0.0.1:{WEB_PORT}:{WEB_PORT}"))
        );
        let _ = writeln!(y, "    volumes:");
        let _ = writeln!(
            y,
            "      - {}",
            q(&format!("{}:{SCENARIO_DIR}:ro", self.dir))
        );
        let _ = writeln!(y, "      - {}", q(&format!("telemetry:{RUNS_DIR}")));
        if self.req.secure {
            // Its identity, and what the identities were made for (checked at the start).
            for f in ["coordinator.json5", "manifest.json"] {
                self.secret(y, f);
            }
        }
    }

    /// Ship `id`'s service, running `agent` with the endpoints `setup` gives it.
    fn ship(&self, y: &mut String, setup: &Setup, id: ShipId) {
        let _ = writeln!(y);
        self.service(y, &format!("ship-{id}"));
        let mut cmd: Vec<String> = [
            "agent",
            "--scenario",
            &self.inside,
            "--ship",
            &id.to_string(),
            "--run",
            &self.run_id,
            "--record",
            RECORD_DIR,
        ]
        .map(String::from)
        .to_vec();
        cmd.extend(setup.endpoint_args(id));
        let _ = writeln!(y, "    command: {}", list(&cmd));
        let _ = writeln!(y, "    depends_on: [coordinator]");
        let _ = writeln!(y, "    volumes:");
        let _ = writeln!(
            y,
            "      - {}",
            q(&format!("{}:{SCENARIO_DIR}:ro", self.dir))
        );
        let _ = writeln!(
            y,
            "      - {}",
            q(&format!("ship-{id}-record:{RECORD_DIR}"))
        );
        if self.req.secure {
            self.secret(y, &format!("{}.json5", secure::ship_cn(id)));
        }
    }
}
