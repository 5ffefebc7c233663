//! Scenario parsing and validation: defaults, and errors that name the key and line.

use super::*;
use crate::control::faults::{FaultPlan, Scope};
use crate::control::formation::AdaptParams;
use crate::geometry::map::Obstacle;

/// Two ships past a rock and a buoy: the fixture the CLI's tests use too.
const SMALL: &str = include_str!("../../../../tests/fixtures/two-ships.toml");

#[test]
fn small_scenario_parses_with_thesis_defaults() {
    let s = Scenario::parse(SMALL).unwrap();
    assert_eq!(s.name, "small");
    assert_eq!(s.ships(), 2);
    assert_eq!(s.leader_id(), 2);
    assert_eq!(s.formation.adapt, AdaptParams::default());
    assert_eq!(s.potential, PotentialParams::default());
    assert_eq!(s.formation.gamma, 1.0);
    assert_eq!(s.formation.max_speed, 8.0);
    assert_eq!(s.safety.min_separation, 2.0);
    assert_eq!(s.comms.max_age, 0.5);
    assert_eq!(s.comms.hold_time, 10.0);
    assert_eq!(s.comms.faults, FaultPlan::none(3));
    let p = s.follower_params(1);
    assert_eq!(p.normal, Vec2::new(-10.0, 0.0));
    assert_eq!(p.safe, Vec2::new(-5.0, 0.0));
    let map = s.build_map(None).unwrap();
    assert_eq!((map.rows(), map.cols()), (100, 200));
    s.check_map(&map).unwrap();
}

#[test]
fn unknown_key_is_named_with_its_line() {
    let text = SMALL.replace("speed = 2.0", "speed = 2.0\nsped = 3.0");
    let err = Scenario::parse(&text).unwrap_err().to_string();
    assert!(err.contains("sped") && err.contains("line 19"), "{err}");
}

#[test]
fn wrong_deviation_count_is_an_error() {
    let text = SMALL.replace("S2 = [-5, 0]", "S2 = [-5, 0, 1]");
    let err = Scenario::parse(&text).unwrap_err().to_string();
    assert!(
        err.contains("follower[1].S2 (line 28)") && err.contains("3 numbers"),
        "{err}"
    );
    let text = SMALL.replace("S2 = [-5, 0]\n", "");
    let err = Scenario::parse(&text).unwrap_err().to_string();
    assert!(
        err.contains("formation.safe") && err.contains("S2"),
        "{err}"
    );
    let text = SMALL.replace(
        "adjacency = [[0, 1], [0, 0]]",
        "adjacency = [[0, 0, 1], [0, 0, 1], [0, 0, 0]]",
    );
    let err = Scenario::parse(&text).unwrap_err().to_string();
    assert!(
        err.contains("2 followers") && err.contains("1 [[follower]]"),
        "{err}"
    );
}

#[test]
fn follower_with_a_different_set_of_shapes_is_named() {
    let text = format!("{SMALL}\n[[follower]]\nstart = [10, 60]\nS1 = [-10, 10]\nS3 = [0, 0]\n")
        .replace(
            "adjacency = [[0, 1], [0, 0]]",
            "adjacency = [[0, 0, 1], [0, 0, 1], [0, 0, 0]]",
        );
    let err = Scenario::parse(&text).unwrap_err().to_string();
    assert!(
        err.starts_with("follower[2]") && err.contains("S3"),
        "{err}"
    );
}

#[test]
fn start_on_land_is_named() {
    let text = SMALL.replace("start = [10, 50]", "start = [100, 10]");
    let s = Scenario::parse(&text).unwrap();
    let err = s
        .check_map(&s.build_map(None).unwrap())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("follower[1].start") && err.contains("on land") && err.contains("line 26"),
        "{err}"
    );
}

#[test]
fn graph_errors_carry_the_adjacency_line() {
    let text = SMALL.replace(
        "adjacency = [[0, 1], [0, 0]]",
        "adjacency = [[0, 0], [1, 0]]",
    );
    let err = Scenario::parse(&text).unwrap_err().to_string();
    assert!(
        err.contains("formation.adjacency (line 21)") && err.contains("leader"),
        "{err}"
    );
}

#[test]
fn unknown_obstacle_type_and_field_are_errors() {
    let text = SMALL.replace("type = \"circle\"", "type = \"blob\"");
    assert!(Scenario::parse(&text)
        .unwrap_err()
        .to_string()
        .contains("blob"));
    let text = SMALL.replace("radius = 5", "radius = 5, colour = 1");
    assert!(Scenario::parse(&text)
        .unwrap_err()
        .to_string()
        .contains("colour"));
}

