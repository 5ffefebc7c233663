//! A run on a map from a chart, in lon/lat: `tracks.geojson` for GIS tools, the leader's
//! plan as a MAVLink mission (`mission.waypoints`) for a real autopilot, and the lat/lon
//! columns of `path.csv` and `waypoints.csv`. Nothing is written for other maps.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde_json::{json, Value};
use shared::geometry::chart::{Bbox, Georef};
use shared::geometry::map::Vec2;
use shared::run::scenario::Scenario;
use shared::run::world::World;
use shoal_view::data::RunData;
use shoal_view::plots::Palette;

/// Degrees written with 8 decimals (about a millimetre), as GIS files commonly are.
fn degrees(v: f64) -> f64 {
    (v * 1e8).round() / 1e8
}

/// `[lon, lat]` of a world point, RFC 7946's order.
fn lon_lat(g: &Georef, p: Vec2) -> Result<Value> {
    let (lon, lat) = g
        .to_lonlat(p)
        .with_context(|| format!("cannot put ({}, {}) m in lon/lat", p.x, p.y))?;
    Ok(json!([degrees(lon), degrees(lat)]))
}

/// At most `most` positions of a track, evenly spaced by index, the first and the last
/// among them.
fn thinned<T: Copy>(pts: &[T], most: usize) -> Vec<T> {
    if pts.len() <= most {
        return pts.to_vec();
    }
    // Indices 0, every, 2 every, ... and the last: at most `most` in all.
    let every = (pts.len() - 1).div_ceil(most.max(3) - 2);
    let mut out: Vec<T> = pts.iter().copied().step_by(every).collect();
    if let Some(&last) = pts.last() {
        if !(pts.len() - 1).is_multiple_of(every) {
            out.push(last);
        }
    }
    out
}

/// Write `features` as a GeoJSON FeatureCollection over `bbox` (one line).
pub fn write_geojson(path: PathBuf, bbox: &Bbox, features: Vec<serde_json::Value>) -> Result<()> {
    let doc = json!({
        "type": "FeatureCollection",
        "bbox": [bbox.west, bbox.south, bbox.east, bbox.north],
        "features": features,
    });
    std::fs::write(&path, serde_json::to_string(&doc)?)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// After `run` or `merge` on a chart's map: `tracks.geojson` from the run's `data` and
/// `mission.waypoints`, with their paths; nothing on other maps.
pub fn write_run(out: &Path, s: &Scenario, world: &World, data: &RunData) -> Result<Vec<PathBuf>> {
    if s.map.georef().is_none() {
        return Ok(Vec::new());
    }
    write_tracks(out, s, world, data)?;
    write_mission(out, s, world)?;
    Ok(vec![
        out.join("tracks.geojson"),
        out.join("mission.waypoints"),
    ])
}

/// `tracks.geojson`: a LineString per ship (at most 5,000 positions each) and the
/// leader's planned path, with `ship`, `role` (`leader`, `follower`, `plan`) and the
/// plots' `colour` as properties.
pub fn write_tracks(out: &Path, s: &Scenario, world: &World, data: &RunData) -> Result<()> {
    let Some(g) = s.map.georef() else {
        return Ok(());
    };
    let palette = Palette::new(s);
    let mut features = Vec::new();
    for (i, track) in data.tracks.iter().enumerate() {
        let ship = i as u32 + 1;
        let pts: Vec<Vec2> = thinned(track, 5000).iter().map(|p| p.pos).collect();
        if pts.len() < 2 {
            continue;
        }
        let leader = ship == s.leader_id();
        let colour = if leader {
            "#000000".to_string()
        } else {
            let c = palette.follower(i + 1);
            format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)
        };
        features.push(json!({
            "type": "Feature",
            "properties": {
                "ship": ship,
                "role": if leader { "leader" } else { "follower" },
                "colour": colour,
            },
            "geometry": {
                "type": "LineString",
                "coordinates": pts.iter().map(|&p| lon_lat(&g, p)).collect::<Result<Vec<_>>>()?,
            },
        }));
    }
    let plan = thinned(&world.path.waypoints, 5000);
    if plan.len() >= 2 {
        features.push(json!({
            "type": "Feature",
            "properties": { "ship": s.leader_id(), "role": "plan", "colour": "#ff00ff" },
            "geometry": {
                "type": "LineString",
                "coordinates": plan.iter().map(|&p| lon_lat(&g, p)).collect::<Result<Vec<_>>>()?,
            },
        }));
    }
    write_geojson(out.join("tracks.geojson"), &g.bbox(), features)
}

