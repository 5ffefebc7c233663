//! A finished run read back from its directory, in the compact form the plots and the
//! live views use: each ship's track, the events, the link counters; and from the events,
//! where each ship's safety filter acted and where it trailed behind the leader.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::Path;

use anyhow::{bail, Context, Result};
use shared::control::graph::ShipId;
use shared::control::ship::{LinkStats, ShipState};
use shared::geometry::map::Vec2;
use shared::protocol::events::{Kind, Record};
use shared::protocol::telemetry::{self, push_link_rows, LinkSample, LINKS_HEADER};

/// A source of rows in (step, ship) order.
pub type Rows = Box<dyn Iterator<Item = Result<ShipState>>>;

/// The rows of a telemetry file, checked line by line (errors name the file and line).
pub fn read_rows(path: &Path) -> Result<Rows> {
    let f = File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let path = path.to_path_buf();
    let mut lines = BufReader::new(f).lines().enumerate();
    let geo = match lines.next() {
        Some((_, Ok(h))) => {
            let (base, geo) = match h.strip_suffix(telemetry::GEO_COLUMNS) {
                Some(base) => (base, true),
                None => (h.as_str(), false),
            };
            if base != telemetry::HEADER && base != telemetry::KINETIC_HEADER {
                bail!("{}: not a telemetry file (header {h:?})", path.display());
            }
            geo
        }
        Some((_, Err(e))) => bail!("cannot read {}: {e}", path.display()),
        None => return Ok(Box::new(std::iter::empty())),
    };
    Ok(Box::new(lines.map(move |(i, line)| {
        let line = line.with_context(|| format!("cannot read {}", path.display()))?;
        telemetry::parse_row_with(&line, geo)
            .map_err(|e| anyhow::anyhow!("{} line {}: {e}", path.display(), i + 1))
    })))
}

/// One row of a ship's track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    pub step: u64,
    pub t: f64,
    pub pos: Vec2,
    pub dev: Vec2,
    pub mode: u8,
}

impl From<&ShipState> for Point {
    fn from(s: &ShipState) -> Self {
        Self {
            step: s.step,
            t: s.t,
            pos: s.pos,
            dev: s.dev,
            mode: s.mode.code(),
        }
    }
}

/// A run's telemetry, events and link counters.
#[derive(Debug, Default)]
pub struct RunData {
    /// Per ship (index id - 1), its rows in step order.
    pub tracks: Vec<Vec<Point>>,
    pub events: Vec<Record>,
    /// Per receiving ship, its samples in step order.
    pub links: BTreeMap<ShipId, Vec<LinkSample>>,
}

impl RunData {
    /// Read `telemetry.csv`, `events.jsonl` and `links.csv` (the last two may be absent)
    /// of a run of `ships` ships.
    pub fn load(dir: &Path, ships: usize) -> Result<Self> {
        let mut tracks = vec![Vec::new(); ships];
        for row in read_rows(&dir.join("telemetry.csv"))? {
            let s = row?;
            let Some(track) = (s.ship as usize)
                .checked_sub(1)
                .and_then(|i| tracks.get_mut(i))
            else {
                bail!(
                    "telemetry.csv has ship {}, the scenario has {ships}",
                    s.ship
                );
            };
            track.push(Point::from(&s));
        }
        Ok(Self {
            tracks,
            events: read_events(&dir.join("events.jsonl"))?,
            links: read_links(&dir.join("links.csv"))?,
        })
    }

    /// The simulated time of the last step.
    pub fn duration(&self) -> f64 {
        self.tracks
            .iter()
            .filter_map(|t| t.last())
            .map(|p| p.t)
            .fold(0.0, f64::max)
    }

    /// Whether any link lost a message.
    pub fn any_loss(&self) -> bool {
        (self.links.values())
            .filter_map(|v| v.last())
            .any(|l| l.links.iter().any(|s| s.dropped + s.missing > 0))
    }
}

/// What a ship's events switch on and off that the views mark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Flag {
    /// Its safety filter is acting: from `safety_engaged` to `safety_released`.
    Engaged,
    /// It trails behind the leader: from `formation_trail` `trailing: true` to `false`.
    Trailing,
}

impl Flag {
    /// The flag an event switches, and to what (none for the other events).
    pub fn of(kind: &Kind) -> Option<(Flag, bool)> {
        match kind {
            Kind::SafetyEngaged => Some((Flag::Engaged, true)),
            Kind::SafetyReleased { .. } => Some((Flag::Engaged, false)),
            Kind::FormationTrail { trailing } => Some((Flag::Trailing, *trailing)),
            _ => None,
        }
    }
}

/// A stretch of a ship's run with a [`Flag`] on: from the step of the event that switched
/// it on to the step of the one that switched it off, or to the run's end (`to: None`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Episode {
    pub ship: ShipId,
    pub flag: Flag,
    pub from: u64,
    pub to: Option<u64>,
}

impl Episode {
    /// Whether `step` lies in it (both ends included).
    pub fn holds(&self, step: u64) -> bool {
        step >= self.from && self.to.is_none_or(|to| step <= to)
    }
}

