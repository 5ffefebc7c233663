//! `comms.png`, when links were degraded: the fleet's delivered and lost messages per
//! second over time with the run's events marked, and below it one row per directed link
//! coloured by the share of its messages lost in each time bin (so that it stays readable
//! with hundreds of links); the legend and the colour bar beside them. Made from the
//! ships' link counters, sampled once per simulated second. Drawn when a ship spent time
//! degraded (see [`super::comms_wanted`]).

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use shared::control::graph::ShipId;
use shared::protocol::events::Kind;
use shared::run::scenario::Scenario;

use super::{colour_bar, err, side_legend, tick, Entry, Figure, Mark, FONT, RIGHT_MARGIN, SIDE};
use crate::data::RunData;

pub struct Comms<'a> {
    s: &'a Scenario,
    data: &'a RunData,
}

/// Delivered and lost messages of one link (or the fleet) per time bin.
#[derive(Clone)]
struct Binned {
    label: String,
    delivered: Vec<f64>,
    lost: Vec<f64>,
}

/// Bins of at least one second, at most 150 of them over the run.
const MAX_BINS: usize = 150;

/// A white-to-red ramp for the share lost, in [0, 1]; grey where nothing was expected.
fn loss_colour(share: Option<f64>) -> RGBColor {
    match share {
        None => RGBColor(235, 235, 235),
        Some(x) => {
            let x = x.clamp(0.0, 1.0);
            let c = |hi: f64, lo: f64| (hi + (lo - hi) * x).round() as u8;
            RGBColor(c(250.0, 180.0), c(250.0, 10.0), c(250.0, 20.0))
        }
    }
}

impl<'a> Comms<'a> {
    pub fn new(s: &'a Scenario, data: &'a RunData) -> Self {
        Self { s, data }
    }

    fn bin_width(&self) -> f64 {
        // Whole seconds, so that every bin holds as many one-second samples.
        (self.data.duration() / MAX_BINS as f64).ceil().max(1.0)
    }

    fn bins(&self) -> usize {
        ((self.data.duration() / self.bin_width()).ceil() as usize).max(1)
    }

    /// Per directed link, its messages per bin, in (receiver, sender) order.
    fn links(&self) -> Vec<Binned> {
        let (width, bins) = (self.bin_width(), self.bins());
        let mut out = Vec::new();
        for (to, samples) in &self.data.links {
            let mut froms: Vec<ShipId> = samples
                .iter()
                .flat_map(|s| s.links.iter().map(|l| l.from))
                .collect();
            froms.sort();
            froms.dedup();
            for from in froms {
                let mut b = Binned {
                    label: format!("{from}->{to}"),
                    delivered: vec![0.0; bins],
                    lost: vec![0.0; bins],
                };
                let mut last = (0u64, 0u64);
                for s in samples {
                    let Some(l) = s.links.iter().find(|l| l.from == from) else {
                        continue;
                    };
                    let now = (l.received - l.dropped, l.dropped + l.missing);
                    let k = ((s.t / width) as usize).min(bins - 1);
                    b.delivered[k] += now.0.saturating_sub(last.0) as f64;
                    b.lost[k] += now.1.saturating_sub(last.1) as f64;
                    last = now;
                }
                out.push(b);
            }
        }
        out
    }

    fn totals(&self, links: &[Binned]) -> Binned {
        let bins = self.bins();
        let mut t = Binned {
            label: "fleet".into(),
            delivered: vec![0.0; bins],
            lost: vec![0.0; bins],
        };
        for l in links {
            for k in 0..bins {
                t.delivered[k] += l.delivered[k];
                t.lost[k] += l.lost[k];
            }
        }
        t
    }