#[test]
fn comms_section_builds_the_fault_plan() {
    let text = format!(
        "{SMALL}\n[comms]\nmax_age = 0.4\ndrop = 0.1\nburst = {{ p_enter = 0.01, p_leave = 0.3 }}\nrange = 150\nlinks = [{{ from = 2, to = 1, drop = 0.3 }}]\noutages = [{{ ship = 1, from = 4.0, to = 9.0 }}, {{ link = [2, 1], from = 1.0, to = 2.0 }}, {{ from = 20.0, to = 21.0 }}]\n"
    );
    let s = Scenario::parse(&text).unwrap();
    let f = &s.comms.faults;
    assert_eq!(f.seed, 3);
    assert_eq!(f.default.drop, 0.1);
    assert_eq!(f.default.burst.unwrap().loss_bad, 1.0);
    assert_eq!(f.link(2, 1).drop, 0.3);
    assert_eq!(f.range, Some(150.0));
    assert_eq!(f.outages[0].scope, Scope::Ship(1));
    assert_eq!(f.outages[1].scope, Scope::Link { from: 2, to: 1 });
    assert_eq!(f.outages[2].scope, Scope::Fleet);
    for (bad, needle) in [
        ("drop = 1.5", "comms.drop"),
        ("links = [{ from = 1, to = 2 }]", "not a link"),
        ("links = [{ from = 9, to = 1 }]", "ship 9 does not exist"),
        ("outages = [{ from = 5.0, to = 1.0 }]", "from < to"),
        ("burst = { p_enter = 2.0, p_leave = 0.1 }", "p_enter"),
        ("dorp = 0.1", "dorp"),
    ] {
        let text = format!("{SMALL}\n[comms]\n{bad}\n");
        let err = Scenario::parse(&text).unwrap_err().to_string();
        assert!(err.contains(needle), "{bad}: {err}");
    }
}

#[test]
fn map_needs_exactly_one_source() {
    let text = SMALL.replace("size = [200, 100]", "size = [200, 100]\nimage = \"x.png\"");
    assert!(Scenario::parse(&text)
        .unwrap_err()
        .to_string()
        .contains("not both"));
}

#[test]
fn missing_required_key_of_a_section_is_named_with_the_section_line() {
    let text = SMALL.replace("speed = 2.0\n", "");
    let err = Scenario::parse(&text).unwrap_err().to_string();
    assert!(
        err.contains("leader.speed (line 15)") && err.contains("missing"),
        "{err}"
    );
    let text = SMALL.replace("normal = \"S1\"\n", "");
    let err = Scenario::parse(&text).unwrap_err().to_string();
    assert!(
        err.contains("formation.normal") && err.contains("missing"),
        "{err}"
    );
    let text = SMALL.replace(
        "[[follower]]",
        "[comms]\nburst = { p_leave = 0.1 }\n\n[[follower]]",
    );
    let err = Scenario::parse(&text).unwrap_err().to_string();
    assert!(
        err.contains("comms.burst.p_enter") && err.contains("missing"),
        "{err}"
    );
}

#[test]
fn defaults_are_those_of_each_sections_default() {
    let s = Scenario::parse(SMALL).unwrap();
    assert_eq!(
        s.comms,
        CommsSpec {
            faults: FaultPlan::none(3),
            ..CommsSpec::default()
        }
    );
    // The plan keeps the followers' filter distance (3 m and half a 1 m cell's diagonal).
    assert_eq!(
        s.planner,
        PlannerParams {
            clearance: 3.0 + std::f64::consts::FRAC_1_SQRT_2 * s.map.resolution(),
            ..PlannerParams::default()
        }
    );
    assert_eq!(s.leader.goal_tolerance, 2.0);
    assert_eq!(s.formation.settle_tolerance, 0.1);
}

#[test]
fn an_influence_wider_than_the_fields_can_hold_is_refused_with_its_size() {
    let text = SMALL.replace("[leader]", "[potential]\nscale = 20000.0\n\n[leader]");
    let err = map_check(&text).unwrap_err();
    assert!(
        err.contains("potential.scale") && err.contains("20000 cells"),
        "{err}"
    );
    // The thesis scale is far inside the bound.
    map_check(SMALL).unwrap();
}

/// The scenario's check against its own map.
fn map_check(text: &str) -> std::result::Result<(), String> {
    let s = Scenario::parse(text).unwrap();
    s.check_map(&s.build_map(None).unwrap())
        .map_err(|e| e.to_string())
}

