//! A ship's world from the coordinator's map message: the plan it carries rebuilds the
//! planner's path bit for bit, the lazily computed fields sail the fleet exactly as the
//! fields computed up front, and a plan that is no path on the map is refused.

use std::path::PathBuf;

use shared::geometry::map::Vec2;
use shared::protocol::wire::{decode_map, encode, MapMsg, COORDINATOR};
use shared::run::scenario::Scenario;
use shared::run::sim::simulate;
use shared::run::world::World;

fn scenario(path: &str) -> Scenario {
    let full = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(path);
    Scenario::parse(&std::fs::read_to_string(full).unwrap()).unwrap()
}

/// The world a ship builds from the message the coordinator serves for `s`.
fn received(s: &Scenario, world: &World) -> World {
    let bytes = encode(
        "r",
        COORDINATOR,
        0,
        0.0,
        MapMsg::new(&world.map, &world.path),
    );
    let msg = decode_map(&bytes, "r").unwrap().body;
    let map = msg.to_map().unwrap();
    let path = msg.plan.to_path(&map).unwrap();
    World::with_plan(s, map, path).unwrap()
}

#[test]
fn the_plan_in_the_map_message_is_the_planners_path_bit_for_bit() {
    // The thesis's potential field, and the wavefront a bay forces it back on.
    for file in ["configs/thesis-4-case1.toml", "tests/fixtures/bay.toml"] {
        let s = scenario(file);
        let world = World::prepare(&s, s.build_map(None).unwrap()).unwrap();
        let ship = received(&s, &world);
        let (a, b) = (&world.path, &ship.path);
        let bits = |v: &[Vec2]| {
            v.iter()
                .map(|p| (p.x.to_bits(), p.y.to_bits()))
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&a.timed.samples), bits(&b.timed.samples), "{file}");
        assert_eq!(a.timed.duration().to_bits(), b.timed.duration().to_bits());
        assert_eq!((a.method, &a.fallback), (b.method, &b.fallback), "{file}");
        assert_eq!(a.waypoints, b.waypoints);
    }
    // The bay does force the fallback: the second case is the wavefront's path.
    let bay = scenario("tests/fixtures/bay.toml");
    let world = World::prepare(&bay, bay.build_map(None).unwrap()).unwrap();
    assert!(world.path.fallback.is_some());
}

#[test]
fn a_fleet_on_lazily_computed_fields_sails_exactly_as_on_fields_computed_up_front() {
    let s = scenario("configs/thesis-4-case1.toml");
    let world = World::prepare(&s, s.build_map(None).unwrap()).unwrap();
    let ship = received(&s, &world);
    // Before any ship reads them, only the chunks under the plan are computed (its
    // clearance, sampled once at set-up for the followers' trail).
    let (computed, all) = ship.fields.chunks_computed();
    let under_plan = ship.fields.chunks_near(
        &ship.path.timed.samples,
        2.0 * ship.map.resolution(),
        ship.path.timed.start(),
    );
    assert!(
        computed <= under_plan.len(),
        "{computed} of {all} chunks computed at set-up"
    );
    let mut eager = Vec::new();
    let a = simulate(&s, &world, |states, _| eager.extend_from_slice(states));
    let mut lazy = Vec::new();
    let b = simulate(&s, &ship, |states, _| lazy.extend_from_slice(states));
    assert!(eager == lazy, "the runs differ");
    assert_eq!(
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&b).unwrap()
    );
    assert!(a.reached_goal && a.min_clearance_m > 0.0);
}

#[test]
fn a_plan_that_is_no_path_on_the_map_is_refused_with_the_reason() {
    let s = scenario("configs/thesis-4-case1.toml");
    let map = s.build_map(None).unwrap();
    let world = World::prepare(&s, map.clone()).unwrap();
    let good = MapMsg::new(&world.map, &world.path).plan;
    let refused = |edit: &dyn Fn(&mut shared::protocol::wire::PlanMsg)| {
        let mut plan = good.clone();
        edit(&mut plan);
        match plan.to_path(&map) {
            Ok(_) => panic!("a bad plan was accepted"),
            Err(e) => e.to_string(),
        }
    };
    assert!(refused(&|p| p.waypoints.truncate(1)).contains("1 waypoints"));
    assert!(refused(&|p| p.waypoints[1] = [f64::NAN, 3.0]).contains("not finite"));
    assert!(refused(&|p| p.speed = 0.0).contains("cruise speed"));
    // Through a point on land.
    let (w, h) = map.size();
    let land = (0..1000)
        .flat_map(|i| {
            (0..1000).map(move |j| Vec2::new(w * i as f64 / 1000.0, h * j as f64 / 1000.0))
        })
        .find(|q| !map.is_water(*q))
        .unwrap();
    let start = good.waypoints[0];
    let goal = good.waypoints[good.waypoints.len() - 1];
    let msg = refused(&|p| p.waypoints = vec![start, [land.x, land.y], goal]);
    assert!(msg.contains("not on water"), "{msg}");
    // Between two waypoints on water, across land.
    let across = (0..400)
        .flat_map(|i| (0..400).map(move |j| Vec2::new(w * i as f64 / 400.0, h * j as f64 / 400.0)))
        .filter(|q| !map.is_water(*q))
        .flat_map(|q| {
            [30.0, 60.0, 120.0, 240.0]
                .into_iter()
                .flat_map(move |r| [Vec2::new(0.0, r), Vec2::new(r, 0.0)].map(|d| (q - d, q + d)))
        })
        .find(|(a, b)| map.is_water(*a) && map.is_water(*b))
        .unwrap();
    let msg = refused(&|p| p.waypoints = vec![[across.0.x, across.0.y], [across.1.x, across.1.y]]);
    assert!(msg.contains("crosses land"), "{msg}");
    // Far longer than any path on the map: refused before it is smoothed.
    let msg = refused(&|p| {
        p.waypoints = (0..200_000)
            .map(|i| if i % 2 == 0 { start } else { goal })
            .collect()
    });
    assert!(msg.contains("more than this map's paths"), "{msg}");
    // Another scenario's leader: refused by the ship.
    let mut other = s.clone();
    other.leader.speed *= 2.0;
    let e = World::with_plan(&other, map.clone(), good.to_path(&map).unwrap()).unwrap_err();
    assert!(e.to_string().contains("another scenario"), "{e}");
    // The map message without a plan (as `MapMsg::from_map` makes it) is refused too.
    assert!(MapMsg::from_map(&map).plan.to_path(&map).is_err());
}
