//! The safety filter on maps nobody tuned for: seeded random islands, rocks, moles, bays
//! and turns, each with the thesis's case-1 fleet and a 20-ship fleet, point model. Every
//! run where the leader has a path (a plan that keeps `min_clearance` from land) must keep
//! every ship off land and `min_clearance` clear of it, keep every pair of ships
//! `min_separation` apart, and bring the leader to its goal; the tally is printed, and a
//! single unsafe run fails.

use shared::geometry::map::Vec2;
use shared::run::metrics::Summary;
use shared::run::scenario::Scenario;
use shared::run::sim::simulate;
use shared::run::world::World;

/// xorshift64*: the maps are the same on every machine.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

const W: f64 = 1200.0;
const H: f64 = 450.0;
const START: [f64; 2] = [150.0, 225.0];
const GOAL: [f64; 2] = [1100.0, 225.0];

/// The kinds of map, one per seed in turn.
const KINDS: [&str; 4] = ["islands", "rocks and moles", "bays", "turns"];

fn circle(x: f64, y: f64, r: f64) -> String {
    format!("  {{ type = \"circle\", center = [{x:.1}, {y:.1}], radius = {r:.1} }},\n")
}

fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> String {
    format!("  {{ type = \"rect\", min = [{x0:.1}, {y0:.1}], max = [{x1:.1}, {y1:.1}] }},\n")
}

/// A star-shaped polygon of `n` corners around (x, y), radii between `r/2` and `r`.
fn blob(rng: &mut Rng, x: f64, y: f64, r: f64) -> String {
    let n = 5 + (rng.next() * 5.0) as usize;
    let pts: Vec<String> = (0..n)
        .map(|i| {
            let a = i as f64 / n as f64 * std::f64::consts::TAU;
            let rr = rng.range(r * 0.5, r);
            format!("[{:.1}, {:.1}]", x + rr * a.cos(), y + rr * a.sin())
        })
        .collect();
    format!(
        "  {{ type = \"polygon\", points = [{}] }},\n",
        pts.join(", ")
    )
}

/// The obstacles of map `seed`: land on the leader's way, so that it goes round.
fn obstacles(seed: u64) -> String {
    let mut rng = Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1);
    let mut o = String::new();
    match KINDS[seed as usize % KINDS.len()] {
        "islands" => {
            for _ in 0..2 + (rng.next() * 4.0) as usize {
                let (x, y) = (rng.range(350.0, 950.0), rng.range(145.0, 305.0));
                if rng.next() < 0.5 {
                    o += &circle(x, y, rng.range(15.0, 55.0));
                } else {
                    let r = rng.range(25.0, 70.0);
                    o += &blob(&mut rng, x, y, r);
                }
            }
        }
        "rocks and moles" => {
            // Shores top and bottom, moles out from them, rocks between.
            o += &rect(0.0, 0.0, W, 30.0);
            o += &rect(0.0, H - 30.0, W, H);
            for _ in 0..2 + (rng.next() * 3.0) as usize {
                let x = rng.range(350.0, 950.0);
                let w = rng.range(8.0, 25.0);
                let len = rng.range(80.0, 170.0);
                if rng.next() < 0.5 {
                    o += &rect(x, 0.0, x + w, 30.0 + len);
                } else {
                    o += &rect(x, H - 30.0 - len, x + w, H);
                }
            }
            for _ in 0..4 + (rng.next() * 6.0) as usize {
                let (x, y) = (rng.range(300.0, 1000.0), rng.range(60.0, 390.0));
                o += &circle(x, y, rng.range(2.0, 8.0));
            }
        }
        "bays" => {
            // A coast along the top with bays cut into it (the land between them as
            // blocks), and an island or two off it.
            let coast = rng.range(300.0, 360.0);
            let mut x = 0.0;
            while x < W {
                let land = rng.range(60.0, 200.0);
                o += &rect(x, coast, (x + land).min(W), H);
                x += land + rng.range(40.0, 120.0);
            }
            for _ in 0..1 + (rng.next() * 2.0) as usize {
                let (x, y) = (rng.range(400.0, 900.0), rng.range(120.0, 220.0));
                let r = rng.range(20.0, 45.0);
                o += &blob(&mut rng, x, y, r);
            }
        }
        _ => {
            // Turns: staggered capes from either shore make the leader zig-zag.
            let n = 2 + (rng.next() * 2.0) as usize;
            for i in 0..n {
                let x = 350.0 + i as f64 * 600.0 / n as f64 + rng.range(-40.0, 40.0);
                let reach = rng.range(190.0, 250.0);
                let w = rng.range(20.0, 60.0);
                if i % 2 == 0 {
                    o += &rect(x, 0.0, x + w, reach);
                } else {
                    o += &rect(x, H - reach, x + w, H);
                }
            }
        }
    }
    o
}

