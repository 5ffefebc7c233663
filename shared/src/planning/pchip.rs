//! Monotone piecewise cubic Hermite interpolation, matching MATLAB's `pchip`.
//!
//! The interpolant is a C¹ piecewise cubic through the data points whose
//! slopes are chosen to preserve the shape of the data (Fritsch & Carlson,
//! 1980): it is monotone wherever the data are monotone and never overshoots
//! the data on any interval. The slopes are exactly those of MATLAB's
//! `pchip`:
//!
//! - at an interior point where the two neighbouring secants `δ₁`, `δ₂` have
//!   the same strict sign, the weighted harmonic mean of Fritsch & Butland
//!   (1984), `(w₁ + w₂) / d = w₁ / δ₁ + w₂ / δ₂` with `w₁ = 2h₂ + h₁` and
//!   `w₂ = h₂ + 2h₁` (`h₁`, `h₂` the interval widths to the left and right);
//!   otherwise (a local extremum or a flat secant) the slope is zero;
//! - at each end, the one-sided three-point estimate
//!   `((2h₁ + h₂)δ₁ − h₁δ₂) / (h₁ + h₂)`, set to zero if its sign differs from
//!   `δ₁`, and limited to `3δ₁` if the secants change sign and it exceeds
//!   that in magnitude;
//! - with only two points, the straight line through them.

/// Why a [`Pchip`] could not be built from the given data.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PchipError {
    /// Fewer than two data points were given.
    #[error("pchip needs at least 2 points, got {got}")]
    TooFewPoints {
        /// Number of points given.
        got: usize,
    },
    /// `xs` and `ys` have different lengths.
    #[error("pchip xs and ys differ in length: {xs} xs, {ys} ys")]
    LengthMismatch {
        /// Length of `xs`.
        xs: usize,
        /// Length of `ys`.
        ys: usize,
    },
    /// `xs[index]` is not strictly greater than `xs[index - 1]`.
    #[error("pchip xs must be strictly increasing, but xs[{index}] <= xs[{}]", index.saturating_sub(1))]
    NotIncreasing {
        /// Index of the first offending abscissa.
        index: usize,
    },
    /// `xs[index]` or `ys[index]` is NaN or infinite, or the secant slope
    /// from point `index - 1` to point `index` overflows to infinity.
    #[error("pchip data at index {index} is not finite (or its secant slope overflows)")]
    NotFinite {
        /// Index of the first offending point.
        index: usize,
    },
}

/// A shape-preserving piecewise cubic Hermite interpolant (MATLAB `pchip`).
#[derive(Debug, Clone)]
pub struct Pchip {
    /// Strictly increasing abscissae, at least two.
    xs: Vec<f64>,
    /// Ordinates, one per abscissa.
    ys: Vec<f64>,
    /// Derivative of the interpolant at each abscissa.
    slopes: Vec<f64>,
}

impl Pchip {
    /// Builds the interpolant through the points `(xs[i], ys[i])`.
    ///
    /// `xs` must be strictly increasing, every value must be finite, and at
    /// least two points are needed (two points give the straight line between
    /// them). Checks are made in the order: lengths, count, finiteness,
    /// ordering, and the first failure is reported.
    ///
    /// # Errors
    ///
    /// - [`PchipError::LengthMismatch`] if `xs.len() != ys.len()`;
    /// - [`PchipError::TooFewPoints`] if fewer than two points are given;
    /// - [`PchipError::NotFinite`] if any value is NaN or infinite, or a
    ///   secant slope overflows (e.g. `ys` spanning most of the `f64` range);
    /// - [`PchipError::NotIncreasing`] if `xs` is not strictly increasing.
    pub fn new(xs: &[f64], ys: &[f64]) -> Result<Pchip, PchipError> {
        if xs.len() != ys.len() {
            return Err(PchipError::LengthMismatch {
                xs: xs.len(),
                ys: ys.len(),
            });
        }
        let n = xs.len();
        if n < 2 {
            return Err(PchipError::TooFewPoints { got: n });
        }
        if let Some(index) = xs
            .iter()
            .zip(ys)
            .position(|(x, y)| !x.is_finite() || !y.is_finite())
        {
            return Err(PchipError::NotFinite { index });
        }
        if let Some(i) = xs.windows(2).position(|w| w[1] <= w[0]) {
            return Err(PchipError::NotIncreasing { index: i + 1 });
        }

        let h: Vec<f64> = xs.windows(2).map(|w| w[1] - w[0]).collect();
        let del: Vec<f64> = ys
            .windows(2)
            .zip(&h)
            .map(|(w, hk)| (w[1] - w[0]) / hk)
            .collect();
        if let Some(i) = h
            .iter()
            .zip(&del)
            .position(|(hk, dk)| !hk.is_finite() || !dk.is_finite())
        {
            return Err(PchipError::NotFinite { index: i + 1 });
        }

        let slopes = slopes(&h, &del);
        Ok(Pchip {
            xs: xs.to_vec(),
            ys: ys.to_vec(),
            slopes,
        })
    }

