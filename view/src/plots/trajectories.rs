//! `trajectories.png`/`.svg`: the map with its land, the leader's planned path, every
//! ship's track in its own colour, the formation drawn at ten evenly spaced moments (as
//! thesis figures 3.24 and 4.5), start, goal, and beside the map a legend (with a colour
//! bar by ship id for large fleets). Where a follower's safety filter acted, a band lies
//! under its track; where it trailed behind the leader, open circles sit on it (each in
//! the legend only when the run has one).

use plotters::coord::Shift;
use plotters::prelude::*;
use shared::control::graph::ShipId;
use shared::geometry::map::Vec2;
use shared::run::scenario::Scenario;
use shared::run::world::World;

use super::{
    err, fleet_bar, land_rects, map_chart, side_height, side_legend, thin, Entry, Figure, Mark,
    Palette, LAND, RING_RADIUS, SIDE,
};
use crate::data::{episodes, Episode, Flag, Point, RunData};

/// Moments at which the formation is drawn.
const MOMENTS: usize = 10;

/// The band under a track where the ship's safety filter acted: a highlighter's yellow,
/// no ship's colour.
fn engaged_band() -> ShapeStyle {
    RGBColor(255, 200, 0).mix(0.6).stroke_width(12)
}

/// The open circles on a track where the ship trailed behind the leader.
fn trail_ring() -> ShapeStyle {
    BLACK.mix(0.8).stroke_width(2)
}

/// Circles along a trailing stretch: one every this fraction of the map's width.
const RINGS_PER_WIDTH: f64 = 80.0;

pub struct Trajectories<'a> {
    s: &'a Scenario,
    world: &'a World,
    data: &'a RunData,
    palette: Palette,
    /// The followers' episodes with the filter acting or trailing.
    episodes: Vec<Episode>,
}

impl<'a> Trajectories<'a> {
    pub fn new(s: &'a Scenario, world: &'a World, data: &'a RunData) -> Self {
        let leader = s.leader_id();
        Self {
            s,
            world,
            data,
            palette: Palette::new(s),
            episodes: (episodes(&data.events).into_iter())
                .filter(|e| e.ship != leader)
                .collect(),
        }
    }

    /// Whether any follower had the flag on.
    fn has(&self, flag: Flag) -> bool {
        self.episodes.iter().any(|e| e.flag == flag)
    }

    /// The legend lines of the marks the run has.
    fn marks(&self) -> usize {
        [Flag::Engaged, Flag::Trailing]
            .into_iter()
            .filter(|f| self.has(*f))
            .count()
    }

    /// The parts of the tracks where the flag was on, as points in metres.
    fn stretches(&self, flag: Flag) -> Vec<Vec<(f64, f64)>> {
        (self.episodes.iter().filter(|e| e.flag == flag))
            .filter_map(|e| {
                let track = self.data.tracks.get((e.ship as usize).checked_sub(1)?)?;
                let a = track.partition_point(|p| p.step < e.from);
                let b = track.partition_point(|p| e.to.is_none_or(|to| p.step <= to));
                let pts: Vec<(f64, f64)> = thin(track.get(a..b)?, 4000)
                    .iter()
                    .map(|p| (p.pos.x, p.pos.y))
                    .collect();
                (!pts.is_empty()).then_some(pts)
            })
            .collect()
    }

    fn colour(&self, ship: ShipId) -> RGBColor {
        if ship == self.s.leader_id() {
            BLACK
        } else {
            self.palette.follower(ship as usize)
        }
    }

    /// The ships' positions at simulated time `t` (the last row at or before it).
    fn at(&self, t: f64) -> Vec<Option<Vec2>> {
        (self.data.tracks.iter())
            .map(|track: &Vec<Point>| {
                let i = track.partition_point(|p| p.t <= t + 1e-9);
                i.checked_sub(1).map(|i| track[i].pos)
            })
            .collect()
    }
}

