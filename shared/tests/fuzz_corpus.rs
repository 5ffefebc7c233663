//! The fuzz targets' corpus and crash regressions (`fuzz/corpus/<target>/`,
//! `fuzz/regressions/<target>/`) replayed through the same bodies as the fuzzers run
//! (`shared::run::fuzz`): a plain, deterministic test, so that CI needs no fuzzer to
//! keep every input found so far harmless. The seed corpus holds what today's encoders
//! write; `SHOAL_WRITE_SEEDS=1 cargo test -p shared --test fuzz_corpus` rewrites it after
//! a format change.

use std::path::{Path, PathBuf};

use shared::control::faults::FaultCommand;
use shared::control::ship::{ShipEvent, ShipState};
use shared::geometry::map::{GridMap, Vec2};
use shared::protocol::wire::{
    self, Clock, ControlMsg, EventMsg, MapMsg, RecordMsg, RecordQuery, RecordedEvent,
    RecordedState, ShipCounters, StateMsg, StatusMsg, COORDINATOR,
};
use shared::run::fuzz::{RUN, TARGETS};

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz")
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut out: Vec<PathBuf> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_file())
        .collect();
    out.sort();
    out
}

#[test]
fn every_corpus_input_and_crash_regression_replays_without_a_panic() {
    let root = fuzz_dir();
    for (name, body) in TARGETS {
        let corpus = files(&root.join("corpus").join(name));
        assert!(
            corpus.len() >= 3,
            "fuzz/corpus/{name} holds {} inputs",
            corpus.len()
        );
        let regressions = files(&root.join("regressions").join(name));
        for p in corpus.iter().chain(&regressions) {
            let bytes = std::fs::read(p).unwrap();
            // A panic here names the input through the test's own message.
            eprintln!("{name}: {}", p.display());
            body(&bytes);
        }
        eprintln!(
            "{name}: {} corpus inputs, {} regressions replayed",
            corpus.len(),
            regressions.len()
        );
    }
}

fn state(ship: u32, x: f64) -> ShipState {
    let mut s = ShipState::at_rest(ship, Vec2::new(x, 20.0), Vec2::new(-10.0, 5.0));
    s.step = 7;
    s.t = 0.35;
    s.vel = Vec2::new(1.5, -0.25);
    s
}

