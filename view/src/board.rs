//! The fleet's picture at one moment, as the views draw it: each ship's latest state,
//! whether it is alive, silent or dead, whether its safety filter is acting and whether it
//! trails behind the leader; each formation link live, lossy or cut. Fed with
//! telemetry rows, events and link counters, in any mix (a live run, an MCAP replay, the
//! MCAP writer); pure, so that all three show the same thing.

use std::collections::{BTreeMap, BTreeSet};

use serde::Serialize;
use shared::control::graph::ShipId;
use shared::control::ship::{Mode, ShipState};
use shared::protocol::events::{Kind, Record};
use shared::protocol::telemetry::LinkSample;
use shared::run::scenario::Scenario;

use crate::data::Flag;
use crate::overview::Overview;

/// What the views know about a ship's process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    Alive,
    /// Heard nothing for longer than its silence limit.
    Silent,
    /// Its process or liveliness token is gone.
    Dead,
}

/// A formation link as drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LinkState {
    /// Messages arrive and none was lost in the last sample.
    Live,
    /// Messages arrive, but some were lost in the last sample.
    Lossy,
    /// The receiver stopped using it, or one end is silent or dead.
    Cut,
}

/// One ship in a [`Frame`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ShipView {
    pub ship: ShipId,
    pub x: f64,
    pub y: f64,
    pub vx: f64,
    pub vy: f64,
    pub mode: &'static str,
    pub leader_hops: u8,
    pub status: Status,
    /// Its safety filter is acting (a `safety_engaged` not yet released).
    pub safety_engaged: bool,
    /// It trails behind the leader (the last `formation_trail` said `trailing`).
    pub trailing: bool,
}

/// One directed formation link in a [`Frame`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LinkView {
    pub from: ShipId,
    pub to: ShipId,
    pub state: LinkState,
}

/// What `/api/stream` sends: the fleet at one step.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Frame {
    pub step: u64,
    pub t: f64,
    pub ships: Vec<ShipView>,
    pub links: Vec<LinkView>,
    /// State messages delivered on the formation links per simulated second, over the
    /// last samples of the ships' counters.
    pub link_msgs_per_s: f64,
    /// Messages lost on the formation links so far (injected, dropped or missing).
    pub lost: u64,
    /// How the run ended, once it has.
    pub ended: Option<String>,
}

pub fn mode_name(m: Mode) -> &'static str {
    match m {
        Mode::Normal => "normal",
        Mode::Degraded => "degraded",
        Mode::Hold => "hold",
        Mode::Stopped => "stopped",
    }
}

/// Counters of one link at the last sample: (t, delivered, lost).
type Counts = (f64, u64, u64);

#[derive(Debug, Clone)]
pub struct Board {
    links: Vec<(ShipId, ShipId)>,
    /// Each ship's latest state, by ship id (index 0 unused): looked up for every state
    /// logged.
    states: Vec<Option<ShipState>>,
    status: BTreeMap<ShipId, Status>,
    /// The ships' flags that are on ([`Flag::of`] their events).
    flags: BTreeSet<(ShipId, Flag)>,
    /// Links whose receiver reported them lost and not yet restored.
    cut: BTreeSet<(ShipId, ShipId)>,
    /// Links that lost messages between their last two samples.
    lossy: BTreeSet<(ShipId, ShipId)>,
    last: BTreeMap<(ShipId, ShipId), Counts>,
    /// Per receiver: delivered messages per simulated second in its last sample interval.
    rate: BTreeMap<ShipId, f64>,
    step: u64,
    t: f64,
}

impl Board {
    pub fn new(s: &Scenario) -> Self {
        let g = &s.formation.graph;
        let links = (1..=s.ships() as ShipId)
            .flat_map(|to| g.in_links(to).iter().map(move |(from, _)| (*from, to)))
            .collect();
        Self::with_links(s.ships(), links)
    }

    /// The board of a recorded run.
    pub fn from_overview(o: &Overview) -> Self {
        let links = o.adjacency.iter().map(|l| (l.from, l.to)).collect();
        Self::with_links(o.ships.len(), links)
    }

    fn with_links(ships: usize, links: Vec<(ShipId, ShipId)>) -> Self {
        Self {
            links,
            states: Vec::new(),
            status: (1..=ships as ShipId).map(|i| (i, Status::Alive)).collect(),
            flags: BTreeSet::new(),
            cut: BTreeSet::new(),
            lossy: BTreeSet::new(),
            last: BTreeMap::new(),
            rate: BTreeMap::new(),
            step: 0,
            t: 0.0,
        }
    }

