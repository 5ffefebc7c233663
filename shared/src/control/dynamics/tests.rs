use super::guidance::{allocate, Gains, HullCommand};
use super::hull::{otter, Hull};
use super::*;

/// Run the Otter at fixed shaft speeds (port, starboard) from rest, heading east, and
/// return its motion at every `dt` for `seconds`.
fn otter_run(n: [f64; 2], seconds: f64, env: &Environment) -> Vec<(Motion, Body)> {
    let h = Hull::otter();
    let dt = 0.05;
    let mut now = Motion::at_rest();
    let mut body = Body::default();
    let mut out = Vec::new();
    for _ in 0..(seconds / dt).round() as usize {
        now = hull_step(&h, now, &mut body, HullCommand { n }, env, dt);
        out.push((now, body));
    }
    out
}

#[test]
fn the_otters_matrices_are_the_published_ones() {
    let h = Hull::otter();
    // MSS otter.py: M = MRB + MA and D on surge, sway, yaw (printed by its own code).
    let close = |a: f64, b: f64| (a - b).abs() < 1e-6 * b.abs().max(1.0);
    assert!(close(h.m[(0, 0)], 85.5) && close(h.m[(1, 1)], 162.5));
    assert!(close(h.m[(2, 2)], 42.651_450_195) && close(h.m[(1, 2)], 12.25));
    assert!(close(h.d[(0, 0)], 77.554_432_348) && close(h.d[(1, 1)], 162.5));
    assert!(close(h.d[(2, 2)], 42.651_450_195));
    assert!(close(h.props.n_max, 103.930_864_274) && close(h.props.n_min, -101.736_665_504));
    let (fwd, astern) = h.props.thrust_range();
    assert!(close(2.0 * fwd, otter::THRUST_FORWARD_KGF * hull::G));
    assert!(close(-2.0 * astern, otter::THRUST_ASTERN_KGF * hull::G));
}

#[test]
fn the_otter_at_full_thrust_settles_at_its_maximum_speed() {
    let h = Hull::otter();
    assert!((h.steady_surge(h.props.n_max) - otter::MAX_SPEED).abs() < 1e-9);
    let run = otter_run([h.props.n_max; 2], 40.0, &Environment::default());
    let (last, body) = run.last().unwrap();
    assert!((body.u - otter::MAX_SPEED).abs() < 1e-3, "{}", body.u);
    assert!(body.v.abs() < 1e-9 && last.r.abs() < 1e-9 && last.psi.abs() < 1e-9);
    assert!((last.vel.x - otter::MAX_SPEED).abs() < 1e-3);
}

/// The speed step from rest to full thrust against Fossen's own simulator (Python Vehicle
/// Simulator `otter.py`, 6 DOF, Euler at 5 ms, run here), as fractions of the final
/// speed: 0.257 at 0.5 s, 0.522 at 1 s, 0.795 at 2 s, 0.912 at 3 s. Within 0.05: the 6-DOF
/// model couples surge with pitch, which the 3-DOF one has not (its final speed is
/// 3.22 m/s, 4 % above the 6 knots the 3-DOF damping is set from).
#[test]
fn the_otters_speed_step_response_agrees_with_fossens_simulator() {
    let h = Hull::otter();
    let run = otter_run([h.props.n_max; 2], 30.0, &Environment::default());
    let u_end = run.last().unwrap().1.u;
    for (t, want) in [(0.5, 0.257), (1.0, 0.522), (2.0, 0.795), (3.0, 0.912)] {
        let got = run[(t / 0.05f64).round() as usize - 1].1.u / u_end;
        assert!(
            (got - want).abs() < 0.05,
            "at {t} s: {got:.3} of the final speed, want {want}"
        );
    }
}