/// The seeds: one input per message kind, as the encoders write them today.
fn seeds() -> Vec<(&'static str, String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut wire_seed = |name: &str, which: u8, bytes: Vec<u8>| {
        let mut v = vec![which];
        v.extend(bytes);
        out.push(("wire", name.to_string(), v));
    };
    wire_seed("state", 0, wire::encode_state(RUN, &state(1, 10.0)));
    wire_seed(
        "sea",
        1,
        wire::encode_sea(RUN, 7, 0.35, &[state(1, 10.0), state(3, 30.0)], 4),
    );
    for (i, c) in [
        ControlMsg::Start {
            clock: Clock::Realtime,
            time_warp: 10.0,
            t0_unix_ns: 1_766_000_000_000_000_000,
        },
        ControlMsg::Stop { at_step: 900 },
        ControlMsg::Frontier { step: 40 },
        ControlMsg::Release,
        ControlMsg::Fault(FaultCommand::Cut { from: 5, to: 3 }),
        ControlMsg::Fault(FaultCommand::Drop {
            probability: Some(0.2),
        }),
    ]
    .into_iter()
    .enumerate()
    {
        wire_seed(
            &format!("control-{i}"),
            2,
            wire::encode(RUN, COORDINATOR, 3, 0.15, c),
        );
    }
    let status = StatusMsg {
        clock: Clock::Realtime,
        time_warp: 1.0,
        t0_unix_ns: 5,
        last: Some(StateMsg::from_state(&state(1, 10.0))),
        last_step: 7,
    };
    wire_seed("status", 3, wire::encode(RUN, COORDINATOR, 7, 0.35, status));
    wire_seed(
        "event-ready",
        3,
        wire::encode(RUN, 1, 0, 0.0, EventMsg::Ready),
    );
    wire_seed(
        "event-ship",
        3,
        wire::encode(
            RUN,
            1,
            9,
            0.45,
            EventMsg::Ship(ShipEvent::LinkLost { from: 4 }),
        ),
    );
    let cells = (0..20 * 30).map(|i| i % 30 > 24 || i / 30 < 2).collect();
    let map = GridMap::from_cells(20, 30, 1.0, cells).unwrap();
    wire_seed(
        "map",
        4,
        wire::encode(RUN, COORDINATOR, 0, 0.0, MapMsg::from_map(&map)),
    );
    wire_seed(
        "query",
        5,
        wire::encode(
            RUN,
            COORDINATOR,
            0,
            0.0,
            RecordQuery::Steps { from: 0, to: 99 },
        ),
    );
    let record = RecordMsg {
        states: vec![RecordedState {
            step: 7,
            t: 0.35,
            state: StateMsg::from_state(&state(1, 10.0)),
        }],
        events: vec![RecordedEvent {
            step: 7,
            t: 0.35,
            event: ShipEvent::SafeStop,
        }],
        counters: None,
        links: Vec::new(),
        more: true,
    };
    out.push((
        "record",
        "reply".into(),
        wire::encode(RUN, 1, 7, 0.35, record),
    ));
    let last = RecordMsg {
        states: Vec::new(),
        events: Vec::new(),
        counters: Some(ShipCounters::default()),
        links: Vec::new(),
        more: false,
    };
    out.push((
        "record",
        "final".into(),
        wire::encode(RUN, 1, 900, 45.0, last),
    ));
    out.push((
        "record",
        "query-final".into(),
        wire::encode(
            RUN,
            COORDINATOR,
            0,
            0.0,
            RecordQuery::Final { at_step: 900 },
        ),
    ));
    out.push(("map_image", "small.png".into(), map.to_png()));
    for (name, format) in [
        ("colour.bmp", image::ImageFormat::Bmp),
        ("colour.png", image::ImageFormat::Png),
    ] {
        let img = image::RgbImage::from_fn(12, 8, |x, y| match (x + y) % 3 {
            0 => image::Rgb([255, 255, 255]),
            1 => image::Rgb([20, 90, 200]),
            _ => image::Rgb([0, 0, 0]),
        });
        let mut bytes = std::io::Cursor::new(Vec::new());
        image::DynamicImage::ImageRgb8(img)
            .write_to(&mut bytes, format)
            .unwrap();
        out.push(("map_image", name.into(), bytes.into_inner()));
    }
    for (i, words) in [
        "cut 5->3",
        "restore 1->2",
        "kill-link-of 2",
        "drop 0.2",
        "drop off",
        "restore-all",
    ]
    .iter()
    .enumerate()
    {
        out.push((
            "fault_command",
            format!("words-{i}"),
            words.as_bytes().to_vec(),
        ));
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for dir in ["configs", "tests/fixtures"] {
        for p in files(&root.join(dir)) {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            let bytes = std::fs::read(&p).unwrap();
            if name.ends_with(".toml") {
                out.push(("scenario", name, bytes));
            } else if name.ends_with(".csv") {
                out.push(("current_csv", name, bytes));
            }
        }
    }
    out.push((
        "current_csv",
        "tiny.csv".into(),
        b"x,y,u,v\n0,0,0.1,0\n10,0,0.2,0\n0,10,0.1,0.1\n10,10,0,0\n".to_vec(),
    ));
    out.push((
        "scenario",
        "chart-islands.toml".into(),
        std::fs::read(root.join("tests/fixtures/chart/islands.toml")).unwrap(),
    ));
    out.push((
        "chart",
        "islands.geojson".into(),
        std::fs::read(root.join("tests/fixtures/chart/islands.geojson")).unwrap(),
    ));
    out.push((
        "chart",
        "geometry.geojson".into(),
        br#"{"type":"MultiPolygon","coordinates":[[[[10.31,63.433],[10.32,63.433],[10.32,63.437],[10.31,63.433]],[[10.314,63.4335],[10.316,63.4335],[10.316,63.434],[10.314,63.4335]]]]}"#.to_vec(),
    ));
    out.push((
        "chart",
        "feature.geojson".into(),
        br#"{"type":"Feature","id":3,"properties":{"name":"skerry"},"geometry":{"type":"Polygon","coordinates":[[[10.2,63.42],[10.305,63.42],[10.305,63.435],[10.2,63.42]]]}}"#.to_vec(),
    ));
    out.push((
        "current_csv",
        "header-only.csv".into(),
        b"x,y,u,v\n".to_vec(),
    ));
    out
}

#[test]
fn the_seed_corpus_holds_what_the_encoders_write_today() {
    let write = std::env::var_os("SHOAL_WRITE_SEEDS").is_some();
    let mut stale = Vec::new();
    for (target, name, bytes) in seeds() {
        let p = fuzz_dir()
            .join("corpus")
            .join(target)
            .join(format!("seed-{name}"));
        if write {
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(&p, &bytes).unwrap();
        } else if std::fs::read(&p).ok().as_deref() != Some(&bytes[..]) {
            stale.push(p.display().to_string());
        }
    }
    assert!(
        stale.is_empty(),
        "seeds missing or stale (rewrite with SHOAL_WRITE_SEEDS=1 cargo test -p shared --test fuzz_corpus): {stale:?}"
    );
}
