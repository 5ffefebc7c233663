//! Plots of a run, as the thesis draws them: trajectories with the formation at ten
//! moments (figures 3.24, 4.5), each follower's deviations against time with its S1 and
//! S2 values (4.6-4.10), the field with the planned path (4.2), and the links' delivered
//! and lost messages when any was lost. PNG and SVG, drawn with plotters and a font
//! shipped in the repository (`view/assets/DejaVuSans.ttf`), so no system font is
//! needed.

mod comms;
mod deviations;
mod field;
pub mod sweep;
mod trajectories;

use std::path::{Path, PathBuf};
use std::sync::Once;

use anyhow::{anyhow, Context, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use shared::geometry::map::GridMap;
use shared::run::scenario::Scenario;
use shared::run::world::World;

use crate::data::RunData;

pub use comms::Comms;
pub use deviations::Deviations;
pub use field::Field;
pub use trajectories::Trajectories;

/// The font every plot is drawn with.
pub const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is shipped with the binary: it always parses.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES);
    });
}

/// A figure that can be drawn on any plotters backend.
pub trait Figure {
    /// Width and height in pixels.
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// A plotters error as text (its type depends on the backend).
pub fn err<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

/// The chart every map figure draws on: the map's extent in metres, axes labelled.
pub type MapChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Space right of a chart's plotting area, so that the last x tick label (centred on the
/// right edge) is drawn whole.
pub const RIGHT_MARGIN: u32 = 40;

/// Width of the panel beside a chart that holds its legend and colour bar: legends go
/// outside the data, where they cover nothing.
pub const SIDE: u32 = 300;

/// A tick label as short as its value allows: `1200`, `0.5`, `-12.25`.
pub fn tick(v: f64) -> String {
    let s = format!("{v:.2}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

/// A chart over `size` (the map's width and height in metres) with the mesh drawn.
pub fn map_chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: String,
    caption_size: u32,
    (w, h): (f64, f64),
) -> Result<MapChart<'a, DB>, String> {
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, caption_size))
        .margin(15)
        .margin_right(RIGHT_MARGIN)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..w, 0.0..h)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .label_style((FONT, 15))
        .draw()
        .map_err(err)?;
    Ok(chart)
}

/// How a legend line shows what it names.
#[derive(Clone, Copy)]
pub enum Mark {
    Line(ShapeStyle),
    /// A dashed line: the dash and the gap in pixels.
    Dashes(ShapeStyle, i32, i32),
    Triangle(RGBColor),
    Cross(RGBColor),
    /// A dot with a dark rim.
    Dot(RGBColor),
    /// An open circle.
    Ring(ShapeStyle),
    /// A filled box: the colour of an area (land).
    Swatch(RGBColor),
    /// A short upright line: a moment (an event).
    Tick(ShapeStyle),
    /// Nothing: the label goes on from the line above.
    None,
}

/// One line of a legend.
pub struct Entry {
    pub label: String,
    pub mark: Mark,
}

impl Entry {
    pub fn new(label: impl Into<String>, mark: Mark) -> Self {
        Self {
            label: label.into(),
            mark,
        }
    }
}

/// The legend of `entries`, boxed, in `area` (a panel beside the chart) from `top`
/// pixels down; the y below it.
pub fn side_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[Entry],
    top: i32,
    font_size: u32,
) -> Result<i32, String> {
    if entries.is_empty() {
        return Ok(top);
    }
    let line = font_size as i32 + 8;
    let (left, width) = (8, area.dim_in_pixel().0 as i32 - 16);
    let bottom = top + 8 + line * entries.len() as i32;
    area.draw(&Rectangle::new(
        [(left, top), (left + width, bottom)],
        BLACK.mix(0.5).stroke_width(1),
    ))
    .map_err(err)?;
    let font = (FONT, font_size).into_font().color(&BLACK);
    for (i, e) in entries.iter().enumerate() {
        let y = top + 4 + line * i as i32 + line / 2;
        let (x0, x1) = (left + 8, left + 34);
        let xm = (x0 + x1) / 2;
        match e.mark {
            Mark::Line(style) => area.draw(&PathElement::new(vec![(x0, y), (x1, y)], style)),
            Mark::Dashes(style, dash, gap) => {
                let mut x = x0;
                while x < x1 {
                    let to = (x + dash).min(x1);
                    area.draw(&PathElement::new(vec![(x, y), (to, y)], style))
                        .map_err(err)?;
                    x = to + gap;
                }
                Ok(())
            }
            Mark::Triangle(c) => area.draw(&TriangleMarker::new((xm, y), 7, c.filled())),
            Mark::Cross(c) => area.draw(&Cross::new((xm, y), 6, c.stroke_width(3))),
            Mark::Dot(c) => area
                .draw(&Circle::new((xm, y), 4, c.filled()))
                .and_then(|()| area.draw(&Circle::new((xm, y), 4, BLACK.stroke_width(1)))),
            Mark::Ring(style) => area.draw(&Circle::new((xm, y), RING_RADIUS, style)),
            Mark::Swatch(c) => area.draw(&Rectangle::new(
                [(x0 + 2, y - 6), (x1 - 2, y + 6)],
                c.filled(),
            )),
            Mark::Tick(style) => {
                area.draw(&PathElement::new(vec![(xm, y - 7), (xm, y + 7)], style))
            }
            Mark::None => Ok(()),
        }
        .map_err(err)?;
        area.draw(&Text::new(
            e.label.clone(),
            (x1 + 10, y),
            font.pos(Pos::new(HPos::Left, VPos::Center)),
        ))
        .map_err(err)?;
    }
    Ok(bottom)
}