/// Case 1's fleet (thesis-4-case1.toml's formation) or a 20-ship V in two wings.
fn fleet(twenty: bool) -> String {
    if !twenty {
        return "[formation]\n\
            adjacency = [[0,0,0,0,1],[1,0,0,0,1],[0,0,0,1,1],[0,0,0,0,1],[0,0,0,0,0]]\n\
            normal = \"S1\"\nsafe = \"S2\"\ngamma = 1.0\nmax_speed = 8.0\nadaptive = true\n"
            .to_string()
            + &[
                ([-50.0, 100.0], [-50.0, 0.0]),
                ([-25.0, 50.0], [-25.0, 0.0]),
                ([-25.0, -50.0], [-12.5, 0.0]),
                ([-50.0, -100.0], [-37.5, 0.0]),
            ]
            .iter()
            .map(|(s1, s2)| follower(*s1, *s2))
            .collect::<String>();
    }
    // Ship i (1-based) in wing i % 2, rank (i + 1) / 2; it hears the ship ahead of it in
    // its wing (the leader for the first rank) and the leader.
    let n: usize = 19;
    let mut rows = Vec::new();
    let mut ships = String::new();
    for i in 1..=n {
        let rank = i.div_ceil(2);
        let side = if i % 2 == 1 { 1.0 } else { -1.0 };
        let s1 = [-12.0 * rank as f64, side * 10.0 * rank as f64];
        let s2 = [-12.0 * rank as f64 - 6.0 * (i % 2) as f64, side * 2.0];
        ships += &follower(s1, s2);
        let mut row = vec![0; n + 1];
        row[n] = 1;
        if rank > 1 {
            row[i - 3] = 1;
        }
        rows.push(row);
    }
    rows.push(vec![0; n + 1]);
    let adj: Vec<String> = rows
        .iter()
        .map(|r| {
            format!(
                "[{}]",
                r.iter()
                    .map(|v| v.to_string())
                    .collect::<Vec<_>>()
                    .join(",")
            )
        })
        .collect();
    format!(
        "[formation]\nadjacency = [{}]\nnormal = \"S1\"\nsafe = \"S2\"\ngamma = 1.0\n\
         max_speed = 8.0\nadaptive = true\n{ships}",
        adj.join(",")
    )
}

fn follower(s1: [f64; 2], s2: [f64; 2]) -> String {
    format!(
        "[[follower]]\nstart = [{:.1}, {:.1}]\nS1 = [{:.1}, {:.1}]\nS2 = [{:.1}, {:.1}]\n",
        START[0] + s1[0],
        START[1] + s1[1],
        s1[0],
        s1[1],
        s2[0],
        s2[1]
    )
}

fn scenario(seed: u64, twenty: bool) -> String {
    format!(
        "name = \"random-{seed}\"\ndt = 0.05\nmax_steps = 12000\nseed = {seed}\n\
         [map]\nsize = [{W}, {H}]\nresolution = 1.0\nobstacles = [\n{}]\n\
         [leader]\nstart = [{}, {}]\ngoal = [{}, {}]\nspeed = 2.5\ngoal_tolerance = 1.0\n{}",
        obstacles(seed),
        START[0],
        START[1],
        GOAL[0],
        GOAL[1],
        fleet(twenty)
    )
}

/// What one run came to, or why it does not count (no safe plan, a start on land).
enum Run {
    NoPath(String),
    Done {
        safe: bool,
        line: String,
        /// Some follower lost its path to the leader (it held, and perhaps stopped).
        held: bool,
        /// Off land and `min_clearance` clear of it, and the leader arrived.
        off_land: bool,
        /// Pair-steps under `min_separation`.
        pairs: u64,
        /// Every follower whose S1 place is open water at the end is back in it.
        back: bool,
    },
}