/// MAVLink's `MAV_CMD_NAV_WAYPOINT`.
const NAV_WAYPOINT: u32 = 16;
/// MAVLink's `MAV_CMD_DO_CHANGE_SPEED`.
const DO_CHANGE_SPEED: u32 = 178;
/// `MAV_FRAME_GLOBAL` (home) and `MAV_FRAME_GLOBAL_RELATIVE_ALT` (the items).
const FRAME_GLOBAL: u32 = 0;
const FRAME_RELATIVE: u32 = 3;

/// `mission.waypoints`: the leader's plan as a mission in QGroundControl's plain-text
/// WPL 110 format, which ArduPilot's ground stations (Mission Planner, QGroundControl,
/// MAVProxy's `wp load`) read: item 0 is home (the leader's start), item 1 sets the
/// cruise speed over ground to the leader's speed, then one waypoint per planned
/// waypoint, the goal last.
pub fn write_mission(out: &Path, s: &Scenario, world: &World) -> Result<()> {
    let Some(g) = s.map.georef() else {
        return Ok(());
    };
    let ll = |p: Vec2| {
        g.to_lonlat(p)
            .with_context(|| format!("cannot put ({}, {}) m in lon/lat", p.x, p.y))
    };
    let mut text = String::from("QGC WPL 110\n");
    let item =
        |text: &mut String, i: usize, frame: u32, cmd: u32, params: [f64; 4], at: (f64, f64)| {
            let _ = writeln!(
                text,
                "{i}\t{}\t{frame}\t{cmd}\t{}\t{}\t{}\t{}\t{:.8}\t{:.8}\t0\t1",
                u8::from(i == 0),
                params[0],
                params[1],
                params[2],
                params[3],
                at.1,
                at.0
            );
        };
    let (lon, lat) = ll(s.leader.start)?;
    item(
        &mut text,
        0,
        FRAME_GLOBAL,
        NAV_WAYPOINT,
        [0.0; 4],
        (lon, lat),
    );
    // Speed type 1 is ground speed; -1 leaves the throttle as it is.
    item(
        &mut text,
        1,
        FRAME_RELATIVE,
        DO_CHANGE_SPEED,
        [1.0, s.leader.speed, -1.0, 0.0],
        (0.0, 0.0),
    );
    // The plan's first waypoint is home itself.
    let mut pts: Vec<Vec2> = world.path.waypoints.to_vec();
    if pts.first() == Some(&s.leader.start) {
        pts.remove(0);
    }
    if pts.last() != Some(&s.leader.goal) {
        pts.push(s.leader.goal);
    }
    let last = pts.len() - 1;
    for (k, p) in pts.into_iter().enumerate() {
        // Acceptance radius (param 2): the autopilot's own on the way, the leader's goal
        // tolerance at the goal.
        let radius = if k == last {
            s.leader.goal_tolerance
        } else {
            0.0
        };
        item(
            &mut text,
            k + 2,
            FRAME_RELATIVE,
            NAV_WAYPOINT,
            [0.0, radius, 0.0, 0.0],
            ll(p)?,
        );
    }
    let p = out.join("mission.waypoints");
    std::fs::write(&p, text).with_context(|| format!("cannot write {}", p.display()))
}

/// The header's end and each row's end of a CSV of positions: `,lat,lon` and the
/// position's latitude and longitude on a chart's map, nothing otherwise.
pub fn columns(s: &Scenario) -> Option<impl Fn(&mut String, Vec2)> {
    let g = s.map.georef()?;
    Some(move |text: &mut String, p: Vec2| {
        let (lon, lat) = g.to_lonlat(p).unwrap_or((f64::NAN, f64::NAN));
        text.push(',');
        shared::protocol::decimal::push_f64(text, lat);
        text.push(',');
        shared::protocol::decimal::push_f64(text, lon);
    })
}

#[cfg(test)]
mod tests {
    use super::thinned;

    #[test]
    fn a_thinned_track_keeps_its_first_and_last_positions_and_at_most_the_limit_more() {
        for n in [0usize, 1, 2, 5, 4999, 5000, 5001, 12_345] {
            let pts: Vec<usize> = (0..n).collect();
            let t = thinned(&pts, 5000);
            assert!(t.len() <= 5000 && t.len() <= n, "{n}: {}", t.len());
            assert_eq!(t.first(), pts.first());
            assert_eq!(t.last(), pts.last());
            assert!(t.windows(2).all(|w| w[0] < w[1]));
        }
    }
}
