//! Known answers from the thesis for the consensus tracking law (appendix C, section 3.2.1).

use shared::control::formation::AdaptParams;
use shared::control::graph::Graph;
use shared::control::ship::{follower_step, FollowerParams, ShipState};
use shared::geometry::field::{Fields, PotentialParams};
use shared::geometry::map::GridMap;
use shared::Vec2;

const H: f64 = 0.01;

/// Runs the appendix C fleet (adjacency as printed: 1 hears 2, 3, 4; 2 hears 3; 3 hears 2
/// and the leader; 4 hears the leader) with the leader at `reference(k)` and followers
/// starting at `start`, with deviations `dev(i)`. Returns, per step, the errors
/// ξ_i - δ_i - ξ^r of the four followers.
fn run(
    reference: impl Fn(u64) -> f64,
    start: [f64; 4],
    dev: impl Fn(u32) -> f64,
    steps: u64,
) -> Vec<[f64; 4]> {
    let graph = Graph::new(&[
        vec![0., 1., 1., 1., 0.],
        vec![0., 0., 1., 0., 0.],
        vec![0., 1., 0., 0., 1.],
        vec![0., 0., 0., 0., 1.],
        vec![0., 0., 0., 0., 0.],
    ])
    .unwrap();
    let map = GridMap::from_obstacles(10.0, 10.0, 1.0, &[]).unwrap();
    let fields = Fields::new(&map, PotentialParams::default());
    let params = |i: u32| {
        FollowerParams::new(
            Vec2::new(dev(i), 0.0),
            Vec2::new(dev(i), 0.0),
            AdaptParams::default(),
            1.0,
            1e9,
            shared::control::formation::Frame::World,
        )
    };
    // The leader publishes its reference with the backward-difference velocity.
    let leader = |k: u64| {
        let vel = if k == 0 {
            0.0
        } else {
            (reference(k) - reference(k - 1)) / H
        };
        ShipState {
            step: k,
            t: k as f64 * H,
            vel: Vec2::new(vel, 0.0),
            ..ShipState::at_rest(5, Vec2::new(reference(k), 0.0), Vec2::zeros())
        }
    };
    let mut states: Vec<ShipState> = (1..=4)
        .map(|i| {
            ShipState::at_rest(
                i,
                Vec2::new(start[i as usize - 1], 0.0),
                Vec2::new(dev(i), 0.0),
            )
        })
        .chain([leader(0)])
        .collect();
    let mut errors = Vec::new();
    for k in 0..steps {
        let next: Vec<ShipState> = (1..=4u32)
            .map(|i| {
                let n = graph
                    .in_links(i)
                    .iter()
                    .map(|(j, a)| (*a, &states[*j as usize - 1]));
                let own = &states[i as usize - 1];
                follower_step(fields.repulsive_force(own.pos), 0.0, &params(i), H, own, n)
            })
            .chain([leader(k + 1)])
            .collect();
        states = next;
        let r = states[4].pos.x;
        errors.push(std::array::from_fn(|i| {
            states[i].pos.x - states[i].dev.x - r
        }));
    }
    errors
}

/// The tolerance, derived rather than guessed. Without saturation the errors
/// e_i = ξ_i - δ_i - ξ^r of the discrete law are a linear system driven by
/// w(k) = v^r(k) - v^r(k+1), the change of the leader's published (backward-difference)
/// velocity, because the followers feed forward the velocity of the previous step. So
/// |e_i(k)| <= ‖g_i‖₁ · max|w| + (decaying initial transient), where g_i is the response of
/// e_i to a unit impulse of w. We measure ‖g_i‖₁ with the same code: a fleet in formation
/// behind a leader at rest that starts a unit-speed ramp (w = -1 at k = 0 only).
/// For ξ^r = cos t, max|w| <= h · max|ξ̈^r| = h. The transient decays with the slowest
/// mode, the {2, 3} block of I - D⁻¹A (eigenvalue 1 - 1/√2 ≈ 0.293), from < 3 to
/// < 3·e^{-0.293·40} ≈ 2.4e-5 by t = 40 s, when the check starts.
fn tracking_bound() -> f64 {
    let ramp = |k: u64| k as f64 * H;
    let impulse = run(ramp, [0.0, -1.0, -2.0, -3.0], |i| 1.0 - i as f64, 10_000);
    let gain = (0..4)
        .map(|i| impulse.iter().map(|e| e[i].abs()).sum::<f64>())
        .fold(0.0, f64::max);
    gain * H * 1.0 + 2.4e-5
}

fn worst_after_40s(dev: impl Fn(u32) -> f64) -> f64 {
    let errors = run(
        |k| (k as f64 * H).cos(),
        [1.5, 0.5, 0.0, -0.5],
        dev,
        (60.0 / H) as u64,
    );
    errors[(40.0 / H) as usize..]
        .iter()
        .flat_map(|e| e.iter())
        .fold(0.0, |m, e| m.max(e.abs()))
}

#[test]
fn appendix_c_followers_rendezvous_on_the_cosine_reference() {
    let (worst, bound) = (worst_after_40s(|_| 0.0), tracking_bound());
    eprintln!(
        "appendix C: worst error over t in [40, 60] s: {worst:.5} m, derived bound {bound:.5}"
    );
    assert!(worst <= bound, "worst tracking error {worst} > {bound}");
    assert!(bound < 0.1, "the bound itself must be meaningful: {bound}");
}

#[test]
fn section_3_2_1_followers_track_cosine_with_deviations_one_minus_i() {
    let (worst, bound) = (worst_after_40s(|i| 1.0 - i as f64), tracking_bound());
    eprintln!(
        "section 3.2.1: worst error over t in [40, 60] s: {worst:.5} m, derived bound {bound:.5}"
    );
    assert!(worst <= bound, "worst tracking error {worst} > {bound}");
}