/// The episodes of `events`, by ship and then by the step they began. An event that
/// switches on a flag already on, or off one already off, changes nothing.
pub fn episodes(events: &[Record]) -> Vec<Episode> {
    let mut open: BTreeMap<(ShipId, Flag), usize> = BTreeMap::new();
    let mut out: Vec<Episode> = Vec::new();
    let mut events: Vec<&Record> = events.iter().collect();
    events.sort_by_key(|r| r.step);
    for r in events {
        let (Some(ship), Some((flag, on))) = (r.ship, Flag::of(&r.kind)) else {
            continue;
        };
        let key = (ship, flag);
        match (on, open.get(&key)) {
            (true, None) => {
                open.insert(key, out.len());
                out.push(Episode {
                    ship,
                    flag,
                    from: r.step,
                    to: None,
                });
            }
            (false, Some(&i)) => {
                out[i].to = Some(r.step);
                open.remove(&key);
            }
            _ => {}
        }
    }
    out.sort_by_key(|e| (e.ship, e.from, e.flag));
    out
}

/// The lines of an `events.jsonl` (none if it is absent).
pub fn read_events(path: &Path) -> Result<Vec<Record>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    (text.lines().enumerate())
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l)
                .with_context(|| format!("{} line {}: not an event", path.display(), i + 1))
        })
        .collect()
}

/// A `links.csv` (none if it is absent): the samples of each receiving ship.
pub fn read_links(path: &Path) -> Result<BTreeMap<ShipId, Vec<LinkSample>>> {
    let mut out: BTreeMap<ShipId, Vec<LinkSample>> = BTreeMap::new();
    if !path.exists() {
        return Ok(out);
    }
    let f = std::fs::File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    for (i, line) in BufReader::new(f).lines().enumerate() {
        let line = line.with_context(|| format!("cannot read {}", path.display()))?;
        if i == 0 {
            if line != LINKS_HEADER {
                bail!("{}: not a links file (header {line:?})", path.display());
            }
            continue;
        }
        let bad = || anyhow::anyhow!("{} line {}: expected {LINKS_HEADER}", path.display(), i + 1);
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 8 {
            return Err(bad());
        }
        let int = |k: usize| f[k].parse::<u64>().map_err(|_| bad());
        let (step, t) = (int(0)?, f[1].parse::<f64>().map_err(|_| bad())?);
        let id = |k: usize| int(k).and_then(|v| ShipId::try_from(v).map_err(|_| bad()));
        let (from, to) = (id(2)?, id(3)?);
        let stats = LinkStats {
            from,
            received: int(4)?,
            dropped: int(5)?,
            missing: int(6)?,
            implausible: int(7)?,
        };
        let samples = out.entry(to).or_default();
        match samples.last_mut() {
            Some(last) if last.step == step => last.links.push(stats),
            _ => samples.push(LinkSample {
                step,
                t,
                links: vec![stats],
            }),
        }
    }
    Ok(out)
}

/// Write `links.csv` from `(receiving ship, sample)` pairs in step order.
pub fn write_links<'a>(
    path: &Path,
    samples: impl IntoIterator<Item = (ShipId, &'a LinkSample)>,
) -> Result<()> {
    let mut text = String::from(LINKS_HEADER);
    text.push('\n');
    for (to, s) in samples {
        push_link_rows(&mut text, to, s);
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(ship: ShipId, kind: Kind, step: u64) -> Record {
        Record {
            kind,
            ship: Some(ship),
            step,
            t: step as f64 * 0.05,
        }
    }

    fn episode(ship: ShipId, flag: Flag, from: u64, to: Option<u64>) -> Episode {
        Episode {
            ship,
            flag,
            from,
            to,
        }
    }

    #[test]
    fn episodes_run_from_engaged_to_released_and_from_trail_on_to_off() {
        let released = Kind::SafetyReleased {
            max_correction: 0.3,
        };
        let trail = |trailing| Kind::FormationTrail { trailing };
        let events = [
            ev(3, Kind::SafetyEngaged, 10),
            ev(2, Kind::LinkLost { from: 1 }, 11),
            ev(3, Kind::SafetyInfeasible, 12),
            ev(3, trail(true), 15),
            ev(3, released, 40),
            ev(3, trail(false), 60),
            ev(3, Kind::SafetyEngaged, 70),
            ev(3, released, 90),
        ];
        assert_eq!(
            episodes(&events),
            [
                episode(3, Flag::Engaged, 10, Some(40)),
                episode(3, Flag::Trailing, 15, Some(60)),
                episode(3, Flag::Engaged, 70, Some(90)),
            ]
        );
        let e = episode(3, Flag::Engaged, 10, Some(40));
        assert!(!e.holds(9) && e.holds(10) && e.holds(40) && !e.holds(41));
    }

    #[test]
    fn an_episode_still_on_at_the_end_runs_to_the_end_and_repeats_change_nothing() {
        let events = [
            ev(
                1,
                Kind::SafetyReleased {
                    max_correction: 0.1,
                },
                5,
            ),
            ev(1, Kind::SafetyEngaged, 20),
            ev(2, Kind::FormationTrail { trailing: true }, 25),
            ev(1, Kind::SafetyEngaged, 30),
            ev(2, Kind::FormationTrail { trailing: true }, 35),
        ];
        let got = episodes(&events);
        assert_eq!(
            got,
            [
                episode(1, Flag::Engaged, 20, None),
                episode(2, Flag::Trailing, 25, None),
            ]
        );
        assert!(got[0].holds(u64::MAX));
        assert!(episodes(&[]).is_empty());
    }
}
