//! The bodies of the fuzz targets (`fuzz/`, outside the workspace): every decoder of
//! outside input fed arbitrary bytes. Each must answer with a value or an error, never
//! panic, and stay within its memory cap; what it accepts must survive its own round
//! trip. The same bodies replay the checked-in corpus and every crash found as a plain
//! test (`shared/tests/fuzz_corpus.rs`).

use crate::control::dynamics::current::CurrentGrid;
use crate::control::faults::FaultCommand;
use crate::geometry::chart::{chart_map, Bbox, Georef};
use crate::geometry::map::GridMap;
use crate::protocol::wire::{self, ControlMsg, EventMsg, RecordQuery, StatusMsg, COORDINATOR};
use crate::run::scenario::overrides::{self, Override};
use crate::run::scenario::Scenario;

/// The run id every wire input is decoded for.
pub const RUN: &str = "fuzz";

/// A target's body.
pub type Body = fn(&[u8]);

/// Every target: its name (the directory of its corpus) and its body.
pub const TARGETS: [(&str, Body); 7] = [
    ("wire", wire),
    ("record", record),
    ("scenario", scenario),
    ("map_image", map_image),
    ("fault_command", fault_command),
    ("current_csv", current_csv),
    ("chart", chart),
];

/// The wire decoders a ship or the coordinator runs on what the network brings; the
/// first byte picks one, the rest is the message. A state or a sea-area picture decoded
/// is encoded again and must decode to itself; a map must become a map or an error, and
/// its plan a path on it or an error.
pub fn wire(data: &[u8]) {
    let Some((&which, bytes)) = data.split_first() else {
        return;
    };
    match which % 6 {
        0 => {
            if let Ok(s) = wire::decode_state(bytes, RUN, 1) {
                let again = wire::encode_state(RUN, &s);
                assert_eq!(wire::decode_state(&again, RUN, 1), Ok(s));
            }
        }
        1 => {
            if let Ok(sea) = wire::decode_sea(bytes, RUN) {
                let t = sea.states.first().map_or(0.0, |s| s.t);
                let again = wire::encode_sea(RUN, sea.step, t, &sea.states, sea.quiet);
                let back = wire::decode_sea(&again, RUN).expect("an encoded picture decodes");
                assert_eq!(back.states, sea.states);
            }
        }
        2 => {
            let _ = wire::decode::<ControlMsg>(bytes, RUN, None);
        }
        3 => {
            let _ = wire::decode::<StatusMsg>(bytes, RUN, Some(COORDINATOR));
            let _ = wire::decode::<EventMsg>(bytes, RUN, Some(1));
        }
        4 => {
            if let Ok(env) = wire::decode_map(bytes, RUN) {
                if let Ok(map) = env.body.to_map() {
                    let _ = env.body.plan.to_path(&map);
                }
            }
        }
        _ => {
            let _ = wire::decode::<RecordQuery>(bytes, RUN, Some(COORDINATOR));
        }
    }
}

/// A ship's record reply, as the coordinator and `merge` decode it, and a record query.
pub fn record(data: &[u8]) {
    let _ = wire::decode_record(data, RUN, 1);
    let _ = wire::decode::<RecordQuery>(data, RUN, Some(COORDINATOR));
}

/// The scenario parser and `--set`: the bytes as a scenario file; when they hold a line
/// `#set KEY=VALUE`, that override applied first.
pub fn scenario(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let sets: Vec<Override> = text
        .lines()
        .filter_map(|l| l.strip_prefix("#set "))
        .filter_map(|s| s.parse().ok())
        .collect();
    let Ok(text) = overrides::apply(text, &sets) else {
        return;
    };
    if let Ok(s) = Scenario::parse(&text) {
        // Vector maps are built from the file alone: bounded by the map's cell limit.
        if s.current_file.is_none() {
            if let Ok(map) = s.build_map(None) {
                let _ = s.check_map(&map);
            }
        }
    }
}

/// The map image loader (PNG or BMP), at 1 m per cell: a map or an error.
pub fn map_image(data: &[u8]) {
    if let Ok(map) = GridMap::from_image_bytes(data, 1.0) {
        assert!(map.rows() > 0 && map.cols() > 0);
        // What the loader accepts, the map's own PNG gives back.
        let again = GridMap::from_image_bytes(&map.to_png(), 1.0).expect("its own PNG reads");
        assert!(again.land() == map.land());
    }
}

/// `coordinator fault`'s words, split at whitespace.
pub fn fault_command(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let words: Vec<&str> = text.split_whitespace().collect();
    if let Ok(FaultCommand::Drop {
        probability: Some(p),
    }) = FaultCommand::parse(&words)
    {
        assert!((0.0..=1.0).contains(&p));
    }
}

/// `[environment] current_file`: the current grid's CSV.
pub fn current_csv(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = CurrentGrid::from_csv(text);
}

/// `[map] chart`: a GeoJSON chart of land over a 1.5 km x 1.1 km bbox at 10 m a cell: a
/// map on the bbox's grid, or an error.
pub fn chart(data: &[u8]) {
    let bbox = Bbox::new([10.30, 63.43, 10.33, 63.44]).expect("a valid bbox");
    if let Ok(c) = chart_map(data, bbox, 10.0) {
        let (rows, cols) = Georef::new(bbox).unwrap().grid(10.0).unwrap();
        assert_eq!((c.map.rows(), c.map.cols()), (rows, cols));
        assert!(c.map.land().count() > 0, "outside the bbox is land");
    }
}
