//! Consensus laws: the basic algorithm of appendix B (eq. B.2) and Ren's consensus
//! tracking with relative deviations (eq. 3.10), in discrete time.

use crate::geometry::map::Vec2;

/// What a ship needs to know of one in-neighbour j for eq. 3.10. The leader appears as a
/// neighbour with zero deviation and rate, which makes its term
/// `a_i(n+1) [ξ̇^r - γ (ξ_i - δ_i - ξ^r)]` the same expression as the followers' terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeighbourState {
    /// a_ij > 0.
    pub weight: f64,
    pub pos: Vec2,
    pub vel: Vec2,
    pub dev: Vec2,
    pub dev_rate: Vec2,
}

/// Eq. 3.10 before saturation:
/// `u_i = δ̇_i + 1/η_i Σ_j a_ij { ξ̇_j - δ̇_j - γ [(ξ_i - ξ_j) - (δ_i - δ_j)] }`,
/// with η_i the sum of the weights of the neighbours given (so a caller that passes only
/// its live links gets η over the live links). Returns `None` with no neighbour.
pub fn tracking_input(
    pos: Vec2,
    dev: Vec2,
    dev_rate: Vec2,
    gamma: f64,
    neighbours: impl IntoIterator<Item = NeighbourState>,
) -> Option<Vec2> {
    let mut eta = 0.0;
    let mut sum = Vec2::zeros();
    for n in neighbours {
        eta += n.weight;
        sum += n.weight * (n.vel - n.dev_rate - gamma * ((pos - n.pos) - (dev - n.dev)));
    }
    (eta > 0.0).then(|| dev_rate + sum / eta)
}

/// Per-axis saturation |u_x|, |u_y| <= max.
pub fn saturate(u: Vec2, max: f64) -> Vec2 {
    u.map(|v| v.clamp(-max, max))
}

/// Eq. B.2, `u_i = -Σ_j a_ij (x_i - x_j)`, for scalar states (row i of the matrix; the
/// diagonal is ignored).
pub fn basic_input(i: usize, a: &[Vec<f64>], x: &[f64]) -> f64 {
    a[i].iter()
        .enumerate()
        .filter(|(j, _)| *j != i)
        .map(|(j, aij)| -aij * (x[i] - x[j]))
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Appendix B: six models, matrix B.3 (its off-diagonal part is the adjacency; the
    /// diagonal holds -η_i, i.e. B.3 is -L). Models 1 and 2 only listen to each other, so
    /// under forward Euler `x1 + x2` is conserved exactly and everyone converges to
    /// (0.1 + 0.3) / 2 = 0.2.
    ///
    /// Tolerance derivation: the error e = x - 0.2·1 evolves as e(k+1) = (I + hA) e(k).
    /// The eigenvalues of B.3 are 0 (the consensus mode), -2 (the 1-2 pair), and those of
    /// the {3,4,5,6} block [[-2,0,1,0],[0,-2,0,1],[1,1,-2,0],[0,0,1,-1]], whose
    /// characteristic polynomial is λ⁴+7λ³+17λ²+16λ+4 = (λ+2)²(λ²+3λ+1): -2, -2 and
    /// (-3 ± √5)/2, the slowest being -0.382. So |e(t)| ≲ C |e(0)| e^{-0.382 t}; with
    /// |e(0)| = 0.9 and t = 150 s (the thesis's settling time) e^{-0.382·150} ≈ 1e-25, so
    /// even a transient constant C of 1e10 leaves the error below 1e-12, the bound asserted
    /// (Euler with h = 0.01 maps each eigenvalue λ to 1 + hλ, which keeps the same rate to
    /// within 0.2 %).
    #[test]
    fn appendix_b_six_models_converge_to_the_average_of_the_root_pair() {
        let b3 = [
            [-1., 1., 0., 0., 0., 0.],
            [1., -1., 0., 0., 0., 0.],
            [1., 0., -2., 0., 1., 0.],
            [0., 1., 0., -2., 0., 1.],
            [0., 0., 1., 1., -2., 0.],
            [0., 0., 0., 0., 1., -1.],
        ];
        let a: Vec<Vec<f64>> = b3.iter().map(|r| r.to_vec()).collect();
        // The characteristic-polynomial bracket used in the derivation above.
        let slowest = (-3.0 + 5f64.sqrt()) / 2.0;
        let f = |l: f64| l.powi(4) + 7.0 * l.powi(3) + 17.0 * l * l + 16.0 * l + 4.0;
        assert!(f(slowest).abs() < 1e-12 && f(-2.0).abs() < 1e-12);
        let h = 0.01;
        let mut x = vec![0.1, 0.3, 0.5, 0.7, 0.9, 1.1];
        for _ in 0..(150.0 / h) as usize {
            let u: Vec<f64> = (0..6).map(|i| basic_input(i, &a, &x)).collect();
            x.iter_mut().zip(&u).for_each(|(xi, ui)| *xi += h * ui);
        }
        for (i, xi) in x.iter().enumerate() {
            assert!((xi - 0.2).abs() < 1e-12, "model {} at {xi}", i + 1);
        }
    }

    #[test]
    fn tracking_input_with_only_the_leader_is_feedforward_plus_error_feedback() {
        let leader = NeighbourState {
            weight: 1.0,
            pos: Vec2::new(10.0, 0.0),
            vel: Vec2::new(2.0, 0.0),
            dev: Vec2::zeros(),
            dev_rate: Vec2::zeros(),
        };
        let u = tracking_input(
            Vec2::new(7.0, 1.0),
            Vec2::new(-2.0, 0.0),
            Vec2::zeros(),
            0.5,
            [leader],
        )
        .unwrap();
        // ξ̇^r - γ (ξ_i - δ_i - ξ^r) = (2,0) - 0.5 * ((7,1) - (-2,0) - (10,0)) = (2.5, -0.5)
        assert!((u - Vec2::new(2.5, -0.5)).norm() < 1e-12);
        assert_eq!(
            tracking_input(Vec2::zeros(), Vec2::zeros(), Vec2::zeros(), 1.0, []),
            None
        );
    }

    #[test]
    fn saturation_is_per_axis() {
        assert_eq!(saturate(Vec2::new(10.0, -9.0), 8.0), Vec2::new(8.0, -8.0));
        assert_eq!(saturate(Vec2::new(1.0, -2.0), 8.0), Vec2::new(1.0, -2.0));
    }
}
