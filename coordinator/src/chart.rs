//! `coordinator chart`: a land chart in lon/lat cropped to a bbox and rasterised, read
//! feature by feature, with its report (cells, land fraction, the narrowest passage on a
//! route) and the files GIS tools read (the cropped chart, the map image, its world file
//! and projection).

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde_json::json;
use shared::geometry::chart::{land_map, Bbox, ChartMap, Georef, Land};
use shared::geometry::field::{Fields, PotentialParams};
use shared::geometry::map::{GridMap, Vec2};
use shared::planning::planner::{self, LeaderSpec, PlannerParams};

use crate::{files, geo, landfile};

/// The farthest (m) a passage's width is measured to each side of the route.
const MAX_SIDE: f64 = 5000.0;

pub fn chart_cmd(
    path: &Path,
    bbox: &[f64],
    resolution: f64,
    route: Option<(Vec<f64>, Vec<f64>)>,
    out: &Path,
) -> Result<()> {
    let [w, s, e, n] = <[f64; 4]>::try_from(bbox)
        .map_err(|_| anyhow::anyhow!("--bbox: give four numbers W,S,E,N, got {}", bbox.len()))?;
    let bbox = Bbox::new([w, s, e, n]).context("--bbox")?;
    let georef = Georef::new(bbox).context("--bbox")?;
    georef.grid(resolution).context("--resolution")?;
    let (land, features) = landfile::read(path, &bbox)?;
    let chart = land_map(&land, georef, resolution)
        .with_context(|| format!("invalid chart {}", path.display()))?;
    files::out_dir(out)?;
    write_cropped(out, &land, &bbox)?;
    write_image(out, &chart)?;
    let (rows, cols) = (chart.map.rows(), chart.map.cols());
    let land_cells = chart.map.land().count();
    let mut report = json!({
        "chart": path.display().to_string(),
        "bbox": [w, s, e, n],
        "resolution_m": resolution,
        "rows": rows,
        "cols": cols,
        "cells": rows * cols,
        "land_fraction": land_cells as f64 / (rows * cols) as f64,
        "features_read": features,
        "polygons_kept": chart.polygons,
        "polygons_skipped": chart.skipped,
        "scale_error": chart.georef.scale_error(),
    });
    let mut lines = vec![
        format!(
            "{}: {features} features, {} polygons meet the bbox, {} skipped",
            path.display(),
            chart.polygons,
            chart.skipped
        ),
        format!(
            "  {cols} x {rows} cells at {resolution} m/cell = {:.0} m x {:.0} m, {:.1}% land, \
             scale error at most {:.1e}",
            cols as f64 * resolution,
            rows as f64 * resolution,
            100.0 * land_cells as f64 / (rows * cols) as f64,
            chart.georef.scale_error()
        ),
    ];
    if let Some((from, to)) = route {
        let (r, line) = route_report(&chart, &from, &to)?;
        report["route"] = r;
        lines.push(line);
    }
    files::write_json(out.join("chart.json"), &report)?;
    for line in lines {
        shoal_io::say!("{line}");
    }
    shoal_io::say!(
        "  -> {} (land.geojson, map.png, map.pgw, map.prj, chart.json)",
        out.display()
    );
    Ok(())
}

/// `land.geojson`: each feature that meets the bbox as a MultiPolygon of its polygons
/// clipped to it, with `source_feature`, its index in the chart read.
fn write_cropped(out: &Path, land: &Land, bbox: &Bbox) -> Result<()> {
    let mut by_feature: std::collections::BTreeMap<usize, Vec<serde_json::Value>> =
        Default::default();
    for (i, rings) in land.clipped(bbox) {
        let rings: Vec<Vec<[f64; 2]>> = rings
            .iter()
            .map(|r| r.iter().map(|&(lon, lat)| [lon, lat]).collect())
            .collect();
        by_feature.entry(i).or_default().push(json!(rings));
    }
    let features: Vec<_> = by_feature
        .into_iter()
        .map(|(i, polygons)| {
            json!({
                "type": "Feature",
                "properties": { "source_feature": i },
                "geometry": { "type": "MultiPolygon", "coordinates": polygons },
            })
        })
        .collect();
    geo::write_geojson(out.join("land.geojson"), bbox, features)
}

