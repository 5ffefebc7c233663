//! Charts end to end: a map drawn in metres, the same map as a PNG and charted in lon/lat
//! give the same grid and the same run, and the chart fixture is sailed safely by points and hulls.

use shared::geometry::chart::Georef;
use shared::geometry::map::{GridMap, Vec2};
use shared::run::metrics::Summary;
use shared::run::scenario::Scenario;
use shared::run::sim::simulate;
use shared::run::world::World;

fn fixture(rel: &str) -> Vec<u8> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fixtures")
        .join(rel);
    std::fs::read(path).unwrap()
}

fn run(s: &Scenario, map: GridMap) -> Summary {
    let world = World::prepare(s, map).unwrap();
    simulate(s, &world, |_, _| {})
}

/// The thesis-4-case1 channel inside a frame of land, on the grid of a chart over
/// `bbox`, with the fleet's positions given in metres.
fn drawn(map: &str, ox: f64, oy: f64) -> String {
    let p = |x: f64, y: f64| format!("[{}, {}]", x + ox, y + oy);
    let follower = |s1: [f64; 2], s2: [f64; 2]| {
        format!(
            "[[follower]]\nstart = {}\nS1 = [{}, {}]\nS2 = [{}, {}]\n",
            p(150.0 + s1[0], 225.0 + s1[1]),
            s1[0],
            s1[1],
            s2[0],
            s2[1]
        )
    };
    format!(
        "name = \"charted\"\ndt = 0.05\nmax_steps = 20000\nseed = 1\n{map}\n\
         [leader]\nstart = {}\ngoal = {}\nspeed = 2.5\n\
         [formation]\nadjacency = [[0, 0, 1, 0, 1], [0, 0, 1, 0, 1], [0, 1, 0, 0, 1], \
         [1, 0, 0, 0, 1], [0, 0, 0, 0, 0]]\nnormal = \"S1\"\nsafe = \"S2\"\nadaptive = true\n{}{}{}{}",
        p(150.0, 225.0),
        p(1100.0, 225.0),
        follower([-50.0, 100.0], [-50.0, 0.0]),
        follower([-25.0, 50.0], [-25.0, 0.0]),
        follower([-25.0, -50.0], [-12.5, 0.0]),
        follower([-50.0, -100.0], [-37.5, 0.0]),
    )
}

