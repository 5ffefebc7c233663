//! Speed of the core on the chapter-4 map (1200 x 450 cells): distance transform, field
//! build, planning, and simulator throughput in ship-steps per second. Prints figures;
//! run with `cargo bench -p shared --bench core`.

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
