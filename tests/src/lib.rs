//! Helpers for the end-to-end tests: locating the workspace and the built binaries,
//! running them, reading their outputs, and skipping a test whose tool is missing.
//!
//! # Skips
//!
//! The standard test harness has no runtime skip and captures what `eprintln!` prints, so
//! a test that cannot run without a tool (Python's zenoh, Chromium, root for network
//! namespaces, ...) calls [`skip`] (or [`available`]), which writes one line
//! `SKIP <test>: <why>` straight to the process's stderr, past the capture, and returns:
//! the test passes, and the run says what it did not check. With the tool's variable set
//! to `require` ([`Tool::var`]; `.ci/run` sets one for every tool it installs) a missing
//! tool fails the test instead.

pub mod doc_commands;
pub mod netns;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

/// A tool that some end-to-end tests need beyond Rust.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tool {
    /// `python3` with `eclipse-zenoh` (the Python client, the rogue clients).
    PythonZenoh,
    /// The browser and MCAP checks: `tests/web/node_modules` (`npm ci`), Chromium, and
    /// Python's `mcap`, `mcap-ros2-support` and `jsonschema`.
    Web,
    /// `docker-compose`, which validates the compose files.
    Compose,
    /// `openssl`, which reads the generated certificates.
    Openssl,
    /// Network namespaces: root and `iproute2`.
    Netns,
    /// `script` (util-linux), which gives a child a terminal.
    Tty,
    /// Python's `pymavlink`, whose `mavwp` reads the mission files.
    Mavlink,
}

impl Tool {
    /// The environment variable that, set to `require`, makes the tool's absence a
    /// failure.
    pub fn var(self) -> &'static str {
        match self {
            Tool::PythonZenoh => "SHOAL_PYTHON",
            Tool::Web => "SHOAL_WEB",
            Tool::Compose => "SHOAL_COMPOSE",
            Tool::Openssl => "SHOAL_OPENSSL",
            Tool::Netns => "SHOAL_NETNS",
            Tool::Tty => "SHOAL_TTY",
            Tool::Mavlink => "SHOAL_MAVLINK",
        }
    }

    /// What is missing of the tool here, or `None` when it is all here. (Network
    /// namespaces are found out by trying: [`netns::Lab::new`].)
    pub fn missing(self) -> Option<String> {
        let runs = |program: &str, args: &[&str]| {
            Command::new(program)
                .args(args)
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success())
        };
        match self {
            Tool::PythonZenoh => (!runs("python3", &["-c", "import zenoh"])).then(|| {
                "python3 with eclipse-zenoh is missing (pip install eclipse-zenoh==1.10.2)".into()
            }),
            Tool::Web => {
                let web = workspace_root().join("tests/web");
                let chromium = chromium();
                let mut missing = Vec::new();
                if !web.join("node_modules/playwright-core").exists()
                    || !web.join("node_modules/@foxglove/schemas").exists()
                {
                    missing.push("tests/web/node_modules (run `npm ci` in tests/web)".to_string());
                }
                if !Path::new(&chromium).exists() {
                    missing.push(format!("Chromium at {chromium} (or $CHROMIUM)"));
                }
                if !runs("python3", &["-c", "import mcap, mcap_ros2, jsonschema"]) {
                    missing.push(
                        "Python's mcap, mcap-ros2-support and jsonschema \
                         (pip install mcap mcap-ros2-support jsonschema)"
                            .into(),
                    );
                }
                (!missing.is_empty()).then(|| format!("missing {}", missing.join(", ")))
            }
            Tool::Compose => (!runs("docker-compose", &["version"]))
                .then(|| "docker-compose is missing (apt-get install docker-compose)".into()),
            Tool::Openssl => (!runs("openssl", &["version"]))
                .then(|| "openssl is missing (apt-get install openssl)".into()),
            Tool::Netns => None,
            Tool::Tty => (!runs("script", &["--version"]))
                .then(|| "`script` is missing to give the run a terminal (util-linux)".into()),
            Tool::Mavlink => (!runs("python3", &["-c", "from pymavlink import mavwp"]))
                .then(|| "Python's pymavlink is missing (pip install pymavlink==2.4.50)".into()),
        }
    }
}

/// The Chromium the browser checks drive: `$CHROMIUM`, or /usr/bin/chromium.
pub fn chromium() -> String {
    std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into())
}

/// Say that the running test skips (all of it, or the part the caller leaves out) because
/// `why`: one line `SKIP <test>: <why>` on the process's stderr, which the harness does not
/// capture. Panics instead when the tool's variable is `require`.
pub fn skip(tool: Tool, why: &str) {
    let var = tool.var();
    if std::env::var(var).as_deref() == Ok("require") {
        panic!("{var}=require, but {why}");
    }
    let test = std::thread::current()
        .name()
        .unwrap_or("<unnamed test>")
        .to_string();
    let line = format!("SKIP {test}: {why} (set {var}=require to fail instead)\n");
    let mut err = std::io::stderr().lock();
    let _ = err.write_all(line.as_bytes());
    let _ = err.flush();
}

