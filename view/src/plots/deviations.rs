//! `deviations.png`/`.svg`: each follower's deviation δx and δy against time, with its
//! S1 and S2 values as dashed reference lines (thesis figures 4.6-4.10), the legend (and a
//! large fleet's colour bar) beside the panels.

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use shared::run::scenario::Scenario;

use super::{
    err, fleet_bar, side_legend, thin, tick, Entry, Figure, Mark, Palette, FONT, RIGHT_MARGIN, SIDE,
};
use crate::data::RunData;

/// A panel's chart: time against deviation, in metres.
type Panel<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

pub struct Deviations<'a> {
    s: &'a Scenario,
    data: &'a RunData,
    palette: Palette,
}

impl<'a> Deviations<'a> {
    pub fn new(s: &'a Scenario, data: &'a RunData) -> Self {
        Self {
            s,
            data,
            palette: Palette::new(s),
        }
    }

    /// Component `axis` (0 = x, 1 = y) of a vector.
    fn pick(v: shared::geometry::map::Vec2, axis: usize) -> f64 {
        if axis == 0 {
            v.x
        } else {
            v.y
        }
    }

    /// Follower `i`'s S1 and S2 offsets along `axis`.
    fn shapes(&self, i: usize, axis: usize) -> (f64, f64) {
        let p = self.s.follower_params(i as u32);
        (Self::pick(p.normal, axis), Self::pick(p.safe, axis))
    }

    /// The lowest and highest deviation along `axis`, the shapes' offsets included.
    fn range(&self, axis: usize) -> (f64, f64) {
        (1..=self.s.ships() - 1)
            .flat_map(|i| {
                let (a, b) = self.shapes(i, axis);
                let track = self.data.tracks[i - 1]
                    .iter()
                    .map(|p| Self::pick(p.dev, axis));
                track.chain([a, b])
            })
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            })
    }

    /// The panel of `axis`: every follower's deviation against time, with its shapes'
    /// offsets.
    fn panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        axis: usize,
    ) -> Result<(), String> {
        let end = self.data.duration().max(1e-6);
        let (lo, hi) = self.range(axis);
        let pad = ((hi - lo) * 0.08).max(1.0);
        let name = if axis == 0 { "δx (m)" } else { "δy (m)" };
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .margin_right(RIGHT_MARGIN)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..end, (lo - pad)..(hi + pad))
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc(name)
            .x_label_formatter(&|v| tick(*v))
            .y_label_formatter(&|v| tick(*v))
            .label_style((FONT, 14))
            .light_line_style(BLACK.mix(0.06))
            .draw()
            .map_err(err)?;
        for i in 1..=self.s.ships() - 1 {
            self.follower(&mut chart, i, axis, end)?;
        }
        Ok(())
    }

    /// The legend: one line per follower (or one for all, with the colour bar), then the
    /// two kinds of dashes.
    fn entries(&self) -> Vec<Entry> {
        let mut entries = Vec::new();
        let followers = self.s.ships() - 1;
        if self.palette.legend_per_ship() {
            for i in 1..=followers {
                let style = self.palette.follower(i).stroke_width(2);
                entries.push(Entry::new(format!("follower {i}"), Mark::Line(style)));
            }
        } else {
            let style = self.palette.follower(1).stroke_width(2);
            entries.push(Entry::new(
                format!("followers 1-{followers} (colour bar)"),
                Mark::Line(style),
            ));
        }
        let grey = BLACK.mix(0.6).stroke_width(1);
        let (normal, safe) = (&self.s.formation.normal, &self.s.formation.safe);
        entries.push(Entry::new(
            format!("normal shape {normal}, long dashes"),
            Mark::Dashes(grey, 12, 6),
        ));
        entries.push(Entry::new(
            format!("safe shape {safe}, short dashes"),
            Mark::Dashes(grey, 3, 5),
        ));
        entries
    }

    /// Follower `i` on the panel of `axis`: its S1 offset in long dashes, its S2 offset in
    /// short ones, up to `end`, and its deviation (labelled when each ship has a legend
    /// entry).
    fn follower<DB: DrawingBackend>(
        &self,
        chart: &mut Panel<'_, DB>,
        i: usize,
        axis: usize,
        end: f64,
    ) -> Result<(), String> {
        let colour = self.palette.follower(i);
        let (s1, s2) = self.shapes(i, axis);
        let s1_style = colour.mix(0.7).stroke_width(1);
        chart
            .draw_series(DashedLineSeries::new(
                vec![(0.0, s1), (end, s1)],
                12,
                6,
                s1_style,
            ))
            .map_err(err)?;
        chart
            .draw_series(DashedLineSeries::new(
                vec![(0.0, s2), (end, s2)],
                3,
                5,
                s1_style,
            ))
            .map_err(err)?;
        let pts: Vec<(f64, f64)> = thin(&self.data.tracks[i - 1], 3000)
            .iter()
            .map(|p| (p.t, Self::pick(p.dev, axis)))
            .collect();
        let style = colour.stroke_width(2);
        chart
            .draw_series(LineSeries::new(pts, style))
            .map_err(err)?;
        Ok(())
    }
}

impl Figure for Deviations<'_> {
    fn size(&self) -> (u32, u32) {
        (1300 + SIDE, 900)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let (width, _) = root.dim_in_pixel();
        let per_ship = self.palette.legend_per_ship();
        let (area, side) = root.split_horizontally(width - SIDE);
        let area = area
            .titled(
                &format!("{}: deviations from the leader", self.s.name),
                (FONT, 24),
            )
            .map_err(err)?;
        let panels = area.split_evenly((2, 1));
        self.panel(&panels[0], 0)?;
        self.panel(&panels[1], 1)?;
        let below = side_legend(&side, &self.entries(), 50, 14)?;
        if !per_ship {
            fleet_bar(&side, below, self.s.ships() - 1)?;
        }
        Ok(())
    }
}
