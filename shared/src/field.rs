//! Potential fields of the thesis (appendix E-2): attractive, repulsive, their gradients,
//! and sampling at any world position.
//!
//! - attractive: `U_att(q) = k_att * |q - goal|^2` (E-2 folds the 1/2 of eq. 3.1 into k_att),
//!   force `-grad U_att = -2 k_att (q - goal)`, analytic.
//! - repulsive: `U_rep(q) = k_rep * (1/(d/s + 1) - 1/d0)^2` where `d` is the distance to
//!   land in metres, zero once `d/s + 1 > d0`, i.e. beyond the influence distance
//!   `s * (d0 - 1)`. The `+1` keeps it finite on land (eq. 3.6 in E-2's regularised form).
//!   Its gradient is taken by central differences on the grid (MATLAB `gradient`) and
//!   sampled bilinearly.

use crate::edt;
use crate::map::{Grid, GridMap, Vec2};

/// Potential-field parameters; `Default` gives the thesis values (appendix E-2).
///
/// Deserialised straight from its scenario section (`#[serde(default)]`: a missing key
/// takes the value of `Default`); `scenario` validates it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PotentialParams {
    /// Attractive gain k_att (E-2: `nu1 = 0.20 * 0.008`).
    pub k_att: f64,
    /// Repulsive gain k_rep (E-2: `nu = 350`).
    pub k_rep: f64,
    /// Distance scale s in metres (E-2: `d2 = d/50 + 1`).
    pub scale: f64,
    /// Influence parameter d0 (E-2: 2), dimensionless: influence distance is `s * (d0 - 1)`.
    pub d0: f64,
}

impl Default for PotentialParams {
    fn default() -> Self {
        Self {
            k_att: 0.20 * 0.008,
            k_rep: 350.0,
            scale: 50.0,
            d0: 2.0,
        }
    }
}

impl PotentialParams {
    /// Distance from land, in metres, beyond which the repulsive potential is zero.
    pub fn influence_distance(&self) -> f64 {
        self.scale * (self.d0 - 1.0)
    }

    /// Repulsive potential at a distance `d` (metres) from land.
    pub fn repulsive(&self, d: f64) -> f64 {
        let d2 = d / self.scale + 1.0;
        // Also zero for d = +inf (no land) and NaN.
        if d2.is_nan() || d2 > self.d0 {
            return 0.0;
        }
        let v = 1.0 / d2 - 1.0 / self.d0;
        self.k_rep * v * v
    }

    /// Attractive potential at `q` towards `goal`.
    pub fn attractive(&self, q: Vec2, goal: Vec2) -> f64 {
        self.k_att * (q - goal).norm_squared()
    }

    /// Attractive force `-grad U_att` at `q`.
    pub fn attractive_force(&self, q: Vec2, goal: Vec2) -> Vec2 {
        -2.0 * self.k_att * (q - goal)
    }
}

/// Fields precomputed for one map: distance to land, repulsive potential and force.
#[derive(Debug, Clone)]
pub struct Fields {
    pub params: PotentialParams,
    /// Distance to the nearest land cell in metres (0 on land, +inf when there is no land).
    pub distance: Grid,
    /// Repulsive potential U_rep per cell.
    pub repulsive: Grid,
    /// Repulsive force `-grad U_rep`, x component.
    force_x: Grid,
    /// Repulsive force `-grad U_rep`, y component.
    force_y: Grid,
}

impl Fields {
    /// Distance transform of the map, then the repulsive potential and its force.
    pub fn new(map: &GridMap, params: PotentialParams) -> Self {
        let (rows, cols, res) = (map.rows(), map.cols(), map.resolution());
        let distance = Grid {
            rows,
            cols,
            resolution: res,
            data: edt::distance_transform(map.land(), rows, cols, res),
        };
        let repulsive = Grid {
            rows,
            cols,
            resolution: res,
            data: distance.data.iter().map(|&d| params.repulsive(d)).collect(),
        };
        let (mut force_x, mut force_y) = repulsive.gradient();
        force_x.data.iter_mut().for_each(|v| *v = -*v);
        force_y.data.iter_mut().for_each(|v| *v = -*v);
        Self {
            params,
            distance,
            repulsive,
            force_x,
            force_y,
        }
    }

    /// Repulsive force vector at a world position (bilinear).
    pub fn repulsive_force(&self, q: Vec2) -> Vec2 {
        Vec2::new(self.force_x.sample(q), self.force_y.sample(q))
    }

    /// Total force (attractive + repulsive) at a world position.
    pub fn total_force(&self, q: Vec2, goal: Vec2) -> Vec2 {
        self.params.attractive_force(q, goal) + self.repulsive_force(q)
    }

    /// Distance to land at a world position (bilinear between cell centres).
    pub fn clearance(&self, q: Vec2) -> f64 {
        self.distance.sample(q)
    }

    /// Total potential per cell (attractive + repulsive), image order.
    pub fn total_potential(&self, map: &GridMap, goal: Vec2) -> Grid {
        let mut data = self.repulsive.data.clone();
        for r in 0..map.rows() {
            for c in 0..map.cols() {
                data[r * map.cols() + c] += self.params.attractive(map.centre(r, c), goal);
            }
        }
        Grid {
            data,
            ..self.repulsive.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::Obstacle;

    #[test]
    fn thesis_defaults_give_a_fifty_metre_influence_and_finite_value_on_land() {
        let p = PotentialParams::default();
        assert!((p.influence_distance() - 50.0).abs() < 1e-12);
        assert!((p.repulsive(0.0) - 350.0 * 0.25).abs() < 1e-12);
        assert_eq!(p.repulsive(50.0), 0.0);
        assert_eq!(p.repulsive(60.0), 0.0);
        assert_eq!(p.repulsive(f64::INFINITY), 0.0);
        assert!(p.repulsive(10.0) > p.repulsive(20.0));
    }

    #[test]
    fn repulsive_force_points_away_from_land_and_vanishes_far_away() {
        // Land in the bottom 20 m of a 100 m x 200 m map.
        let map = GridMap::from_obstacles(
            100.0,
            200.0,
            1.0,
            &[Obstacle::Rect {
                min: Vec2::new(0.0, 0.0),
                max: Vec2::new(100.0, 20.0),
            }],
        )
        .unwrap();
        let f = Fields::new(&map, PotentialParams::default());
        let near = f.repulsive_force(Vec2::new(50.0, 30.0));
        assert!(near.y > 0.0 && near.x.abs() < 1e-9, "{near:?}");
        let far = f.repulsive_force(Vec2::new(50.0, 150.0));
        assert_eq!(far, Vec2::zeros());
        // Analytic check of the magnitude at d = 10 m: dU/dd = -2 k (1/d2 - 1/d0) / d2^2 / s.
        let q = Vec2::new(50.0, 30.5); // cell centre 10 m above the land edge's centre
        let d = f.clearance(q);
        let p = f.params;
        let d2 = d / p.scale + 1.0;
        let expected = 2.0 * p.k_rep * (1.0 / d2 - 1.0 / p.d0) / (d2 * d2) / p.scale;
        let got = f.repulsive_force(q).y;
        assert!(
            (got - expected).abs() / expected < 0.01,
            "{got} vs {expected}"
        );
    }

    #[test]
    fn attractive_force_pulls_towards_the_goal() {
        let p = PotentialParams::default();
        let f = p.attractive_force(Vec2::new(0.0, 0.0), Vec2::new(10.0, 0.0));
        assert!((f.x - 2.0 * p.k_att * 10.0).abs() < 1e-12 && f.y == 0.0);
    }
}