/// Whether `tool` is here; when it is not, the test skips ([`skip`]) and should return
/// (or leave out what needs it).
pub fn available(tool: Tool) -> bool {
    match tool.missing() {
        None => true,
        Some(why) => {
            skip(tool, &why);
            false
        }
    }
}

/// The workspace root (the parent of this crate).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ lives inside the workspace")
        .to_path_buf()
}

/// A binary of the workspace (`coordinator`, `agent`), found next to the test executable's
/// `deps/` directory. `cargo test --workspace` builds them, since both packages have
/// integration tests of their own.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("current test executable");
    let dir = exe
        .parent()
        .and_then(|deps| deps.parent())
        .expect("target/<profile>/deps/<test>");
    let path = dir.join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    assert!(
        path.exists(),
        "{} is not built: run `cargo test --workspace` (or `cargo build --workspace`) first",
        path.display()
    );
    path
}

/// Every scenario file shipped in `configs/`, sorted.
pub fn shipped_scenarios() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(workspace_root().join("configs"))
        .expect("configs/ exists")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    v.sort();
    v
}

/// Run the coordinator with arguments, returning its output.
pub fn coordinator(args: &[&str]) -> Output {
    Command::new(bin("coordinator"))
        .args(args)
        .output()
        .expect("coordinator starts")
}

/// Read `summary.json` of a run directory.
pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json written");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

/// A TCP port on 127.0.0.1 that was free a moment ago.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free loopback port")
}

/// A base port such that `n` consecutive loopback ports from it were free a moment ago,
/// taken below the ephemeral range (where outgoing connections take their ports).
pub fn free_port_block(n: u16) -> u16 {
    let start = 20_000 + (std::process::id() % 500) as u16 * 20;
    (start..30_000)
        .step_by(n as usize + 1)
        .find(|&b| (b..b + n).all(port_is_free))
        .expect("a block of free loopback ports")
}

/// Whether a loopback port can be bound again (nothing left listening on it).
pub fn port_is_free(port: u16) -> bool {
    std::net::TcpListener::bind(("127.0.0.1", port)).is_ok()
}

/// A fixture scenario under `tests/fixtures/`.
pub fn fixture(name: &str) -> PathBuf {
    workspace_root().join("tests/fixtures").join(name)
}

/// A shipped scenario under `configs/`.
pub fn config(name: &str) -> PathBuf {
    workspace_root().join("configs").join(name)
}

