//! A sweep's figures: one metric against one varied key, its mean with a band (the
//! success rate's 95 % Wilson interval, or a metric's ± one standard deviation) and its
//! worst, for one key or pooled over the others; and the success rate over two varied
//! keys as a heat map.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{err, tick, Figure, FONT, RIGHT_MARGIN};

/// A metric against one varied key. Values that all read as numbers are placed at their
/// value, others one after another.
pub struct Line {
    pub key: String,
    pub ylabel: String,
    /// The key's values, as written.
    pub xs: Vec<String>,
    pub mean: Vec<Option<f64>>,
    pub band: Vec<Option<(f64, f64)>>,
    pub worst: Option<Vec<Option<f64>>>,
    /// Runs per point, shown in the caption.
    pub runs: Vec<usize>,
    /// The other varied keys, when each value's runs are pooled over theirs.
    pub pooled: Option<String>,
}

impl Line {
    /// Each value as a finite number, if every one reads as one.
    fn numbers(&self) -> Option<Vec<f64>> {
        self.xs
            .iter()
            .map(|x| x.parse::<f64>().ok().filter(|v| v.is_finite()))
            .collect()
    }
    fn x(&self) -> Vec<f64> {
        self.numbers()
            .unwrap_or_else(|| (0..self.xs.len()).map(|i| i as f64).collect())
    }
    fn numeric(&self) -> bool {
        self.numbers().is_some()
    }
}

