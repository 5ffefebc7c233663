//! The nearest velocity to a wanted one inside a set of half-planes `a·v <= b`: a
//! two-dimensional quadratic programme solved incrementally (as Seidel's linear programme
//! is), exact, allocation-free and deterministic (the constraints are taken in the order
//! given, so every transport computes the same bits).

use crate::geometry::map::Vec2;

/// One constraint `a·v <= b` with `|a| = 1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HalfPlane {
    pub a: Vec2,
    pub b: f64,
}

impl HalfPlane {
    /// How far `v` lies outside (positive) or inside (negative or zero).
    pub fn excess(&self, v: Vec2) -> f64 {
        self.a.dot(&v) - self.b
    }
}

/// A little room for rounding: a point this far outside a plane it was put on counts as
/// on it.
pub(crate) const EPS: f64 = 1e-9;

/// The point of every half-plane nearest to `want`, or `None` when they have no common
/// point. When `want` satisfies them all it is returned as it is, bit for bit.
///
/// If the optimum over the first i planes breaks plane i, the optimum over the first
/// i + 1 lies on plane i's line (the objective is strictly convex), where it is a
/// one-dimensional problem: the projection of `want` on the line, clamped to the interval
/// the earlier planes leave. O(m²) in the worst case for m planes.
pub fn nearest(want: Vec2, planes: &[HalfPlane]) -> Option<Vec2> {
    let mut v = want;
    for (i, p) in planes.iter().enumerate() {
        if p.excess(v) <= EPS {
            continue;
        }
        // The line a·v = b: a point on it and its direction.
        let origin = p.a * p.b;
        let dir = Vec2::new(-p.a.y, p.a.x);
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for q in &planes[..i] {
            // q.a·(origin + t dir) <= q.b
            let slope = q.a.dot(&dir);
            let room = q.b - q.a.dot(&origin);
            if slope.abs() < 1e-12 {
                if room < -EPS {
                    return None;
                }
                continue;
            }
            let t = room / slope;
            if slope > 0.0 {
                hi = hi.min(t);
            } else {
                lo = lo.max(t);
            }
        }
        if lo > hi + EPS {
            return None;
        }
        let t = (want - origin).dot(&dir).clamp(lo, hi.max(lo));
        v = origin + dir * t;
    }
    Some(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(ax: f64, ay: f64, b: f64) -> HalfPlane {
        let a = Vec2::new(ax, ay);
        let n = a.norm();
        HalfPlane { a: a / n, b: b / n }
    }

    #[test]
    fn a_feasible_wish_comes_back_bit_for_bit() {
        let want = Vec2::new(-0.0, 1.0 / 3.0);
        let got = nearest(want, &[plane(1.0, 0.0, 5.0), plane(0.0, 1.0, 5.0)]).unwrap();
        assert_eq!(got.x.to_bits(), want.x.to_bits());
        assert_eq!(got.y.to_bits(), want.y.to_bits());
    }

    #[test]
    fn one_broken_plane_projects_onto_it() {
        let got = nearest(Vec2::new(3.0, 2.0), &[plane(1.0, 0.0, 1.0)]).unwrap();
        assert!((got - Vec2::new(1.0, 2.0)).norm() < 1e-12);
    }

    #[test]
    fn two_broken_planes_meet_at_their_corner() {
        let planes = [plane(1.0, 0.0, 1.0), plane(0.0, 1.0, 1.0)];
        let got = nearest(Vec2::new(3.0, 3.0), &planes).unwrap();
        assert!((got - Vec2::new(1.0, 1.0)).norm() < 1e-12);
    }

    #[test]
    fn planes_with_no_common_point_are_infeasible() {
        let planes = [plane(1.0, 0.0, -1.0), plane(-1.0, 0.0, -1.0)];
        assert_eq!(nearest(Vec2::new(0.0, 0.0), &planes), None);
    }

    /// Against brute force over a fine grid on random sets of planes that all hold the
    /// origin: the result is feasible and no grid point inside is nearer.
    #[test]
    fn the_result_is_the_nearest_feasible_point_on_random_sets() {
        let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..60 {
            let m = 1 + (rnd() * 8.0) as usize;
            let planes: Vec<HalfPlane> = (0..m)
                .map(|_| {
                    let th = rnd() * std::f64::consts::TAU;
                    HalfPlane {
                        a: Vec2::new(th.cos(), th.sin()),
                        b: rnd() * 2.0,
                    }
                })
                .collect();
            let want = Vec2::new(rnd() * 8.0 - 4.0, rnd() * 8.0 - 4.0);
            let got = nearest(want, &planes).expect("the origin is inside");
            assert!(planes.iter().all(|p| p.excess(got) <= 1e-7), "{got:?}");
            let best = (got - want).norm();
            for i in -80..=80 {
                for j in -80..=80 {
                    let v = Vec2::new(i as f64 * 0.05, j as f64 * 0.05);
                    if planes.iter().all(|p| p.excess(v) <= 0.0) {
                        assert!(
                            (v - want).norm() >= best - 1e-9,
                            "{v:?} nearer than {got:?}"
                        );
                    }
                }
            }
        }
    }
}