#[test]
fn a_hull_whose_backstop_cannot_read_the_field_far_enough_is_refused() {
    let otter = format!("{SMALL}\n[dynamics]\nmodel = \"otter\"\n");
    let text = otter.replace("[leader]", "[potential]\nscale = 1.0\n\n[leader]");
    let err = map_check(&text).unwrap_err();
    assert!(
        err.contains("potential.scale") && err.contains("backstop"),
        "{err}"
    );
    // Without the filter, or with the thesis's scale, it runs.
    map_check(&format!("{text}\n[safety]\nenabled = false\n")).unwrap();
    map_check(&otter).unwrap();
}

#[test]
fn dynamics_default_to_the_point_model_and_take_each_models_keys() {
    let s = Scenario::parse(SMALL).unwrap();
    assert!(s.dynamics.model.is_point() && !s.kinetic());
    assert_eq!(
        s.environment,
        crate::control::dynamics::Environment::default()
    );
    let otter = format!(
        "{SMALL}\n[dynamics]\nmodel = \"otter\"\nturn_rate = 0.25\n\
         [environment]\ncurrent = [0.0, 0.3]\n"
    );
    let s = Scenario::parse(&otter).unwrap();
    assert!(s.kinetic() && s.dynamics.gains.max_yaw_rate == 0.25);
    assert_eq!(s.environment.current, Vec2::new(0.0, 0.3));
    // The Otter's top speed plus the current, with room for a gust or a turn.
    assert!(s.fastest_ship() > 3.0864 + 0.3);
    let uni = format!(
        "{SMALL}\n[dynamics]\nmodel = \"unicycle\"\nmax_speed = 2.0\nmax_accel = 0.5\n\
         max_yaw_rate = 0.4\n"
    );
    let s = Scenario::parse(&uni).unwrap();
    assert_eq!(s.dynamics.model.max_speed(), Some(2.0));
    let hull = format!(
        "{SMALL}\n[dynamics]\nmodel = \"fossen3dof\"\n\
         inertia = [[85.5, 0, 0], [0, 162.5, 12.25], [0, 12.25, 42.65]]\n\
         damping = [[77.55, 0, 0], [0, 162.5, 0], [0, 0, 42.65]]\n\
         propeller_arm = 0.395\nk_forward = 0.01108\nk_astern = 0.006445\n\
         n_max = 103.9\nn_min = -101.7\npropeller_time_constant = 0.1\n"
    );
    let s = Scenario::parse(&hull).unwrap();
    let top = s.dynamics.model.max_speed().unwrap();
    assert!((top - 3.086).abs() < 0.01, "{top}");
}

#[test]
fn dynamics_errors_name_the_key() {
    let err = |extra: &str| {
        Scenario::parse(&format!("{SMALL}\n{extra}"))
            .unwrap_err()
            .to_string()
    };
    let e = err("[dynamics]\nmodel = \"boat\"\n");
    assert!(
        e.contains("dynamics.model") && e.contains("\"otter\""),
        "{e}"
    );
    let e = err("[dynamics]\nmodel = \"otter\"\nmax_accel = 1.0\n");
    assert!(
        e.contains("dynamics.max_accel") && e.contains("does not apply"),
        "{e}"
    );
    let e = err("[dynamics]\nmodel = \"unicycle\"\nmax_speed = 2.0\nmax_accel = 0.5\n");
    assert!(e.contains("dynamics.max_yaw_rate"), "{e}");
    let e = err(
        "[dynamics]\nmodel = \"unicycle\"\nmax_speed = -2.0\nmax_accel = 0.5\nmax_yaw_rate = 1\n",
    );
    assert!(e.contains("dynamics.max_speed"), "{e}");
    let e = err(
        "[dynamics]\nmodel = \"fossen3dof\"\ninertia = [[1, 2, 0], [0, 1, 0], [0, 0, 1]]\n\
         damping = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n",
    );
    assert!(
        e.contains("dynamics.inertia") && e.contains("symmetric"),
        "{e}"
    );
    let e = err("[environment]\ncurrent = [0.0, 0.3]\n");
    assert!(
        e.contains("environment") && e.contains("point model"),
        "{e}"
    );
    let e = err(
        "[dynamics]\nmodel = \"unicycle\"\nmax_speed = 2.0\nmax_accel = 0.5\nmax_yaw_rate = 1\n\
         [environment]\nwind = [5.0, 0.0]\nwind_frontal_area = 1\nwind_lateral_area = 2\n",
    );
    assert!(
        e.contains("environment.wind") && e.contains("unicycle"),
        "{e}"
    );
    let e = err("[dynamics]\nmodel = \"otter\"\n[environment]\nwind = [5.0, 0.0]\n");
    assert!(e.contains("environment.wind_frontal_area"), "{e}");
    let e = err("[dynamics]\nmodel = \"otter\"\n[environment]\nwind_drag = 1.0\n");
    assert!(
        e.contains("environment.wind_drag") && e.contains("needs"),
        "{e}"
    );
    let e = err(
        "[dynamics]\nmodel = \"unicycle\"\nmax_speed = 2.0\nmax_accel = 0.5\nmax_yaw_rate = 1\n\
         turn_rate = 0.2\n",
    );
    assert!(
        e.contains("dynamics.turn_rate") && e.contains("unicycle"),
        "{e}"
    );
    let e = err("[dynamics]\nmodel = \"fossen3dof\"\n\
         inertia = [[1e-110, 0, 0], [0, 1e-110, 0], [0, 0, 1e-110]]\n\
         damping = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n");
    assert!(e.contains("dynamics.inertia"), "{e}");
    let e = err("[dynamics]\nmodel = \"otter\"\nmass = 3\n");
    assert!(e.contains("mass"), "{e}");
}

