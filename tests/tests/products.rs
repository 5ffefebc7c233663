//! What a run leaves to look at: the plots, `telemetry.mcap` (checked by independent
//! readers: the `mcap` package from PyPI and the official Foxglove schemas from npm), the
//! live web view and the replay in a real headless Chromium, and `--log-format json`.
//!
//! The browser and MCAP checks need node with `tests/web/node_modules` (`npm ci` there),
//! Chromium and Python's `mcap`, `mcap-ros2-support` and `jsonschema`; without them they
//! print a `SKIP` line and pass, unless `SHOAL_WEB=require` (as in CI), where a missing
//! tool fails them.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use shoal_tests::{available, Tool};
use shoal_tests::{
    bin, coordinator, fixture, serial, simulate, summary, telemetry_rows, wait_with_deadline,
    workspace_root, write_scenario, LineWatcher,
};

/// Whether the web and MCAP tools are here; when they are not, the test skips (one
/// `SKIP` line; a failure with `SHOAL_WEB=require`).
fn web_tools() -> bool {
    available(Tool::Web)
}

/// Where the tests leave screenshots for people to look at: target/test-artifacts/.
fn artifacts() -> PathBuf {
    let dir = workspace_root().join("target/test-artifacts");
    std::fs::create_dir_all(&dir).expect("target/test-artifacts");
    dir
}

/// short.toml with lossy links and an outage of ship 2, so that comms.png and events exist.
fn short_with_loss(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(fixture("short.toml")).expect("short.toml");
    write_scenario(
        dir,
        "short-loss.toml",
        &format!(
            "{text}\n[comms]\ndrop = 0.3\noutages = [{{ ship = 2, from = 10.0, to = 14.0 }}]\n"
        ),
    )
}

/// Width and height of a PNG file, from its IHDR chunk (the signature checked).
fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(
        bytes.len() > 33 && bytes.starts_with(b"\x89PNG\r\n\x1a\n") && &bytes[12..16] == b"IHDR",
        "{} is not a PNG",
        path.display()
    );
    let be = |i: usize| u32::from_be_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    (be(16), be(20))
}

/// The width of an SVG drawn by plotters, and its texts with their x.
fn svg_texts(svg: &str) -> (f64, Vec<(f64, String)>) {
    let attr = |tag: &str, name: &str| -> Option<f64> {
        let at = tag.find(&format!(" {name}=\""))? + name.len() + 3;
        tag[at..].split('"').next()?.parse().ok()
    };
    let width = svg
        .find("<svg")
        .and_then(|i| attr(&svg[i..], "width"))
        .expect("an svg width");
    let mut texts = Vec::new();
    for part in svg.split("<text").skip(1) {
        let (tag, rest) = part.split_once('>').expect("a text tag");
        let body = rest.split("</text>").next().unwrap_or_default().trim();
        texts.push((attr(tag, "x").expect("a text x"), body.to_string()));
    }
    (width, texts)
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// One HTTP/1.1 request on a fresh connection; (status, body).
fn http(addr: SocketAddr, method: &str, path: &str, body: Option<&str>) -> (u16, Vec<u8>) {
    let mut s = TcpStream::connect_timeout(&addr, Duration::from_secs(5)).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let body = body.unwrap_or("");
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\
         Content-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    )
    .unwrap();
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).expect("response");
    let split = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("headers");
    let head = String::from_utf8_lossy(&raw[..split]).to_string();
    let status = head.split_whitespace().nth(1).and_then(|c| c.parse().ok());
    (status.expect("status code"), raw[split + 4..].to_vec())
}

/// Count SSE frames on `/api/stream` during `window`; (frames, the last frame's JSON).
fn count_frames(addr: SocketAddr, window: Duration) -> (usize, serde_json::Value) {
    let mut s = TcpStream::connect_timeout(&addr, Duration::from_secs(5)).expect("connect");
    s.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    write!(
        s,
        "GET /api/stream HTTP/1.1\r\nHost: {addr}\r\nAccept: text/event-stream\r\n\r\n"
    )
    .unwrap();
    let mut r = BufReader::new(s);
    let (start, mut frames, mut last) = (Instant::now(), 0, serde_json::Value::Null);
    let mut line = String::new();
    while start.elapsed() < window {
        line.clear();
        match r.read_line(&mut line) {
            Ok(0) => break,
            Ok(_) => {
                if let Some(data) = line.trim_end().strip_prefix("data:") {
                    if let Ok(v) = serde_json::from_str::<serde_json::Value>(data.trim()) {
                        if v.get("ships").is_some() {
                            frames += 1;
                            last = v;
                        }
                    }
                }
            }
            Err(_) => continue,
        }
    }
    (frames, last)
}

