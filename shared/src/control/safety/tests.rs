use super::*;
use crate::geometry::field::PotentialParams;

/// A 60 m x 40 m map at 1 m with land for x >= 40.
fn wall() -> (GridMap, Fields) {
    let (rows, cols) = (40, 60);
    let cells = (0..rows * cols).map(|i| i % cols >= 40).collect();
    let map = GridMap::from_cells(rows, cols, 1.0, cells).unwrap();
    let fields = Fields::new(&map, PotentialParams::default());
    (map, fields)
}

fn land_distance(map: &GridMap, p: Vec2) -> f64 {
    let mut best = f64::INFINITY;
    for row in 0..map.rows() {
        for col in 0..map.cols() {
            if map.land().get(row * map.cols() + col) {
                let c = map.centre(row, col);
                let h = map.resolution() / 2.0;
                // The distance to the cell's square.
                let dx = ((p.x - c.x).abs() - h).max(0.0);
                let dy = ((p.y - c.y).abs() - h).max(0.0);
                best = best.min(dx.hypot(dy));
            }
        }
    }
    best
}

const DT: f64 = 0.05;
const MAX: f64 = 8.0;

fn guard() -> Guard {
    Guard::new(SafetyParams::default(), 1.0, MAX, MAX * 2f64.sqrt(), DT)
}

#[test]
fn far_from_land_and_ships_the_command_comes_back_bit_for_bit() {
    let (map, fields) = wall();
    let mut g = guard();
    let want = Vec2::new(-0.0, 1.0 / 3.0);
    let got = g.filter(
        Vec2::new(10.0, 20.0),
        want,
        MAX,
        &map,
        &fields,
        &[],
        DT,
        0.0,
        |_| panic!("no change expected"),
    );
    assert_eq!(got.x.to_bits(), want.x.to_bits());
    assert_eq!(got.y.to_bits(), want.y.to_bits());
    assert_eq!(g.stats(), SafetyStats::default());
}

#[test]
fn a_wide_disc_of_a_ship_unheard_for_a_while_leaves_a_command_it_does_not_bind_untouched() {
    // A ship last sensed 1.5 s ago, 21 m away: it may be anywhere within 17 m of where it
    // was, so it is within the ships' window, but at 8 m/s towards it this ship keeps its
    // barrier for this step. No turn to starboard, no event: the law's command as it is.
    let (map, fields) = wall();
    let mut g = guard();
    let pos = Vec2::new(10.0, 10.0);
    let other = Other {
        pos: Vec2::new(10.0, 31.0),
        vel: Vec2::zeros(),
        share: Share::Blind {
            speed: MAX * 2f64.sqrt(),
        },
        grow: MAX * 2f64.sqrt() * 1.5,
    };
    assert!((other.pos - pos).norm() < g.ships_window() + other.grow);
    let want = Vec2::new(0.3, MAX);
    let got = g.filter(pos, want, MAX, &map, &fields, &[other], DT, 0.0, |c| {
        panic!("no change expected: {c:?}")
    });
    assert_eq!(
        (got.x.to_bits(), got.y.to_bits()),
        (want.x.to_bits(), want.y.to_bits())
    );
    // Nearer, the same command breaks its barrier and is changed (with a turn).
    let near = Other {
        pos: Vec2::new(10.0, 30.0),
        ..other
    };
    let mut changes = Vec::new();
    let got = g.filter(pos, want, MAX, &map, &fields, &[near], DT, 0.0, |c| {
        changes.push(c)
    });
    assert!(got.y < want.y && got.x != want.x, "{got:?}");
    assert_eq!(changes, vec![Change::Engaged]);
}

#[test]
fn a_ship_driven_at_the_shore_at_full_speed_keeps_its_clearance_and_slides_along() {
    let (map, fields) = wall();
    let mut g = guard();
    let mut p = Vec2::new(20.0, 5.0);
    let mut changes = Vec::new();
    for k in 0..2000 {
        let want = Vec2::new(MAX, 2.0);
        let v = g.filter(p, want, MAX, &map, &fields, &[], DT, k as f64 * DT, |c| {
            changes.push(c)
        });
        p += v * DT;
        assert!(
            land_distance(&map, p) >= 3.0 - 1e-9,
            "step {k}: {p:?} at {}",
            land_distance(&map, p)
        );
        if p.y > 30.0 {
            break;
        }
    }
    // It slid along the shore rather than stopping.
    assert!(p.y > 30.0, "stuck at {p:?}");
    assert_eq!(changes.first(), Some(&Change::Engaged));
    assert!(g.stats().acting_steps > 0 && g.stats().max_correction > 7.0);
}

#[test]
fn a_ship_does_not_leave_the_map() {
    let (map, fields) = wall();
    let mut g = guard();
    let mut p = Vec2::new(10.0, 10.0);
    for k in 0..400 {
        let v = g.filter(
            p,
            Vec2::new(-MAX, -MAX),
            MAX,
            &map,
            &fields,
            &[],
            DT,
            k as f64 * DT,
            |_| {},
        );
        p += v * DT;
        assert!(map.contains(p), "step {k}: {p:?}");
    }
}

#[test]
fn two_ships_that_hear_each_other_driven_head_on_never_come_closer_than_min_separation() {
    let (map, fields) = wall();
    let (mut a, mut b) = (guard(), guard());
    let (mut pa, mut pb) = (Vec2::new(5.0, 20.0), Vec2::new(35.0, 20.0));
    let (mut va, mut vb) = (Vec2::zeros(), Vec2::zeros());
    for k in 0..600 {
        let t = k as f64 * DT;
        let oa = [Other {
            pos: pb,
            vel: vb,
            share: Share::Half,
            grow: 0.0,
        }];
        let ob = [Other {
            pos: pa,
            vel: va,
            share: Share::Half,
            grow: 0.0,
        }];
        va = a.filter(
            pa,
            Vec2::new(MAX, 0.0),
            MAX,
            &map,
            &fields,
            &oa,
            DT,
            t,
            |_| {},
        );
        vb = b.filter(
            pb,
            Vec2::new(-MAX, 0.0),
            MAX,
            &map,
            &fields,
            &ob,
            DT,
            t,
            |_| {},
        );
        pa += va * DT;
        pb += vb * DT;
        assert!((pa - pb).norm() >= 2.0 - 1e-9, "step {k}: {pa:?} {pb:?}");
    }
}