/// A steady turn with the port shaft at 80 and the starboard one at 120 rad/s, against
/// Fossen's simulator in the same run: u 2.419 m/s, |v| 0.262 m/s, |r| 0.288 rad/s,
/// radius 8.45 m, turning to port. Within 10 %, the sway within 15 % (the 6-DOF model
/// heels 0.9 degrees in the turn and couples sway with roll). Measured here: u 2.34,
/// |v| 0.231, r 0.272, radius 8.63.
#[test]
fn the_otters_turning_circle_agrees_with_fossens_simulator() {
    let run = otter_run([80.0, 120.0], 120.0, &Environment::default());
    let (m, body) = run.last().unwrap();
    eprintln!(
        "u {} v {} r {} radius {}",
        body.u,
        body.v,
        m.r,
        m.vel.norm() / m.r
    );
    let within = |got: f64, want: f64| (got - want).abs() <= 0.1 * want;
    assert!(
        m.r > 0.0,
        "more thrust to starboard turns to port (counter-clockwise)"
    );
    assert!(within(body.u, 2.419), "u {}", body.u);
    assert!((body.v.abs() - 0.262).abs() <= 0.15 * 0.262, "v {}", body.v);
    assert!(within(m.r, 0.288), "r {}", m.r);
    let radius = m.vel.norm() / m.r;
    assert!(within(radius, 8.45), "radius {radius}");
    // Steady: the last 20 s turn at one rate.
    let rates: Vec<f64> = run[run.len() - 400..].iter().map(|(m, _)| m.r).collect();
    let (lo, hi) = rates
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &r| (a.min(r), b.max(r)));
    assert!(hi - lo < 1e-6, "{lo}..{hi}");
}

#[test]
fn a_current_carries_a_drifting_otter_at_its_speed() {
    let env = Environment {
        current: Vec2::new(0.0, 0.3),
        ..Environment::default()
    };
    let run = otter_run([0.0, 0.0], 60.0, &env);
    let (m, _) = run.last().unwrap();
    assert!((m.vel - env.current).norm() < 1e-3, "{:?}", m.vel);
}

/// Wind on a drifting Otter pushes it downwind, to the speed where the wind's drag meets
/// the hull's, and a following wind speeds it up at full thrust.
#[test]
fn wind_pushes_an_otter_downwind() {
    let wind = |velocity| Environment {
        current: Vec2::zeros(),
        grid: None,
        wind: Some(Wind {
            velocity,
            frontal_area: 0.4,
            lateral_area: 0.8,
            cd: 1.0,
        }),
    };
    let ahead = otter_run([0.0, 0.0], 120.0, &wind(Vec2::new(10.0, 0.0)));
    let abeam = otter_run([0.0, 0.0], 120.0, &wind(Vec2::new(0.0, 10.0)));
    let (a, b) = (ahead.last().unwrap().0.vel, abeam.last().unwrap().0.vel);
    assert!(a.x > 0.0 && a.y.abs() < 1e-9, "{a:?}");
    // Abeam, the sway-yaw coupling of the hull's centre of gravity turns it a little.
    assert!(b.y > 0.0 && b.x.abs() < 0.05 * b.y, "{b:?}");
    // Still water and no thrust: the drift is where the wind's drag balances the hull's.
    let h = Hull::otter();
    let drag = 0.5 * RHO_AIR * 0.4 * (10.0 - a.x).powi(2);
    assert!(
        (drag - h.d[(0, 0)] * a.x).abs() < 1e-3 * drag,
        "{drag} {}",
        a.x
    );
    let n = [h.props.n_max; 2];
    let calm = otter_run(n, 60.0, &Environment::default())
        .last()
        .unwrap()
        .0
        .vel
        .x;
    let pushed = otter_run(n, 60.0, &wind(Vec2::new(10.0, 0.0)))
        .last()
        .unwrap()
        .0
        .vel
        .x;
    assert!(pushed > calm, "{pushed} <= {calm}");
}

#[test]
fn allocation_keeps_the_turn_and_respects_the_shaft_limits() {
    let h = Hull::otter();
    let (fwd, _) = h.props.thrust_range();
    // Asking for more than full thrust and a turn: the turn is kept, the surge cut.
    let c = allocate(&h, 10.0 * fwd, 20.0);
    let (tp, ts) = (h.props.thrust(c.n[0]), h.props.thrust(c.n[1]));
    assert!(((ts - tp) * h.props.y - 20.0).abs() < 1e-6, "{tp} {ts}");
    for n in c.n {
        assert!(n <= h.props.n_max && n >= h.props.n_min);
    }
    // A plain request is met exactly.
    let c = allocate(&h, 100.0, -5.0);
    let (tp, ts) = (h.props.thrust(c.n[0]), h.props.thrust(c.n[1]));
    assert!((tp + ts - 100.0).abs() < 1e-9 && ((ts - tp) * h.props.y + 5.0).abs() < 1e-9);
}