    /// The directed formation links (from, to), receivers in id order.
    #[cfg(test)]
    pub fn links(&self) -> &[(ShipId, ShipId)] {
        &self.links
    }

    pub fn state(&mut self, st: &ShipState) {
        if st.step >= self.step {
            (self.step, self.t) = (st.step, st.t);
        }
        let i = st.ship as usize;
        if i >= self.states.len() {
            self.states.resize(i + 1, None);
        }
        let slot = &mut self.states[i];
        if slot.is_none_or(|old| old.step <= st.step) {
            *slot = Some(*st);
        }
    }

    pub fn event(&mut self, r: &Record) {
        if let (Some(ship), Some((flag, on))) = (r.ship, Flag::of(&r.kind)) {
            if on {
                self.flags.insert((ship, flag));
            } else {
                self.flags.remove(&(ship, flag));
            }
        }
        match (r.kind, r.ship) {
            (Kind::LinkLost { from }, Some(to)) => {
                self.cut.insert((from, to));
            }
            (Kind::LinkRestored { from }, Some(to)) => {
                self.cut.remove(&(from, to));
            }
            (Kind::ShipDead, Some(ship)) => {
                self.status.insert(ship, Status::Dead);
            }
            (Kind::ShipSilent, Some(ship)) => {
                self.status.insert(ship, Status::Silent);
            }
            (Kind::ShipRejoined, Some(ship)) => {
                self.status.insert(ship, Status::Alive);
            }
            _ => {}
        }
    }

    /// A receiver's link counters (counts since its start).
    pub fn sample(&mut self, to: ShipId, sample: &LinkSample) {
        let mut delivered = 0u64;
        let mut dt = 0.0f64;
        for l in &sample.links {
            let now = (
                sample.t,
                l.received - l.dropped.min(l.received),
                l.dropped + l.missing,
            );
            let before = self.last.insert((l.from, to), now);
            match before {
                Some((t0, d0, lost0)) if t0 < sample.t => {
                    if now.2 > lost0 {
                        self.lossy.insert((l.from, to));
                    } else {
                        self.lossy.remove(&(l.from, to));
                    }
                    delivered += now.1.saturating_sub(d0);
                    dt = dt.max(sample.t - t0);
                }
                // A ship that restarted its counters (rejoined) starts over.
                Some(_) | None => {
                    self.lossy.remove(&(l.from, to));
                }
            }
        }
        if dt > 0.0 {
            self.rate.insert(to, delivered as f64 / dt);
        }
    }

    pub fn status(&self, ship: ShipId) -> Status {
        self.status.get(&ship).copied().unwrap_or(Status::Alive)
    }

    pub fn link_state(&self, from: ShipId, to: ShipId) -> LinkState {
        let ends_up = self.status(from) == Status::Alive && self.status(to) == Status::Alive;
        if !ends_up || self.cut.contains(&(from, to)) {
            LinkState::Cut
        } else if self.lossy.contains(&(from, to)) {
            LinkState::Lossy
        } else {
            LinkState::Live
        }
    }

    pub fn frame(&self, ended: Option<String>) -> Frame {
        let ships = (self.states.iter().flatten())
            .map(|st| ShipView {
                ship: st.ship,
                x: st.pos.x,
                y: st.pos.y,
                vx: st.vel.x,
                vy: st.vel.y,
                mode: mode_name(st.mode),
                leader_hops: st.leader_hops,
                status: self.status(st.ship),
                safety_engaged: self.flags.contains(&(st.ship, Flag::Engaged)),
                trailing: self.flags.contains(&(st.ship, Flag::Trailing)),
            })
            .collect();
        let links = (self.links.iter())
            .map(|&(from, to)| LinkView {
                from,
                to,
                state: self.link_state(from, to),
            })
            .collect();
        Frame {
            step: self.step,
            t: self.t,
            ships,
            links,
            link_msgs_per_s: self.rate.values().sum(),
            lost: self.last.values().map(|c| c.2).sum(),
            ended,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::control::ship::LinkStats;
    use shared::geometry::map::Vec2;

    fn scenario() -> Scenario {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../configs/thesis-4-case1.toml"
        ))
        .unwrap();
        Scenario::parse(&text).unwrap()
    }

