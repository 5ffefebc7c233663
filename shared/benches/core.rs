//! Speed of the core on the chapter-4 map (1200 x 450 cells): distance transform, field
//! build, planning, and simulator throughput in ship-steps per second, with the safety
//! layer on and off side by side (the ratio is the figure to compare across machines),
//! and where the filter acts (the bay fixture). Prints figures; run with
//! `cargo bench -p shared --bench core`.

use std::time::{Duration, Instant};

use shared::geometry::edt::distance_transform;
use shared::geometry::field::Fields;
use shared::planning::planner::plan;
use shared::run::scenario::Scenario;
use shared::run::sim::simulate;
use shared::run::world::World;

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn time<T>(runs: usize, mut f: impl FnMut() -> T) -> Duration {
    median(
        (0..runs)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(f());
                t.elapsed()
            })
            .collect(),
    )
}

fn main() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../configs/thesis-4-case1.toml"
    );
    let text = std::fs::read_to_string(path).expect("configs/thesis-4-case1.toml");
    let s = Scenario::parse(&text).expect("valid scenario");
    let map = s.build_map(None).expect("vector map");
    println!(
        "map: {} x {} cells, {} land",
        map.cols(),
        map.rows(),
        map.land_cells()
    );

    let land = map.land().to_bools();
    let edt = time(50, || {
        distance_transform(&land, map.rows(), map.cols(), map.resolution())
    });
    println!(
        "distance transform: {:.3} ms (median of 50)",
        edt.as_secs_f64() * 1e3
    );

    let fields_t = time(20, || Fields::new(&map, s.potential));
    println!(
        "field build (EDT + repulsive potential + gradient): {:.3} ms (median of 20)",
        fields_t.as_secs_f64() * 1e3
    );

    let fields = Fields::new(&map, s.potential);
    let plan_t = time(10, || {
        plan(&map, &fields, &s.leader, &s.planner).expect("plan")
    });
    println!(
        "planning (descent + PCHIP + re-timing): {:.3} ms (median of 10)",
        plan_t.as_secs_f64() * 1e3
    );

    let world = World::prepare(&s, map).expect("world");
    safety_ratio(&s, &world);
    let mut steps = 0u64;
    // A run takes a few ms: many of them, after a few to warm up, so that the median is
    // the loop's speed and not the host's noise.
    let runs = 31;
    time(3, || simulate(&s, &world, |_, _| {}));
    let sim_t = time(runs, || {
        let sum = simulate(&s, &world, |_, _| {});
        steps = sum.steps + 1;
    });
    let ship_steps = steps * s.ships() as u64;
    println!(
        "simulator: {} fleet steps x {} ships in {:.1} ms = {:.2} M ship-steps/s (median of {runs}, metrics included)",
        steps,
        s.ships(),
        sim_t.as_secs_f64() * 1e3,
        ship_steps as f64 / sim_t.as_secs_f64() / 1e6
    );
}

/// The simulator with the safety layer on (as shipped: it never acts in case 1) and off,
/// run by turns so that both see the same machine, and the ratio of their medians; then
/// the bay fixture, where one follower's filter acts and it trails.
fn safety_ratio(s: &Scenario, world: &World) {
    let mut off = s.clone();
    off.safety.enabled = false;
    let rounds = 15;
    let (mut on_t, mut off_t) = (Vec::new(), Vec::new());
    for _ in 0..rounds {
        on_t.push(time(3, || simulate(s, world, |_, _| {})));
        off_t.push(time(3, || simulate(&off, world, |_, _| {})));
    }
    let (on_m, off_m) = (median(on_t), median(off_t));
    println!(
        "safety layer on / off, thesis-4-case1 (it never acts there): {:.2} ms / {:.2} ms = {:.3} (target <= 1.3; median of {rounds} rounds by turns)",
        on_m.as_secs_f64() * 1e3,
        off_m.as_secs_f64() * 1e3,
        on_m.as_secs_f64() / off_m.as_secs_f64()
    );
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/fixtures/bay.toml");
    let bay = Scenario::parse(&std::fs::read_to_string(path).expect("bay.toml")).expect("bay");
    let world = World::prepare(&bay, bay.build_map(None).expect("map")).expect("world");
    let mut steps = 0;
    let t = time(5, || steps = simulate(&bay, &world, |_, _| {}).steps + 1);
    let ship_steps = steps * bay.ships() as u64;
    println!(
        "bay fixture (the filter acts, a follower trails): {:.2} M ship-steps/s ({steps} fleet steps x {} ships, median of 5)",
        ship_steps as f64 / t.as_secs_f64() / 1e6,
        bay.ships()
    );
}
