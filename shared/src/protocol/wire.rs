//! Wire messages and their codec: bincode 2 in serde mode with fixed-width little-endian
//! integers, inside a versioned envelope. Call sites use [`encode`] and [`decode`] only.
//!
//! Every message is `Envelope<T>`:
//! `version: u16, run: string, sender: u32, step: u64, time: f64, body: T`
//! (a string is a u64 byte length then UTF-8; see ARCHITECTURE.md for each body).
//! Decoding is strict: wrong version, trailing bytes, another run id, or a sender that does
//! not match the key are errors the caller counts; nothing here panics on any input.

use serde::{de::DeserializeOwned, Deserialize, Serialize};

use crate::control::faults::FaultCommand;
use crate::control::graph::ShipId;
use crate::control::ship::{LinkStats, Mode, ShipEvent, ShipState};
use crate::geometry::map::{GridMap, MapError, Vec2};
use crate::planning::planner::{PlanError, PlanMethod, PlannedPath};

/// Protocol version carried by every envelope (2: `FaultCommand::Drop` carries an
/// `Option`; `EventMsg::Arrived` and `Finished` are gone, the final counters come with the
/// handover of a ship's record, [`RecordQuery`] and [`RecordMsg`]; 4: [`ShipCounters`]
/// carry the realtime tick lateness; 5: states carry heading and yaw rate; 6: the map
/// carries the coordinator's plan, [`PlanMsg`]).
pub const VERSION: u16 = 7;

/// Sender id of the coordinator (ships are 1..=n+1).
pub const COORDINATOR: ShipId = 0;

/// Lockstep flow control: how far (in steps) a ship may run ahead of the coordinator's
/// last `Frontier`. Bounds every receiver's memory; large enough never to stall.
pub const WINDOW: u64 = 256;

/// Lockstep: how long (wall seconds) ships go on without the coordinator, whose flow
/// control paces the run, before giving up; the coordinator waits as long for them.
pub const LOCKSTEP_ORPHAN_S: f64 = 30.0;

/// Largest state/control/event message accepted, in bytes.
const SMALL_LIMIT: usize = 64 * 1024;
/// Largest map message accepted, in bytes.
const MAP_LIMIT: usize = 256 * 1024 * 1024;
/// Largest record reply accepted, in bytes.
const RECORD_LIMIT: usize = 16 * 1024 * 1024;

/// States per record reply at most (about 170 kB).
pub const RECORD_CHUNK: usize = 2000;

/// The envelope around every message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Envelope<T> {
    pub version: u16,
    pub run: String,
    pub sender: ShipId,
    pub step: u64,
    pub time: f64,
    pub body: T,
}

/// A ship's state (`.../ship/<id>/state`); the envelope's sender, step and time are the
/// ship's id, step and simulated time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StateMsg {
    pub pos: [f64; 2],
    pub vel: [f64; 2],
    pub dev: [f64; 2],
    pub dev_rate: [f64; 2],
    /// Heading (rad, counter-clockwise from +x) and yaw rate (rad/s); 0 and 0 under the
    /// point model.
    pub psi: f64,
    pub r: f64,
    /// 0 normal, 1 degraded, 2 hold, 3 stopped.
    pub mode: u8,
    /// Hops from the leader over live links; 255 = no path.
    pub leader_hops: u8,
}

/// The map (reply to a query on `.../map`): the land mask row-major in image order as
/// run lengths, water first (a map starting with land starts with a run of 0). The
/// thesis maps are about 10 kB instead of 540 kB raw: a large reply ties up the
/// coordinator's queue to a ship while it is sent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapMsg {
    pub rows: u32,
    pub cols: u32,
    pub resolution: f64,
    pub runs: Vec<u32>,
    /// The leader's path the coordinator planned on this map: every ship sails by this
    /// one instead of planning it again.
    pub plan: PlanMsg,
}

/// A planned path as its waypoints and cruise speed: [`PlannedPath::from_waypoints`]
/// rebuilds the very same timed curve from them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanMsg {
    pub waypoints: Vec<[f64; 2]>,
    pub speed: f64,
    pub method: PlanMethod,
    pub fallback: Option<String>,
}

impl PlanMsg {
    pub fn new(path: &PlannedPath) -> Self {
        Self {
            waypoints: path.waypoints.iter().map(|w| [w.x, w.y]).collect(),
            speed: path.timed.speed(),
            method: path.method,
            fallback: path.fallback.clone(),
        }
    }

