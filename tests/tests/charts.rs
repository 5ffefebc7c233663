//! A run on a chart, in lon/lat: the telemetry's lat/lon columns are the projection of its
//! metres, `tracks.geojson` is RFC 7946 GeoJSON of every ship and the plan, the mission
//! file loads in pymavlink, and one process per ship in lockstep equals `simulate`.

use serde_json::Value;
use shared::geometry::chart::Georef;
use shared::geometry::map::Vec2;
use shared::run::scenario::Scenario;
use shoal_tests::*;

fn scenario() -> (std::path::PathBuf, Scenario, Georef) {
    let path = fixture("chart/islands.toml");
    let s = Scenario::parse(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let g = s.map.georef().unwrap();
    (path, s, g)
}

#[test]
fn a_run_on_a_chart_writes_lat_lon_columns_and_geojson_tracks_of_every_ship_and_the_plan() {
    let (path, s, g) = scenario();
    let run = simulate(&path);
    let dir = run.path();
    let csv = std::fs::read_to_string(dir.join("telemetry.csv")).unwrap();
    let mut lines = csv.lines();
    assert!(lines.next().unwrap().ends_with(",mode,leader_hops,lat,lon"));
    let mut rows = 0;
    for line in lines.step_by(97) {
        let f: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
        let (lon, lat) = g.to_lonlat(Vec2::new(f[3], f[4])).unwrap();
        assert_eq!((f[13], f[14]), (lat, lon), "{line}");
        assert!(g.bbox().contains(lon, lat));
        rows += 1;
    }
    assert!(rows > 100);
    let path_csv = std::fs::read_to_string(dir.join("path.csv")).unwrap();
    assert!(path_csv.starts_with("t,x,y,vx,vy,lat,lon\n"));

    let tracks: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("tracks.geojson")).unwrap())
            .unwrap();
    assert_eq!(tracks["type"], "FeatureCollection");
    let features = tracks["features"].as_array().unwrap();
    assert_eq!(features.len(), s.ships() + 1, "every ship and the plan");
    let b = g.bbox();
    for f in features {
        assert_eq!(f["type"], "Feature");
        assert_eq!(f["geometry"]["type"], "LineString");
        let role = f["properties"]["role"].as_str().unwrap();
        assert!(["leader", "follower", "plan"].contains(&role), "{role}");
        assert!(f["properties"]["colour"].as_str().unwrap().starts_with('#'));
        let coords = f["geometry"]["coordinates"].as_array().unwrap();
        assert!(coords.len() >= 2);
        for c in coords {
            // RFC 7946: longitude first.
            let (lon, lat) = (c[0].as_f64().unwrap(), c[1].as_f64().unwrap());
            assert!(b.contains(lon, lat), "[{lon}, {lat}] outside {b:?}");
        }
        if role == "leader" {
            let first = &coords[0];
            let start = g.to_world(first[0].as_f64().unwrap(), first[1].as_f64().unwrap());
            assert!((start.unwrap() - s.leader.start).norm() < 0.01);
        }
    }
    // A map in metres writes neither.
    let plain = simulate(&fixture("two-ships.toml"));
    assert!(!plain.path().join("tracks.geojson").exists());
    assert!(!plain.path().join("mission.waypoints").exists());
}

/// The exported mission as an autopilot's ground station reads it: pymavlink's `mavwp`
/// loads it, item 0 is home at the leader's start, item 1 sets the ground speed to the
/// leader's, and the last waypoint is the goal.
#[test]
fn the_leaders_plan_exports_as_a_mission_that_pymavlink_loads() {
    if !available(Tool::Mavlink) {
        return;
    }
    let (path, s, g) = scenario();
    let run = simulate(&path);
    let mission = run.path().join("mission.waypoints");
    let script = r#"
import sys
from pymavlink import mavwp
w = mavwp.MAVWPLoader()
n = w.load(sys.argv[1])
items = [w.wp(i) for i in range(w.count())]
print(n)
for it in items:
    print(it.seq, it.command, it.frame, it.param1, it.param2, repr(it.x), repr(it.y))
"#;
    let o = std::process::Command::new("python3")
        .args(["-c", script])
        .arg(&mission)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    let mut lines = text.lines();
    let n: usize = lines.next().unwrap().parse().unwrap();
    let items: Vec<Vec<String>> = lines
        .map(|l| l.split(' ').map(String::from).collect())
        .collect();
    assert_eq!(n, items.len());
    assert!(n >= 4, "{text}");
    let ll = |it: &Vec<String>| (it[6].parse::<f64>().unwrap(), it[5].parse::<f64>().unwrap());
    let near = |(lon, lat): (f64, f64), p: Vec2| (g.to_world(lon, lat).unwrap() - p).norm() < 0.01;
    assert_eq!(items[0][1], "16", "home is a waypoint");
    assert!(near(ll(&items[0]), s.leader.start));
    assert_eq!((items[1][1].as_str(), items[1][3].as_str()), ("178", "1.0"));
    assert_eq!(items[1][4].parse::<f64>().unwrap(), s.leader.speed);
    let last = items.last().unwrap();
    assert_eq!(last[1], "16");
    assert!(near(ll(last), s.leader.goal));
    for (i, it) in items.iter().enumerate() {
        assert_eq!(it[0], i.to_string());
    }
}