#[test]
fn the_formation_frame_is_world_by_default_and_must_be_world_or_path() {
    use crate::control::formation::Frame;
    assert_eq!(
        Scenario::parse(SMALL).unwrap().formation.frame,
        Frame::World
    );
    let path = SMALL.replace("safe = \"S2\"", "safe = \"S2\"\nframe = \"path\"");
    assert_eq!(Scenario::parse(&path).unwrap().formation.frame, Frame::Path);
    let bad = SMALL.replace("safe = \"S2\"", "safe = \"S2\"\nframe = \"body\"");
    let e = Scenario::parse(&bad).unwrap_err().to_string();
    assert!(
        e.contains("formation.frame") && e.contains("\"path\""),
        "{e}"
    );
}

#[test]
fn a_current_file_is_kept_for_the_caller_and_excludes_a_uniform_current() {
    let otter = format!("{SMALL}\n[dynamics]\nmodel = \"otter\"\n");
    let grid = format!("{otter}[environment]\ncurrent_file = \"c.csv\"\n");
    let mut s = Scenario::parse(&grid).unwrap();
    assert_eq!(s.current_file.as_deref(), Some("c.csv"));
    assert!(s.environment.grid.is_none());
    let e = s
        .set_current_csv("x,y,vx,vy\n0,0,0,0\n")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("environment.current_file") && e.contains("two distinct"),
        "{e}"
    );
    s.set_current_csv("x,y,vx,vy\n0,0,0,0\n10,0,0,0\n0,10,0.5,0\n10,10,0.5,0\n")
        .unwrap();
    assert_eq!(
        s.environment.current_at(Vec2::new(5.0, 5.0)),
        Vec2::new(0.25, 0.0)
    );
    let both = format!("{otter}[environment]\ncurrent_file = \"c.csv\"\ncurrent = [0, 1]\n");
    let e = Scenario::parse(&both).unwrap_err().to_string();
    assert!(e.contains("not both"), "{e}");
    let point = format!("{SMALL}\n[environment]\ncurrent_file = \"c.csv\"\n");
    assert!(Scenario::parse(&point)
        .unwrap_err()
        .to_string()
        .contains("point model"));
}

/// The synthetic chart fixture: positions in lon/lat, deviations in metres.
const CHART: &str = include_str!("../../../../tests/fixtures/chart/islands.toml");
const CHART_JSON: &[u8] = include_bytes!("../../../../tests/fixtures/chart/islands.geojson");

#[test]
fn a_chart_map_takes_positions_in_lon_lat_and_builds_from_the_chart() {
    let s = Scenario::parse(CHART).unwrap();
    let MapSpec::Chart { path, bbox, .. } = &s.map else {
        panic!("{:?}", s.map)
    };
    assert_eq!(path, "islands.geojson");
    assert_eq!(bbox.west, 10.30);
    let g = s.map.georef().unwrap();
    let start = g.to_world(10.303, 63.4355).unwrap();
    assert_eq!(s.leader.start, start);
    // A follower's start is projected, its deviations stay metres.
    assert_eq!(s.follower_params(1).normal, Vec2::new(-30.0, 30.0));
    let f1 = g.to_lonlat(s.followers[0].start).unwrap();
    assert!(
        (f1.0 - 10.3024).abs() < 1e-9 && (f1.1 - 63.4358).abs() < 1e-9,
        "{f1:?}"
    );
    let map = s.build_map(Some(CHART_JSON)).unwrap();
    assert_eq!((map.cols(), map.rows()), (749, 558));
    s.check_map(&map).unwrap();
    let err = s.build_map(None).unwrap_err().to_string();
    assert!(
        err.contains("map.chart") && err.contains("not provided"),
        "{err}"
    );
}