    /// The path on `map`, or why it is not one.
    pub fn to_path(&self, map: &GridMap) -> Result<PlannedPath, PlanError> {
        let waypoints = self
            .waypoints
            .iter()
            .map(|w| Vec2::new(w[0], w[1]))
            .collect();
        PlannedPath::from_waypoints(
            map,
            waypoints,
            self.speed,
            self.method,
            self.fallback.clone(),
        )
    }
}

/// Which clock a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Clock {
    /// Step k+1 once every in-neighbour's step k is held; deterministic.
    Lockstep,
    /// One step every dt / time_warp of wall time, with the latest neighbour states.
    Realtime,
}

/// Commands from the coordinator (`.../control`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum ControlMsg {
    /// Begin the run. In realtime, step 0 is at `t0_unix_ns` wall time.
    Start {
        clock: Clock,
        time_warp: f64,
        t0_unix_ns: u64,
    },
    /// End the run after step `at_step` (telemetry holds steps 0..=at_step).
    Stop { at_step: u64 },
    /// Flow control: the coordinator has recorded every ship's steps up to `step`; ships
    /// may run at most the window ahead of it.
    Frontier { step: u64 },
    /// The coordinator has every ship's final counters: agents may close their sessions
    /// (closing right after the last put can lose it).
    Release,
    /// A live fault command, applied by every receiver it concerns.
    Fault(FaultCommand),
}

/// Reply of the status queryable (`.../status/<id>`): what a restarted ship needs to
/// rejoin a realtime run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StatusMsg {
    pub clock: Clock,
    pub time_warp: f64,
    pub t0_unix_ns: u64,
    /// The asking ship's last recorded state, if any.
    pub last: Option<StateMsg>,
    pub last_step: u64,
}

/// The coordinator's picture of a sea-area tile at one step (`.../sea/<tile>`, the
/// envelope's step): the states of every ship recorded in the tile and its eight
/// neighbours, for the ships in the tile to sense (`safety.sensing_range`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeaMsg {
    /// Steps after this one for which the tile's followers need no picture (no ship can
    /// come near enough to matter to their filters).
    pub quiet: u32,
    pub states: Vec<(ShipId, StateMsg)>,
}

impl SeaMsg {
    pub fn new(states: &[ShipState], quiet: u32) -> Self {
        Self {
            quiet,
            states: states
                .iter()
                .map(|s| (s.ship, StateMsg::from_state(s)))
                .collect(),
        }
    }
}

/// Encode a sea-area picture of step `step` at time `t`.
pub fn encode_sea(run: &str, step: u64, t: f64, states: &[ShipState], quiet: u32) -> Vec<u8> {
    encode(run, COORDINATOR, step, t, SeaMsg::new(states, quiet))
}

/// A decoded sea-area picture.
#[derive(Debug, Clone, PartialEq)]
pub struct Sea {
    pub step: u64,
    pub quiet: u32,
    pub states: Vec<ShipState>,
}

/// Decode a sea-area picture: the coordinator's, every state finite, of the envelope's
/// step, each ship once.
pub fn decode_sea(bytes: &[u8], run: &str) -> Result<Sea, WireError> {
    let env = decode_limited::<SeaMsg, RECORD_LIMIT>(bytes, run, Some(COORDINATOR))?;
    // Each ship once, and never the coordinator: sorted ids, so that a picture as big as
    // the limit allows costs n log n to check, not n².
    let mut ids: Vec<ShipId> = env.body.states.iter().map(|(ship, _)| *ship).collect();
    ids.sort_unstable();
    let twice = ids.windows(2).find(|w| w[0] == w[1]).map(|w| w[0]);
    if let Some(ship) = twice.or(ids.contains(&COORDINATOR).then_some(COORDINATOR)) {
        return Err(WireError::Malformed(format!(
            "ship {ship} in a sea-area picture"
        )));
    }
    let mut out = Vec::with_capacity(env.body.states.len());
    for (ship, m) in &env.body.states {
        out.push(m.to_state(*ship, env.step, env.time)?);
    }
    Ok(Sea {
        step: env.step,
        quiet: env.body.quiet,
        states: out,
    })
}

/// Events from ships (`.../events`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum EventMsg {
    /// The ship has the map, its fields (and path) and is subscribed: it can start.
    Ready,
    /// The ship gave up with an error.
    Failed { message: String },
    /// A change in the ship's connectivity (envelope step and time say when).
    Ship(ShipEvent),
    /// The ship's in-link counters, once per simulated second (for live views).
    Links(Vec<LinkStats>),
}