fn run(seed: u64, twenty: bool) -> Run {
    run_text(seed, twenty, scenario(seed, twenty))
}

fn run_text(seed: u64, twenty: bool, text: String) -> Run {
    let s = Scenario::parse(&text).unwrap_or_else(|e| panic!("seed {seed}: {e}\n{text}"));
    let map = s.build_map(None).unwrap();
    let world = match World::prepare(&s, map) {
        Ok(w) => w,
        Err(e) => return Run::NoPath(e.to_string()),
    };
    // "The leader has a path": a plan keeping min_clearance (and a cell) from land.
    let timed = &world.path.timed;
    let plan_clear = (0..=(timed.duration() / s.dt) as u64)
        .map(|k| world.fields.clearance(timed.position(k as f64 * s.dt)))
        .fold(f64::INFINITY, f64::min);
    if plan_clear < s.safety.min_clearance + world.map.resolution() {
        return Run::NoPath(format!("the plan passes {plan_clear:.1} m from land"));
    }
    let mut min_gap = f64::INFINITY;
    let mut last = Vec::new();
    let mut held = false;
    let sum = simulate(&s, &world, |states, events| {
        held |= events.iter().any(|e| {
            matches!(
                e.event,
                shared::control::ship::ShipEvent::LeaderPathLost
                    | shared::control::ship::ShipEvent::SafeStop
            )
        });
        for a in states {
            min_gap = min_gap.min(world.fields.clearance(a.pos));
        }
        last = states.to_vec();
    });
    let leader = *last.last().unwrap();
    let formation_error = last[..last.len() - 1]
        .iter()
        .map(|st| (st.pos - leader.pos - s.follower_params(st.ship).normal).norm())
        .fold(0.0, f64::max);
    // Back in S1 where S1 is open water: a follower whose normal place at the end lies
    // beyond the potential's influence (no repulsive force, so the thesis's adaptation
    // asks for S1 there) is within 1 m of it. Places nearer land may keep an adapted shape.
    let open = world.fields.params.influence_distance();
    let (mut in_open, mut back) = (0, 0);
    for st in &last[..last.len() - 1] {
        let place = leader.pos + s.follower_params(st.ship).normal;
        if world.fields.clearance(place) >= open {
            in_open += 1;
            back += ((st.pos - place).norm() <= 1.0) as usize;
        }
    }
    let safe = sum.obstacle_collisions == 0
        && sum.ship_collisions == 0
        && sum.min_separation_m >= s.safety.min_separation
        && sum.reached_goal
        && min_gap >= s.safety.min_clearance - 1e-9
        && back == in_open;
    let off_land = sum.obstacle_collisions == 0
        && sum.reached_goal
        && min_gap >= s.safety.min_clearance - 1e-9;
    Run::Done {
        safe,
        held,
        off_land,
        pairs: sum.ship_collisions,
        back: back == in_open,
        line: format!(
            "seed {seed:2} {:15} {:>8}: land {:4}, pairs under {} m {:4}, closest to land \
             {min_gap:6.2} m, closest pair {:6.2} m, \
             arrived {}, end error {formation_error:6.1} m, back in S1 {back} of {in_open} in open water",
            KINDS[seed as usize % KINDS.len()],
            if twenty { "20 ships" } else { "case 1" },
            sum.obstacle_collisions,
            s.safety.min_separation,
            sum.ship_collisions,
            sum.min_separation_m,
            sum.reached_goal,
        ),
    }
}

#[test]
fn on_random_maps_no_ship_touches_land_or_another_ship_point_model() {
    let (mut runs, mut unsafe_runs, mut skipped) = (0, Vec::new(), 0);
    for seed in 1..=24 {
        for twenty in [false, true] {
            match run(seed, twenty) {
                Run::NoPath(why) => {
                    skipped += 1;
                    eprintln!("seed {seed:2}: no safe plan ({why})");
                }
                Run::Done { safe, line, .. } => {
                    runs += 1;
                    eprintln!("{line}");
                    if !safe {
                        unsafe_runs.push(line);
                    }
                }
            }
        }
    }
    eprintln!(
        "tally: {runs} runs, {} unsafe, {skipped} without a safe plan",
        unsafe_runs.len()
    );
    assert!(runs >= 40, "only {runs} runs had a safe plan");
    assert!(
        unsafe_runs.is_empty(),
        "unsafe:\n{}",
        unsafe_runs.join("\n")
    );
}

