//! Formations in the leader's path frame (issue 12): on the S-shaped channel, shapes
//! written along the path keep the V a V behind the leader through both turns, and the
//! same run in world axes is worse.

use std::path::PathBuf;

use shared::control::formation::from_world;
use shared::run::scenario::Scenario;
use shared::run::sim::simulate;
use shared::run::world::World;

fn s_channel(frame: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../configs/s-channel.toml");
    let text = std::fs::read_to_string(path).unwrap();
    let text = text.replace("frame = \"path\"", &format!("frame = {frame:?}"));
    Scenario::parse(&text).unwrap()
}

struct Run {
    /// The largest distance of a follower from its S1 place behind the leader, in the
    /// leader's path frame, over the whole run (m).
    worst_shape_error: f64,
    land_steps: u64,
    ship_collisions: u64,
    min_clearance: f64,
    summary: shared::run::metrics::Summary,
}

fn run(frame: &str) -> Run {
    let s = s_channel(frame);
    let map = s.build_map(None).unwrap();
    let world = World::prepare(&s, map).unwrap();
    let timed = world.path.timed.clone();
    let leader = s.leader_id();
    let mut worst = 0.0f64;
    let summary = simulate(&s, &world, |states, _| {
        let l = states.iter().find(|st| st.ship == leader).unwrap();
        let heading = timed.heading(l.t);
        for st in states.iter().filter(|st| st.ship != leader) {
            let behind = from_world(st.pos - l.pos, heading);
            let s1 = s.follower_params(st.ship).normal;
            worst = worst.max((behind - s1).norm());
        }
    });
    Run {
        worst_shape_error: worst,
        land_steps: summary.obstacle_collisions,
        ship_collisions: summary.ship_collisions,
        min_clearance: summary.min_clearance_m,
        summary,
    }
}

#[test]
fn a_path_frame_v_stays_behind_the_leader_through_the_turns_and_world_axes_do_worse() {
    let path = run("path");
    let world = run("world");
    eprintln!(
        "path frame: worst shape error {:.1} m, {} steps on land, clearance {:.1} m; \
         world axes: {:.1} m, {} steps on land, clearance {:.1} m",
        path.worst_shape_error,
        path.land_steps,
        path.min_clearance,
        world.worst_shape_error,
        world.land_steps,
        world.min_clearance
    );
    let p = &path.summary;
    assert!(
        p.reached_goal && p.settled,
        "the path-frame run arrives in shape"
    );
    assert_eq!(
        path.land_steps, 0,
        "no ship of the path-frame run touches land"
    );
    assert_eq!(path.ship_collisions, 0);
    // Bounded while turning: at most the S1 -> S2 adaptation in the neck (50 m for the
    // outer wing, 75 m for the last of the line) plus the lag of a turning deviation.
    assert!(
        path.worst_shape_error < 85.0,
        "{:.1} m",
        path.worst_shape_error
    );
    // World axes: the V stays pointed east while the fleet goes north.
    assert!(
        world.worst_shape_error > path.worst_shape_error + 20.0,
        "world {:.1} m against path {:.1} m",
        world.worst_shape_error,
        path.worst_shape_error
    );
    assert!(world.land_steps > 0 || world.min_clearance < path.min_clearance);
}