/// A query to a ship's record (`.../ship/<id>/record`), as the query's payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum RecordQuery {
    /// The states of steps `from..=to` and the events of those steps, at most
    /// [`RECORD_CHUNK`] states per reply (`more` says to ask again from after the last).
    Steps { from: u64, to: u64 },
    /// The run is over after `at_step`: the ship's counters and every event up to it.
    Final { at_step: u64 },
}

/// One recorded state: step and time, then the state as on the state key.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RecordedState {
    pub step: u64,
    pub t: f64,
    pub state: StateMsg,
}

/// One recorded event of the ship.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RecordedEvent {
    pub step: u64,
    pub t: f64,
    pub event: ShipEvent,
}

/// A ship's answer to a [`RecordQuery`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordMsg {
    pub states: Vec<RecordedState>,
    pub events: Vec<RecordedEvent>,
    /// With `Final`: the ship's counters.
    pub counters: Option<ShipCounters>,
    /// With `Final`: its in-link counters once per simulated second.
    pub links: Vec<crate::protocol::telemetry::LinkSample>,
    /// More states of the range asked for remain.
    pub more: bool,
}

/// A ship's message counters, reported when it finishes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ShipCounters {
    /// State messages published.
    pub sent: u64,
    /// Neighbour state messages accepted.
    pub received: u64,
    /// Messages that failed to decode or had a wrong version or trailing bytes.
    pub decode_errors: u64,
    /// Well-formed messages of another run or with a sender not matching their key.
    pub foreign: u64,
    /// Peak resident set size in KiB (0 where unknown).
    pub peak_rss_kib: u64,
    /// Simulated seconds spent degraded, holding or stopped.
    pub degraded_s: f64,
    /// Realtime: how late the ship's ticks woke against their schedule, in microseconds,
    /// median, 99th percentile and worst (0 in lockstep; absent from older records).
    #[serde(default)]
    pub tick_late_p50_us: u64,
    #[serde(default)]
    pub tick_late_p99_us: u64,
    #[serde(default)]
    pub tick_late_max_us: u64,
    /// Sea-area pictures received, for sensing (absent from older records).
    #[serde(default)]
    pub sea_pictures: u64,
    /// Ship states in them (the ship itself included).
    #[serde(default)]
    pub sea_states: u64,
    /// Per in-link counters.
    pub links: Vec<LinkStats>,
}

/// Why a message was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    #[error("malformed message: {0}")]
    Malformed(String),
    #[error("message has {0} trailing bytes")]
    TrailingBytes(usize),
    #[error("protocol version {got}, expected {VERSION}")]
    Version { got: u16 },
    #[error("message of run {got:?}, expected {expected:?}")]
    ForeignRun { got: String, expected: String },
    #[error("sender {got} does not match the key's ship {expected}")]
    SenderMismatch { got: ShipId, expected: ShipId },
    #[error("ship {0} is not part of this fleet")]
    UnknownShip(ShipId),
}

impl WireError {
    /// Well-formed but not ours (counted apart from decode errors).
    pub fn is_foreign(&self) -> bool {
        matches!(
            self,
            WireError::ForeignRun { .. }
                | WireError::SenderMismatch { .. }
                | WireError::UnknownShip(_)
        )
    }
}

fn config<const LIMIT: usize>() -> impl bincode::config::Config {
    bincode::config::standard()
        .with_little_endian()
        .with_fixed_int_encoding()
        .with_limit::<LIMIT>()
}

/// Encode a message in its envelope.
pub fn encode<T: Serialize>(run: &str, sender: ShipId, step: u64, time: f64, body: T) -> Vec<u8> {
    let env = Envelope {
        version: VERSION,
        run: run.to_string(),
        sender,
        step,
        time,
        body,
    };
    // Serialising plain data into a Vec cannot fail.
    bincode::serde::encode_to_vec(&env, config::<MAP_LIMIT>()).unwrap_or_default()
}

/// Decode and check a message: version, no trailing bytes, the expected run, and (when
/// given) the sender the key names. Messages over 64 KiB are refused (the map has
/// [`decode_map`]).
pub fn decode<T: DeserializeOwned>(
    bytes: &[u8],
    run: &str,
    sender: Option<ShipId>,
) -> Result<Envelope<T>, WireError> {
    decode_limited::<T, SMALL_LIMIT>(bytes, run, sender)
}