/// `map.png` with its world file (`map.pgw`: the pixel size and the centre of the
/// top-left pixel in the projection's metres) and projection (`map.prj`, WKT).
fn write_image(out: &Path, chart: &ChartMap) -> Result<()> {
    let map = &chart.map;
    let res = map.resolution();
    let o = chart.georef.origin();
    let (x, y) = (o.x + 0.5 * res, o.y + (map.rows() as f64 - 0.5) * res);
    let pgw = format!("{res:?}\n0.0\n0.0\n{:?}\n{x:?}\n{y:?}\n", -res);
    for (name, bytes) in [
        ("map.png", map.to_png()),
        ("map.pgw", pgw.into_bytes()),
        ("map.prj", chart.georef.wkt().into_bytes()),
    ] {
        let p = out.join(name);
        std::fs::write(&p, bytes).with_context(|| format!("cannot write {}", p.display()))?;
    }
    Ok(())
}

/// The route the leader would plan from `from` to `to` (lon, lat) with the planner's
/// defaults, and the narrowest passage on it: at every cell's length along the route,
/// the water across it (perpendicular, each side out to the first land cell).
fn route_report(chart: &ChartMap, from: &[f64], to: &[f64]) -> Result<(serde_json::Value, String)> {
    let g = &chart.georef;
    let at = |v: &[f64], what: &str| -> Result<Vec2> {
        let p = g
            .to_world(v[0], v[1])
            .with_context(|| format!("--{what}"))?;
        if chart.map.is_land(p) != Some(false) {
            bail!("--{what} {},{} is on land", v[0], v[1]);
        }
        Ok(p)
    };
    for (v, what) in [(from, "from"), (to, "to")] {
        if v.len() != 2 {
            bail!("--{what}: give two numbers LON,LAT, got {}", v.len());
        }
    }
    let (start, goal) = (at(from, "from")?, at(to, "to")?);
    let fields = Fields::new(&chart.map, PotentialParams::default());
    let leader = LeaderSpec {
        start,
        goal,
        speed: 1.0,
        goal_tolerance: 2.0,
    };
    let path = planner::plan(&chart.map, &fields, &leader, &PlannerParams::default())
        .context("no route from --from to --to")?;
    let timed = &path.timed;
    let res = chart.map.resolution();
    let steps = (timed.length() / res).ceil().max(1.0) as usize;
    let mut narrowest = (f64::INFINITY, start);
    for k in 0..=steps {
        let t = timed.duration() * k as f64 / steps as f64;
        let (p, h) = (timed.position(t), timed.heading(t));
        let across = Vec2::new(-h.sin(), h.cos());
        let width = side(&chart.map, p, across, res) + side(&chart.map, p, -across, res);
        if width < narrowest.0 {
            narrowest = (width, p);
        }
    }
    let (lon, lat) = g.to_lonlat(narrowest.1)?;
    let report = json!({
        "from": from,
        "to": to,
        "length_m": timed.length(),
        "method": path.method.name(),
        "min_clearance_m": path.min_clearance(&fields),
        "narrowest_passage_m": narrowest.0,
        "narrowest_at": [lon, lat],
    });
    let line = format!(
        "  route: {:.0} m ({}), {:.1} m from land at the closest; narrowest passage {:.1} m \
         wide at {lon:.6},{lat:.6}",
        timed.length(),
        path.method.name(),
        path.min_clearance(&fields),
        narrowest.0
    );
    Ok((report, line))
}

/// How far (m) water reaches from `p` along `dir` before land or the map's edge, in
/// steps of half a cell, at most [`MAX_SIDE`].
fn side(map: &GridMap, p: Vec2, dir: Vec2, res: f64) -> f64 {
    let step = res / 2.0;
    let mut d = 0.0;
    while d < MAX_SIDE {
        if map.is_land(p + dir * (d + step)) != Some(false) {
            return d;
        }
        d += step;
    }
    MAX_SIDE
}