#[test]
fn chart_keys_and_lon_lat_positions_are_checked_with_their_line() {
    let err = |from: &str, to: &str| {
        assert!(CHART.contains(from), "{from}");
        Scenario::parse(&CHART.replace(from, to))
            .unwrap_err()
            .to_string()
    };
    let e = err("bbox = [10.30, 63.430, 10.33, 63.440]", "");
    assert!(e.contains("map.bbox") && e.contains("needs `bbox"), "{e}");
    let e = err(
        "bbox = [10.30, 63.430, 10.33, 63.440]",
        "bbox = [179.9, 63.43, -179.9, 63.44]",
    );
    assert!(e.contains("antimeridian") && e.contains("line 10"), "{e}");
    let e = err("resolution = 2.0", "resolution = 2.0\nsize = [100, 100]");
    assert!(e.contains("`chart` (with `bbox`) or `size`"), "{e}");
    let e = err("resolution = 2.0", "resolution = 0.01");
    assert!(e.contains("too large"), "{e}");
    let e = err("goal = { lon = 10.327,", "goal = { lon = 10.337,");
    assert!(
        e.contains("leader.goal") && e.contains("outside the map's bbox") && e.contains("line 17"),
        "{e}"
    );
    let e = err("goal = { lon = 10.327,", "goal = { lon = 10.327, alt = 3,");
    assert!(e.contains("alt") && e.contains("lon"), "{e}");
    let e = err(
        "goal = { lon = 10.327, lat = 63.4355 }",
        "goal = { lon = 10.327 }",
    );
    assert!(e.contains("lat"), "{e}");
    let e = err("S1 = [-60, 0]", "S1 = { lon = 10.3, lat = 63.435 }");
    assert!(
        e.contains("follower[3].S1") && e.contains("deviation is metres"),
        "{e}"
    );
    // Without a chart, lon/lat has nothing to be projected with.
    let e = Scenario::parse(&SMALL.replacen("start = [", "start = { lon = 1, lat = 2 }\n#[", 1))
        .unwrap_err()
        .to_string();
    assert!(e.contains("needs a map from a chart"), "{e}");
}

#[test]
fn obstacles_take_lon_lat_on_a_chart_only_and_rects_take_metres_only() {
    let on_chart = |obstacles: &str| {
        Scenario::parse(&CHART.replace(
            "resolution = 2.0\n",
            &format!("resolution = 2.0\nobstacles = [{obstacles}]\n"),
        ))
    };
    let s = on_chart(
        "{ type = \"circle\", center = { lon = 10.309, lat = 63.4355 }, radius = 12 }, \
         { type = \"rect\", min = [100, 100], max = [120, 110] }",
    )
    .unwrap();
    let MapSpec::Chart { obstacles, .. } = &s.map else {
        panic!("{:?}", s.map)
    };
    let centre = s.map.georef().unwrap().to_world(10.309, 63.4355).unwrap();
    assert_eq!(
        obstacles[0],
        Obstacle::Circle {
            center: centre,
            radius: 12.0
        }
    );
    let e = on_chart("{ type = \"rect\", min = { lon = 10.31, lat = 63.435 }, max = [9, 9] }")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("map.obstacles[0]")
            && e.contains("axis-aligned in metres")
            && e.contains("line 10"),
        "{e}"
    );
    let e = on_chart("{ type = \"circle\", center = [1, 2], radius = 1 }, { type = \"polygon\", points = [[1, 2, 3]] }")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("map.obstacles[1]") && e.contains("3 numbers"),
        "{e}"
    );
    let e = on_chart("{ type = \"circle\", center = { lon = 10.4, lat = 63.435 }, radius = 1 }")
        .unwrap_err()
        .to_string();
    assert!(e.contains("map.obstacles[0]") && e.contains("bbox"), "{e}");
    // On a map in metres, lon/lat has nothing to be projected with.
    let small = SMALL.replacen("center = [150, 80]", "center = { lon = 1, lat = 2 }", 1);
    let e = Scenario::parse(&small).unwrap_err().to_string();
    assert!(
        e.contains("map.obstacles[1]") && e.contains("needs a map from a chart"),
        "{e}"
    );
}