/// The address a coordinator prints after "at http://" (the port may have been 0).
fn served_addr(watch: &mut LineWatcher, needle: &str) -> SocketAddr {
    assert!(
        watch.wait_for(needle, Duration::from_secs(60)).is_some(),
        "no {needle:?} line; stderr:\n{}",
        watch.text()
    );
    let text = watch.text();
    let line = text.lines().find(|l| l.contains(needle)).unwrap();
    let url = line.split("http://").nth(1).expect("a URL");
    url.split('/').next().unwrap().parse().expect("an address")
}

/// `coordinator view DIR --serve 127.0.0.1:0`, killed if the test fails before `stop`.
struct View {
    child: Option<std::process::Child>,
    watch: LineWatcher,
    addr: SocketAddr,
}

impl View {
    fn start(dir: &Path) -> Self {
        let mut child = Command::new(bin("coordinator"))
            .arg("view")
            .arg(dir)
            .args(["--serve", "127.0.0.1:0"])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("coordinator view starts");
        let watch = LineWatcher::stderr(&mut child);
        let mut view = Self {
            child: Some(child),
            watch,
            addr: SocketAddr::from(([127, 0, 0, 1], 0)),
        };
        view.addr = served_addr(&mut view.watch, " at http://");
        view
    }

    /// Ctrl-C, then wait for it to exit; its output and stderr.
    fn stop(&mut self) -> (std::process::Output, String) {
        let child = self.child.take().expect("running");
        shoal_tests::signal(child.id(), "INT");
        let o = wait_with_deadline(child, "coordinator view", 20);
        (o, self.watch.text())
    }
}

impl Drop for View {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// A child killed if the test fails before it is taken back.
struct Killed(Option<std::process::Child>);

impl Killed {
    fn get(&mut self) -> &mut std::process::Child {
        self.0.as_mut().expect("running")
    }