/// An upright colour bar in `area` between `top` and `bottom` (pixels), low values at the
/// bottom: `colour` of a position in [0, 1], `ticks` as (position, label), a `title`
/// above it.
pub fn colour_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    (top, bottom): (i32, i32),
    title: &str,
    colour: impl Fn(f64) -> RGBColor,
    ticks: &[(f64, String)],
) -> Result<(), String> {
    let (x0, x1) = (24, 50);
    let font = (FONT, 14).into_font().color(&BLACK);
    area.draw(&Text::new(
        title.to_string(),
        (10, top - 12),
        font.pos(Pos::new(HPos::Left, VPos::Bottom)),
    ))
    .map_err(err)?;
    let steps = 100;
    for k in 0..steps {
        let y0 = bottom - (bottom - top) * k / steps;
        let y1 = bottom - (bottom - top) * (k + 1) / steps;
        let c = colour((k as f64 + 0.5) / steps as f64);
        area.draw(&Rectangle::new([(x0, y1), (x1, y0)], c.filled()))
            .map_err(err)?;
    }
    area.draw(&Rectangle::new(
        [(x0, top), (x1, bottom)],
        BLACK.mix(0.6).stroke_width(1),
    ))
    .map_err(err)?;
    for (at, label) in ticks {
        let y = bottom - ((bottom - top) as f64 * at.clamp(0.0, 1.0)).round() as i32;
        area.draw(&PathElement::new(
            vec![(x1, y), (x1 + 6, y)],
            BLACK.stroke_width(1),
        ))
        .map_err(err)?;
        area.draw(&Text::new(
            label.clone(),
            (x1 + 10, y),
            font.pos(Pos::new(HPos::Left, VPos::Center)),
        ))
        .map_err(err)?;
    }
    Ok(())
}

/// The height a side panel needs for a legend of `entries` lines with a colour bar below.
pub fn side_height(entries: usize) -> u32 {
    60 + 23 * entries as u32 + 60 + 240 + 50
}

/// The colour bar of a large fleet's ramp, from follower 1 to the last, below `below`
/// (the legend's bottom) in `area`.
pub fn fleet_bar<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    below: i32,
    followers: usize,
) -> Result<(), String> {
    let (_, h) = area.dim_in_pixel();
    let span = (below + 60, (below + 380).min(h as i32 - 50));
    let mut ticks = vec![(0.0, "follower 1".to_string())];
    if followers > 2 {
        let mid = followers.div_ceil(2);
        let at = (mid - 1) as f64 / (followers - 1) as f64;
        ticks.push((at, format!("follower {mid}")));
    }
    ticks.push((1.0, format!("follower {followers}")));
    colour_bar(area, span, "ship colour", ramp, &ticks)
}

/// Draw `fig` as a PNG at `png`, and as an SVG at `svg` when given.
pub fn render(fig: &impl Figure, png: &Path, svg: Option<&Path>) -> Result<()> {
    render_png(fig, png)?;
    svg.map_or(Ok(()), |svg| render_svg(fig, svg))
}

/// Draw `fig` as a PNG at `png`.
pub fn render_png(fig: &impl Figure, png: &Path) -> Result<()> {
    register_font();
    let (w, h) = fig.size();
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        fig.draw(&root)
            .map_err(|e| anyhow!("drawing {}: {e}", png.display()))?;
        root.present()
            .map_err(|e| anyhow!("drawing {}: {e:?}", png.display()))?;
    }
    let img = image::RgbImage::from_raw(w, h, buf).ok_or_else(|| anyhow!("bad image buffer"))?;
    img.save_with_format(png, image::ImageFormat::Png)
        .with_context(|| format!("cannot write {}", png.display()))
}