#[test]
fn a_map_drawn_in_metres_as_a_png_and_charted_gives_the_same_grid_and_the_same_run() {
    let bbox = [10.375, 63.428, 10.4035, 63.4335];
    let g = Georef::new(shared::geometry::chart::Bbox::new(bbox).unwrap()).unwrap();
    let (rows, cols) = g.grid(1.0).unwrap();
    let (w, h) = (cols as f64, rows as f64);
    let (ox, oy) = (60.0, 60.0);
    assert!(w > 1200.0 + 2.0 * ox && h > 450.0 + 2.0 * oy, "{w} x {h}");
    // The channel, and land all round it (where the chart's bbox ends too).
    let shift = |pts: &[[f64; 2]]| {
        pts.iter()
            .map(|q| format!("[{}, {}]", q[0] + ox, q[1] + oy))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let rect = |x0: f64, y0: f64, x1: f64, y1: f64| {
        format!("{{ type = \"rect\", min = [{x0}, {y0}], max = [{x1}, {y1}] }}")
    };
    let obstacles = [
        format!(
            "{{ type = \"polygon\", points = [{}] }}",
            shift(&[
                [200.0, 450.0],
                [450.0, 300.0],
                [800.0, 300.0],
                [950.0, 400.0],
                [1100.0, 450.0]
            ])
        ),
        format!(
            "{{ type = \"polygon\", points = [{}] }}",
            shift(&[
                [200.0, 0.0],
                [450.0, 150.0],
                [650.0, 150.0],
                [750.0, 60.0],
                [850.0, 150.0],
                [950.0, 150.0],
                [1100.0, 0.0]
            ])
        ),
        rect(0.0, 0.0, ox, h),
        rect(ox + 1200.0, 0.0, w, h),
        rect(0.0, 0.0, w, oy),
        rect(0.0, oy + 450.0, w, h),
    ];
    let metres = Scenario::parse(&drawn(
        &format!(
            "[map]\nsize = [{w}, {h}]\nresolution = 1.0\nobstacles = [{}]\n",
            obstacles.join(", ")
        ),
        ox,
        oy,
    ))
    .unwrap();
    let by_metres = metres.build_map(None).unwrap();
    assert_eq!((by_metres.rows(), by_metres.cols()), (rows, cols));

    // Its land, one polygon per run of land cells on a row, in lon/lat.
    let land = by_metres.land();
    let mut features = Vec::new();
    for r in 0..rows {
        let mut c = 0;
        while c < cols {
            if !land[r * cols + c] {
                c += 1;
                continue;
            }
            let start = c;
            while c < cols && land[r * cols + c] {
                c += 1;
            }
            let y0 = (rows - r - 1) as f64;
            let ring: Vec<String> = [(start, 0.0), (c, 0.0), (c, 1.0), (start, 1.0), (start, 0.0)]
                .iter()
                .map(|&(x, dy)| {
                    let (lon, lat) = g.to_lonlat(Vec2::new(x as f64, y0 + dy)).unwrap();
                    format!("[{lon},{lat}]")
                })
                .collect();
            features.push(format!(
                r#"{{"type":"Feature","properties":{{}},"geometry":{{"type":"Polygon","coordinates":[[{}]]}}}}"#,
                ring.join(",")
            ));
        }
    }
    let chart = format!(
        r#"{{"type":"FeatureCollection","features":[{}]}}"#,
        features.join(",")
    );
    let charted = Scenario::parse(&drawn(
        &format!(
            "[map]\nchart = \"drawn.geojson\"\nbbox = [{}, {}, {}, {}]\nresolution = 1.0\n",
            bbox[0], bbox[1], bbox[2], bbox[3]
        ),
        ox,
        oy,
    ))
    .unwrap();
    let by_chart = charted.build_map(Some(chart.as_bytes())).unwrap();
    let differ = (0..rows * cols)
        .filter(|&i| by_chart.land()[i] != land[i])
        .count();
    eprintln!(
        "{rows} x {cols} cells, {} land, {} polygons: {differ} cells differ",
        land.count(),
        features.len()
    );
    assert_eq!(differ, 0);

    // The same map as a PNG image, as a user's map file would be.
    let png = by_metres.to_png();
    let imaged = Scenario::parse(&drawn(
        "[map]\nimage = \"drawn.png\"\nresolution = 1.0\n",
        ox,
        oy,
    ))
    .unwrap();
    let by_image = imaged.build_map(Some(&png)).unwrap();
    assert!(
        by_image.land() == by_chart.land(),
        "the PNG and the chart differ"
    );
    let c = run(&imaged, by_image);
    let (a, b) = (run(&metres, by_metres), run(&charted, by_chart));
    eprintln!(
        "metres: reached {} in {} steps, clearance {:.2} m; chart: reached {} in {} steps, \
         clearance {:.2} m",
        a.reached_goal, a.steps, a.min_clearance_m, b.reached_goal, b.steps, b.min_clearance_m
    );
    assert!(a.reached_goal && a.obstacle_collisions == 0 && a.ship_collisions == 0);
    let same = |s: &Summary| Summary {
        wall_time_s: 0.0,
        ..s.clone()
    };
    assert_eq!(same(&a), same(&b));
    assert_eq!(same(&c), same(&b));
}

/// The synthetic chart fixture (a holm with a tarn and an islet, a rock, a mole), with
/// the fleet as points, unicycles and Otters: the leader arrives, nobody touches land or
/// another ship.
#[test]
fn the_chart_fixture_is_sailed_without_touching_land_or_each_other_by_every_model() {
    let text = String::from_utf8(fixture("chart/islands.toml")).unwrap();
    let chart = fixture("chart/islands.geojson");
    for model in ["point", "unicycle", "otter"] {
        let t = match model {
            "point" => text.clone(),
            "unicycle" => format!(
                "{text}\n[dynamics]\nmodel = \"unicycle\"\nmax_speed = 3.0\nmax_accel = 0.5\n\
                 max_yaw_rate = 0.5\n"
            ),
            m => format!("{text}\n[dynamics]\nmodel = \"{m}\"\n"),
        };
        let s = Scenario::parse(&t).unwrap();
        let sum = run(&s, s.build_map(Some(&chart)).unwrap());
        eprintln!(
            "{model}: reached {}, {} steps, clearance {:.2} m, separation {:.2} m, {} on land, \
             {} pair-steps",
            sum.reached_goal,
            sum.steps,
            sum.min_clearance_m,
            sum.min_separation_m,
            sum.obstacle_collisions,
            sum.ship_collisions
        );
        assert!(sum.reached_goal, "{model}");
        assert_eq!(
            (sum.obstacle_collisions, sum.ship_collisions),
            (0, 0),
            "{model}"
        );
        assert!(sum.min_clearance_m >= s.safety.min_clearance, "{model}");
    }
}

/// The chart fixture with a rock and a small square written in `{ lon, lat }`, or the
/// same two in metres.
fn with_obstacles(text: &str, rock: &str, square: &[String]) -> String {
    text.replace(
        "resolution = 2.0\n",
        &format!(
            "resolution = 2.0\nobstacles = [\n  {{ type = \"circle\", center = {rock}, radius = 12 }},\n  \
             {{ type = \"polygon\", points = [{}] }},\n]\n",
            square.join(", ")
        ),
    )
}

#[test]
fn obstacles_in_lon_lat_on_a_chart_are_the_same_land_as_in_metres_and_the_fleet_goes_round_them() {
    let text = String::from_utf8(fixture("chart/islands.toml")).unwrap();
    let chart = fixture("chart/islands.geojson");
    let bare = Scenario::parse(&text).unwrap();
    let g = bare.map.georef().unwrap();
    let corners = [
        (10.3215, 63.4353),
        (10.3221, 63.4353),
        (10.3221, 63.4357),
        (10.3215, 63.4357),
    ];
    let lonlat = with_obstacles(
        &text,
        "{ lon = 10.309, lat = 63.4355 }",
        &corners.map(|(lon, lat)| format!("{{ lon = {lon}, lat = {lat} }}")),
    );
    let m = |lon: f64, lat: f64| {
        let p = g.to_world(lon, lat).unwrap();
        format!("[{:?}, {:?}]", p.x, p.y)
    };
    let metres = with_obstacles(
        &text,
        &m(10.309, 63.4355),
        &corners.map(|(lon, lat)| m(lon, lat)),
    );
    let (s, s_m) = (
        Scenario::parse(&lonlat).unwrap(),
        Scenario::parse(&metres).unwrap(),
    );
    let map = s.build_map(Some(&chart)).unwrap();
    assert_eq!(map, s_m.build_map(Some(&chart)).unwrap());
    // Both lie in open water on the chart alone and are land with them, and the leader's
    // straight line crosses both.
    let plain = bare.build_map(Some(&chart)).unwrap();
    let rock = g.to_world(10.309, 63.4355).unwrap();
    let square = g.to_world(10.3218, 63.4355).unwrap();
    for p in [rock, square] {
        assert!(plain.is_water(p) && !map.is_water(p), "{p:?}");
    }
    let added = map.land().count() - plain.land().count();
    // The rock's 452 m² and the square's about 1,340 m², on 4 m² cells.
    assert!((400..=500).contains(&added), "{added} cells");

    let world = World::prepare(&s, map).unwrap();
    let passes = |c: Vec2, r: f64| {
        let path = &world.path.timed;
        (0..=1000)
            .map(|i| path.position(path.duration() * i as f64 / 1000.0))
            .map(|p| (p - c).norm())
            .fold(f64::INFINITY, f64::min)
            > r
    };
    assert!(passes(rock, 12.0 + s.safety.min_clearance), "the rock");
    assert!(passes(square, 15.0), "the square");
    let sum = simulate(&s, &world, |_, _| {});
    eprintln!(
        "reached {}, clearance {:.2} m, separation {:.2} m, {} on land, {} pair-steps",
        sum.reached_goal,
        sum.min_clearance_m,
        sum.min_separation_m,
        sum.obstacle_collisions,
        sum.ship_collisions
    );
    assert!(sum.reached_goal);
    assert_eq!((sum.obstacle_collisions, sum.ship_collisions), (0, 0));
    assert!(sum.min_clearance_m >= s.safety.min_clearance);
}
