//! `telemetry.mcap`: one log of the whole run for Foxglove or Lichtblick, log time = the
//! run's simulated time. Channels: `/ship/<id>/state` (every telemetry row, CDR with the
//! ROS 2 schema of [`cdr`]), and in JSON with their JSON schemas `/fleet/scene`
//! (`foxglove.SceneUpdate`, about twice per simulated second), `/fleet/events` and
//! `/fleet/links` (the ships' link counters); on a map from a chart also
//! `/ship/<id>/fix` (`foxglove.LocationFix`, at each scene frame's step), for Foxglove's
//! Map panel. Attachments `overview.json` and `map.png` make the file enough for
//! `coordinator view`, which reads it back with [`read`].

use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use mcap::records::MessageHeader;
use serde::{Deserialize, Serialize};
use shared::control::graph::ShipId;
use shared::control::ship::{LinkStats, Mode, ShipState};
use shared::geometry::map::Vec2;
use shared::protocol::events::Record;
use shared::protocol::telemetry::LinkSample;
use shared::run::scenario::Scenario;
use shared::run::world::World;

use crate::board::Board;
use crate::cdr;
use crate::data::read_rows;
use crate::data::RunData;
use crate::overview::{map_png, Overview};
use crate::scene;
use crate::scene::json as scene_json;

pub const FILE: &str = "telemetry.mcap";

const EVENT_SCHEMA: &str = include_str!("../assets/schemas/shoal.Event.json");
const LINKS_SCHEMA: &str = include_str!("../assets/schemas/shoal.LinkSample.json");
const SCENE_SCHEMA: &str = include_str!("../assets/schemas/foxglove.SceneUpdate.json");
const FIX_SCHEMA: &str = include_str!("../assets/schemas/foxglove.LocationFix.json");

/// Simulated seconds between two scene frames.
const SCENE_EVERY_S: f64 = 0.5;

/// A telemetry row as JSON, as the state channels carried it before they were CDR (still
/// read).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateJson {
    pub step: u64,
    pub t: f64,
    pub ship: ShipId,
    pub x: f64,
    pub y: f64,
    pub vx: f64,
    pub vy: f64,
    pub dx: f64,
    pub dy: f64,
    pub ddx: f64,
    pub ddy: f64,
    pub mode: u8,
    pub leader_hops: u8,
    /// Heading (rad, counter-clockwise from +x) and yaw rate (rad/s); 0 under the point
    /// model, and in recordings made before they were recorded.
    #[serde(default)]
    pub psi: f64,
    #[serde(default)]
    pub r: f64,
}

impl From<&ShipState> for StateJson {
    fn from(s: &ShipState) -> Self {
        Self {
            step: s.step,
            t: s.t,
            ship: s.ship,
            x: s.pos.x,
            y: s.pos.y,
            vx: s.vel.x,
            vy: s.vel.y,
            dx: s.dev.x,
            dy: s.dev.y,
            ddx: s.dev_rate.x,
            ddy: s.dev_rate.y,
            mode: s.mode.code(),
            leader_hops: s.leader_hops,
            psi: s.psi,
            r: s.r,
        }
    }
}

impl StateJson {
    fn state(&self) -> Result<ShipState> {
        Ok(ShipState {
            ship: self.ship,
            step: self.step,
            t: self.t,
            pos: Vec2::new(self.x, self.y),
            vel: Vec2::new(self.vx, self.vy),
            dev: Vec2::new(self.dx, self.dy),
            dev_rate: Vec2::new(self.ddx, self.ddy),
            mode: Mode::from_code(self.mode).ok_or_else(|| anyhow!("bad mode {}", self.mode))?,
            leader_hops: self.leader_hops,
            psi: self.psi,
            r: self.r,
        })
    }
}

/// A receiver's link sample as JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinksJson {
    pub step: u64,
    pub t: f64,
    pub to: ShipId,
    pub links: Vec<LinkStats>,
}