/// The maps are what they say: every kind puts land where a straight line from the
/// start to the goal would cross it or pass near it.
#[test]
fn every_random_map_has_land_near_the_straight_way() {
    for seed in 1..=24 {
        let s = Scenario::parse(&scenario(seed, false)).unwrap();
        let map = s.build_map(None).unwrap();
        let near = (0..=950)
            .map(|i| Vec2::new(START[0] + i as f64, START[1]))
            .any(|p| (-60..=60).any(|dy| map.is_land(p + Vec2::new(0.0, dy as f64)) == Some(true)));
        assert!(near, "seed {seed}: no land within 60 m of the straight way");
    }
}

fn fixture_run(
    rel: &str,
    edit: impl FnOnce(&mut toml::Table),
) -> (
    Scenario,
    shared::run::metrics::Summary,
    Vec<shared::control::ship::EventAt>,
) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(rel);
    let mut doc: toml::Table = std::fs::read_to_string(path).unwrap().parse().unwrap();
    edit(&mut doc);
    let s = Scenario::parse(&toml::to_string(&doc).unwrap()).unwrap();
    let world = World::prepare(&s, s.build_map(None).unwrap()).unwrap();
    let mut events = Vec::new();
    let sum = simulate(&s, &world, |_, e| events.extend_from_slice(e));
    (s, sum, events)
}

/// The bay the leader goes round: without the filter follower 3 sails through it (80
/// ship-steps on land); with it, none, and the summary says how long the filter acted and
/// by how much, as its events do.
#[test]
fn the_bay_fixture_stays_off_land_and_the_summary_counts_the_filter() {
    let (_, off, _) = fixture_run("tests/fixtures/bay.toml", |d| {
        d.insert(
            "safety".into(),
            toml::Value::Table(toml::toml! { enabled = false }),
        );
    });
    assert!(
        off.obstacle_collisions > 0,
        "the bay is a test of something"
    );
    let (_, on, events) = fixture_run("tests/fixtures/bay.toml", |_| {});
    assert_eq!(on.obstacle_collisions, 0);
    assert_eq!(on.ship_collisions, 0);
    assert!(on.reached_goal);
    let acted: Vec<_> = on.ships.iter().filter(|s| s.safety_s > 0.0).collect();
    assert!(!acted.is_empty(), "the filter acted");
    for s in &acted {
        let released = events.iter().filter_map(|e| match e.event {
            shared::control::ship::ShipEvent::SafetyReleased { max_correction }
                if e.ship == s.ship =>
            {
                Some(max_correction)
            }
            _ => None,
        });
        assert_eq!(released.fold(0.0, f64::max), s.safety_max_correction_m_s);
    }
    assert!(on
        .ships
        .iter()
        .filter(|s| s.safety_s == 0.0)
        .all(|s| s.safety_max_correction_m_s == 0.0));
}

/// The S-channel with its shapes in world axes (the thesis's frame) runs its followers
/// over the banks without the filter; with it, not at all.
#[test]
fn the_s_channel_in_world_axes_stays_off_land() {
    let world_axes = |d: &mut toml::Table| {
        d["formation"]
            .as_table_mut()
            .unwrap()
            .insert("frame".into(), "world".into());
    };
    let (_, off, _) = fixture_run("configs/s-channel.toml", |d| {
        world_axes(d);
        d.insert(
            "safety".into(),
            toml::Value::Table(toml::toml! { enabled = false }),
        );
    });
    let (_, on, _) = fixture_run("configs/s-channel.toml", world_axes);
    eprintln!(
        "s-channel in world axes: {} ship-steps on land without the filter, {} with it",
        off.obstacle_collisions, on.obstacle_collisions
    );
    assert!(off.obstacle_collisions > 0);
    assert_eq!(on.obstacle_collisions, 0);
    assert_eq!(on.ship_collisions, 0);
    assert!(on.reached_goal);
}