impl Figure for Trajectories<'_> {
    fn size(&self) -> (u32, u32) {
        let (w, h) = self.world.map.size();
        let plot_w = 1300.0;
        let plot_h = (plot_w * h / w).clamp(300.0, 1400.0);
        // Tall enough for the legend and a colour bar beside the map.
        let marks = self.marks();
        let side_h = if self.palette.legend_per_ship() {
            80 + 23 * (self.s.ships() + 5 + marks) as u32
        } else {
            side_height(7 + marks)
        };
        (1300 + 100 + SIDE, (plot_h as u32 + 140).max(side_h))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let (width, _) = root.dim_in_pixel();
        let per_ship = self.palette.legend_per_ship();
        let (area, side) = root.split_horizontally(width - SIDE);
        let (w, h) = self.world.map.size();
        let mut chart = map_chart(&area, format!("{}: trajectories", self.s.name), 26, (w, h))?;
        let land = land_rects(&self.world.map, 800);
        chart
            .draw_series(land.iter().map(|r| Rectangle::new(*r, LAND.filled())))
            .map_err(err)?;
        let band = self.draw_engaged(&mut chart)?;
        let mut entries = self.draw_tracks(&mut chart, per_ship)?;
        entries.extend(band);
        entries.extend(self.draw_trailing(&mut chart)?);
        self.draw_moments(&mut chart)?;
        let path: Vec<(f64, f64)> = thin(&self.world.path.timed.samples, 3000)
            .iter()
            .map(|p| (p.x, p.y))
            .collect();
        let planned = RGBColor(220, 0, 200).stroke_width(2);
        chart
            .draw_series(DashedLineSeries::new(path, 10, 6, planned))
            .map_err(err)?;
        entries.push(Entry::new(
            "leader's planned path (on top)",
            Mark::Dashes(planned, 8, 4),
        ));
        entries.extend(self.draw_ends(&mut chart)?);
        entries.push(Entry::new(
            "formation at 10 moments",
            Mark::Line(BLACK.mix(0.55).stroke_width(1)),
        ));
        entries.push(Entry::new("land", Mark::Swatch(LAND)));
        let below = side_legend(&side, &entries, 60, 15)?;
        if !per_ship {
            fleet_bar(&side, below, self.s.ships() - 1)?;
        }
        Ok(())
    }
}

type Chart<'b, DB> = ChartContext<
    'b,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