#[test]
fn a_ship_that_does_not_hear_us_is_avoided_as_a_moving_obstacle() {
    let (map, fields) = wall();
    let mut a = guard();
    let mut pa = Vec2::new(20.0, 20.0);
    let mut pb = Vec2::new(5.0, 20.0);
    let vb = Vec2::new(3.0, 0.0);
    // (Until it has pushed the ship against the shore, at about step 190.)
    for k in 0..150 {
        let o = [Other {
            pos: pb,
            vel: vb,
            share: Share::Full,
            grow: 0.0,
        }];
        let v = a.filter(
            pa,
            Vec2::zeros(),
            MAX,
            &map,
            &fields,
            &o,
            DT,
            k as f64 * DT,
            |_| {},
        );
        pa += v * DT;
        pb += vb * DT;
        assert!((pa - pb).norm() >= 2.0 - 1e-9, "step {k}: {pa:?} {pb:?}");
    }
}

#[test]
fn a_ship_that_does_not_hear_us_and_may_turn_at_any_time_is_avoided_at_its_worst() {
    let (map, fields) = wall();
    let mut a = guard();
    let mut pa = Vec2::new(20.0, 20.0);
    // The other zig-zags at full speed, towards and away, and never tells.
    let mut pb = Vec2::new(17.5, 20.0);
    // (Until it has pushed the ship against the shore.)
    for k in 0..100 {
        let o = [Other {
            pos: pb,
            vel: Vec2::zeros(),
            share: Share::Blind {
                speed: MAX * 2f64.sqrt(),
            },
            grow: 0.0,
        }];
        let v = a.filter(
            pa,
            Vec2::new(-1.0, 0.0),
            MAX,
            &map,
            &fields,
            &o,
            DT,
            k as f64 * DT,
            |_| {},
        );
        pa += v * DT;
        let toward = (pa - pb).normalize() * MAX;
        pb += if k % 3 == 0 { -toward } else { toward } * DT;
        assert!((pa - pb).norm() >= 2.0, "step {k}: {pa:?} {pb:?}");
    }
}

#[test]
fn engage_and_release_are_events_with_hysteresis_and_the_release_names_the_largest_correction() {
    let (map, fields) = wall();
    let mut g = guard();
    let p = Vec2::new(36.5, 20.0);
    let mut changes = Vec::new();
    // Pushing at the shore for 10 steps (acting each time), then away for 3 s.
    for k in 0..70 {
        let want = if k < 10 {
            Vec2::new(MAX, 0.0)
        } else {
            Vec2::new(-1.0, 0.0)
        };
        g.filter(p, want, MAX, &map, &fields, &[], DT, k as f64 * DT, |c| {
            changes.push((k, c))
        });
    }
    assert_eq!(changes.len(), 2, "{changes:?}");
    assert_eq!(changes[0], (0, Change::Engaged));
    let (k, Change::Released { max_correction }) = changes[1] else {
        panic!("{changes:?}")
    };
    // Released a second after the last correction (step 9).
    assert_eq!(k, 9 + 20);
    assert_eq!(max_correction, g.stats().max_correction);
    assert_eq!(g.stats().acting_steps, 10);
}

#[test]
fn with_no_velocity_keeping_every_barrier_it_keeps_clear_of_land_and_says_so() {
    let (map, fields) = wall();
    let mut g = guard();
    // Pinned between the shore and a ship that does not hear it, coming at it.
    let p = Vec2::new(36.5, 20.0);
    let other = [Other {
        pos: Vec2::new(34.3, 20.0),
        vel: Vec2::new(8.0, 0.0),
        share: Share::Full,
        grow: 0.0,
    }];
    let mut changes = Vec::new();
    let v = g.filter(p, Vec2::zeros(), MAX, &map, &fields, &other, DT, 0.0, |c| {
        changes.push(c)
    });
    assert!(changes.contains(&Change::Infeasible), "{changes:?}");
    assert!(land_distance(&map, p + v * DT) >= 3.0 - 1e-9);
}

#[test]
fn inside_the_disc_of_a_ship_unheard_for_a_while_it_moves_out_rather_than_forget_it() {
    // 10 m from where a ship was last sensed 1.5 s ago (it may be anywhere within 17 m):
    // no velocity keeps that barrier. The law wants to go straight at it; the ship backs
    // away as fast as its command allows, and says so.
    let (map, fields) = wall();
    let mut g = guard();
    let pos = Vec2::new(20.0, 10.0);
    let other = Other {
        pos: Vec2::new(20.0, 20.0),
        vel: Vec2::zeros(),
        share: Share::Blind {
            speed: MAX * 2f64.sqrt(),
        },
        grow: MAX * 2f64.sqrt() * 1.5,
    };
    let mut changes = Vec::new();
    let v = g.filter(
        pos,
        Vec2::new(0.0, MAX),
        MAX,
        &map,
        &fields,
        &[other],
        DT,
        0.0,
        |c| changes.push(c),
    );
    assert!(changes.contains(&Change::Infeasible), "{changes:?}");
    assert!(
        (v.y + MAX).abs() < 1e-6,
        "straight away at full speed: {v:?}"
    );
}