/// Two followers whose S1 places are on each other's side, so that their ways cross head
/// on, over the graph `adjacency` (ship 3 the leader): the scenario's text, the scenario
/// and its world, the closest they came and the summary.
fn crossing(name: &str, adjacency: &str) -> (String, Scenario, World, f64, Summary) {
    let text = format!(
        "name = \"{name}\"\ndt = 0.05\nmax_steps = 8000\n\
        [map]\nsize = [400, 200]\nresolution = 1.0\n\
        [leader]\nstart = [60, 100]\ngoal = [340, 100]\nspeed = 1.0\ngoal_tolerance = 1.0\n\
        [formation]\nadjacency = {adjacency}\nnormal = \"S1\"\nsafe = \"S2\"\n\
        gamma = 1.0\nmax_speed = 4.0\nadaptive = false\n\
        [[follower]]\nstart = [40, 120]\nS1 = [-20, -20]\nS2 = [-20, -20]\n\
        [[follower]]\nstart = [40, 80]\nS1 = [-20, 20]\nS2 = [-20, 20]\n"
    );
    let s = Scenario::parse(&text).unwrap();
    let world = World::prepare(&s, s.build_map(None).unwrap()).unwrap();
    let mut closest = f64::INFINITY;
    let sum = simulate(&s, &world, |st, _| {
        closest = closest.min((st[0].pos - st[1].pos).norm());
    });
    eprintln!(
        "closest {closest:.2} m, end error {:.2} m",
        sum.final_formation_error_m
    );
    assert!(closest >= s.safety.min_separation, "{closest} m");
    assert!(closest < 10.0, "their ways did cross");
    assert!(
        sum.reached_goal && sum.final_formation_error_m < 1.0,
        "{sum:?}"
    );
    (text, s, world, closest, sum)
}

/// Two followers that hear each other cross head on. They pass without touching (the
/// filter shares the barrier and turns each to starboard) and without freezing face to
/// face: both end in their places.
#[test]
fn two_followers_swapping_sides_pass_each_other_without_touching_or_deadlock() {
    let (_, s, world, _, _) = crossing("swap", "[[0,1,1],[1,0,1],[0,0,0]]");
    // Without the filter they would have gone straight through each other.
    let mut off = s.clone();
    off.safety.enabled = false;
    let mut closest_off = f64::INFINITY;
    simulate(&off, &world, |st, _| {
        closest_off = closest_off.min((st[0].pos - st[1].pos).norm());
    });
    assert!(closest_off < s.safety.min_separation, "{closest_off} m");
}

/// The same crossing between two followers that do not hear each other (each hears only
/// the leader): they sense each other within `sensing_range`, as radar would, and pass
/// apart. With a sensing range shorter than the filter's window the scenario is refused.
#[test]
fn two_followers_that_do_not_hear_each_other_sense_each_other_and_pass_apart() {
    let (text, ..) = crossing("swap-blind", "[[0,0,1],[0,0,1],[0,0,0]]");
    let short = text.replace("[formation]", "[safety]\nsensing_range = 3.0\n[formation]");
    let e = Scenario::parse(&short).unwrap_err().to_string();
    assert!(
        e.contains("safety.sensing_range") && e.contains("at least"),
        "{e}"
    );
}

/// Faults on the same maps: 30 % loss in bursts, a follower cut off from everyone for 12 s
/// (it holds, then stops: hold_time 5 s), another for 3 s, and the leader's link to
/// follower 3 cut for 20 s. Whatever a follower's mode (degraded, holding on the plan,
/// stopped) and however stale its neighbours' states, no ship touches land, no two ships
/// come within min_separation, and the leader arrives.
#[test]
fn on_random_maps_under_faults_no_ship_touches_land_point_model() {
    let comms = "[comms]\ndrop = 0.3\nburst = { p_enter = 0.01, p_leave = 0.3 }\nhold_time = 5.0\n\
                 outages = [{ ship = 2, from = 150.0, to = 162.0 }, { ship = 4, from = 100.0, to = 103.0 }, \
                 { link = [5, 3], from = 60.0, to = 80.0 }]\n";
    let (mut runs, mut unsafe_runs, mut holding) = (0, Vec::new(), 0);
    for seed in 1..=24 {
        let text = scenario(seed, false).replace("[formation]", &format!("{comms}[formation]"));
        if let Run::Done {
            safe, line, held, ..
        } = run_text(seed, false, text)
        {
            runs += 1;
            holding += held as usize;
            eprintln!("faults: {line}");
            if !safe {
                unsafe_runs.push(line);
            }
        }
    }
    eprintln!(
        "tally under faults: {runs} runs, {holding} with a follower holding or stopped, {} unsafe",
        unsafe_runs.len()
    );
    assert!(runs >= 20, "only {runs} runs");
    assert_eq!(
        holding, runs,
        "the outage makes follower 2 hold in every run"
    );
    assert!(
        unsafe_runs.is_empty(),
        "unsafe:\n{}",
        unsafe_runs.join("\n")
    );
}