impl Trajectories<'_> {
    fn draw_tracks<DB: DrawingBackend>(
        &self,
        chart: &mut Chart<'_, DB>,
        per_ship: bool,
    ) -> Result<Vec<Entry>, String> {
        let leader = self.s.leader_id();
        let mut entries = Vec::new();
        for (i, track) in self.data.tracks.iter().enumerate() {
            let ship = i as ShipId + 1;
            let colour = self.colour(ship);
            let style = colour.stroke_width(if ship == leader { 3 } else { 2 });
            let pts: Vec<(f64, f64)> = thin(track, 4000)
                .iter()
                .map(|p| (p.pos.x, p.pos.y))
                .collect();
            chart
                .draw_series(LineSeries::new(pts, style))
                .map_err(err)?;
            let label = match (ship == leader, per_ship) {
                (true, _) => Some(format!("leader (ship {ship})")),
                (false, true) => Some(format!("follower {ship}")),
                (false, false) if ship == 1 => {
                    Some(format!("followers 1-{} (colour bar)", leader - 1))
                }
                _ => None,
            };
            if let Some(label) = label {
                entries.push(Entry::new(label, Mark::Line(style)));
            }
        }
        Ok(entries)
    }

    /// The band under the tracks where a filter acted (drawn before them); its legend line
    /// if there was one.
    fn draw_engaged<DB: DrawingBackend>(
        &self,
        chart: &mut Chart<'_, DB>,
    ) -> Result<Option<Entry>, String> {
        let stretches = self.stretches(Flag::Engaged);
        if stretches.is_empty() {
            return Ok(None);
        }
        let band = engaged_band();
        for pts in stretches {
            // Round ends, so that a ship held in place still shows a spot.
            let ends = [pts[0], pts[pts.len() - 1]];
            let radius = band.stroke_width as i32 / 2;
            chart.draw_series(LineSeries::new(pts, band)).map_err(err)?;
            chart
                .draw_series(ends.map(|p| Circle::new(p, radius, band.color.filled())))
                .map_err(err)?;
        }
        Ok(Some(Entry::new("safety filter acting", Mark::Line(band))))
    }

    /// Open circles on the tracks where a follower trailed behind the leader, one at its
    /// start and one every 1/80 of the map's width along it; its legend line if there was
    /// one.
    fn draw_trailing<DB: DrawingBackend>(
        &self,
        chart: &mut Chart<'_, DB>,
    ) -> Result<Option<Entry>, String> {
        let stretches = self.stretches(Flag::Trailing);
        if stretches.is_empty() {
            return Ok(None);
        }
        let spacing = self.world.map.size().0 / RINGS_PER_WIDTH;
        let ring = trail_ring();
        for pts in stretches {
            let mut at = Vec::new();
            let mut last: Option<(f64, f64)> = None;
            for p in pts {
                if last.is_none_or(|q| (p.0 - q.0).hypot(p.1 - q.1) >= spacing) {
                    at.push(p);
                    last = Some(p);
                }
            }
            chart
                .draw_series(at.into_iter().map(|p| Circle::new(p, RING_RADIUS, ring)))
                .map_err(err)?;
        }
        Ok(Some(Entry::new("trailing the leader", Mark::Ring(ring))))
    }

    /// The formation at ten moments: each follower joined to its in-neighbours.
    fn draw_moments<DB: DrawingBackend>(&self, chart: &mut Chart<'_, DB>) -> Result<(), String> {
        let end = self.data.duration();
        let graph = &self.s.formation.graph;
        for m in 0..MOMENTS {
            let t = end * m as f64 / (MOMENTS - 1) as f64;
            let at = self.at(t);
            let mut lines = Vec::new();
            for (i, p) in at.iter().enumerate() {
                let Some(p) = p else { continue };
                for (j, _) in graph.in_links(i as ShipId + 1) {
                    if let Some(q) = at[*j as usize - 1] {
                        lines.push(vec![(p.x, p.y), (q.x, q.y)]);
                    }
                }
            }
            chart
                .draw_series(
                    lines
                        .into_iter()
                        .map(|l| PathElement::new(l, BLACK.mix(0.55).stroke_width(1))),
                )
                .map_err(err)?;
            let marks = at.iter().enumerate().filter_map(|(i, p)| {
                p.map(|p| Circle::new((p.x, p.y), 4, self.colour(i as ShipId + 1).filled()))
            });
            chart.draw_series(marks).map_err(err)?;
        }
        Ok(())
    }

    fn draw_ends<DB: DrawingBackend>(
        &self,
        chart: &mut Chart<'_, DB>,
    ) -> Result<[Entry; 2], String> {
        let (start, goal) = (self.s.leader.start, self.s.leader.goal);
        let green = RGBColor(0, 140, 60);
        chart
            .draw_series(std::iter::once(TriangleMarker::new(
                (start.x, start.y),
                10,
                green.filled(),
            )))
            .map_err(err)?;
        chart
            .draw_series(std::iter::once(Cross::new(
                (goal.x, goal.y),
                10,
                RED.stroke_width(3),
            )))
            .map_err(err)?;
        Ok([
            Entry::new("start", Mark::Triangle(green)),
            Entry::new("goal", Mark::Cross(RED)),
        ])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plots::render_svg;
    use shared::protocol::events::{Kind, Record};

    fn case1() -> (Scenario, World) {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../configs/thesis-4-case1.toml"
        );
        let s = Scenario::parse(&std::fs::read_to_string(path).unwrap()).unwrap();
        let world = World::prepare(&s, s.build_map(None).unwrap()).unwrap();
        (s, world)
    }

    /// Every ship sailing east from its start for `steps` steps.
    fn run(s: &Scenario, steps: u64) -> RunData {
        let starts: Vec<Vec2> = (s.followers.iter().map(|f| f.start))
            .chain([s.leader.start])
            .collect();
        let tracks = (starts.iter())
            .map(|p| {
                (0..steps)
                    .map(|k| Point {
                        step: k,
                        t: k as f64 * s.dt,
                        pos: Vec2::new(p.x + k as f64, p.y),
                        dev: Vec2::zeros(),
                        mode: 0,
                    })
                    .collect()
            })
            .collect();
        RunData {
            tracks,
            ..RunData::default()
        }
    }

    fn svg(t: &Trajectories) -> String {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("trajectories.svg");
        render_svg(t, &path).unwrap();
        std::fs::read_to_string(path).unwrap()
    }

    #[test]
    fn the_legend_names_the_filters_band_and_the_trail_only_when_the_run_has_them() {
        let (s, world) = case1();
        let mut data = run(&s, 100);
        let calm = Trajectories::new(&s, &world, &data);
        let text = svg(&calm);
        assert!(!text.contains("safety filter acting") && !text.contains("trailing"));
        let before = calm.size();
        let ev = |kind, step| Record {
            kind,
            ship: Some(2),
            step,
            t: step as f64 * s.dt,
        };
        // Engaged from step 20 to the end; trailing from 30 to 60.
        data.events = vec![
            ev(Kind::SafetyEngaged, 20),
            ev(Kind::FormationTrail { trailing: true }, 30),
            ev(Kind::FormationTrail { trailing: false }, 60),
        ];
        let marked = Trajectories::new(&s, &world, &data);
        let text = svg(&marked);
        assert!(
            text.contains("safety filter acting"),
            "no band in the legend"
        );
        assert!(
            text.contains("trailing the leader"),
            "no trail in the legend"
        );
        assert!(marked.size().1 >= before.1);
        let band = marked.stretches(Flag::Engaged);
        assert_eq!(band.len(), 1);
        let start = s.followers[1].start;
        assert_eq!(band[0].first(), Some(&(start.x + 20.0, start.y)));
        assert_eq!(band[0].last(), Some(&(start.x + 99.0, start.y)));
        let trail = marked.stretches(Flag::Trailing);
        assert_eq!(trail[0].len(), 31, "steps 30 to 60");
        // The leader's events are not the followers' marks.
        data.events = vec![Record {
            ship: Some(s.leader_id()),
            ..ev(Kind::SafetyEngaged, 20)
        }];
        assert!(!svg(&Trajectories::new(&s, &world, &data)).contains("safety filter acting"));
    }
}