    /// Value of the interpolant at `x`.
    ///
    /// `x` is clamped to [`x_range`](Self::x_range): below the first point
    /// the first ordinate is returned, above the last point the last one (no
    /// extrapolation). At a data point the data value is returned exactly.
    /// A NaN `x` gives NaN.
    #[must_use]
    pub fn eval(&self, x: f64) -> f64 {
        match self.locate(x) {
            Located::Nan => f64::NAN,
            Located::Last => self.ys[self.ys.len() - 1],
            Located::Inside { k, s } => {
                let (h, dy, d0, d1) = self.interval(k);
                let r = 1.0 - s;
                // Cubic Hermite basis, written so that s = 0 gives y_k exactly.
                self.ys[k] + s * s * (3.0 - 2.0 * s) * dy + h * s * r * (r * d0 - s * d1)
            }
        }
    }

    /// Derivative `dy/dx` of the interpolant at `x`.
    ///
    /// `x` is clamped to [`x_range`](Self::x_range) exactly as in
    /// [`eval`](Self::eval), so outside the range this is the one-sided
    /// derivative at the nearer end point. At a data point it is the slope
    /// chosen there. A NaN `x` gives NaN.
    #[must_use]
    pub fn derivative(&self, x: f64) -> f64 {
        match self.locate(x) {
            Located::Nan => f64::NAN,
            Located::Last => self.slopes[self.slopes.len() - 1],
            Located::Inside { k, s } => {
                let (h, dy, d0, d1) = self.interval(k);
                let r = 1.0 - s;
                6.0 * s * r * (dy / h) + r * (1.0 - 3.0 * s) * d0 + s * (3.0 * s - 2.0) * d1
            }
        }
    }

    /// The interval `(first x, last x)` covered by the data.
    #[must_use]
    pub fn x_range(&self) -> (f64, f64) {
        (self.xs[0], self.xs[self.xs.len() - 1])
    }

    /// Finds the interval holding the clamped `x` by binary search.
    fn locate(&self, x: f64) -> Located {
        if x.is_nan() {
            return Located::Nan;
        }
        let (lo, hi) = self.x_range();
        if x >= hi {
            return Located::Last;
        }
        let x = if x < lo { lo } else { x };
        // Number of knots <= x is at least 1 (xs[0] <= x) and at most n - 1
        // (x < xs[n - 1]), so k is a valid interval index.
        let k = self
            .xs
            .partition_point(|&xi| xi <= x)
            .saturating_sub(1)
            .min(self.xs.len() - 2);
        let h = self.xs[k + 1] - self.xs[k];
        Located::Inside {
            k,
            s: (x - self.xs[k]) / h,
        }
    }

    /// Width `h`, rise `dy` and end slopes `d0`, `d1` of interval `k`.
    /// (The constructor checked that `h` and `dy / h` are finite.)
    fn interval(&self, k: usize) -> (f64, f64, f64, f64) {
        (
            self.xs[k + 1] - self.xs[k],
            self.ys[k + 1] - self.ys[k],
            self.slopes[k],
            self.slopes[k + 1],
        )
    }
}