/// One process per ship on a chart: the agents build the map from the coordinator's, as
/// on any map, and the run's telemetry, lat/lon columns included, is `simulate`'s.
#[test]
fn lockstep_run_on_a_chart_equals_simulate() {
    let _serial = serial();
    let (path, _, _) = scenario();
    let sim = simulate(&path);
    let out = tempfile::tempdir().unwrap();
    let port = free_port();
    let o = wait_with_deadline(spawn_run(&path, out.path(), port, &[]), "chart run", 300);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_telemetry(sim.path(), out.path());
    for file in ["tracks.geojson", "mission.waypoints", "path.csv"] {
        assert_eq!(
            std::fs::read(sim.path().join(file)).unwrap(),
            std::fs::read(out.path().join(file)).unwrap(),
            "{file}"
        );
    }
}

/// The MCAP log of a run on a chart, read by Python's `mcap` and validated with
/// `jsonschema` against the official Foxglove schemas: every state as on any map, and a
/// `foxglove.LocationFix` per ship at each scene frame's step, with the telemetry's
/// lat/lon, for Foxglove's Map panel.
#[test]
fn telemetry_mcap_on_a_chart_has_location_fixes_valid_against_the_foxglove_schema() {
    if !available(Tool::Web) {
        return;
    }
    let (path, s, _) = scenario();
    let run = simulate(&path);
    let dir = tempfile::tempdir().unwrap();
    let schema = |name: &str| {
        let o = std::process::Command::new("node")
            .arg(workspace_root().join("tests/web/foxglove-schema.js"))
            .arg(name)
            .output()
            .expect("node runs");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let p = dir.path().join(format!("{name}.json"));
        std::fs::write(&p, &o.stdout).unwrap();
        p
    };
    let (scene, fix) = (
        schema("foxglove.SceneUpdate"),
        schema("foxglove.LocationFix"),
    );
    let o = std::process::Command::new("python3")
        .arg(workspace_root().join("tests/python/check_mcap.py"))
        .args([run.path(), &scene, &fix])
        .output()
        .expect("python3 runs");
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    let report: Value = serde_json::from_str(text.trim())
        .unwrap_or_else(|_| panic!("no report: {text}\n{}", String::from_utf8_lossy(&o.stderr)));
    assert!(o.status.success(), "{report:#}");
    let sum = summary(run.path());
    let steps = sum["steps"].as_u64().unwrap();
    // Every ship at every step whose number is a multiple of the scene's 10 steps.
    let frames = steps / 10 + 1;
    assert_eq!(report["fixes"], frames * s.ships() as u64, "{report:#}");
    assert_eq!(report["topics"]["/ship/1/fix"], frames);
}