/// Draw `fig` as an SVG at `svg`.
pub fn render_svg(fig: &impl Figure, svg: &Path) -> Result<()> {
    register_font();
    let root = SVGBackend::new(svg, fig.size()).into_drawing_area();
    fig.draw(&root)
        .map_err(|e| anyhow!("drawing {}: {e}", svg.display()))?;
    root.present()
        .map_err(|e| anyhow!("cannot write {}: {e:?}", svg.display()))
}

/// A file of a figure being drawn on a thread of its own.
type Drawing<'scope> = (PathBuf, std::thread::ScopedJoinHandle<'scope, Result<()>>);

/// Start drawing `fig` as a PNG at `out/name.png` and, with `svg`, as an SVG beside it:
/// each file on a thread of its own (the two are as slow as each other, and the
/// deviations' alone took as long as every other plot together).
fn draw_files<'scope, 'env, F: Figure + Sync>(
    scope: &'scope std::thread::Scope<'scope, 'env>,
    fig: &'env F,
    out: &Path,
    name: &str,
    svg: bool,
    drawings: &mut Vec<Drawing<'scope>>,
) {
    let png = out.join(format!("{name}.png"));
    let at = png.clone();
    drawings.push((png, scope.spawn(move || render_png(fig, &at))));
    if svg {
        let svg = out.join(format!("{name}.svg"));
        let at = svg.clone();
        drawings.push((svg, scope.spawn(move || render_svg(fig, &at))));
    }
}

/// Every plot of a run in `out`; the files written. Every file is drawn on a thread of
/// its own; the first error is told once all have finished.
pub fn write_all(out: &Path, s: &Scenario, world: &World, data: &RunData) -> Result<Vec<PathBuf>> {
    let trajectories = Trajectories::new(s, world, data);
    let deviations = (s.ships() > 1).then(|| Deviations::new(s, data));
    let field = Field::new(s, world);
    let comms = comms_wanted(data).then(|| Comms::new(s, data));
    std::thread::scope(|scope| {
        let mut drawings = Vec::new();
        draw_files(
            scope,
            &trajectories,
            out,
            "trajectories",
            true,
            &mut drawings,
        );
        if let Some(d) = &deviations {
            draw_files(scope, d, out, "deviations", true, &mut drawings);
        }
        draw_files(scope, &field, out, "field", false, &mut drawings);
        if let Some(c) = &comms {
            draw_files(scope, c, out, "comms", false, &mut drawings);
        }
        let mut written = Vec::new();
        let mut first_error = None;
        for (path, drawing) in drawings {
            let done = (drawing.join())
                .unwrap_or_else(|_| Err(anyhow!("drawing {} panicked", path.display())));
            match done {
                Ok(()) => written.push(path),
                Err(e) => {
                    first_error.get_or_insert(e);
                }
            }
        }
        first_error.map_or(Ok(written), Err)
    })
}

/// Whether a run gets `comms.png`: when a ship spent time degraded (out of its normal
/// mode), the summary's "degraded" rule. A lost message that degraded nobody is no story
/// worth a plot.
pub fn comms_wanted(data: &RunData) -> bool {
    let normal = shared::control::ship::Mode::Normal.code();
    (data.tracks.iter().flatten()).any(|p| p.mode != normal)
}

/// Colours of ships: a qualitative palette for small fleets, a ramp by id for large ones
/// (then a colour bar explains it); the leader is black.
pub struct Palette {
    followers: usize,
}

const TABLEAU: [(u8, u8, u8); 10] = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
];

impl Palette {
    pub fn new(s: &Scenario) -> Self {
        Self {
            followers: s.ships() - 1,
        }
    }

    /// Whether each ship gets a legend line of its own (else a colour bar).
    pub fn legend_per_ship(&self) -> bool {
        self.followers <= TABLEAU.len()
    }

    /// The colour of follower `i` (1-based); the leader is [`BLACK`].
    pub fn follower(&self, i: usize) -> RGBColor {
        if self.legend_per_ship() {
            let (r, g, b) = TABLEAU[(i - 1) % TABLEAU.len()];
            return RGBColor(r, g, b);
        }
        ramp((i - 1) as f64 / (self.followers.max(2) - 1) as f64)
    }
}