/// Decode a ship's record reply (up to 16 MiB) from ship `ship`.
pub fn decode_record(
    bytes: &[u8],
    run: &str,
    ship: ShipId,
) -> Result<Envelope<RecordMsg>, WireError> {
    let env = decode_limited::<RecordMsg, RECORD_LIMIT>(bytes, run, Some(ship))?;
    let finite = |v: &[f64; 2]| v.iter().all(|x| x.is_finite());
    for r in &env.body.states {
        let s = &r.state;
        if !(r.t.is_finite() && [s.pos, s.vel, s.dev, s.dev_rate].iter().all(finite)) {
            return Err(WireError::Malformed(
                "non-finite value in a recorded state".into(),
            ));
        }
    }
    Ok(env)
}

/// Decode the coordinator's map reply (up to 256 MiB).
pub fn decode_map(bytes: &[u8], run: &str) -> Result<Envelope<MapMsg>, WireError> {
    decode_limited::<MapMsg, MAP_LIMIT>(bytes, run, Some(COORDINATOR))
}

fn decode_limited<T: DeserializeOwned, const LIMIT: usize>(
    bytes: &[u8],
    run: &str,
    sender: Option<ShipId>,
) -> Result<Envelope<T>, WireError> {
    // Peek at the version first so that a future format fails as a version mismatch.
    if bytes.len() >= 2 {
        let v = u16::from_le_bytes([bytes[0], bytes[1]]);
        if v != VERSION {
            return Err(WireError::Version { got: v });
        }
    }
    if bytes.len() > LIMIT {
        return Err(WireError::Malformed(format!(
            "{} bytes is over the {LIMIT}-byte limit",
            bytes.len()
        )));
    }
    let (env, used) = bincode::serde::decode_from_slice::<Envelope<T>, _>(bytes, config::<LIMIT>())
        .map_err(|e| WireError::Malformed(e.to_string()))?;
    if used != bytes.len() {
        return Err(WireError::TrailingBytes(bytes.len() - used));
    }
    if env.run != run {
        return Err(WireError::ForeignRun {
            got: env.run,
            expected: run.to_string(),
        });
    }
    if let Some(expected) = sender {
        if env.sender != expected {
            return Err(WireError::SenderMismatch {
                got: env.sender,
                expected,
            });
        }
    }
    Ok(env)
}

fn arr(v: Vec2) -> [f64; 2] {
    [v.x, v.y]
}

impl StateMsg {
    pub fn from_state(s: &ShipState) -> Self {
        Self {
            pos: arr(s.pos),
            vel: arr(s.vel),
            dev: arr(s.dev),
            dev_rate: arr(s.dev_rate),
            psi: s.psi,
            r: s.r,
            mode: s.mode.code(),
            leader_hops: s.leader_hops,
        }
    }

    pub fn to_state(&self, ship: ShipId, step: u64, t: f64) -> Result<ShipState, WireError> {
        let all = [
            self.pos,
            self.vel,
            self.dev,
            self.dev_rate,
            [self.psi, self.r],
        ];
        if !t.is_finite() || all.iter().flatten().any(|v| !v.is_finite()) {
            return Err(WireError::Malformed("non-finite value in a state".into()));
        }
        let v = |a: [f64; 2]| Vec2::new(a[0], a[1]);
        Ok(ShipState {
            ship,
            step,
            t,
            pos: v(self.pos),
            vel: v(self.vel),
            dev: v(self.dev),
            dev_rate: v(self.dev_rate),
            psi: self.psi,
            r: self.r,
            mode: Mode::from_code(self.mode)
                .ok_or_else(|| WireError::Malformed(format!("mode {}", self.mode)))?,
            leader_hops: self.leader_hops,
        })
    }
}

/// Encode a ship state.
pub fn encode_state(run: &str, s: &ShipState) -> Vec<u8> {
    encode(run, s.ship, s.step, s.t, StateMsg::from_state(s))
}

/// Decode a ship state received on ship `ship`'s state key.
pub fn decode_state(bytes: &[u8], run: &str, ship: ShipId) -> Result<ShipState, WireError> {
    let env: Envelope<StateMsg> = decode(bytes, run, Some(ship))?;
    env.body.to_state(env.sender, env.step, env.time)
}

impl MapMsg {
    /// The map as runs, with the plan made on it.
    pub fn new(map: &GridMap, plan: &PlannedPath) -> Self {
        let mut msg = Self::from_map(map);
        msg.plan = PlanMsg::new(plan);
        msg
    }