    fn sample(t: f64, from: ShipId, received: u64, dropped: u64, missing: u64) -> LinkSample {
        LinkSample {
            step: (t * 20.0) as u64,
            t,
            links: vec![LinkStats {
                from,
                received,
                dropped,
                missing,
                implausible: 0,
            }],
        }
    }

    #[test]
    fn every_formation_link_of_the_graph_is_on_the_board() {
        let s = scenario();
        let b = Board::new(&s);
        let expected: usize = (1..=s.ships() as ShipId)
            .map(|i| s.formation.graph.in_links(i).len())
            .sum();
        assert_eq!(b.links().len(), expected);
        assert!(b
            .frame(None)
            .links
            .iter()
            .all(|l| l.state == LinkState::Live));
    }

    #[test]
    fn a_link_is_lossy_while_its_last_sample_lost_messages_and_live_after() {
        let s = scenario();
        let mut b = Board::new(&s);
        let (from, to) = b.links()[0];
        b.sample(to, &sample(1.0, from, 20, 0, 0));
        assert_eq!(b.link_state(from, to), LinkState::Live);
        b.sample(to, &sample(2.0, from, 40, 5, 1));
        assert_eq!(b.link_state(from, to), LinkState::Lossy);
        assert_eq!(b.frame(None).lost, 6);
        assert!((b.frame(None).link_msgs_per_s - 15.0).abs() < 1e-9);
        b.sample(to, &sample(3.0, from, 60, 5, 1));
        assert_eq!(b.link_state(from, to), LinkState::Live);
    }

    #[test]
    fn a_lost_link_is_cut_until_restored_and_a_dead_ship_cuts_its_links() {
        let s = scenario();
        let mut b = Board::new(&s);
        let (from, to) = b.links()[0];
        let ev = |kind, ship| Record {
            kind,
            ship: Some(ship),
            step: 1,
            t: 0.05,
        };
        b.event(&ev(Kind::LinkLost { from }, to));
        assert_eq!(b.link_state(from, to), LinkState::Cut);
        b.event(&ev(Kind::LinkRestored { from }, to));
        assert_eq!(b.link_state(from, to), LinkState::Live);
        b.event(&ev(Kind::ShipDead, from));
        assert_eq!(b.status(from), Status::Dead);
        assert_eq!(b.link_state(from, to), LinkState::Cut);
        b.event(&ev(Kind::ShipRejoined, from));
        assert_eq!(b.link_state(from, to), LinkState::Live);
    }

    #[test]
    fn a_ship_is_engaged_from_safety_engaged_to_released_and_trailing_while_it_says_so() {
        let s = scenario();
        let mut b = Board::new(&s);
        for id in [1, 2] {
            b.state(&ShipState::at_rest(id, Vec2::zeros(), Vec2::zeros()));
        }
        let flags = |b: &Board| {
            (b.frame(None).ships.iter())
                .map(|v| (v.ship, v.safety_engaged, v.trailing))
                .collect::<Vec<_>>()
        };
        assert_eq!(flags(&b), [(1, false, false), (2, false, false)]);
        let ev = |kind, step| Record {
            kind,
            ship: Some(2),
            step,
            t: step as f64 * 0.05,
        };
        b.event(&ev(Kind::SafetyEngaged, 10));
        assert_eq!(flags(&b), [(1, false, false), (2, true, false)]);
        b.event(&ev(Kind::FormationTrail { trailing: true }, 12));
        b.event(&ev(Kind::SafetyInfeasible, 13));
        assert_eq!(flags(&b), [(1, false, false), (2, true, true)]);
        b.event(&ev(
            Kind::SafetyReleased {
                max_correction: 0.5,
            },
            40,
        ));
        assert_eq!(flags(&b), [(1, false, false), (2, false, true)]);
        b.event(&ev(Kind::FormationTrail { trailing: false }, 50));
        assert_eq!(flags(&b), [(1, false, false), (2, false, false)]);
    }

    #[test]
    fn the_frame_keeps_each_ships_newest_state() {
        let s = scenario();
        let mut b = Board::new(&s);
        let mut st = ShipState::at_rest(2, Vec2::new(1.0, 2.0), Vec2::zeros());
        st.step = 5;
        b.state(&st);
        let mut old = st;
        old.step = 3;
        old.pos = Vec2::new(9.0, 9.0);
        b.state(&old);
        let f = b.frame(None);
        assert_eq!((f.step, f.ships.len()), (5, 1));
        assert_eq!((f.ships[0].x, f.ships[0].y), (1.0, 2.0));
    }
}