/// The hull models the tally runs, with the water they sail in.
const HULLS: [(&str, &str); 4] = [
    ("unicycle", "[dynamics]\nmodel = \"unicycle\"\nmax_speed = 3.0\nmax_accel = 0.5\nmax_yaw_rate = 0.5\n"),
    ("unicycle, current", "[dynamics]\nmodel = \"unicycle\"\nmax_speed = 3.0\nmax_accel = 0.5\nmax_yaw_rate = 0.5\n[environment]\ncurrent = [0.0, 0.3]\n"),
    ("otter", "[dynamics]\nmodel = \"otter\"\n"),
    ("otter, current", "[dynamics]\nmodel = \"otter\"\n[environment]\ncurrent = [0.0, 0.3]\n"),
];

/// Every hull model on the same maps, in still water and in a 0.3 m/s current across the
/// leader's way: the backstop keeps every hull off land and `min_clearance` clear of it
/// (docs/safety.md: what is assumed), the leader arrives. Pairs of hulls under
/// `min_separation` and followers left off S1 are counted and printed: the hull's filter
/// keeps no guarantee between ships yet.
#[test]
fn on_random_maps_no_hull_touches_land() {
    hull_tally("hull tally", false);
}

/// The generated 20-ship V of the point tally as hulls, on the same maps, every model in
/// still water and in the current: the same criteria as the hull tally (no hull on land
/// or within `min_clearance`, the leader arrives; pairs and followers off S1 counted).
/// Slow (hulls near land roll their backups out every step, 20 of them): run by hand,
/// `cargo test --release -p shared --test safety_maps -- --ignored twenty --nocapture`;
/// its last measured tally is in docs/safety.md.
#[test]
#[ignore = "slow: 96 runs of 20 hulls; run by hand in release"]
fn on_random_maps_no_hull_of_a_twenty_ship_fleet_touches_land() {
    hull_tally("twenty-hull tally", true);
}

/// Every hull model on the 24 maps with case 1's fleet or the 20-ship V (one model a
/// thread: the runs are independent): prints each run and the tally, and fails on a
/// hull on land or within `min_clearance`, or a leader that did not arrive.
fn hull_tally(label: &str, twenty: bool) {
    let lines: Vec<Vec<(String, HullRun)>> = std::thread::scope(|scope| {
        let each: Vec<_> = HULLS
            .iter()
            .map(|&(name, model)| {
                scope.spawn(move || {
                    (1..=24)
                        .filter_map(|seed| {
                            hull_run(seed, twenty, &(scenario(seed, twenty) + model))
                        })
                        .map(|r| (name.to_string(), r))
                        .collect()
                })
            })
            .collect();
        each.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let (mut runs, mut on_land, mut pairs, mut off_s1) = (0, Vec::new(), 0, 0);
    for (name, r) in lines.iter().flatten() {
        runs += 1;
        eprintln!("{name:18} {}", r.line);
        pairs += (r.pairs > 0) as usize;
        off_s1 += !r.back as usize;
        if !r.off_land {
            on_land.push(format!("{name}: {}", r.line));
        }
    }
    eprintln!(
        "{label}: {runs} runs, {} touching land or within min_clearance, {pairs} with a pair \
         under min_separation, {off_s1} with a follower in open water not back in S1",
        on_land.len()
    );
    assert!(runs >= 80, "only {runs} runs had a safe plan");
    assert!(on_land.is_empty(), "on land:\n{}", on_land.join("\n"));
}

fn hull_run(seed: u64, twenty: bool, text: &str) -> Option<HullRun> {
    match run_text(seed, twenty, text.to_string()) {
        Run::NoPath(why) => {
            eprintln!("seed {seed:2}: no safe plan ({why})");
            None
        }
        Run::Done {
            line,
            off_land,
            pairs,
            back,
            ..
        } => Some(HullRun {
            line,
            off_land,
            pairs,
            back,
        }),
    }
}

struct HullRun {
    line: String,
    off_land: bool,
    pairs: u64,
    back: bool,
}