/// Where an abscissa falls.
enum Located {
    /// The abscissa is NaN.
    Nan,
    /// At or beyond the last data point.
    Last,
    /// On interval `k`, at fraction `s` in `[0, 1)` of its width.
    Inside { k: usize, s: f64 },
}

/// MATLAB-style sign: -1, 0 or 1.
fn sign(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// MATLAB `pchip` slopes from interval widths `h` and secants `del`
/// (both of length `n - 1 >= 1`).
fn slopes(h: &[f64], del: &[f64]) -> Vec<f64> {
    let m = del.len();
    let n = m + 1;
    if m == 1 {
        return vec![del[0]; 2];
    }
    let mut d = vec![0.0; n];
    for k in 0..m - 1 {
        let (d1, d2) = (del[k], del[k + 1]);
        if sign(d1) * sign(d2) > 0.0 {
            let (h1, h2) = (h[k], h[k + 1]);
            let hs = h1 + h2;
            let w1 = (h1 + hs) / (3.0 * hs);
            let w2 = (hs + h2) / (3.0 * hs);
            let dmax = d1.abs().max(d2.abs());
            let dmin = d1.abs().min(d2.abs());
            d[k + 1] = dmin / (w1 * (d1 / dmax) + w2 * (d2 / dmax));
        }
    }
    d[0] = end_slope(h[0], h[1], del[0], del[1]);
    d[n - 1] = end_slope(h[m - 1], h[m - 2], del[m - 1], del[m - 2]);
    d
}

/// MATLAB `pchipend`: shape-preserving one-sided three-point end slope.
fn end_slope(h1: f64, h2: f64, del1: f64, del2: f64) -> f64 {
    let d = ((2.0 * h1 + h2) * del1 - h1 * del2) / (h1 + h2);
    if sign(d) != sign(del1) {
        0.0
    } else if sign(del1) != sign(del2) && d.abs() > (3.0 * del1).abs() {
        3.0 * del1
    } else {
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_xs(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
        let mut x = rng.gen_range(-10.0..10.0);
        (0..n)
            .map(|_| {
                x += rng.gen_range(0.05..3.0);
                x
            })
            .collect()
    }

    #[test]
    fn interpolates_every_data_point_exactly() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..200 {
            let n = rng.gen_range(2..20);
            let xs = random_xs(&mut rng, n);
            let ys: Vec<f64> = (0..n).map(|_| rng.gen_range(-5.0..5.0)).collect();
            let p = Pchip::new(&xs, &ys).expect("valid data");
            for (x, y) in xs.iter().zip(&ys) {
                assert_eq!(p.eval(*x), *y);
            }
        }
    }

    #[test]
    fn monotone_data_gives_monotone_output_on_dense_samples() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for trial in 0..100 {
            let n = rng.gen_range(2..15);
            let xs = random_xs(&mut rng, n);
            let increasing = trial % 2 == 0;
            let mut y = 0.0;
            let ys: Vec<f64> = (0..n)
                .map(|_| {
                    // Include flat steps (zero increments) on purpose.
                    let step = if rng.gen_bool(0.2) {
                        0.0
                    } else {
                        rng.gen_range(0.0..4.0)
                    };
                    y += if increasing { step } else { -step };
                    y
                })
                .collect();
            let p = Pchip::new(&xs, &ys).expect("valid data");
            let (lo, hi) = p.x_range();
            let samples = 2000;
            let mut prev = p.eval(lo);
            for i in 1..=samples {
                let x = lo + (hi - lo) * i as f64 / samples as f64;
                let v = p.eval(x);
                let tol = 1e-12 * (1.0 + v.abs());
                if increasing {
                    assert!(v >= prev - tol, "trial {trial}: decreased at x={x}");
                } else {
                    assert!(v <= prev + tol, "trial {trial}: increased at x={x}");
                }
                prev = v;
            }
        }
    }

    #[test]
    fn step_data_does_not_overshoot() {
        let xs = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];
        let ys = [0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0];
        let p = Pchip::new(&xs, &ys).expect("valid data");
        for i in 0..=7000 {
            let x = i as f64 / 1000.0;
            let v = p.eval(x);
            assert!((0.0..=1.0).contains(&v), "overshoot {v} at x={x}");
            // Flat parts stay exactly flat.
            if x <= 2.0 {
                assert_eq!(v, 0.0, "x={x}");
            }
            if x >= 3.0 {
                assert_eq!(v, 1.0, "x={x}");
            }
        }
    }

    #[test]
    fn output_stays_between_neighbouring_data_values_on_every_interval() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..200 {
            let n = rng.gen_range(2..12);
            let xs = random_xs(&mut rng, n);
            let ys: Vec<f64> = (0..n).map(|_| rng.gen_range(-5.0..5.0)).collect();
            let p = Pchip::new(&xs, &ys).expect("valid data");
            for k in 0..n - 1 {
                let (lo, hi) = (ys[k].min(ys[k + 1]), ys[k].max(ys[k + 1]));
                let tol = 1e-12 * (1.0 + lo.abs().max(hi.abs()));
                for i in 0..=100 {
                    let x = xs[k] + (xs[k + 1] - xs[k]) * i as f64 / 100.0;
                    let v = p.eval(x);
                    assert!(v >= lo - tol && v <= hi + tol, "{v} outside [{lo}, {hi}]");
                }
            }
        }
    }

    #[test]
    fn linear_data_is_reproduced_with_constant_derivative() {
        let xs = [-2.0, -1.5, 0.0, 0.25, 3.0, 7.0];
        let ys: Vec<f64> = xs.iter().map(|x| 2.5 * x - 1.0).collect();
        let p = Pchip::new(&xs, &ys).expect("valid data");
        for i in 0..=900 {
            let x = -2.0 + i as f64 / 100.0;
            assert!((p.eval(x) - (2.5 * x - 1.0)).abs() < 1e-12, "x={x}");
            assert!((p.derivative(x) - 2.5).abs() < 1e-12, "x={x}");
        }
    }

    #[test]
    fn two_points_give_a_straight_line() {
        let p = Pchip::new(&[1.0, 3.0], &[10.0, 4.0]).expect("valid data");
        assert_eq!(p.x_range(), (1.0, 3.0));
        assert_eq!(p.eval(1.0), 10.0);
        assert_eq!(p.eval(2.0), 7.0);
        assert_eq!(p.eval(1.5), 8.5);
        assert_eq!(p.eval(3.0), 4.0);
        assert_eq!(p.derivative(1.2), -3.0);
        assert_eq!(p.derivative(3.0), -3.0);
    }

    #[test]
    fn eval_and_derivative_clamp_outside_the_range() {
        let p = Pchip::new(&[0.0, 1.0, 2.0], &[0.0, 1.0, 4.0]).expect("valid data");
        assert_eq!(p.eval(-5.0), 0.0);
        assert_eq!(p.eval(f64::NEG_INFINITY), 0.0);
        assert_eq!(p.eval(9.0), 4.0);
        assert_eq!(p.eval(f64::INFINITY), 4.0);
        assert_eq!(p.derivative(-5.0), p.derivative(0.0));
        assert_eq!(p.derivative(9.0), p.derivative(2.0));
        assert!(p.eval(f64::NAN).is_nan());
        assert!(p.derivative(f64::NAN).is_nan());
    }

    /// x = [1 2 3 4 5], y = [1 2 1 3 0]. Secants are [1 -1 2 -3]: they
    /// alternate in sign, so every interior slope is 0. End slopes:
    /// d1 = ((2+1)*1 - 1*(-1))/2 = 2 (same sign as δ1, |2| <= 3), and
    /// d5 = ((2+1)*(-3) - 1*2)/2 = -5.5 (same sign as δ4, |5.5| <= 9).
    /// Then on [1,2]: c = 3-4-0 = -1, b = 2-2+0 = 0, y(1.5) = 1 + .5(2 - .5) = 1.75;
    /// on [2,3] and [3,4] zero end slopes give the midpoint average;
    /// on [4,5]: c = -9-0+5.5 = -3.5, b = 0+6-5.5 = 0.5,
    /// y(4.5) = 3 + .25(-3.5 + .25) = 2.1875. All dyadic, so exact in f64.
    #[test]
    fn matches_hand_derived_matlab_pchip_values() {
        let p =
            Pchip::new(&[1.0, 2.0, 3.0, 4.0, 5.0], &[1.0, 2.0, 1.0, 3.0, 0.0]).expect("valid data");
        assert_eq!(p.slopes, vec![2.0, 0.0, 0.0, 0.0, -5.5]);
        assert_eq!(p.eval(1.5), 1.75);
        assert_eq!(p.eval(2.5), 1.5);
        assert_eq!(p.eval(3.5), 2.0);
        assert_eq!(p.eval(4.5), 2.1875);
        assert_eq!(p.derivative(1.0), 2.0);
        assert_eq!(p.derivative(3.0), 0.0);
        assert_eq!(p.derivative(5.0), -5.5);
    }

    /// x = [0 1 3], y = [0 1 5]: h = [1 2], δ = [1 2].
    /// Interior: (w1 + w2)/d = w1/δ1 + w2/δ2 with w1 = 2h2 + h1 = 5,
    /// w2 = h2 + 2h1 = 4: 9/d = 5 + 2, d = 9/7.
    /// Ends: d1 = ((2+2)*1 - 1*2)/3 = 2/3, d3 = ((4+1)*2 - 2*1)/3 = 8/3.
    #[test]
    fn slopes_follow_weighted_harmonic_mean_and_three_point_ends() {
        let p = Pchip::new(&[0.0, 1.0, 3.0], &[0.0, 1.0, 5.0]).expect("valid data");
        let expected = [2.0 / 3.0, 9.0 / 7.0, 8.0 / 3.0];
        for (got, want) in p.slopes.iter().zip(expected) {
            assert!((got - want).abs() < 1e-15, "{got} vs {want}");
        }
    }

    #[test]
    fn end_slope_is_zeroed_when_its_sign_differs_from_the_end_secant() {
        // δ = [1, 10], h = [1, 1]: (3*1 - 10)/2 = -3.5 has the wrong sign.
        let p = Pchip::new(&[0.0, 1.0, 2.0], &[0.0, 1.0, 11.0]).expect("valid data");
        assert_eq!(p.slopes[0], 0.0);
    }

    #[test]
    fn end_slope_is_limited_to_three_secants_when_secants_change_sign() {
        // h = [1, 10], δ = [1, -1]: ((2+10)*1 - 1*(-1))/11 = 13/11 < 3, kept.
        let kept = Pchip::new(&[0.0, 1.0, 11.0], &[0.0, 1.0, -9.0]).expect("valid data");
        assert!((kept.slopes[0] - 13.0 / 11.0).abs() < 1e-15);
        // h = [10, 1], δ = [1, -100]: ((20+1)*1 - 10*(-100))/11 = 1021/11 > 3, limited.
        let limited = Pchip::new(&[0.0, 10.0, 11.0], &[0.0, 10.0, -90.0]).expect("valid data");
        assert_eq!(limited.slopes[0], 3.0);
    }

    #[test]
    fn derivative_matches_finite_difference_of_eval() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for _ in 0..100 {
            let n = rng.gen_range(2..12);
            let xs = random_xs(&mut rng, n);
            let ys: Vec<f64> = (0..n).map(|_| rng.gen_range(-5.0..5.0)).collect();
            let p = Pchip::new(&xs, &ys).expect("valid data");
            for k in 0..n - 1 {
                let (a, b) = (xs[k], xs[k + 1]);
                for _ in 0..5 {
                    // Stay away from the knots so both samples are on one cubic.
                    let x = rng.gen_range(a + 0.1 * (b - a)..b - 0.1 * (b - a));
                    let eps = 1e-6;
                    let fd = (p.eval(x + eps) - p.eval(x - eps)) / (2.0 * eps);
                    let d = p.derivative(x);
                    assert!((fd - d).abs() < 1e-5 * (1.0 + d.abs()), "{fd} vs {d}");
                }
            }
        }
    }

    #[test]
    fn derivative_is_continuous_across_knots() {
        let xs = [0.0, 1.0, 2.5, 3.0, 6.0];
        let ys = [1.0, 3.0, 4.0, 2.0, 2.5];
        let p = Pchip::new(&xs, &ys).expect("valid data");
        for &x in &xs[1..4] {
            let left = p.derivative(x - 1e-9);
            let right = p.derivative(x + 1e-9);
            assert!((left - right).abs() < 1e-6, "at {x}: {left} vs {right}");
        }
    }

    #[test]
    fn extreme_but_accepted_inputs_give_finite_results() {
        let cases: [(&[f64], &[f64]); 3] = [
            (&[-1e300, 0.0, 1e300], &[0.0, 1e300, -1e300]),
            (
                &[0.0, 1e-300, 2e-300, 3e-300],
                &[0.0, 1e-300, 1e-300, 5e-300],
            ),
            (&[0.0, 1.0, 2.0], &[1e307, -1e307, 1e307]),
        ];
        for (xs, ys) in cases {
            let p = Pchip::new(xs, ys).expect("accepted data");
            let (lo, hi) = p.x_range();
            for i in 0..=1000 {
                let x = lo + (hi - lo) * (i as f64 / 1000.0);
                assert!(p.eval(x).is_finite(), "eval at {x}");
                assert!(p.derivative(x).is_finite(), "derivative at {x}");
            }
            for (x, y) in xs.iter().zip(ys) {
                assert_eq!(p.eval(*x), *y);
            }
        }
    }

    #[test]
    fn bad_inputs_are_rejected_with_specific_errors() {
        assert_eq!(
            Pchip::new(&[0.0, 1.0], &[0.0]).unwrap_err(),
            PchipError::LengthMismatch { xs: 2, ys: 1 }
        );
        assert_eq!(
            Pchip::new(&[], &[]).unwrap_err(),
            PchipError::TooFewPoints { got: 0 }
        );
        assert_eq!(
            Pchip::new(&[1.0], &[2.0]).unwrap_err(),
            PchipError::TooFewPoints { got: 1 }
        );
        assert_eq!(
            Pchip::new(&[0.0, 1.0, 1.0], &[0.0, 1.0, 2.0]).unwrap_err(),
            PchipError::NotIncreasing { index: 2 }
        );
        assert_eq!(
            Pchip::new(&[0.0, 2.0, 1.0], &[0.0, 1.0, 2.0]).unwrap_err(),
            PchipError::NotIncreasing { index: 2 }
        );
        assert_eq!(
            Pchip::new(&[0.0, f64::NAN, 1.0], &[0.0, 1.0, 2.0]).unwrap_err(),
            PchipError::NotFinite { index: 1 }
        );
        assert_eq!(
            Pchip::new(&[0.0, 1.0, 2.0], &[0.0, 1.0, f64::INFINITY]).unwrap_err(),
            PchipError::NotFinite { index: 2 }
        );
        assert_eq!(
            Pchip::new(&[0.0, 1.0], &[-f64::MAX, f64::MAX]).unwrap_err(),
            PchipError::NotFinite { index: 1 }
        );
        assert_eq!(
            Pchip::new(&[-f64::MAX, f64::MAX], &[0.0, 1.0]).unwrap_err(),
            PchipError::NotFinite { index: 1 }
        );
        let message = PchipError::NotIncreasing { index: 2 }.to_string();
        assert!(message.contains("xs[2]"), "{message}");
    }
}