/// A blue-green-yellow ramp (viridis-like) at `x` in [0, 1].
pub fn ramp(x: f64) -> RGBColor {
    const STOPS: [(f64, (f64, f64, f64)); 5] = [
        (0.0, (68.0, 1.0, 84.0)),
        (0.25, (59.0, 82.0, 139.0)),
        (0.5, (33.0, 145.0, 140.0)),
        (0.75, (94.0, 201.0, 98.0)),
        (1.0, (253.0, 231.0, 37.0)),
    ];
    let x = x.clamp(0.0, 1.0);
    let i = STOPS
        .iter()
        .rposition(|(s, _)| *s <= x)
        .unwrap_or(0)
        .min(STOPS.len() - 2);
    let ((a, ca), (b, cb)) = (STOPS[i], STOPS[i + 1]);
    let w = (x - a) / (b - a);
    let mix = |p: f64, q: f64| (p + (q - p) * w).round() as u8;
    RGBColor(mix(ca.0, cb.0), mix(ca.1, cb.1), mix(ca.2, cb.2))
}

/// The land of a map as rectangles in world metres: runs of land cells per row of the
/// map, downsampled so that there are at most `max_cols` columns (a cell is land if most
/// of its block is).
pub fn land_rects(map: &GridMap, max_cols: usize) -> Vec<[(f64, f64); 2]> {
    let (rows, cols, res) = (map.rows(), map.cols(), map.resolution());
    let block = cols.div_ceil(max_cols).max(1);
    let land = map.land();
    let mut out = Vec::new();
    for br in (0..rows).step_by(block) {
        let mut run_start: Option<usize> = None;
        for bc in (0..cols).step_by(block).chain(std::iter::once(cols)) {
            let is_land = bc < cols && {
                let (mut n, mut l) = (0, 0);
                for r in br..(br + block).min(rows) {
                    for c in bc..(bc + block).min(cols) {
                        n += 1;
                        l += land[r * cols + c] as usize;
                    }
                }
                2 * l > n
            };
            match (is_land, run_start) {
                (true, None) => run_start = Some(bc),
                (false, Some(a)) => {
                    let y_top = (rows - br) as f64 * res;
                    let y_bottom = (rows - (br + block).min(rows)) as f64 * res;
                    out.push([
                        (a as f64 * res, y_bottom),
                        (bc.min(cols) as f64 * res, y_top),
                    ]);
                    run_start = None;
                }
                _ => {}
            }
        }
    }
    out
}

/// The radius of the open circles that mark moments along a track (pixels).
pub const RING_RADIUS: i32 = 5;

/// The colour of land.
pub const LAND: RGBColor = RGBColor(205, 190, 160);

/// At most `n` points of a series, evenly picked (the last always kept).
pub fn thin<T: Copy>(v: &[T], n: usize) -> Vec<T> {
    if v.len() <= n || n < 2 {
        return v.to_vec();
    }
    let step = (v.len() - 1) as f64 / (n - 1) as f64;
    (0..n)
        .map(|i| v[((i as f64 * step).round() as usize).min(v.len() - 1)])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Point;
    use shared::control::ship::Mode;
    use shared::geometry::map::Vec2;

    fn point(step: u64, mode: Mode) -> Point {
        Point {
            step,
            t: step as f64 * 0.1,
            pos: Vec2::zeros(),
            dev: Vec2::zeros(),
            mode: mode.code(),
        }
    }

    #[test]
    fn comms_is_drawn_when_a_ship_was_degraded_not_for_a_loss_alone() {
        let calm = RunData {
            tracks: vec![(0..50).map(|k| point(k, Mode::Normal)).collect(); 3],
            ..RunData::default()
        };
        assert!(!comms_wanted(&calm));
        let mut degraded = calm;
        degraded.tracks[1][20] = point(20, Mode::Degraded);
        assert!(comms_wanted(&degraded));
        let mut stopped = RunData {
            tracks: vec![(0..5).map(|k| point(k, Mode::Normal)).collect()],
            ..RunData::default()
        };
        stopped.tracks[0][4] = point(4, Mode::Stopped);
        assert!(comms_wanted(&stopped));
    }

    #[test]
    fn tick_labels_are_as_short_as_their_values() {
        assert_eq!(tick(1200.0), "1200");
        assert_eq!(tick(0.0), "0");
        assert_eq!(tick(-0.0), "0");
        assert_eq!(tick(0.5), "0.5");
        assert_eq!(tick(-12.25), "-12.25");
        assert_eq!(tick(450.0), "450");
    }
}