impl Figure for Line {
    fn size(&self) -> (u32, u32) {
        (900, 560)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let x = self.x();
        let (x0, x1) = x
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        // No point at all: an empty chart, not an endless one.
        let (x0, x1) = if x0.is_finite() { (x0, x1) } else { (0.0, 1.0) };
        let xpad = if x1 > x0 { (x1 - x0) * 0.05 } else { 0.5 };
        let ys = self
            .band
            .iter()
            .flatten()
            .flat_map(|&(a, b)| [a, b])
            .chain(self.mean.iter().flatten().copied())
            .chain(self.worst.iter().flatten().flatten().copied())
            .filter(|v| v.is_finite());
        let (y0, y1) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
        let (y0, y1) = if y0.is_finite() { (y0, y1) } else { (0.0, 1.0) };
        let ypad = ((y1 - y0) * 0.08).max(0.05);
        let per = if self.pooled.is_some() {
            "value"
        } else {
            "point"
        };
        let runs = match (self.runs.iter().min(), self.runs.iter().max()) {
            (Some(a), Some(b)) if a == b => format!("{a} runs per {per}"),
            (Some(a), Some(b)) => format!("{a}-{b} runs per {per}"),
            _ => String::new(),
        };
        let caption = match &self.pooled {
            None => format!("{} against {} ({runs})", self.ylabel, self.key),
            Some(o) => {
                let what = self.ylabel.split(" (").next().unwrap_or_default();
                format!("{what} against {}, pooled over {o} ({runs})", self.key)
            }
        };
        let mut chart = ChartBuilder::on(root)
            .margin(12)
            .margin_right(RIGHT_MARGIN)
            .caption(
                &caption,
                (FONT, if caption.chars().count() > 90 { 14 } else { 18 }),
            )
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d((x0 - xpad)..(x1 + xpad), (y0 - ypad)..(y1 + ypad))
            .map_err(err)?;
        let numeric = self.numeric();
        let labels = self.xs.clone();
        chart
            .configure_mesh()
            .x_desc(self.key.as_str())
            .y_desc(self.ylabel.as_str())
            .x_labels(if numeric { 12 } else { labels.len().min(30) })
            .x_label_formatter(&|v| {
                if numeric {
                    tick(*v)
                } else {
                    let i = v.round();
                    match (i - v).abs() < 1e-6 && i >= 0.0 {
                        true => labels.get(i as usize).cloned().unwrap_or_default(),
                        false => String::new(),
                    }
                }
            })
            .y_label_formatter(&|v| tick(*v))
            .label_style((FONT, 14))
            .light_line_style(BLACK.mix(0.06))
            .draw()
            .map_err(err)?;
        let blue = RGBColor(31, 119, 180);
        let band: Vec<(f64, (f64, f64))> = x
            .iter()
            .zip(&self.band)
            .filter_map(|(&x, b)| Some((x, (*b)?)))
            .collect();
        if band.len() > 1 {
            let mut poly: Vec<(f64, f64)> = band.iter().map(|(x, (_, hi))| (*x, *hi)).collect();
            poly.extend(band.iter().rev().map(|(x, (lo, _))| (*x, *lo)));
            chart
                .draw_series(std::iter::once(Polygon::new(poly, blue.mix(0.18).filled())))
                .map_err(err)?;
        }
        for (x, (lo, hi)) in &band {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(*x, *lo), (*x, *hi)],
                    blue.mix(0.6).stroke_width(1),
                )))
                .map_err(err)?;
        }
        let mean: Vec<(f64, f64)> = x
            .iter()
            .zip(&self.mean)
            .filter_map(|(&x, m)| Some((x, (*m)?)))
            .collect();
        chart
            .draw_series(LineSeries::new(mean.clone(), blue.stroke_width(2)))
            .map_err(err)?
            .label("mean")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], blue.stroke_width(2))
            });
        chart
            .draw_series(mean.iter().map(|&p| Circle::new(p, 3, blue.filled())))
            .map_err(err)?;
        if let Some(worst) = &self.worst {
            let red = RGBColor(214, 39, 40);
            let w: Vec<(f64, f64)> = x
                .iter()
                .zip(worst)
                .filter_map(|(&x, m)| Some((x, (*m)?)))
                .filter(|(_, v)| v.is_finite())
                .collect();
            chart
                .draw_series(w.iter().map(|&p| Cross::new(p, 4, red.stroke_width(2))))
                .map_err(err)?
                .label("worst run")
                .legend(move |(x, y)| Cross::new((x + 10, y), 4, red.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .label_font((FONT, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.3))
            .draw()
            .map_err(err)?;
        Ok(())
    }
}

/// The success rate over two varied keys.
pub struct Heat {
    pub xkey: String,
    pub ykey: String,
    pub xs: Vec<String>,
    pub ys: Vec<String>,
    /// `rate[iy][ix]`; `None` where no run was made.
    pub rate: Vec<Vec<Option<f64>>>,
}

/// Red (0) through yellow to green (1); grey for no runs.
fn ramp(v: Option<f64>) -> RGBColor {
    let Some(v) = v else {
        return RGBColor(220, 220, 220);
    };
    let v = v.clamp(0.0, 1.0);
    let lerp = |a: f64, b: f64, t: f64| (a + (b - a) * t).round() as u8;
    if v < 0.5 {
        let t = v * 2.0;
        RGBColor(
            lerp(215.0, 250.0, t),
            lerp(48.0, 220.0, t),
            lerp(39.0, 80.0, t),
        )
    } else {
        let t = (v - 0.5) * 2.0;
        RGBColor(
            lerp(250.0, 26.0, t),
            lerp(220.0, 150.0, t),
            lerp(80.0, 65.0, t),
        )
    }
}

impl Figure for Heat {
    fn size(&self) -> (u32, u32) {
        let w = (160 + 80 * self.xs.len()).clamp(720, 1600) as u32;
        let h = (140 + 40 * self.ys.len()).clamp(360, 1200) as u32;
        (w, h)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let (nx, ny) = (self.xs.len().max(1), self.ys.len().max(1));
        let mut chart = ChartBuilder::on(root)
            .margin(12)
            .margin_right(RIGHT_MARGIN)
            .caption(
                format!("success rate over {} and {}", self.ykey, self.xkey),
                (FONT, 18),
            )
            .x_label_area_size(44)
            .y_label_area_size(90)
            .build_cartesian_2d(0.0..nx as f64, 0.0..ny as f64)
            .map_err(err)?;
        let (xs, ys) = (self.xs.clone(), self.ys.clone());
        let label = |names: &[String], v: f64| {
            let i = (v - 0.5).round();
            match ((v - 0.5) - i).abs() < 1e-6 && i >= 0.0 {
                true => names.get(i as usize).cloned().unwrap_or_default(),
                false => String::new(),
            }
        };
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(self.xkey.as_str())
            .y_desc(self.ykey.as_str())
            .x_labels(nx * 2 + 1)
            .y_labels(ny * 2 + 1)
            .x_label_formatter(&|v| label(&xs, *v))
            .y_label_formatter(&|v| label(&ys, *v))
            .label_style((FONT, 13))
            .draw()
            .map_err(err)?;
        for (iy, row) in self.rate.iter().enumerate() {
            for (ix, r) in row.iter().enumerate() {
                let (x, y) = (ix as f64, iy as f64);
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x, y), (x + 1.0, y + 1.0)],
                        ramp(*r).filled(),
                    )))
                    .map_err(err)?;
                let text = r.map_or("-".to_string(), |v| format!("{:.0}%", v * 100.0));
                let style = TextStyle::from((FONT, 13).into_font())
                    .pos(Pos::new(HPos::Center, VPos::Center));
                chart
                    .draw_series(std::iter::once(Text::new(text, (x + 0.5, y + 0.5), style)))
                    .map_err(err)?;
            }
        }
        Ok(())
    }
}