/// `coordinator chart` on the fixture's chart: the cropped chart gives the same map as
/// the whole one, the image is that map, its world file and projection place it, and the
/// report names the narrowest passage on the route; bad input is refused with the reason.
#[test]
fn coordinator_chart_crops_rasterises_and_reports_the_narrowest_passage() {
    use shared::geometry::chart::{chart_map, Bbox};
    let out = tempfile::tempdir().unwrap();
    let chart = fixture("chart/islands.geojson");
    let o = coordinator(&[
        "chart",
        chart.to_str().unwrap(),
        "--bbox",
        "10.30,63.43,10.33,63.44",
        "--resolution",
        "2",
        "--from",
        "10.303,63.4355",
        "--to",
        "10.327,63.4355",
        "--out",
        out.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bbox = Bbox::new([10.30, 63.43, 10.33, 63.44]).unwrap();
    let whole = chart_map(&std::fs::read(&chart).unwrap(), bbox, 2.0).unwrap();
    let cropped = chart_map(
        &std::fs::read(out.path().join("land.geojson")).unwrap(),
        bbox,
        2.0,
    )
    .unwrap();
    assert!(
        cropped.map.land() == whole.map.land(),
        "the cropped chart's map differs"
    );
    let png = shared::geometry::map::GridMap::from_image_bytes(
        &std::fs::read(out.path().join("map.png")).unwrap(),
        2.0,
    )
    .unwrap();
    assert!(png.land() == whole.map.land());
    let pgw: Vec<f64> = std::fs::read_to_string(out.path().join("map.pgw"))
        .unwrap()
        .lines()
        .map(|l| l.parse().unwrap())
        .collect();
    let o0 = whole.georef.origin();
    assert_eq!(pgw[..4], [2.0, 0.0, 0.0, -2.0]);
    assert_eq!(pgw[4], o0.x + 1.0);
    assert_eq!(pgw[5], o0.y + (whole.map.rows() as f64 - 0.5) * 2.0);
    let prj = std::fs::read_to_string(out.path().join("map.prj")).unwrap();
    assert!(prj.contains("Transverse_Mercator") && prj.contains("\"Central_Meridian\",10.315"));
    let report = summary_of(&out.path().join("chart.json"));
    assert_eq!(report["cells"], whole.map.rows() * whole.map.cols());
    let fraction = whole.map.land().count() as f64 / (whole.map.rows() * whole.map.cols()) as f64;
    assert_eq!(report["land_fraction"].as_f64().unwrap(), fraction);
    let route = &report["route"];
    let narrowest = route["narrowest_passage_m"].as_f64().unwrap();
    let clearance = route["min_clearance_m"].as_f64().unwrap();
    // Across the route, water reaches at least its clearance each way (less a cell's
    // half-diagonal and a half-cell step, as the field and the rays are sampled), and the
    // channel between the holm and the shores is under 800 m.
    assert!(
        narrowest >= 2.0 * clearance - 5.0 && narrowest < 800.0,
        "{route}"
    );

    let bad = |args: &[&str]| {
        let mut all = vec!["chart", chart.to_str().unwrap()];
        all.extend_from_slice(args);
        all.extend_from_slice(&["--out", out.path().to_str().unwrap()]);
        let o = coordinator(&all);
        assert!(!o.status.success());
        String::from_utf8_lossy(&o.stderr).to_string()
    };
    let e = bad(&["--bbox", "179.9,63.43,-179.9,63.44"]);
    assert!(e.contains("antimeridian"), "{e}");
    let e = bad(&["--bbox", "10.30,63.43,10.33"]);
    assert!(e.contains("four numbers"), "{e}");
    let e = bad(&[
        "--bbox",
        "10.30,63.43,10.33,63.44",
        "--from",
        "10.315,63.4355",
        "--to",
        "10.327,63.4355",
    ]);
    assert!(e.contains("--from") && e.contains("on land"), "{e}");
    // A collection is read feature by feature: a bad one is named by its index.
    let dir = tempfile::tempdir().unwrap();
    let broken = dir.path().join("broken.geojson");
    let text = std::fs::read_to_string(&chart).unwrap().replacen(
        r#""type": "Polygon""#,
        r#""type": "LineString""#,
        1,
    );
    std::fs::write(&broken, text).unwrap();
    let o = coordinator(&[
        "chart",
        broken.to_str().unwrap(),
        "--bbox",
        "10.30,63.43,10.33,63.44",
        "--out",
        out.path().to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("feature 0") && e.contains("broken.geojson"),
        "{e}"
    );
}

fn summary_of(p: &std::path::Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// The replay of a run on a chart in a browser: under the cursor the page shows the
/// point's metres and its lat/lon (from the server's affine fit of the projection,
/// within the fit's stated error of the projection itself), and a scale bar in metres.
#[test]
fn the_replay_shows_lat_lon_under_the_cursor_and_a_scale_in_metres() {
    use std::io::BufRead;
    if !available(Tool::Web) {
        return;
    }
    let (path, _, g) = scenario();
    let run = simulate(&path);
    let mut child = std::process::Command::new(bin("coordinator"))
        .arg("view")
        .arg(run.path())
        .args(["--serve", "127.0.0.1:0"])
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(child.stderr.take().unwrap()).lines();
    let addr = loop {
        let line = lines.next().expect("view said where it serves").unwrap();
        if let Some(rest) = line.split(" at http://").nth(1) {
            break rest.split('/').next().unwrap().to_string();
        }
    };
    let o = std::process::Command::new("node")
        .arg(workspace_root().join("tests/web/cursor.js"))
        .arg(format!("http://{addr}/"))
        .args(["0.5,0.5", "0.2,0.3", "0.8,0.7", "0.01,0.01"])
        .output()
        .unwrap();
    let _ = child.kill();
    let _ = child.wait();
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    let report: Value = serde_json::from_str(text.trim())
        .unwrap_or_else(|_| panic!("{text}\n{}", String::from_utf8_lossy(&o.stderr)));
    assert!(o.status.success() && report["ok"] == true, "{report:#}");
    assert_eq!(report["errors"], serde_json::json!([]));
    let fit = report["geo"]["max_error_m"].as_f64().unwrap();
    assert!(fit < 0.5, "the fit is {fit} m off");
    let points = report["points"].as_array().unwrap();
    let mut on_map = 0;
    for p in points {
        let Some(x) = p["x"].as_str() else {
            // Off the map (the canvas's padding): nothing to say.
            assert_eq!(p["text"], "–", "{p}");
            continue;
        };
        on_map += 1;
        let num = |k: &str| p[k].as_str().unwrap().parse::<f64>().unwrap();
        let (x, y) = (x.parse::<f64>().unwrap(), num("y"));
        let (lon, lat) = g.to_lonlat(Vec2::new(x, y)).unwrap();
        let shown = g.to_world(num("lon"), num("lat")).unwrap();
        // The page's own x, y are rounded to a centimetre, its lon/lat to 1e-7 degree.
        let off = (shown - Vec2::new(x, y)).norm();
        assert!(off <= fit + 0.05, "{p}: {off} m from ({lon}, {lat})");
        assert!(p["text"].as_str().unwrap().contains("°N"), "{p}");
    }
    assert!(on_map >= 3, "{report:#}");
    // A fifth of the 1,498 m map, rounded down to 1, 2 or 5 times a power of ten.
    assert_eq!(report["scale_m"], 200.0);
}