/// `coordinator simulate` into a fresh directory; returns it.
pub fn simulate(scenario: &Path) -> tempfile::TempDir {
    let out = tempfile::tempdir().expect("temp dir");
    let o = coordinator(&[
        "simulate",
        scenario.to_str().expect("utf-8 path"),
        "--out",
        out.path().to_str().expect("utf-8 path"),
    ]);
    assert!(
        o.status.success(),
        "simulate failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

/// Wait for a child with a deadline; kill it and fail the test if it overruns.
pub fn wait_with_deadline(mut child: std::process::Child, what: &str, secs: u64) -> Output {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(secs);
    loop {
        match child.try_wait().expect("try_wait") {
            Some(_) => return child.wait_with_output().expect("output"),
            None if std::time::Instant::now() > deadline => {
                let _ = child.kill();
                let out = child.wait_with_output().expect("output");
                panic!(
                    "{what} did not finish within {secs} s; stderr:\n{}",
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            None => std::thread::sleep(std::time::Duration::from_millis(20)),
        }
    }
}

/// Start `coordinator run SCENARIO --out OUT --listen tcp/127.0.0.1:PORT EXTRA...`.
pub fn spawn_run(scenario: &Path, out: &Path, port: u16, extra: &[&str]) -> std::process::Child {
    Command::new(bin("coordinator"))
        .arg("run")
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .arg("--listen")
        .arg(format!("tcp/127.0.0.1:{port}"))
        .args(extra)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("coordinator starts")
}

/// Assert two telemetry files are identical, pointing at the first differing line.
pub fn assert_same_telemetry(a: &Path, b: &Path) {
    let ta = std::fs::read_to_string(a.join("telemetry.csv")).expect("telemetry a");
    let tb = std::fs::read_to_string(b.join("telemetry.csv")).expect("telemetry b");
    if ta != tb {
        let (la, lb): (Vec<&str>, Vec<&str>) = (ta.lines().collect(), tb.lines().collect());
        let first = la.iter().zip(&lb).position(|(x, y)| x != y);
        panic!(
            "telemetry differs ({} vs {} lines); first difference at line {:?}: {:?} vs {:?}",
            la.len(),
            lb.len(),
            first.map(|i| i + 1),
            first.map(|i| la[i]),
            first.map(|i| lb[i])
        );
    }
}

/// Processes whose command line mentions `needle` (Linux /proc).
pub fn processes_mentioning(needle: &str) -> Vec<String> {
    let mut out = Vec::new();
    let me = std::process::id().to_string();
    if let Ok(dir) = std::fs::read_dir("/proc") {
        for e in dir.flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            if name == me || !name.chars().all(|c| c.is_ascii_digit()) {
                continue;
            }
            if let Ok(cmd) = std::fs::read(e.path().join("cmdline")) {
                let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
                if cmd.contains(needle) {
                    out.push(format!("{name}: {cmd}"));
                }
            }
        }
    }
    out
}

/// The distributed tests start many processes each; on a 2-core machine they run one at a
/// time so that none starves another past its zenoh lease. Hold the guard for the test.
pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// Lines a child writes to stderr, with the instant each arrived.
pub struct LineWatcher {
    rx: std::sync::mpsc::Receiver<(std::time::Instant, String)>,
    pub seen: Vec<(std::time::Instant, String)>,
}

impl LineWatcher {
    /// Take over the child's stderr (it must have been spawned with a piped stderr).
    pub fn stderr(child: &mut std::process::Child) -> Self {
        use std::io::BufRead;
        let err = child.stderr.take().expect("piped stderr");
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(err).lines().map_while(Result::ok) {
                if tx.send((std::time::Instant::now(), line)).is_err() {
                    break;
                }
            }
        });
        Self {
            rx,
            seen: Vec::new(),
        }
    }

    /// Wait until a line containing `needle` arrives; its arrival instant.
    pub fn wait_for(
        &mut self,
        needle: &str,
        timeout: std::time::Duration,
    ) -> Option<std::time::Instant> {
        if let Some((t, _)) = self.seen.iter().find(|(_, l)| l.contains(needle)) {
            return Some(*t);
        }
        let deadline = std::time::Instant::now() + timeout;
        while let Some(left) = deadline.checked_duration_since(std::time::Instant::now()) {
            match self.rx.recv_timeout(left) {
                Ok((t, line)) => {
                    let hit = line.contains(needle);
                    self.seen.push((t, line));
                    if hit {
                        return Some(t);
                    }
                }
                Err(_) => return None,
            }
        }
        None
    }

    /// Everything seen so far (and whatever is queued), one line each.
    pub fn text(&mut self) -> String {
        while let Ok(x) = self.rx.try_recv() {
            self.seen.push(x);
        }
        self.seen
            .iter()
            .map(|(_, l)| l.as_str())
            .collect::<Vec<_>>()
            .join("\n")
    }
}

/// The pid of the agent of `ship` in run `run`, if one is running.
pub fn agent_pid(run: &str, ship: u32) -> Option<u32> {
    processes_mentioning(&format!("--ship {ship} --run {run} "))
        .first()
        .and_then(|p| p.split(':').next())
        .and_then(|p| p.parse().ok())
}

/// Send a signal with the `kill` command.
pub fn signal(pid: u32, sig: &str) {
    Command::new("kill")
        .args([format!("-{sig}"), pid.to_string()])
        .status()
        .expect("kill runs");
}

/// Rows of `telemetry.csv` as (step, ship, the rest of the fields).
pub fn telemetry_rows(dir: &Path) -> Vec<(u64, u32, Vec<String>)> {
    std::fs::read_to_string(dir.join("telemetry.csv"))
        .expect("telemetry.csv")
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<String> = l.split(',').map(String::from).collect();
            (f[0].parse().expect("step"), f[2].parse().expect("ship"), f)
        })
        .collect()
}

/// Lines of `events.jsonl` parsed.
pub fn events(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("events.jsonl"))
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).expect("events.jsonl line is JSON"))
        .collect()
}

/// Write `text` to a scenario file in `dir`; its path.
pub fn write_scenario(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write scenario");
    p
}

/// thesis-4-case1 with an extra `[comms]` section, written into `dir`.
pub fn case1_with_comms(dir: &Path, comms: &str) -> PathBuf {
    let text = std::fs::read_to_string(config("thesis-4-case1.toml")).expect("case1");
    // The map is given by vector obstacles, so the copy needs no image next to it.
    write_scenario(
        dir,
        "case1-comms.toml",
        &format!("{text}\n[comms]\n{comms}\n"),
    )
}

/// Whether `events.jsonl` lines have `name` for `ship` (and, when given, `from`).
pub fn has_event(ev: &[serde_json::Value], ship: u32, name: &str, from: Option<u32>) -> bool {
    ev.iter()
        .any(|e| e["ship"] == ship && e["event"] == name && from.is_none_or(|f| e["from"] == f))
}