/// Follow a commanded velocity with a model until it settles: the guidance must reach
/// it and stay within the model's limits on the way.
fn track(model: &Model, cmd: Vec2, env: &Environment, seconds: f64) -> Vec<Motion> {
    let g = Gains::default();
    let dt = 0.05;
    let mut now = Motion::at_rest();
    let mut body = Body::default();
    (0..(seconds / dt) as usize)
        .map(|_| {
            now = model.step(&g, now, &mut body, Some(cmd), env, dt);
            now
        })
        .collect()
}

#[test]
fn guidance_brings_each_model_to_the_commanded_velocity_within_its_limits() {
    let uni = Unicycle {
        max_speed: 2.0,
        max_accel: 0.5,
        max_yaw_rate: 0.4,
    };
    let cmd = Vec2::new(-1.0, 1.0); // north-west, behind the ship's initial heading
    for (name, model) in [
        ("unicycle", Model::Unicycle(uni)),
        ("otter", Model::Hull(Box::new(Hull::otter()))),
    ] {
        let max_r = model.max_yaw_rate().unwrap();
        for current in [Vec2::zeros(), Vec2::new(0.0, -0.3)] {
            // A steady wind across the course, on the hull only.
            let wind = matches!(model, Model::Hull(_)).then_some(Wind {
                velocity: Vec2::new(6.0, 6.0),
                frontal_area: 0.4,
                lateral_area: 0.8,
                cd: 1.0,
            });
            let env = Environment {
                current,
                grid: None,
                wind,
            };
            let run = track(&model, cmd, &env, 120.0);
            let end = run.last().unwrap();
            assert!(
                (end.vel - cmd).norm() < 0.05,
                "{name} {current:?}: {:?}",
                end.vel
            );
            let max_speed = model.max_speed().unwrap() + current.norm();
            for m in &run {
                assert!(m.vel.norm() <= max_speed + 1e-9, "{name}: {:?}", m.vel);
                assert!(m.r.abs() <= max_r, "{name}: r {}", m.r);
            }
        }
    }
}

#[test]
fn the_point_model_moves_exactly_as_the_thesis_does() {
    let g = Gains::default();
    let now = Motion {
        pos: Vec2::new(1.0, 2.0),
        vel: Vec2::zeros(),
        psi: 0.3,
        r: 0.0,
    };
    let cmd = Vec2::new(0.7, -1.3);
    let m = Model::Point.step(
        &g,
        now,
        &mut Body::default(),
        Some(cmd),
        &Environment::default(),
        0.05,
    );
    assert_eq!(m.pos, now.pos + cmd * 0.05);
    assert_eq!(m.vel, cmd);
}

#[test]
fn angles_wrap_into_the_half_open_circle() {
    use std::f64::consts::PI;
    for (a, w) in [
        (0.0, 0.0),
        (PI, PI),
        (-PI, PI),
        (3.0 * PI, PI),
        (2.5 * PI, 0.5 * PI),
    ] {
        assert!((wrap(a) - w).abs() < 1e-12, "{a} -> {}", wrap(a));
    }
}

/// The Otter's turn-rate limit is its fastest turn: no pair of constant shaft speeds (an
/// 11 x 11 grid over both ranges, from rest) turns it faster than the spin on full
/// opposite thrust, 0.349 rad/s (20 degrees/s).
#[test]
fn the_otters_fastest_turn_is_the_spin_on_full_opposite_thrust() {
    let h = Hull::otter();
    let limit = Model::Hull(Box::new(h.clone())).max_yaw_rate().unwrap();
    assert!((limit - 0.3487).abs() < 1e-3, "{limit}");
    let span = h.props.n_max - h.props.n_min;
    for i in 0..=10 {
        for j in 0..=10 {
            let n = [i, j].map(|k| h.props.n_min + span * k as f64 / 10.0);
            let run = otter_run(n, 60.0, &Environment::default());
            let r = run.iter().map(|(m, _)| m.r.abs()).fold(0.0, f64::max);
            assert!(r <= limit + 1e-9, "{n:?}: {r} over {limit}");
        }
    }
}