    /// The map as runs, with no plan (a plan of no waypoints, which no ship accepts).
    pub fn from_map(map: &GridMap) -> Self {
        let mut runs = Vec::new();
        let (mut current, mut len) = (false, 0u32);
        for land in map.land().iter() {
            if land != current {
                runs.push(len);
                (current, len) = (land, 0);
            }
            len += 1;
        }
        runs.push(len);
        Self {
            rows: map.rows() as u32,
            cols: map.cols() as u32,
            resolution: map.resolution(),
            runs,
            plan: PlanMsg {
                waypoints: Vec::new(),
                speed: 0.0,
                method: PlanMethod::default(),
                fallback: None,
            },
        }
    }

    pub fn to_map(&self) -> Result<GridMap, MapError> {
        let (rows, cols) = (self.rows as usize, self.cols as usize);
        let cells = rows
            .checked_mul(cols)
            .filter(|&c| c <= crate::geometry::map::MAX_CELLS);
        let Some(cells) = cells else {
            return Err(MapError::TooLarge {
                rows,
                cols,
                max: crate::geometry::map::MAX_CELLS,
            });
        };
        let total: u64 = self.runs.iter().map(|&r| r as u64).sum();
        if total != cells as u64 {
            return Err(MapError::LengthMismatch {
                got: total.min(usize::MAX as u64) as usize,
                expected: cells,
            });
        }
        let mut land = crate::geometry::map::LandMask::water(cells);
        let mut at = 0;
        for (i, &r) in self.runs.iter().enumerate() {
            if i % 2 == 1 {
                land.set_range(at, at + r as usize);
            }
            at += r as usize;
        }
        GridMap::from_mask(rows, cols, self.resolution, land)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> ShipState {
        ShipState {
            ship: 3,
            step: 42,
            t: 2.1,
            pos: Vec2::new(1.5, -2.25),
            vel: Vec2::new(0.1, 0.2),
            dev: Vec2::new(-25.0, 50.0),
            dev_rate: Vec2::new(0.0, -2.5),
            psi: -1.25,
            r: 0.0625,
            mode: Mode::Hold,
            leader_hops: crate::control::ship::NO_PATH,
        }
    }

    #[test]
    fn state_round_trips_exactly() {
        let bytes = encode_state("run-1", &state());
        assert_eq!(decode_state(&bytes, "run-1", 3).unwrap(), state());
    }

    #[test]
    fn layout_is_fixed_width_little_endian() {
        let bytes = encode_state("ab", &state());
        assert_eq!(&bytes[0..2], &VERSION.to_le_bytes());
        assert_eq!(&bytes[2..10], &2u64.to_le_bytes());
        assert_eq!(&bytes[10..12], b"ab");
        assert_eq!(&bytes[12..16], &3u32.to_le_bytes());
        assert_eq!(&bytes[16..24], &42u64.to_le_bytes());
        assert_eq!(&bytes[24..32], &2.1f64.to_le_bytes());
        assert_eq!(&bytes[32..40], &1.5f64.to_le_bytes());
        assert_eq!(&bytes[96..104], &(-1.25f64).to_le_bytes(), "heading");
        assert_eq!(&bytes[104..112], &0.0625f64.to_le_bytes(), "yaw rate");
        assert_eq!(bytes[112], 2, "mode hold");
        assert_eq!(bytes[113], 255, "no leader path");
        assert_eq!(bytes.len(), 32 + 10 * 8 + 2);
        let ctl = encode("ab", COORDINATOR, 0, 0.0, ControlMsg::Stop { at_step: 7 });
        // After the 32-byte header with a 2-byte run id: u32 variant index 1, then u64.
        assert_eq!(&ctl[32..36], &1u32.to_le_bytes());
        assert_eq!(&ctl[36..44], &7u64.to_le_bytes());
    }

    #[test]
    fn a_sea_area_picture_names_each_ship_once_and_never_the_coordinator() {
        let ships = |ids: &[ShipId]| -> Vec<ShipState> {
            (ids.iter())
                .map(|&ship| ShipState { ship, ..state() })
                .collect()
        };
        let good = encode_sea("run-1", 42, 2.1, &ships(&[4, 2, 7]), 3);
        let sea = decode_sea(&good, "run-1").unwrap();
        assert_eq!((sea.step, sea.quiet), (42, 3));
        assert_eq!(sea.states, ships(&[4, 2, 7]), "in the order sent");
        for bad in [&[4, 2, 4][..], &[5, 0, 1]] {
            let bytes = encode_sea("run-1", 42, 2.1, &ships(bad), 0);
            let err = decode_sea(&bytes, "run-1").unwrap_err();
            assert!(
                matches!(&err, WireError::Malformed(m) if m.contains("in a sea-area picture")),
                "{bad:?}: {err:?}"
            );
        }
        // As many states as the limit allows are checked in n log n.
        let n = 20_000;
        let many: Vec<ShipId> = (1..=n).rev().chain([n]).collect();
        let bytes = encode_sea("run-1", 42, 2.1, &ships(&many), 0);
        assert!(bytes.len() <= RECORD_LIMIT, "{} bytes", bytes.len());
        let err = decode_sea(&bytes, "run-1").unwrap_err();
        assert_eq!(
            err,
            WireError::Malformed(format!("ship {n} in a sea-area picture"))
        );
    }

    #[test]
    fn strict_decode_rejects_bad_messages_without_panicking() {
        let good = encode_state("run-1", &state());
        assert!(matches!(
            decode_state(&good, "run-2", 3),
            Err(WireError::ForeignRun { .. })
        ));
        assert!(matches!(
            decode_state(&good, "run-1", 4),
            Err(WireError::SenderMismatch {
                got: 3,
                expected: 4
            })
        ));
        let mut long = good.clone();
        long.push(0);
        assert_eq!(
            decode_state(&long, "run-1", 3),
            Err(WireError::TrailingBytes(1))
        );
        let mut old = good.clone();
        old[0] = 9;
        assert_eq!(
            decode_state(&old, "run-1", 3),
            Err(WireError::Version { got: 9 })
        );
        for n in 0..good.len() {
            assert!(decode_state(&good[..n], "run-1", 3).is_err());
        }
        // A huge claimed string length is refused, not allocated.
        let mut huge = good.clone();
        huge[2..10].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(matches!(
            decode_state(&huge, "run-1", 3),
            Err(WireError::Malformed(_))
        ));
        assert!(decode::<ControlMsg>(b"garbage!", "run-1", None).is_err());
        let mut nan = state();
        nan.pos.x = f64::NAN;
        assert!(matches!(
            decode_state(&encode_state("run-1", &nan), "run-1", 3),
            Err(WireError::Malformed(_))
        ));
    }

    #[test]
    fn record_replies_round_trip_and_refuse_non_finite_states() {
        let rec = RecordMsg {
            states: vec![RecordedState {
                step: 9,
                t: 0.9,
                state: StateMsg::from_state(&state()),
            }],
            events: vec![RecordedEvent {
                step: 9,
                t: 0.9,
                event: ShipEvent::SafeStop,
            }],
            counters: Some(ShipCounters::default()),
            links: Vec::new(),
            more: true,
        };
        let bytes = encode("r", 3, 0, 0.0, rec.clone());
        assert_eq!(decode_record(&bytes, "r", 3).unwrap().body, rec);
        assert!(matches!(
            decode_record(&bytes, "r", 4),
            Err(WireError::SenderMismatch { .. })
        ));
        let mut bad = rec;
        bad.states[0].state.vel[1] = f64::INFINITY;
        let bytes = encode("r", 3, 0, 0.0, bad);
        assert!(matches!(
            decode_record(&bytes, "r", 3),
            Err(WireError::Malformed(_))
        ));
        let q = encode("r", COORDINATOR, 0, 0.0, RecordQuery::Final { at_step: 5 });
        let env: Envelope<RecordQuery> = decode(&q, "r", Some(COORDINATOR)).unwrap();
        assert_eq!(env.body, RecordQuery::Final { at_step: 5 });
    }

    #[test]
    fn map_round_trips_as_runs() {
        let map =
            GridMap::from_cells(2, 3, 0.5, vec![true, false, false, false, true, true]).unwrap();
        let msg = MapMsg::from_map(&map);
        assert_eq!(msg.runs, vec![0, 1, 3, 2]);
        let bytes = encode("r", COORDINATOR, 0, 0.0, msg);
        let env = decode_map(&bytes, "r").unwrap();
        assert_eq!(env.body.to_map().unwrap(), map);
        let short = MapMsg {
            runs: vec![1, 2],
            ..env.body.clone()
        };
        assert!(matches!(
            short.to_map(),
            Err(MapError::LengthMismatch {
                got: 3,
                expected: 6
            })
        ));
        let huge = MapMsg {
            rows: u32::MAX,
            cols: u32::MAX,
            ..env.body
        };
        assert!(huge.to_map().is_err(), "refused before allocating");
    }
}
