//! `trajectories.png`/`.svg`: the map with its land, the leader's planned path, every
//! ship's track in its own colour, the formation drawn at ten evenly spaced moments (as
//! thesis figures 3.24 and 4.5), start, goal and a legend (or a colour bar by ship id for
//! large fleets).

use plotters::coord::Shift;
use plotters::prelude::*;
use shared::control::graph::ShipId;
use shared::geometry::map::Vec2;
use shared::run::scenario::Scenario;
use shared::run::world::World;

use super::{err, land_rects, legend, map_chart, ramp, thin, Figure, Palette, FONT, LAND};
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
        let plot_w = 1400.0;
        let plot_h = (plot_w * h / w).clamp(300.0, 1400.0);
        (1600, plot_h as u32 + 140)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let (width, _) = root.dim_in_pixel();
        let per_ship = self.palette.legend_per_ship();
        let (area, bar) = root.split_horizontally(if per_ship { width } else { width - 110 });
        let (w, h) = self.world.map.size();
        let mut chart = map_chart(&area, format!("{}: trajectories", self.s.name), 26, (w, h))?;
        let land = land_rects(&self.world.map, 800);
        chart
            .draw_series(land.iter().map(|r| Rectangle::new(*r, LAND.filled())))
            .map_err(err)?;
        self.draw_tracks(&mut chart, per_ship)?;
        self.draw_moments(&mut chart)?;
        let path: Vec<(f64, f64)> = thin(&self.world.path.timed.samples, 3000)
            .iter()
            .map(|p| (p.x, p.y))
            .collect();
        let planned = RGBColor(220, 0, 200).stroke_width(2);
        chart
            .draw_series(DashedLineSeries::new(path, 10, 6, planned))
            .map_err(err)?
            .label("leader's planned path (on top)")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], planned));
        self.draw_ends(&mut chart)?;
        legend(&mut chart, 15)?;
        if !per_ship {
            colour_bar(&bar, self.s.ships() - 1)?;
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
    ) -> Result<(), String> {
        let leader = self.s.leader_id();
        for (i, track) in self.data.tracks.iter().enumerate() {
            let ship = i as ShipId + 1;
            let colour = self.colour(ship);
            let style = colour.stroke_width(if ship == leader { 3 } else { 2 });
            let pts: Vec<(f64, f64)> = thin(track, 4000)
                .iter()
                .map(|p| (p.pos.x, p.pos.y))
                .collect();
            let series = chart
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
                series
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], style));
            }
        }
        Ok(())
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

    fn draw_ends<DB: DrawingBackend>(&self, chart: &mut Chart<'_, DB>) -> Result<(), String> {
        let (start, goal) = (self.s.leader.start, self.s.leader.goal);
        let green = RGBColor(0, 140, 60);
        chart
            .draw_series(std::iter::once(TriangleMarker::new(
                (start.x, start.y),
                10,
                green.filled(),
            )))
            .map_err(err)?
            .label("start")
            .legend(move |(x, y)| TriangleMarker::new((x + 12, y), 7, green.filled()));
        chart
            .draw_series(std::iter::once(Cross::new(
                (goal.x, goal.y),
                10,
                RED.stroke_width(3),
            )))
            .map_err(err)?
            .label("goal")
            .legend(move |(x, y)| Cross::new((x + 12, y), 6, RED.stroke_width(3)));
        Ok(())
    }
}

/// A vertical bar of the follower colour ramp, labelled with the first and last ids.
pub fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    followers: usize,
) -> Result<(), String> {
    let (_, h) = area.dim_in_pixel();
    let (top, bottom) = (80i32, h as i32 - 80);
    let steps = 100;
    for k in 0..steps {
        let y0 = bottom - (bottom - top) * k / steps;
        let y1 = bottom - (bottom - top) * (k + 1) / steps;
        let c = ramp(k as f64 / (steps - 1) as f64);
        area.draw(&Rectangle::new([(20, y1), (45, y0)], c.filled()))
            .map_err(err)?;
    }
    let style = (FONT, 14).into_font();
    area.draw(&Text::new(
        format!("follower {followers}"),
        (10, top - 22),
        style.clone(),
    ))
    .map_err(err)?;
    area.draw(&Text::new(
        "follower 1".to_string(),
        (10, bottom + 8),
        style,
    ))
    .map_err(err)?;
    Ok(())
}