    fn totals_panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        side: &DrawingArea<DB, Shift>,
        total: &Binned,
    ) -> Result<(), String> {
        let (width, end) = (self.bin_width(), self.data.duration().max(1e-6));
        let rate = |v: &[f64]| -> Vec<(f64, f64)> {
            v.iter()
                .enumerate()
                .map(|(k, n)| ((k as f64 + 0.5) * width, n / width))
                .collect()
        };
        let top = total
            .delivered
            .iter()
            .chain(&total.lost)
            .fold(1.0f64, |m, n| m.max(n / width))
            * 1.15;
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .margin_right(RIGHT_MARGIN)
            .x_label_area_size(36)
            .y_label_area_size(70)
            .caption("whole fleet, messages per second", (FONT, 16))
            .build_cartesian_2d(0.0..end, 0.0..top)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc("messages per s")
            .x_label_formatter(&|v| tick(*v))
            .y_label_formatter(&|v| tick(*v))
            .label_style((FONT, 14))
            .light_line_style(BLACK.mix(0.06))
            .draw()
            .map_err(err)?;
        let green = RGBColor(0, 140, 60).stroke_width(2);
        let red = RGBColor(210, 30, 30).stroke_width(2);
        chart
            .draw_series(LineSeries::new(rate(&total.delivered), green))
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(rate(&total.lost), red))
            .map_err(err)?;
        let mut entries = vec![
            Entry::new("delivered", Mark::Line(green)),
            Entry::new("lost (injected, dropped", Mark::Line(red)),
            Entry::new("or missing)", Mark::None),
        ];
        entries.extend(self.mark_events(&mut chart, top)?);
        side_legend(side, &entries, 40, 14)?;
        Ok(())
    }

    fn heatmap_panel<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        side: &DrawingArea<DB, Shift>,
        links: &[Binned],
    ) -> Result<(), String> {
        let (width, bins, n) = (self.bin_width(), self.bins(), links.len().max(1));
        let mut chart = ChartBuilder::on(area)
            .margin(12)
            .margin_right(RIGHT_MARGIN)
            .x_label_area_size(36)
            .y_label_area_size(70)
            .caption(
                "share of each link's messages lost (row = sender->receiver)",
                (FONT, 16),
            )
            .build_cartesian_2d(0.0..bins as f64 * width, (0..n).into_segmented())
            .map_err(err)?;
        let every = n.div_ceil(30).max(1);
        let label = |v: &SegmentValue<usize>| match v {
            SegmentValue::CenterOf(y) if *y < n && (n - 1 - y) % every == 0 => {
                links[n - 1 - y].label.clone()
            }
            _ => String::new(),
        };
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("t (s)")
            .x_label_formatter(&|v| tick(*v))
            .y_labels(n)
            .y_label_formatter(&label)
            .label_style((FONT, 12))
            .draw()
            .map_err(err)?;
        let cells = links.iter().enumerate().flat_map(|(row, l)| {
            (0..bins).map(move |k| {
                let sent = l.delivered[k] + l.lost[k];
                let share = (sent > 0.0).then(|| l.lost[k] / sent);
                let y = n - 1 - row;
                Rectangle::new(
                    [
                        (k as f64 * width, SegmentValue::Exact(y)),
                        ((k + 1) as f64 * width, SegmentValue::Exact(y + 1)),
                    ],
                    loss_colour(share).filled(),
                )
            })
        });
        chart.draw_series(cells).map_err(err)?;
        let (_, h) = side.dim_in_pixel();
        let ticks: Vec<(f64, String)> = (0..=4)
            .map(|k| (k as f64 / 4.0, format!("{}%", k * 25)))
            .collect();
        let (top, bottom) = (44, (h as i32 - 50).max(120));
        colour_bar(
            side,
            (top, bottom),
            "share lost (grey: none sent)",
            |x| loss_colour(Some(x)),
            &ticks,
        )
    }

    fn mark_events<DB: DrawingBackend>(
        &self,
        chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
        top: f64,
    ) -> Result<Vec<Entry>, String> {
        let mut entries = Vec::new();
        let kinds: [EventMark; 4] = [
            ("link lost", RGBColor(230, 120, 0), |k| {
                matches!(k, Kind::LinkLost { .. })
            }),
            ("link restored", RGBColor(0, 150, 200), |k| {
                matches!(k, Kind::LinkRestored { .. })
            }),
            ("hold / safe stop", BLACK, |k| {
                matches!(k, Kind::LeaderPathLost | Kind::SafeStop)
            }),
            ("ship dead / silent", RGBColor(128, 0, 160), |k| {
                matches!(k, Kind::ShipDead | Kind::ShipSilent)
            }),
        ];
        for (name, colour, is) in kinds {
            let style = colour.mix(0.6).stroke_width(1);
            let mut lines = (self.data.events.iter())
                .filter(|e| is(&e.kind))
                .map(|e| PathElement::new(vec![(e.t, 0.0), (e.t, top)], style))
                .peekable();
            if lines.peek().is_none() {
                continue;
            }
            chart.draw_series(lines).map_err(err)?;
            entries.push(Entry::new(name, Mark::Tick(colour.stroke_width(2))));
        }
        Ok(entries)
    }
}

impl Figure for Comms<'_> {
    fn size(&self) -> (u32, u32) {
        let links: usize = self
            .data
            .links
            .values()
            .map(|s| s.first().map_or(0, |s| s.links.len()))
            .sum();
        (1300 + SIDE, 420 + (links.clamp(8, 60) as u32) * 14 + 80)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(err)?;
        let root = root
            .titled(
                &format!("{}: messages on the formation links", self.s.name),
                (FONT, 24),
            )
            .map_err(err)?;
        let links = self.links();
        let total = self.totals(&links);
        let (top, bottom) = root.split_vertically(390);
        let (width, _) = top.dim_in_pixel();
        let (top, top_side) = top.split_horizontally(width - SIDE);
        let (bottom, bottom_side) = bottom.split_horizontally(width - SIDE);
        self.totals_panel(&top, &top_side, &total)?;
        self.heatmap_panel(&bottom, &bottom_side, &links)
    }
}

/// An event class in the comms plot: its legend name, colour and which events it marks.
type EventMark = (&'static str, RGBColor, fn(&Kind) -> bool);
