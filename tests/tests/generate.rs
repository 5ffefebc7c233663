//! `coordinator generate` writes valid scenarios of any size, whose fleets shrink from S1
//! to S2 in the narrows and expand back, or go round islands drawn from a seed on the
//! leader's way; and the wavefront planner takes over where the potential field is
//! trapped (a bay), saying so.

use shared::geometry::map::Vec2;
use shared::run::scenario::Scenario;
use shoal_tests::*;

fn generate(dir: &std::path::Path, name: &str, args: &[&str]) -> std::path::PathBuf {
    let out = dir.join(name);
    let mut all = vec!["generate", "--out", out.to_str().unwrap()];
    all.extend(args);
    let o = coordinator(&all);
    assert!(
        o.status.success(),
        "generate {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

#[test]
fn generate_writes_valid_scenarios_for_every_shape_map_and_graph() {
    let dir = tempfile::tempdir().unwrap();
    let mut cases = Vec::new();
    for shape in ["v", "line", "wedge", "grid"] {
        for map in ["open", "channel", "harbour"] {
            cases.push((shape, map, "tree"));
        }
    }
    cases.push(("wedge", "harbour", "chain"));
    // (A drawn map's plan often falls back to the slower wavefront: one shape each.)
    cases.push(("grid", "islands", "tree"));
    cases.push(("line", "strait", "chain"));
    for (shape, map, graph) in cases {
        let f = generate(
            dir.path(),
            &format!("{shape}-{map}-{graph}.toml"),
            &[
                "--ships", "9", "--shape", shape, "--map", map, "--graph", graph,
            ],
        );
        let o = coordinator(&["check", f.to_str().unwrap()]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    // Two hundred ships, with one command.
    let f = generate(dir.path(), "v200.toml", &["--ships", "200"]);
    let o = coordinator(&["check", f.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("200"),
        "check names the fleet"
    );
}

#[test]
fn generate_refuses_what_cannot_be_a_fleet_and_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.toml");
    let out = out.to_str().unwrap();
    for (args, says) in [
        (vec!["--ships", "1"], "at least one follower"),
        (vec!["--ships", "5", "--degree", "0"], "--degree 0"),
        (vec!["--ships", "5", "--size", "300"], "WIDTHxHEIGHT"),
        (
            vec!["--ships", "101", "--shape", "line", "--size", "1200x450"],
            "taller",
        ),
    ] {
        let mut all = vec!["generate", "--out", out];
        all.extend(&args);
        let o = coordinator(&all);
        assert!(!o.status.success(), "{args:?} was accepted");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(says), "{args:?}: {err}");
    }
}

#[test]
fn a_generated_fleet_shrinks_to_s2_in_the_narrows_and_expands_back() {
    let dir = tempfile::tempdir().unwrap();
    let f = generate(
        dir.path(),
        "c11.toml",
        &["--ships", "11", "--map", "channel"],
    );
    let out = tempfile::tempdir().unwrap();
    let o = coordinator(&[
        "simulate",
        f.to_str().unwrap(),
        "--out",
        out.path().to_str().unwrap(),
        "--no-plots",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let sum = summary(out.path());
    assert_eq!(sum["settled"], true, "{sum}");
    assert_eq!(sum["obstacle_collisions"], 0);
    assert_eq!(sum["ship_collisions"], 0);
    assert!(
        sum["final_formation_error_m"].as_f64().unwrap() < 1.0,
        "back in S1"
    );
    // The outermost wing (followers 9 and 10, 50 m to the side in S1) closes in.
    let rows = telemetry_rows(out.path());
    let narrowest = (rows.iter())
        .filter(|(_, ship, _)| *ship == 9)
        .map(|(_, _, f)| f[8].parse::<f64>().unwrap().abs())
        .fold(f64::INFINITY, f64::min);
    assert!(narrowest < 25.0, "follower 9 kept |dy| >= {narrowest} m");
}

/// Metres of the straight line from the leader's start to its goal that are land.
fn land_on_the_straight_way(file: &std::path::Path) -> usize {
    let s = Scenario::parse(&std::fs::read_to_string(file).unwrap()).unwrap();
    let map = s.build_map(None).unwrap();
    let (a, b) = (s.leader.start, s.leader.goal);
    let metres = (b - a).norm().ceil() as usize;
    (0..=metres)
        .map(|i| a + (b - a) * (i as f64 / metres as f64))
        .filter(|&p: &Vec2| map.is_land(p) == Some(true))
        .count()
}

#[test]
fn a_fleet_of_twenty_goes_round_generated_islands_on_the_leaders_way_off_land() {
    let dir = tempfile::tempdir().unwrap();
    let size = ["--ships", "20", "--size", "1200x450"];
    let channel = generate(
        dir.path(),
        "channel.toml",
        &[&size[..], &["--map", "channel"]].concat(),
    );
    assert_eq!(
        land_on_the_straight_way(&channel),
        0,
        "a channel leaves the way open"
    );
    for seed in ["1", "2"] {
        let f = generate(
            dir.path(),
            &format!("islands-{seed}.toml"),
            &[&size[..], &["--map", "islands", "--seed", seed]].concat(),
        );
        // The leader cannot go straight: land lies on the line from its start to its goal.
        let land = land_on_the_straight_way(&f);
        assert!(
            land >= 10,
            "seed {seed}: {land} m of land on the straight way"
        );
        let out = tempfile::tempdir().unwrap();
        let o = coordinator(&[
            "simulate",
            f.to_str().unwrap(),
            "--out",
            out.path().to_str().unwrap(),
            "--no-plots",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let sum = summary(out.path());
        assert_eq!(sum["obstacle_collisions"], 0, "seed {seed}: {sum}");
        assert_eq!(sum["reached_goal"], true, "seed {seed}: {sum}");
    }
}

#[test]
fn the_same_seed_gives_the_same_file_and_another_seed_another() {
    let dir = tempfile::tempdir().unwrap();
    for map in ["islands", "strait", "harbour"] {
        let file = |name: &str, seed: &str| {
            let f = generate(
                dir.path(),
                &format!("{map}-{name}.toml"),
                &["--ships", "9", "--map", map, "--seed", seed],
            );
            std::fs::read(f).unwrap()
        };
        let (a, again, other) = (file("a", "5"), file("again", "5"), file("other", "6"));
        assert!(a == again, "{map}: seed 5 twice gave two files");
        assert!(a != other, "{map}: seeds 5 and 6 gave the same file");
    }
}

#[test]
fn the_wavefront_takes_over_where_the_potential_field_is_trapped_in_a_bay() {
    let out = tempfile::tempdir().unwrap();
    let o = coordinator(&[
        "simulate",
        fixture("bay.toml").to_str().unwrap(),
        "--out",
        out.path().to_str().unwrap(),
        "--no-plots",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("planned with the wavefront"),
        "said in the log: {err}"
    );
    let sum = summary(out.path());
    assert_eq!(sum["planner"]["method"], "fm");
    let why = sum["planner"]["fallback_from_pfm"].as_str().unwrap();
    assert!(why.contains("trapped"), "{why}");
    assert_eq!(sum["reached_goal"], true);
    let leader = (sum["ships"].as_array().unwrap().iter())
        .find(|s| s["ship"] == 5)
        .unwrap();
    assert_eq!(leader["obstacle_collisions"], 0);
    // The passages beside the bay are 45 m wide: the leader keeps to their middle.
    assert!(
        leader["min_clearance_m"].as_f64().unwrap() > 15.0,
        "{leader}"
    );
    // A thesis scenario keeps the potential field.
    let thesis = simulate(&config("thesis-4-case1.toml"));
    let sum = summary(thesis.path());
    assert_eq!(sum["planner"]["method"], "pfm");
    assert!(sum["planner"]["fallback_from_pfm"].is_null());
}

#[test]
fn fifty_followers_in_fifty_one_processes_equal_simulate_in_lockstep() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let f = generate(
        dir.path(),
        "v51.toml",
        &["--ships", "51", "--map", "open", "--size", "1300x700"],
    );
    // The first 20 simulated seconds: enough to prove the fleet steps together.
    let text = std::fs::read_to_string(&f).unwrap();
    let short: String = (text.lines())
        .map(|l| {
            if l.starts_with("max_steps") {
                "max_steps = 400".to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&f, short).unwrap();
    let sim = simulate(&f);
    let out = tempfile::tempdir().unwrap();
    let run = spawn_run(
        &f,
        out.path(),
        free_port(),
        &["--run", "fifty", "--no-plots", "--ready-timeout", "300"],
    );
    let o = wait_with_deadline(run, "the 51-process run", 600);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_telemetry(sim.path(), out.path());
    let sum = summary(out.path());
    assert_eq!(sum["dead_ships"], serde_json::json!([]));
    assert_eq!(sum["agents"].as_array().unwrap().len(), 51);
    sensing_traffic("51 ships in the open", &sum);
}

/// Messages per ship-step, printed: the in-neighbour states the law uses against the
/// sea-area pictures the followers sense through. A follower hears one to four pictures a
/// step, whatever the fleet's size.
fn sensing_traffic(name: &str, sum: &serde_json::Value) -> f64 {
    let agents = sum["agents"].as_array().unwrap();
    let ship_steps = (agents.len() as f64) * sum["steps"].as_f64().unwrap();
    let total = |k: &str| agents.iter().map(|a| a[k].as_f64().unwrap()).sum::<f64>() / ship_steps;
    let (states, pictures, inside) = (
        total("received"),
        total("sea_pictures"),
        total("sea_states"),
    );
    eprintln!(
        "sensing traffic, {name}: per ship-step {states:.2} in-neighbour states, \
         {pictures:.2} sea-area pictures holding {inside:.1} states"
    );
    assert!(
        pictures > 0.5 && pictures <= 4.0,
        "{pictures} pictures per ship-step"
    );
    pictures
}

/// Twenty followers among generated islands, where the filter acts (the fleet passes an
/// island and followers fall in behind the leader), one process each in lockstep: the
/// simulator's telemetry and events exactly, every follower sensing through the
/// coordinator's pictures.
#[test]
fn twenty_followers_among_islands_with_the_filter_acting_equal_simulate_in_lockstep() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let f = generate(
        dir.path(),
        "i21.toml",
        &["--ships", "21", "--map", "islands", "--seed", "2"],
    );
    let sim = simulate(&f);
    let events = |d: &std::path::Path| std::fs::read_to_string(d.join("events.jsonl")).unwrap();
    assert!(
        events(sim.path()).contains("safety_engaged"),
        "the filter acts"
    );
    let out = tempfile::tempdir().unwrap();
    let run = spawn_run(
        &f,
        out.path(),
        free_port(),
        &["--no-plots", "--ready-timeout", "120"],
    );
    let o = wait_with_deadline(run, "the 21-process run", 600);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_telemetry(sim.path(), out.path());
    assert_eq!(events(sim.path()), events(out.path()));
    sensing_traffic("21 ships among islands", &summary(out.path()));
}