    fn take(&mut self) -> std::process::Child {
        self.0.take().expect("running")
    }
}

impl Drop for Killed {
    fn drop(&mut self) {
        if let Some(mut child) = self.0.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// `node tests/web/page.js URL SHOT ARGS...`; its JSON report, checked (`context`: what
/// else to show when it failed).
fn page(url: &str, shot: &Path, args: &[&str]) -> serde_json::Value {
    page_or(url, shot, args, String::new)
}

fn page_or(
    url: &str,
    shot: &Path,
    args: &[&str],
    context: impl FnOnce() -> String,
) -> serde_json::Value {
    let o = Command::new("node")
        .arg(workspace_root().join("tests/web/page.js"))
        .arg(url)
        .arg(shot)
        .args(args)
        .output()
        .expect("node runs");
    let text = String::from_utf8_lossy(&o.stdout);
    let report: serde_json::Value = serde_json::from_str(text.trim()).unwrap_or_else(|_| {
        panic!(
            "page.js printed no report: {text}\n{}",
            String::from_utf8_lossy(&o.stderr)
        )
    });
    assert!(
        o.status.success() && report["ok"] == true,
        "page.js: {report:#}\n{}",
        context()
    );
    assert_eq!(
        report["errors"],
        serde_json::json!([]),
        "errors in the page"
    );
    report
}

/// The page as `chromium --headless --dump-dom` prints it once it has loaded: the
/// attributes of its `#status` element.
fn status_at_load_by_dump_dom(url: &str) -> String {
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    let profile = tempfile::tempdir().unwrap();
    // To a file: the DOM carries the trails, more than a pipe holds unread.
    let dump = profile.path().join("dom.html");
    let child = Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--dump-dom",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg(url)
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&dump).unwrap())
        .stderr(Stdio::null())
        .spawn()
        .expect("chromium runs");
    wait_with_deadline(child, "chromium --dump-dom", 60);
    let dom = read(&dump);
    let at = dom
        .find(r#"<div id="status""#)
        .unwrap_or_else(|| panic!("no #status in {dom}"));
    dom[at..].split('>').next().unwrap_or_default().to_string()
}

/// What the page showed when its load event fired (page.js's `at_load`): every ship,
/// drawn, not "connecting".
fn assert_complete_at_load(report: &serde_json::Value, ships: u64) {
    let at = &report["at_load"];
    assert_ne!(at["state"], "connecting", "at load: {at:#}");
    assert_eq!(at["ships"], ships.to_string(), "at load: {at:#}");
    assert_eq!(at["list"], ships, "at load: {at:#}");
    assert!(
        at["draws"].as_str().is_some_and(|d| d != "0"),
        "at load, nothing drawn: {at:#}"
    );
}

#[test]
fn simulate_draws_trajectories_deviations_field_and_comms_and_no_plots_skips_them() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = short_with_loss(dir.path());
    let out = simulate(&scenario);
    for name in [
        "trajectories.png",
        "deviations.png",
        "field.png",
        "comms.png",
    ] {
        let (w, h) = png_size(&out.path().join(name));
        assert!(w >= 800 && h >= 400, "{name} is {w}x{h}");
    }
    let traj = read(&out.path().join("trajectories.svg"));
    // Start, goal, the planned path and one line per ship are in the legend.
    for label in [
        "follower 1",
        "follower 2",
        "leader (ship 3)",
        "planned path",
        "start",
        "goal",
    ] {
        assert!(traj.contains(label), "trajectories.svg has no {label:?}");
    }
    let dev = read(&out.path().join("deviations.svg"));
    for label in ["follower 1", "normal shape S1", "safe shape S2", "δx", "δy"] {
        assert!(dev.contains(label), "deviations.svg has no {label:?}");
    }
    // The legends are beside the data, right of every tick label of the axes, not on the
    // data; and the last x tick of the map (its width, 300 m) is drawn whole.
    for (name, svg, labels) in [
        (
            "trajectories",
            &traj,
            &["follower 1", "goal", "start", "land"][..],
        ),
        (
            "deviations",
            &dev,
            &["follower 2", "safe shape S2, short dashes"][..],
        ),
    ] {
        let (_, texts) = svg_texts(svg);
        let right = (texts.iter())
            .filter(|(_, t)| t.parse::<f64>().is_ok())
            .map(|(x, _)| *x)
            .fold(0.0, f64::max);
        for label in labels {
            let (x, _) = texts
                .iter()
                .find(|(_, t)| t == label)
                .unwrap_or_else(|| panic!("{name}.svg has no text {label:?}"));
            assert!(
                *x > right + 20.0,
                "{name}.svg: {label:?} at x {x}, on the data (axes end at {right})"
            );
        }
    }
    let (width, texts) = svg_texts(&traj);
    let (x, _) = (texts.iter().find(|(_, t)| t == "300"))
        .expect("the last x tick, 300, is labelled as such");
    assert!(
        x + 15.0 < width - 300.0,
        "the tick label 300 at x {x} is cut off"
    );

