//! `field.png`: the distance to land that the repulsive potential is built on, with the
//! leader's planned path on top (thesis figure 4.2). Beyond the influence distance the
//! repulsive potential is zero; the colour scale stops at twice that distance.

use plotters::coord::Shift;
use plotters::prelude::*;
use shared::run::scenario::Scenario;
use shared::run::world::World;

use super::{err, legend, map_chart, ramp, thin, Figure};

pub struct Field<'a> {
    s: &'a Scenario,
    world: &'a World,
}

impl<'a> Field<'a> {
    pub fn new(s: &'a Scenario, world: &'a World) -> Self {
        Self { s, world }
    }
}

impl Figure for Field<'_> {
    fn size(&self) -> (u32, u32) {
        let (w, h) = self.world.map.size();
        let plot_w = 1300.0;
        (1500, (plot_w * h / w).clamp(300.0, 1300.0) as u32 + 130)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let map = &self.world.map;
        let (w, h) = map.size();
        let influence = self.s.potential.influence_distance();
        let mut chart = map_chart(
            root,
            format!(
                    "{}: distance to land (colour up to {:.0} m; the repulsive potential reaches {:.0} m)",
                    self.s.name,
                    2.0 * influence,
                    influence
                ),
            20,
            (w, h),
        )?;
        let d = &self.world.fields;
        let cols = 360usize.min(d.cols());
        let cell = w / cols as f64;
        let rows = ((h / cell).ceil() as usize).max(1);
        let cells = (0..rows).flat_map(|r| (0..cols).map(move |c| (r, c)));
        chart
            .draw_series(cells.map(|(r, c)| {
                let (x, y) = ((c as f64 + 0.5) * cell, (r as f64 + 0.5) * cell);
                let p = shared::Vec2::new(x.min(w - 1e-6), y.min(h - 1e-6));
                let colour = if !map.is_water(p) {
                    RGBColor(70, 60, 50)
                } else {
                    ramp(1.0 - (d.clearance(p) / (2.0 * influence)).min(1.0))
                };
                let (x0, y0) = (c as f64 * cell, r as f64 * cell);
                Rectangle::new([(x0, y0), (x0 + cell, y0 + cell)], colour.filled())
            }))
            .map_err(err)?;
        let path: Vec<(f64, f64)> = thin(&self.world.path.timed.samples, 3000)
            .iter()
            .map(|p| (p.x, p.y))
            .collect();
        chart
            .draw_series(LineSeries::new(path, RED.stroke_width(3)))
            .map_err(err)?
            .label("leader's planned path")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], RED.stroke_width(3)));
        let waypoints = self
            .world
            .path
            .waypoints
            .iter()
            .map(|p| Circle::new((p.x, p.y), 3, WHITE.filled()));
        chart.draw_series(waypoints).map_err(err)?;
        legend(&mut chart, 15)?;
        Ok(())
    }
}