/// Nanoseconds of simulated time.
fn ns(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

struct Log<W: Write + Seek> {
    w: mcap::Writer<W>,
    /// The last sequence number of each channel, by channel id.
    seq: Vec<u32>,
    /// The bytes of the message being written.
    buf: Vec<u8>,
    /// The text of the scene update being written.
    scene: String,
}

impl<W: Write + Seek> Log<W> {
    fn channel(&mut self, topic: &str, schema: u16, encoding: &str) -> Result<u16> {
        Ok(self
            .w
            .add_channel(schema, topic, encoding, &BTreeMap::new())?)
    }

    fn put(&mut self, channel: u16, t: f64, json: &impl Serialize) -> Result<()> {
        let data = serde_json::to_vec(json)?;
        self.put_bytes(channel, t, &data)
    }

    fn put_scene(&mut self, channel: u16, t: f64, update: &scene::SceneUpdate) -> Result<()> {
        let mut json = std::mem::take(&mut self.scene);
        json.clear();
        scene_json::push_update(&mut json, update);
        let r = self.put_bytes(channel, t, json.as_bytes());
        self.scene = json;
        r
    }

    fn put_bytes(&mut self, channel: u16, t: f64, data: &[u8]) -> Result<()> {
        let i = usize::from(channel);
        if i >= self.seq.len() {
            self.seq.resize(i + 1, 0);
        }
        let seq = &mut self.seq[i];
        *seq += 1;
        let header = MessageHeader {
            channel_id: channel,
            sequence: *seq,
            log_time: ns(t),
            publish_time: ns(t),
        };
        Ok(self.w.write_to_known_channel(&header, data)?)
    }
}

/// Write `telemetry.mcap` in `out` from the run's files there (its telemetry rows) and
/// `data` (its events and link samples).
pub fn write(out: &Path, s: &Scenario, world: &World, data: &RunData) -> Result<PathBuf> {
    let mut log = Stream::create(out, s, world)?;
    let mut samples: Vec<(ShipId, &LinkSample)> = (data.links.iter())
        .flat_map(|(to, v)| v.iter().map(move |sm| (*to, sm)))
        .collect();
    samples.sort_by_key(|(to, sm)| (sm.step, *to));
    let mut samples = samples.into_iter().peekable();
    let mut events = data.events.iter().peekable();
    for row in read_rows(&out.join("telemetry.csv"))? {
        let st = row?;
        if log.is_new(st.step) {
            // The samples and events of the steps before, then this step.
            while let Some((to, sm)) = samples.next_if(|(_, sm)| sm.step < st.step) {
                log.sample(to, sm)?;
            }
            while let Some(e) = events.next_if(|e| e.step < st.step) {
                log.event(e)?;
            }
            log.begin(st.step)?;
        }
        log.state(&st)?;
    }
    // What came after the last row (the last samples, events of the end) is kept too.
    for (to, sm) in samples {
        log.sample(to, sm)?;
    }
    for e in events {
        log.event(e)?;
    }
    log.finish()
}

/// `telemetry.mcap` being written, a step at a time: for each step its states and its
/// link samples, then the events of the step (labelled with it, they come with the states
/// of the next one), then [`Stream::begin`] of the next step. The run is replayed on a [`Board`]
/// as it is logged, and the scene frames are drawn from the board.
pub struct Stream {
    log: Log<BufWriter<std::fs::File>>,
    path: PathBuf,
    channels: Channels,
    board: Board,
    /// Steps between two scene frames.
    scene_every: u64,
    ship_size: f64,
    leader: ShipId,
    ships: usize,
    /// The step and time of the last state logged.
    last: Option<(u64, f64)>,
    /// A chart's projection, for the fixes, and each ship's colour.
    georef: Option<shared::geometry::chart::Georef>,
    colours: Vec<[f64; 3]>,
    /// Whether the ships have a heading (a kinetic model).
    kinetic: bool,
}

impl Stream {
    /// Create `telemetry.mcap` in `out`: its attachments, channels and the scene's
    /// background.
    pub fn create(out: &Path, s: &Scenario, world: &World) -> Result<Self> {
        let path = out.join(FILE);
        let file = std::fs::File::create(&path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        // No CRC of the chunks or of the data section (zero: "not computed", which every
        // reader accepts). The crate writes a state as seven small writes, each through
        // two CRCs (of the chunk as written and as stored, the same bytes without
        // compression): a fifth of this thread, the slowest of `simulate`; measured
        // A/B, six runs each, 0.47-0.50 s with them and 0.43-0.45 s without for 50 ships
        // x 16,000 steps. The summary section and the attachments keep theirs.
        let w = mcap::WriteOptions::new()
            .profile("")
            .calculate_chunk_crcs(false)
            .calculate_data_section_crc(false)
            .create(BufWriter::with_capacity(1 << 16, file))
            .with_context(|| format!("cannot write {}", path.display()))?;
        let mut log = Log {
            w,
            seq: Vec::new(),
            buf: Vec::with_capacity(cdr::LEN),
            scene: String::new(),
        };
        let (width, height) = world.map.size();
        let overview = Overview::new(s, world);
        let start = (|| {
            attach(
                &mut log,
                "overview.json",
                "application/json",
                serde_json::to_vec(&overview)?,
            )?;
            attach(&mut log, "map.png", "image/png", map_png(&world.map))?;
            let channels = Channels::declare(&mut log, s.ships(), s.map.georef().is_some())?;
            let background = scene::background(&world.map, &overview);
            log.put_scene(channels.scene, 0.0, &background)?;
            Ok::<_, anyhow::Error>(channels)
        })();
        let channels = start.with_context(|| format!("cannot write {}", path.display()))?;
        let palette = crate::plots::Palette::new(s);
        Ok(Self {
            log,
            path,
            channels,
            board: Board::new(s),
            scene_every: ((SCENE_EVERY_S / s.dt).round() as u64).max(1),
            // Whole metres: the size is drawn in every frame.
            ship_size: (width.max(height) / 120.0).round().max(1.0),
            leader: s.leader_id(),
            ships: s.ships(),
            last: None,
            georef: s.map.georef(),
            kinetic: s.kinetic(),
            colours: (1..=s.ships())
                .map(|id| {
                    let c = if id as ShipId == s.leader_id() {
                        plotters::style::RGBColor(0, 0, 0)
                    } else {
                        palette.follower(id)
                    };
                    [c.0, c.1, c.2].map(|v| f64::from(v) / 255.0)
                })
                .collect(),
        })
    }

    fn context<T>(&self, r: Result<T>) -> Result<T> {
        r.with_context(|| format!("cannot write {}", self.path.display()))
    }

    /// Whether `step` is not the last state's.
    pub fn is_new(&self, step: u64) -> bool {
        self.last.is_none_or(|(last, _)| last != step)
    }

    /// Start step `step`: the scene frame of the step before, if one is due.
    pub fn begin(&mut self, step: u64) -> Result<()> {
        match self.last {
            Some((last, t)) if last != step && last % self.scene_every == 0 => {
                let r = self.frame(t);
                self.context(r)
            }
            _ => Ok(()),
        }
    }

    /// Log an event (and show it on the board).
    pub fn event(&mut self, e: &Record) -> Result<()> {
        self.board.event(e);
        let r = self.log.put(self.channels.events, e.t, e);
        self.context(r)
    }

    /// Log a receiving ship's link sample (and show it on the board).
    pub fn sample(&mut self, to: ShipId, sm: &LinkSample) -> Result<()> {
        self.board.sample(to, sm);
        let json = LinksJson {
            step: sm.step,
            t: sm.t,
            to,
            links: sm.links.clone(),
        };
        let r = self.log.put(self.channels.links, sm.t, &json);
        self.context(r)
    }

    /// Log a ship's state of the step begun.
    pub fn state(&mut self, st: &ShipState) -> Result<()> {
        let Some(&ch) = (st.ship as usize)
            .checked_sub(1)
            .and_then(|i| self.channels.ships.get(i))
        else {
            bail!(
                "telemetry has ship {}, the scenario has {}",
                st.ship,
                self.ships
            );
        };
        self.board.state(st);
        let mut buf = std::mem::take(&mut self.log.buf);
        cdr::encode(st, &mut buf);
        let r = self.log.put_bytes(ch, st.t, &buf);
        self.log.buf = buf;
        self.last = Some((st.step, st.t));
        self.context(r)?;
        if st.step.is_multiple_of(self.scene_every) {
            let r = self.fix(st);
            self.context(r)?;
        }
        Ok(())
    }

    /// A ship's `foxglove.LocationFix` on a chart's map: its lat/lon, velocity east and
    /// north, heading (clockwise from north) under a kinetic model, and colour.
    fn fix(&mut self, st: &ShipState) -> Result<()> {
        let (Some(g), Some(&ch)) = (&self.georef, self.channels.fixes.get(st.ship as usize - 1))
        else {
            return Ok(());
        };
        let (lon, lat) = g.to_lonlat(st.pos)?;
        let t = ns(st.t);
        let [r, gr, b] = self.colours[st.ship as usize - 1];
        let mut fix = serde_json::json!({
            "timestamp": { "sec": t / 1_000_000_000, "nsec": t % 1_000_000_000 },
            "frame_id": format!("ship-{}", st.ship),
            "latitude": lat,
            "longitude": lon,
            "altitude": 0.0,
            "position_covariance": ([0.0_f64; 9]),
            "position_covariance_type": 0,
            "velocity": { "x": st.vel.x, "y": st.vel.y, "z": 0.0 },
            "color": { "r": r, "g": gr, "b": b, "a": 1.0 },
        });
        if self.kinetic {
            let heading = (std::f64::consts::FRAC_PI_2 - st.psi).rem_euclid(std::f64::consts::TAU);
            fix["heading"] = heading.into();
        }
        self.log.put_bytes(ch, st.t, &serde_json::to_vec(&fix)?)
    }

    /// The last scene frame, then the summary and the end of the file.
    pub fn finish(mut self) -> Result<PathBuf> {
        if let Some((_, t)) = self.last {
            let r = self.frame(t);
            self.context(r)?;
        }
        let r = self.log.w.finish().map_err(anyhow::Error::from);
        self.context(r)?;
        Ok(self.path)
    }

    /// Log a scene frame of the board at `t`.
    fn frame(&mut self, t: f64) -> Result<()> {
        let frame = scene::frame(&self.board.frame(None), ns(t), self.leader, self.ship_size);
        self.log.put_scene(self.channels.scene, t, &frame)
    }
}

/// Attach a file named `name` to the log, at time 0.
fn attach<W: Write + Seek>(
    log: &mut Log<W>,
    name: &str,
    media: &str,
    bytes: Vec<u8>,
) -> Result<()> {
    log.w.attach(&mcap::Attachment {
        log_time: 0,
        create_time: 0,
        name: name.into(),
        media_type: media.into(),
        data: bytes.into(),
    })?;
    Ok(())
}

/// The log's channels, each with its schema.
struct Channels {
    scene: u16,
    events: u16,
    links: u16,
    /// Each ship's state channel, at its id - 1.
    ships: Vec<u16>,
    /// Each ship's fix channel on a chart's map, at its id - 1 (else empty).
    fixes: Vec<u16>,
}

impl Channels {
    /// Add the schemas, then the channels of the fleet and of each of its `ships` ships.
    fn declare<W: Write + Seek>(log: &mut Log<W>, ships: usize, geo: bool) -> Result<Self> {
        let state_schema = log
            .w
            .add_schema(cdr::NAME, "ros2msg", cdr::SCHEMA.as_bytes())?;
        let scene_schema = log.w.add_schema(
            "foxglove.SceneUpdate",
            "jsonschema",
            SCENE_SCHEMA.as_bytes(),
        )?;
        let event_schema =
            log.w
                .add_schema("shoal.Event", "jsonschema", EVENT_SCHEMA.as_bytes())?;
        let links_schema =
            log.w
                .add_schema("shoal.LinkSample", "jsonschema", LINKS_SCHEMA.as_bytes())?;
        let scene = log.channel("/fleet/scene", scene_schema, "json")?;
        let events = log.channel("/fleet/events", event_schema, "json")?;
        let links = log.channel("/fleet/links", links_schema, "json")?;
        let count = ships;
        let ships: Vec<u16> = (1..=count as ShipId)
            .map(|id| log.channel(&format!("/ship/{id}/state"), state_schema, "cdr"))
            .collect::<Result<_>>()?;
        let fixes = match geo {
            false => Vec::new(),
            true => {
                let schema = log.w.add_schema(
                    "foxglove.LocationFix",
                    "jsonschema",
                    FIX_SCHEMA.as_bytes(),
                )?;
                (1..=count as ShipId)
                    .map(|id| log.channel(&format!("/ship/{id}/fix"), schema, "json"))
                    .collect::<Result<_>>()?
            }
        };
        Ok(Self {
            scene,
            events,
            links,
            ships,
            fixes,
        })
    }
}

/// A run read back from its `telemetry.mcap`.
#[derive(Debug)]
pub struct Recording {
    pub overview: Overview,
    pub map_png: Vec<u8>,
    /// Every state, in step order (ships in id order within a step).
    pub states: Vec<ShipState>,
    pub events: Vec<Record>,
    /// (receiving ship, sample), in step order.
    pub links: Vec<(ShipId, LinkSample)>,
}

/// Read a `telemetry.mcap` written by [`Stream`] (from the files by [`write()`], or as
/// `simulate` goes), or one whose states are JSON, as they were before they were CDR.
pub fn read(path: &Path) -> Result<Recording> {
    let buf = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let bad = |what: String| anyhow!("{}: {what}", path.display());
    let summary = mcap::Summary::read(&buf)
        .map_err(|e| bad(format!("not a readable MCAP file ({e})")))?
        .ok_or_else(|| {
            bad("has no summary section (was the run interrupted while writing it?)".into())
        })?;
    let (mut overview, mut map) = (None, None);
    for index in &summary.attachment_indexes {
        let a = mcap::read::attachment(&buf, index)
            .map_err(|e| bad(format!("attachment {}: {e}", index.name)))?;
        match a.name.as_str() {
            "overview.json" => {
                overview = Some(
                    serde_json::from_slice::<Overview>(&a.data)
                        .map_err(|e| bad(format!("overview.json: {e}")))?,
                )
            }
            "map.png" => map = Some(a.data.into_owned()),
            _ => {}
        }
    }
    let overview = overview.ok_or_else(|| {
        bad("has no overview.json attachment: not written by this project".into())
    })?;
    let map_png = map.ok_or_else(|| bad("has no map.png attachment".into()))?;
    let (mut states, mut events, mut links) = (Vec::new(), Vec::new(), Vec::new());
    for msg in mcap::MessageStream::new(&buf).map_err(|e| bad(e.to_string()))? {
        let msg = msg.map_err(|e| bad(e.to_string()))?;
        let topic = msg.channel.topic.as_str();
        let what =
            |e: &dyn std::fmt::Display| bad(format!("message {} on {topic}: {e}", msg.sequence));
        if topic.starts_with("/ship/") && topic.ends_with("/state") {
            let state = match msg.channel.message_encoding.as_str() {
                "cdr" => cdr::decode(&msg.data).map_err(|e| what(&e))?,
                "json" => (serde_json::from_slice::<StateJson>(&msg.data))
                    .map_err(|e| what(&e))?
                    .state()
                    .map_err(|e| what(&e))?,
                other => return Err(what(&format!("message encoding {other:?}"))),
            };
            states.push(state);
        } else if topic == "/fleet/events" {
            events.push(serde_json::from_slice::<Record>(&msg.data).map_err(|e| what(&e))?);
        } else if topic == "/fleet/links" {
            let j: LinksJson = serde_json::from_slice(&msg.data).map_err(|e| what(&e))?;
            links.push((
                j.to,
                LinkSample {
                    step: j.step,
                    t: j.t,
                    links: j.links,
                },
            ));
        }
    }
    states.sort_by_key(|s| (s.step, s.ship));
    events.sort_by_key(|e| e.step);
    links.sort_by_key(|(to, s)| (s.step, *to));
    Ok(Recording {
        overview,
        map_png,
        states,
        events,
        links,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_state_survives_json_exactly() {
        let s = ShipState {
            ship: 3,
            step: 7,
            t: 0.35000000000000003,
            pos: Vec2::new(1.0 / 3.0, -1e-7),
            vel: Vec2::new(2.5, f64::MIN_POSITIVE),
            dev: Vec2::new(-25.0, 50.0),
            dev_rate: Vec2::new(0.1, 0.2),
            psi: 3.0,
            r: -0.25,
            mode: Mode::Hold,
            leader_hops: 255,
        };
        let text = serde_json::to_string(&StateJson::from(&s)).unwrap();
        let back: StateJson = serde_json::from_str(&text).unwrap();
        assert_eq!(back.state().unwrap(), s);
    }
}

#[cfg(test)]
mod recordings {
    use super::*;

    /// A log as the state channels were before they were CDR: JSON states.
    fn json_log(path: &Path, s: &Scenario, world: &World, states: &[ShipState]) {
        let file = std::fs::File::create(path).unwrap();
        let w = mcap::WriteOptions::new()
            .create(BufWriter::new(file))
            .unwrap();
        let mut log = Log {
            w,
            seq: Vec::new(),
            buf: Vec::new(),
            scene: String::new(),
        };
        let overview = serde_json::to_vec(&Overview::new(s, world)).unwrap();
        attach(&mut log, "overview.json", "application/json", overview).unwrap();
        attach(&mut log, "map.png", "image/png", map_png(&world.map)).unwrap();
        let schema = log
            .w
            .add_schema("shoal.ShipState", "jsonschema", b"{}")
            .unwrap();
        let ch = log.channel("/ship/1/state", schema, "json").unwrap();
        for st in states {
            log.put(ch, st.t, &StateJson::from(st)).unwrap();
        }
        log.w.finish().unwrap();
    }

    #[test]
    fn a_recording_with_json_states_still_reads() {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../configs/thesis-4-case1.toml"
        ))
        .unwrap();
        let s = Scenario::parse(&text).unwrap();
        let map = s.build_map(None).unwrap();
        let world = World::prepare(&s, map).unwrap();
        let states: Vec<ShipState> = (0..3)
            .map(|k| ShipState {
                step: k,
                t: k as f64 * 0.05,
                ..ShipState::at_rest(1, Vec2::new(1.0 / 3.0, 2.0), Vec2::new(-50.0, 0.1))
            })
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(FILE);
        json_log(&path, &s, &world, &states);
        assert_eq!(read(&path).unwrap().states, states);
    }
}