    // A run without degraded links has no comms plot; --no-plots leaves only the data.
    let clean = simulate(&fixture("short.toml"));
    assert!(clean.path().join("trajectories.png").exists());
    assert!(!clean.path().join("comms.png").exists());
    // Nor has one whose few lost messages degraded nobody: the plot follows the
    // summary's "degraded", not the first lost message.
    let text = std::fs::read_to_string(fixture("short.toml")).unwrap();
    let few = write_scenario(
        dir.path(),
        "short-few.toml",
        &format!("{text}\n[comms]\ndrop = 0.005\n"),
    );
    let few = simulate(&few);
    let sum = summary(few.path());
    let lost: u64 = (sum["links"].as_array().unwrap().iter())
        .map(|l| l["dropped_injected"].as_u64().unwrap() + l["missing"].as_u64().unwrap())
        .sum();
    assert!(lost > 0, "no message lost: {sum:#}");
    let degraded: Vec<f64> = (sum["ships"].as_array().unwrap().iter())
        .map(|s| s["degraded_s"].as_f64().unwrap())
        .collect();
    assert!(degraded.iter().all(|d| *d == 0.0), "{degraded:?}");
    assert!(
        !few.path().join("comms.png").exists(),
        "comms.png for {lost} lost messages that degraded nobody"
    );
    let bare = tempfile::tempdir().unwrap();
    let o = coordinator(&[
        "simulate",
        scenario.to_str().unwrap(),
        "--out",
        bare.path().to_str().unwrap(),
        "--no-plots",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let left: Vec<String> = std::fs::read_dir(bare.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    assert!(left.iter().any(|f| f == "telemetry.mcap"), "{left:?}");
    assert!(
        !left
            .iter()
            .any(|f| f.ends_with(".png") || f.ends_with(".svg")),
        "--no-plots wrote {left:?}"
    );
}

#[test]
fn plan_draws_the_field_with_the_path_unless_told_not_to() {
    let out = tempfile::tempdir().unwrap();
    let o = coordinator(&[
        "plan",
        fixture("short.toml").to_str().unwrap(),
        "--out",
        out.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (w, h) = png_size(&out.path().join("field.png"));
    assert!(w > 0 && h > 0);
    let bare = tempfile::tempdir().unwrap();
    let o = coordinator(&[
        "plan",
        fixture("short.toml").to_str().unwrap(),
        "--out",
        bare.path().to_str().unwrap(),
        "--no-plots",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!bare.path().join("field.png").exists());
}

/// A V of `n` followers (two chains from the leader) on an open map.
fn v_fleet(n: usize, steps: u64) -> String {
    let ships = n + 1;
    let mut adjacency = vec![vec![0u8; ships]; ships];
    let mut followers = String::new();
    for (i, row) in adjacency.iter_mut().take(n).enumerate() {
        let (wing, rank) = (i % 2, i / 2 + 1);
        // Rank 1 hears the leader, the others the ship ahead of them on their wing.
        let ahead = if rank == 1 { ships - 1 } else { i - 2 };
        row[ahead] = 1;
        let side = if wing == 0 { 1.0 } else { -1.0 };
        let (dx, dy) = (-8.0 * rank as f64, side * 8.0 * rank as f64);
        followers.push_str(&format!(
            "\n[[follower]]\nstart = [{}, {}]\nS1 = [{dx}, {dy}]\nS2 = [{}, {}]\n",
            300.0 + dx,
            400.0 + dy,
            -8.0 * (i + 1) as f64,
            0.0
        ));
    }
    let rows: Vec<String> = adjacency.iter().map(|r| format!("  {:?},", r)).collect();
    format!(
        "name = \"v{n}\"\ndt = 0.1\nmax_steps = {steps}\nseed = 1\n\n[map]\nsize = [900, 800]\n\
         resolution = 1.0\nobstacles = []\n\n[leader]\nstart = [300, 400]\ngoal = [850, 400]\n\
         speed = 4.0\n\n[formation]\nadjacency = [\n{}\n]\nnormal = \"S1\"\nsafe = \"S2\"\n{followers}",
        rows.join("\n")
    )
}

#[test]
fn plots_of_a_fifty_ship_fleet_colour_by_ship_with_a_colour_bar() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = write_scenario(dir.path(), "v50.toml", &v_fleet(50, 300));
    let out = simulate(&scenario);
    assert_eq!(telemetry_rows(out.path()).len(), 51 * 301);
    for name in ["trajectories.png", "deviations.png"] {
        let (w, h) = png_size(&out.path().join(name));
        assert!(w >= 800 && h >= 400, "{name} is {w}x{h}");
    }
    // Fifty legend lines would cover the map: one entry and a colour bar instead.
    for name in ["trajectories.svg", "deviations.svg"] {
        let svg = read(&out.path().join(name));
        // The colour bar runs from follower 1 to follower 50.
        assert!(svg.contains("follower 50"), "{name} has no colour bar");
        assert!(!svg.contains("follower 37"), "{name} lists every ship");
    }
}

#[test]
fn telemetry_mcap_holds_every_row_and_scenes_valid_against_the_foxglove_schemas() {
    if !web_tools() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = simulate(&short_with_loss(dir.path()));
    let schema = dir.path().join("SceneUpdate.json");
    let o = Command::new("node")
        .arg(workspace_root().join("tests/web/foxglove-schema.js"))
        .arg("foxglove.SceneUpdate")
        .output()
        .expect("node runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::write(&schema, &o.stdout).unwrap();
    let check = |run: &Path| {
        let o = Command::new("python3")
            .arg(workspace_root().join("tests/python/check_mcap.py"))
            .arg(run)
            .arg(&schema)
            .output()
            .expect("python3 runs");
        let text = String::from_utf8_lossy(&o.stdout).to_string();
        let report: serde_json::Value = serde_json::from_str(text.trim()).unwrap_or_else(|_| {
            panic!(
                "check_mcap.py printed no report: {text}\n{}",
                String::from_utf8_lossy(&o.stderr)
            )
        });
        (o.status.success(), report)
    };
    let (ok, report) = check(out.path());
    assert!(ok, "{report:#}");
    let rows = telemetry_rows(out.path()).len();
    assert_eq!(report["states"], rows);
    assert_eq!(report["events"], shoal_tests::events(out.path()).len());
    assert!(report["events"].as_u64().unwrap() > 0, "the run had events");
    // The scenes name every ship and draw links, the path and the shoreline.
    let texts = report["scene_texts"].to_string();
    for id in ["\"1\"", "\"2\"", "\"3\""] {
        assert!(texts.contains(id), "no ship {id} in the scenes: {texts}");
    }
    let entities = report["scene_entities"].to_string();
    for e in ["links", "planned_path", "ships", "shoreline"] {
        assert!(entities.contains(e), "no {e} entity: {entities}");
    }

    // The checker is not blind: a row the MCAP file lacks is reported.
    let doctored = tempfile::tempdir().unwrap();
    for f in ["telemetry.csv", "events.jsonl", "telemetry.mcap"] {
        std::fs::copy(out.path().join(f), doctored.path().join(f)).unwrap();
    }
    let mut csv = std::fs::OpenOptions::new()
        .append(true)
        .open(doctored.path().join("telemetry.csv"))
        .unwrap();
    writeln!(csv, "99999,9999.9,1,0,0,0,0,0,0,0,0,0,0").unwrap();
    let (ok, report) = check(doctored.path());
    assert!(!ok, "a missing row went unnoticed: {report:#}");
    assert!(report["problems"]
        .to_string()
        .contains("not in the MCAP file"));
}

#[test]
fn live_view_in_a_browser_shows_every_ship_moving_until_the_run_ends() {
    if !web_tools() {
        return;
    }
    let _serial = serial();
    let out = tempfile::tempdir().unwrap();
    let port = shoal_tests::free_port();
    let mut run = shoal_tests::spawn_run(
        &fixture("short.toml"),
        out.path(),
        port,
        &[
            "--run",
            &format!("live-{port}"),
            "--clock",
            "realtime",
            "--time-warp",
            "4",
            "--serve",
            "127.0.0.1:0",
        ],
    );
    let mut watch = LineWatcher::stderr(&mut run);
    let addr = served_addr(&mut watch, "live view at http://");

    // The scenario, the map and a bounded stream, as any client sees them.
    let (code, body) = http(addr, "GET", "/api/scenario", None);
    assert_eq!(code, 200);
    let scenario: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(
        scenario["ships"].as_array().map(Vec::len),
        Some(3),
        "{scenario:#}"
    );
    assert!(scenario["adjacency"].is_array() && scenario["shapes"].is_object());
    let (code, png) = http(addr, "GET", "/api/map.png", None);
    assert_eq!(code, 200);
    assert!(png.starts_with(b"\x89PNG"));
    let window = Duration::from_secs(3);
    let (frames, last) = count_frames(addr, window);
    // At most 20 frames a second, however fast the fleet steps (and a second of slack).
    assert!(
        frames > 0 && frames <= 20 * 4,
        "{frames} frames in {window:?}"
    );
    for key in ["step", "t", "ships", "links"] {
        assert!(last.get(key).is_some(), "frame without {key}: {last}");
    }
    let ship = &last["ships"][0];
    for key in ["ship", "x", "y", "vx", "vy", "mode", "leader_hops"] {
        assert!(ship.get(key).is_some(), "ship without {key}: {ship}");
    }
    // A live run has no replay controls: the endpoint says so, not silently.
    let (code, _) = http(addr, "POST", "/api/control", Some(r#"{"play":false}"#));
    assert!(code >= 400, "control of a live run answered {code}");

    let shot = artifacts().join("live.png");
    let report = page(&format!("http://{addr}/"), &shot, &["--timeout", "120"]);
    assert_eq!(report["expected"], 3);
    assert_complete_at_load(&report, 3);
    assert_eq!(report["final"]["state"], "ended");
    assert_eq!(
        report["kept"]["state"], "ended",
        "the page kept the last frame"
    );
    assert!(
        report["kept"]["banner"]
            .as_str()
            .is_some_and(|b| b.starts_with("ended: settled")),
        "the page says the run ended: {:#}",
        report["kept"]
    );
    // Without --keep-serving no replay is announced, and the run exits (below).
    assert_eq!(report["final"]["then"], "");
    let (w, h) = png_size(&shot);
    assert!(w > 0 && h > 0);
    let o = wait_with_deadline(run, "the live run", 120);
    let text = watch.text();
    assert!(o.status.success(), "{text}");
    // Not a terminal: a plain progress line every 10 s (the run takes about 17 s).
    assert!(
        text.lines()
            .any(|l| l.starts_with("coordinator: step ") && l.contains("ships alive 3/3")),
        "{text}"
    );
    assert_eq!(summary(out.path())["end"], "settled");
    assert!(out.path().join("telemetry.mcap").exists());
    assert!(out.path().join("trajectories.png").exists());
}

#[test]
fn live_view_with_keep_serving_goes_on_as_a_replay_until_ctrl_c() {
    if !web_tools() {
        return;
    }
    let _serial = serial();
    let out = tempfile::tempdir().unwrap();
    let port = shoal_tests::free_port();
    let mut run = Killed(Some(shoal_tests::spawn_run(
        &fixture("short.toml"),
        out.path(),
        port,
        &[
            "--run",
            &format!("keep-{port}"),
            "--clock",
            "realtime",
            // About 17 s: time for the browser to start and see the ships move.
            "--time-warp",
            "4",
            "--serve",
            "127.0.0.1:0",
            "--keep-serving",
        ],
    )));
    let mut watch = LineWatcher::stderr(run.get());
    let addr = served_addr(&mut watch, "live view at http://");
    assert!(
        watch.text().contains("kept after the run as its replay"),
        "the terminal says the view is kept: {}",
        watch.text()
    );
    let shot = artifacts().join("live-kept.png");
    let report = page_or(
        &format!("http://{addr}/"),
        &shot,
        &["--keep-serving", "--timeout", "120"],
        || format!("coordinator's stderr:\n{}", watch.text()),
    );
    // The page said the run ended and that its replay follows, kept the last picture,
    // then offered the replay, and its link opened it at the same address.
    assert_eq!(report["final"]["state"], "ended");
    assert_eq!(report["final"]["then"], "replay");
    assert_eq!(report["kept"]["state"], "ended");
    assert_eq!(report["kept"]["ships"], "3");
    let offered = report["replay_ready"]["banner"]
        .as_str()
        .unwrap_or_default();
    assert!(
        offered.contains("ended: settled") && offered.contains("watch the replay"),
        "{offered}"
    );
    assert_eq!(report["replayed"]["mode"], "replay");
    assert_eq!(report["replayed"]["ships"], "3");

    // The terminal says so, and the address serves the replay until Ctrl-C.
    assert!(
        watch
            .wait_for("goes on as a replay", Duration::from_secs(10))
            .is_some()
            && watch
                .wait_for("replaying \"short\"", Duration::from_secs(10))
                .is_some(),
        "{}",
        watch.text()
    );
    std::thread::sleep(Duration::from_secs(1));
    let (code, body) = http(addr, "GET", "/api/scenario", None);
    assert_eq!(code, 200);
    let scenario: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(scenario["mode"], "replay");
    assert!(
        run.get().try_wait().unwrap().is_none(),
        "the run exited: {}",
        watch.text()
    );
    shoal_tests::signal(run.get().id(), "INT");
    let o = wait_with_deadline(run.take(), "the kept view", 30);
    assert_eq!(o.status.code(), Some(0), "{}", watch.text());
    assert_eq!(summary(out.path())["end"], "settled");
}

#[test]
fn replay_in_a_browser_plays_pauses_changes_speed_and_seeks() {
    if !web_tools() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = simulate(&short_with_loss(dir.path()));
    let mut view = View::start(out.path());
    let addr = view.addr;

    // Bad control input is refused with a reason.
    for bad in [
        r#"{"speed":-1}"#,
        r#"{"seek":"soon"}"#,
        "not json",
        r#"{"speed":1e9}"#,
    ] {
        let (code, body) = http(addr, "POST", "/api/control", Some(bad));
        assert_eq!(code, 400, "{bad} answered {code}");
        assert!(!body.is_empty(), "{bad}: a 400 without a reason");
    }
    // A page looked at once it has loaded shows the fleet, not "connecting" (it used to,
    // in about half the tries of `chromium --headless --screenshot` and every time with
    // --dump-dom: the page fetched the scenario, then the map, and only then opened the
    // stream, so the first frame came after the load event).
    let status = status_at_load_by_dump_dom(&format!("http://{addr}/"));
    assert!(!status.contains(r#"data-state="connecting""#), "{status}");
    assert!(status.contains(r#"data-ships="3""#), "{status}");
    let shot = artifacts().join("replay.png");
    let report = page(&format!("http://{addr}/"), &shot, &["--replay"]);
    assert_eq!(report["expected"], 3);
    assert_complete_at_load(&report, 3);
    let [paused, still] = [0, 1].map(|i| report["paused_at"][i].as_f64().unwrap());
    assert!(
        (still - paused).abs() < 0.2,
        "paused, yet moved {paused} -> {still}"
    );
    assert_eq!(report["pause"], 200);
    assert_eq!(report["speed"], 200);
    assert_eq!(report["seek"], 200);
    assert_eq!(report["bad_speed"], 400);
    assert_eq!(report["clicked"]["playing"], "false");
    let (o, text) = view.stop();
    assert!(o.status.code().is_some(), "view did not exit: {text}");
}

#[test]
fn replay_of_a_fifty_ship_fleet_shows_every_ship_moving() {
    if !web_tools() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let scenario = write_scenario(dir.path(), "v50.toml", &v_fleet(50, 600));
    let out = simulate(&scenario);
    let mut view = View::start(out.path());
    let addr = view.addr;
    let shot = artifacts().join("replay-50.png");
    let report = page(&format!("http://{addr}/"), &shot, &["--replay"]);
    // Nothing is hard-coded to five: the page found the 51 ships from the run.
    assert_eq!(report["expected"], 51);
    assert_complete_at_load(&report, 51);
    assert_eq!(report["moving"]["moved"], "51");
    let last = &report["clicked"];
    eprintln!(
        "50-ship replay: {} redraws, mean {} ms, max {} ms",
        last["draws"], last["drawMeanMs"], last["drawMaxMs"]
    );
    view.stop();
}

/// The replay's frame once the playhead is at `seek` (paused): POST the seek, then read
/// the stream until a frame says so.
fn replay_frame_at(addr: SocketAddr, seek: f64) -> serde_json::Value {
    let (code, _) = http(
        addr,
        "POST",
        "/api/control",
        Some(&format!("{{\"seek\":{seek}}}")),
    );
    assert_eq!(code, 200);
    let mut last = serde_json::Value::Null;
    for _ in 0..20 {
        let (_, frame) = count_frames(addr, Duration::from_millis(500));
        let at = frame["replay"]["at"].as_f64();
        if at.is_some_and(|at| (at - seek).abs() < 1e-6) && frame["replay"]["playing"] == false {
            return frame;
        }
        last = frame;
    }
    panic!("no paused frame at {seek} s; the last: {last:#}");
}

/// Each ship's (safety filter engaged, trailing) at time `t`, from `events.jsonl`.
fn flags_at(events: &[serde_json::Value], ship: u64, t: f64) -> (bool, bool) {
    let (mut engaged, mut trailing) = (false, false);
    for e in events
        .iter()
        .filter(|e| e["ship"] == ship && e["t"].as_f64().is_some_and(|et| et <= t))
    {
        match e["event"].as_str() {
            Some("safety_engaged") => engaged = true,
            Some("safety_released") => engaged = false,
            Some("formation_trail") => trailing = e["trailing"] == true,
            _ => {}
        }
    }
    (engaged, trailing)
}

#[test]
fn where_the_filter_acts_the_plot_marks_the_track_and_the_replay_and_scene_ring_the_ship() {
    // In the bay a follower is held off the U-shaped bay by its filter.
    let out = simulate(&fixture("bay.toml"));
    let events = shoal_tests::events(out.path());
    let engaged = (events.iter())
        .find(|e| e["event"] == "safety_engaged")
        .expect("the filter acts in the bay");
    let t_on = engaged["t"].as_f64().unwrap();
    let trails = events.iter().any(|e| e["event"] == "formation_trail");
    let traj = read(&out.path().join("trajectories.svg"));
    assert!(
        traj.contains("safety filter acting"),
        "no band in the legend"
    );
    assert_eq!(traj.contains("trailing the leader"), trails);
    // The MCAP file is uncompressed: its scenes are there as text, and a line loop is
    // what a ring is (nothing else in the scene is one).
    let mcap = std::fs::read(out.path().join("telemetry.mcap")).unwrap();
    let has = |needle: &[u8]| mcap.windows(needle.len()).any(|w| w == needle);
    assert!(has(br#"{"type":1,"#), "no ring in the MCAP scenes");
    assert_eq!(has(b" (trailing)"), trails);

    let mut view = View::start(out.path());
    let addr = view.addr;
    let (code, _) = http(addr, "POST", "/api/control", Some(r#"{"play":false}"#));
    assert_eq!(code, 200);
    let last_flag = (events.iter())
        .filter(|e| {
            let kind = e["event"].as_str().unwrap_or_default();
            kind.starts_with("safety_") || kind == "formation_trail"
        })
        .filter_map(|e| e["t"].as_f64())
        .fold(t_on, f64::max);
    let mut engaged_seen = 0;
    for seek in [(t_on - 10.0).max(0.0), t_on + 1.0, last_flag + 1.0] {
        let frame = replay_frame_at(addr, seek);
        let ships = frame["ships"].as_array().expect("ships");
        assert_eq!(ships.len(), 5);
        for s in ships {
            let id = s["ship"].as_u64().unwrap();
            let expected = flags_at(&events, id, seek);
            let got = (s["safety_engaged"] == true, s["trailing"] == true);
            assert_eq!(got, expected, "ship {id} at {seek} s: {s}");
            engaged_seen += usize::from(got.0);
        }
    }
    assert!(engaged_seen > 0, "no frame had a ship engaged");
    // The page shows what the frame says, once loaded (paused where the last seek left it).
    if web_tools() {
        let status = status_at_load_by_dump_dom(&format!("http://{addr}/"));
        let expected = (1..=5)
            .filter(|id| flags_at(&events, *id, last_flag + 1.0).0)
            .count();
        assert!(
            status.contains(&format!(r#"data-engaged="{expected}""#)),
            "{status}"
        );
    }
    view.stop();
}

#[test]
fn view_of_a_directory_without_a_recording_names_what_is_missing() {
    let empty = tempfile::tempdir().unwrap();
    let o = coordinator(&[
        "view",
        empty.path().to_str().unwrap(),
        "--serve",
        "127.0.0.1:0",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("telemetry.mcap"), "{err}");
    let o = coordinator(&["view", empty.path().to_str().unwrap(), "--serve", "here"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--serve"));
}

#[test]
fn log_format_json_makes_every_stderr_line_a_json_object() {
    let out = tempfile::tempdir().unwrap();
    let o = coordinator(&[
        "--log-format",
        "json",
        "simulate",
        fixture("short.toml").to_str().unwrap(),
        "--out",
        out.path().to_str().unwrap(),
        "--no-plots",
    ]);
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    let lines: Vec<&str> = err.lines().collect();
    assert!(!lines.is_empty());
    let mut said = String::new();
    for l in &lines {
        let v: serde_json::Value =
            serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}"));
        assert!(v["level"].is_string() && v["timestamp"].is_string(), "{v}");
        said.push_str(v["fields"]["message"].as_str().unwrap_or_default());
    }
    assert!(
        said.contains("arrived"),
        "the summary is in the log: {said}"
    );
    let o = coordinator(&["--log-format", "xml", "check", "x.toml"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("xml"));
}

#[test]
fn run_on_a_terminal_shows_a_progress_bar() {
    if !available(Tool::Tty) {
        return;
    }
    let _serial = serial();
    let out = tempfile::tempdir().unwrap();
    let port = shoal_tests::free_port();
    let cmd = format!(
        "{} run {} --out {} --no-plots --run tty-{port} --listen tcp/127.0.0.1:{port} \
         --clock realtime --time-warp 8",
        bin("coordinator").display(),
        fixture("short.toml").display(),
        out.path().display()
    );
    let child = Command::new("script")
        .args(["-qfec", &cmd, "/dev/null"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("script runs");
    let o = wait_with_deadline(child, "the run on a terminal", 120);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}");
    // The bar: step of steps, simulated time, ships alive, losses and the time left.
    for want in ["step ", "ships alive 3/3", "lost ", "ETA "] {
        assert!(text.contains(want), "no {want:?} on the terminal: {text}");
    }
    assert!(
        text.contains("arrived"),
        "the summary table follows: {text}"
    );
}
