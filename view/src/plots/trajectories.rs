//! `trajectories.png`/`.svg`: the map with its land, the leader's planned path, every
//! ship's track in its own colour, the formation drawn at ten evenly spaced moments (as
//! thesis figures 3.24 and 4.5), start, goal, and beside the map a legend (with a colour
//! bar by ship id for large fleets).

use plotters::coord::Shift;
use plotters::prelude::*;
use shared::control::graph::ShipId;
use shared::geometry::map::Vec2;
use shared::run::scenario::Scenario;
use shared::run::world::World;

use super::{
    err, fleet_bar, land_rects, map_chart, side_height, side_legend, thin, Entry, Figure, Mark,
    Palette, LAND, SIDE,
};
use crate::data::{Point, RunData};

/// Moments at which the formation is drawn.
const MOMENTS: usize = 10;

pub struct Trajectories<'a> {
    s: &'a Scenario,
    world: &'a World,
    data: &'a RunData,
    palette: Palette,
}

impl<'a> Trajectories<'a> {
    pub fn new(s: &'a Scenario, world: &'a World, data: &'a RunData) -> Self {
        Self {
            s,
            world,
            data,
            palette: Palette::new(s),
        }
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
        let side_h = if self.palette.legend_per_ship() {
            80 + 23 * (self.s.ships() as u32 + 5)
        } else {
            side_height(7)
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
        let mut entries = self.draw_tracks(&mut chart, per_ship)?;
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
