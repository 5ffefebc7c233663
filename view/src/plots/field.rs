//! `field.png`: the distance to land that the repulsive potential is built on, with the
//! leader's planned path on top (thesis figure 4.2), and beside it the legend and a colour
//! bar of the distance. Water is in blues (dark at the shore), land in the plots' sand
//! colour; beyond the influence distance the repulsive potential is zero, and the scale
//! stops at twice that distance.

use plotters::coord::Shift;
use plotters::prelude::*;
use shared::run::scenario::Scenario;
use shared::run::world::World;

use super::{colour_bar, err, map_chart, side_legend, thin, tick, Entry, Figure, Mark, LAND, SIDE};

pub struct Field<'a> {
    s: &'a Scenario,
    world: &'a World,
}

impl<'a> Field<'a> {
    pub fn new(s: &'a Scenario, world: &'a World) -> Self {
        Self { s, world }
    }
}

/// The water's colour at `x` in [0, 1]: 0 at the shore (dark blue), 1 at twice the
/// influence distance or farther (pale blue), far from [`LAND`]'s sand at either end.
pub fn water(x: f64) -> RGBColor {
    const STOPS: [(f64, (f64, f64, f64)); 4] = [
        (0.0, (8.0, 48.0, 107.0)),
        (0.35, (33.0, 113.0, 181.0)),
        (0.7, (107.0, 174.0, 214.0)),
        (1.0, (222.0, 235.0, 247.0)),
    ];
    let x = x.clamp(0.0, 1.0);
    let i = (STOPS.iter().rposition(|(s, _)| *s <= x).unwrap_or(0)).min(STOPS.len() - 2);
    let ((a, ca), (b, cb)) = (STOPS[i], STOPS[i + 1]);
    let w = (x - a) / (b - a);
    let mix = |p: f64, q: f64| (p + (q - p) * w).round() as u8;
    RGBColor(mix(ca.0, cb.0), mix(ca.1, cb.1), mix(ca.2, cb.2))
}

impl Figure for Field<'_> {
    fn size(&self) -> (u32, u32) {
        let (w, h) = self.world.map.size();
        let plot_w = 1300.0;
        let plot_h = ((plot_w * h / w).clamp(300.0, 1300.0) as u32 + 130).max(600);
        (1300 + 100 + SIDE, plot_h)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let (width, _) = root.dim_in_pixel();
        let (area, side) = root.split_horizontally(width - SIDE);
        let map = &self.world.map;
        let (w, h) = map.size();
        let influence = self.s.potential.influence_distance();
        let scale = 2.0 * influence;
        let mut chart = map_chart(
            &area,
            format!(
                "{}: distance to land and the leader's planned path",
                self.s.name
            ),
            22,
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
                    LAND
                } else {
                    water(d.clearance(p) / scale)
                };
                let (x0, y0) = (c as f64 * cell, r as f64 * cell);
                Rectangle::new([(x0, y0), (x0 + cell, y0 + cell)], colour.filled())
            }))
            .map_err(err)?;
        let path: Vec<(f64, f64)> = thin(&self.world.path.timed.samples, 3000)
            .iter()
            .map(|p| (p.x, p.y))
            .collect();
        let red = RED.stroke_width(3);
        chart.draw_series(LineSeries::new(path, red)).map_err(err)?;
        for p in &self.world.path.waypoints {
            chart
                .draw_series([
                    Circle::new((p.x, p.y), 3, WHITE.filled()),
                    Circle::new((p.x, p.y), 3, BLACK.stroke_width(1)),
                ])
                .map_err(err)?;
        }
        let entries = [
            Entry::new("leader's planned path", Mark::Line(red)),
            Entry::new("its waypoints", Mark::Dot(WHITE)),
            Entry::new("land", Mark::Swatch(LAND)),
        ];
        let below = side_legend(&side, &entries, 60, 15)?;
        let (_, h) = side.dim_in_pixel();
        let (top, bottom) = (below + 70, (below + 420).min(h as i32 - 40));
        let mut ticks: Vec<(f64, String)> = (0..=4)
            .map(|k| {
                let v = scale * k as f64 / 4.0;
                (k as f64 / 4.0, format!("{} m", tick(v)))
            })
            .collect();
        ticks[2].1 = format!("{} m: repulsion ends", tick(influence));
        ticks[4].1 = format!("{} m or more", tick(scale));
        colour_bar(&side, (top, bottom), "distance to land", water, &ticks)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plots::render_svg;
    use shared::run::scenario::Scenario;

    #[test]
    fn the_field_has_a_colour_bar_and_water_unlike_land() {
        let s = Scenario::parse(include_str!("../../../tests/fixtures/short.toml")).unwrap();
        let world = World::prepare(&s, s.build_map(None).unwrap()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let svg = dir.path().join("field.svg");
        render_svg(&Field::new(&s, &world), &svg).unwrap();
        let text = std::fs::read_to_string(&svg).unwrap();
        let influence = s.potential.influence_distance();
        for label in [
            "distance to land".to_string(),
            "0 m".to_string(),
            format!("{} m: repulsion ends", tick(influence)),
            format!("{} m or more", tick(2.0 * influence)),
            "land".to_string(),
        ] {
            assert!(text.contains(&label), "field.svg has no {label:?}");
        }
        // Every water colour, far or near, is far from the colour of land.
        let distance = |a: RGBColor, b: RGBColor| {
            let d = |p: u8, q: u8| (p as f64 - q as f64).powi(2);
            (d(a.0, b.0) + d(a.1, b.1) + d(a.2, b.2)).sqrt()
        };
        for k in 0..=10 {
            let x = k as f64 / 10.0;
            assert!(distance(water(x), LAND) > 80.0, "water at {x} is like land");
        }
    }
}
