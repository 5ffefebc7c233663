//! Fossen's 3-DOF manoeuvring model (surge, sway, yaw) of a twin-propeller hull, and the
//! Otter USV's published parameters.
//!
//! Frames: the world is x east, y north, heading ψ counter-clockwise from +x; the body is
//! x forward, y to port, yaw rate r counter-clockwise. Fossen writes the model with y to
//! starboard and z down; for a hull symmetric about its centre line (y_g = 0) the
//! reflection flips v, r and N together and leaves every matrix below as published.
//!
//! M ν̇_r + C(ν_r) ν_r + D(ν_r) ν_r = τ, ν = ν_r + ν_c, with ν_c the current in the body
//! frame (a constant, irrotational current: Fossen 2021, section 10.3, so that the
//! rigid-body terms may use the relative velocity too). C is `m2c` of the whole M (the
//! rigid-body and added-mass Coriolis and centripetal terms at once, since m2c is linear
//! in M). D is linear damping, plus nonlinear yaw damping and strip-theory cross-flow drag
//! when given.

use nalgebra::{Matrix3, Vector3};

/// Acceleration of gravity (m/s²) as the MSS toolbox uses it.
pub const G: f64 = 9.81;

/// Two propellers on the hull's sides, thrust `k n |n|` per propeller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Propellers {
    /// Lateral distance of each propeller from the centre line (m).
    pub y: f64,
    /// Thrust coefficient forwards, N/(rad/s)², one propeller.
    pub k_pos: f64,
    /// Thrust coefficient astern, N/(rad/s)², one propeller.
    pub k_neg: f64,
    /// Shaft speed limits (rad/s), `n_min < 0 < n_max`.
    pub n_max: f64,
    pub n_min: f64,
    /// First-order time constant of the shaft speed (s).
    pub time_constant: f64,
}

impl Propellers {
    /// Thrust of one propeller at shaft speed `n` (saturated to its limits).
    pub fn thrust(&self, n: f64) -> f64 {
        let n = n.clamp(self.n_min, self.n_max);
        if n > 0.0 {
            self.k_pos * n * n.abs()
        } else {
            self.k_neg * n * n.abs()
        }
    }

    /// The shaft speed giving thrust `t`, within the limits.
    pub fn speed_for(&self, t: f64) -> f64 {
        let n = if t >= 0.0 {
            (t / self.k_pos).sqrt()
        } else {
            -(-t / self.k_neg).sqrt()
        };
        n.clamp(self.n_min, self.n_max)
    }

    /// Largest forward and astern thrust of one propeller (N; the second negative).
    pub fn thrust_range(&self) -> (f64, f64) {
        (self.thrust(self.n_max), self.thrust(self.n_min))
    }
}

/// Cross-flow drag by strip theory over the hull's length (Fossen 2021, section 6.7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrossFlow {
    pub length: f64,
    /// Draft (m).
    pub draft: f64,
    /// 2-D drag coefficient of a section (Hoerner's curve at the section's B / 2T).
    pub cd: f64,
    /// Water density (kg/m³).
    pub rho: f64,
    /// Hulls side by side (a catamaran's pontoons each drag).
    pub hulls: f64,
}

impl CrossFlow {
    /// Sway force and yaw moment from the relative sway velocity and yaw rate (20 strips,
    /// 21 stations from stern to bow, as MSS `crossFlowDrag`).
    pub fn force(&self, v: f64, r: f64) -> (f64, f64) {
        let n = 20;
        let dx = self.length / n as f64;
        let k = 0.5 * self.rho * self.draft * self.cd * dx * self.hulls;
        let (mut y, mut nm) = (0.0, 0.0);
        for i in 0..=n {
            let x = -self.length / 2.0 + i as f64 * dx;
            let w = v + x * r;
            let ucf = w.abs() * w;
            y -= k * ucf;
            nm -= k * x * ucf;
        }
        (y, nm)
    }
}

/// Hoerner's 2-D cross-flow drag coefficient against B / 2T, as digitised in MSS.
pub fn hoerner(beam: f64, draft: f64) -> f64 {
    const X: [f64; 20] = [
        0.0109, 0.1766, 0.3530, 0.4519, 0.4728, 0.4929, 0.4933, 0.5585, 0.6464, 0.8336, 0.9880,
        1.3081, 1.6392, 1.8600, 2.3129, 2.6000, 3.0088, 3.4508, 3.7379, 4.0031,
    ];
    const Y: [f64; 20] = [
        1.9661, 1.9657, 1.8976, 1.7872, 1.5837, 1.2786, 1.2108, 1.0836, 0.9986, 0.8796, 0.8284,
        0.7599, 0.6914, 0.6571, 0.6307, 0.5962, 0.5868, 0.5859, 0.5599, 0.5593,
    ];
    let q = beam / (2.0 * draft);
    if q <= X[0] {
        return Y[0];
    }
    for i in 1..X.len() {
        if q <= X[i] {
            let w = (q - X[i - 1]) / (X[i] - X[i - 1]);
            return Y[i - 1] + w * (Y[i] - Y[i - 1]);
        }
    }
    Y[X.len() - 1]
}

/// A hull's 3-DOF model.
#[derive(Debug, Clone, PartialEq)]
pub struct Hull {
    /// System inertia, rigid body plus added mass, in (surge, sway, yaw).
    pub m: Matrix3<f64>,
    pub m_inv: Matrix3<f64>,
    /// Linear damping (positive on the diagonal).
    pub d: Matrix3<f64>,
    /// Nonlinear yaw damping: the moment `-yaw_quadratic |r| r`.
    pub yaw_quadratic: f64,
    pub cross_flow: Option<CrossFlow>,
    pub props: Propellers,
}

/// The Otter's published data, every figure from Fossen's MSS `otter.m` and the Python
/// Vehicle Simulator's `otter.py` (Fossen 2021, Handbook of Marine Craft Hydrodynamics and
/// Motion Control, 2nd ed., Wiley), which follow Maritime Robotics' data sheet.
pub mod otter {
    /// Length and beam (m).
    pub const LENGTH: f64 = 2.0;
    pub const BEAM: f64 = 1.08;
    /// Hull mass and payload (kg), the payload at x = 0.05 m, z = -0.35 m.
    pub const MASS: f64 = 55.0;
    pub const PAYLOAD: f64 = 25.0;
    pub const PAYLOAD_X: f64 = 0.05;
    /// The hull's centre of gravity ahead of the origin (m).
    pub const HULL_CG_X: f64 = 0.2;
    /// Radius of gyration in yaw, 0.25 L (m).
    pub const R66: f64 = 0.25 * LENGTH;
    /// Maximum speed, 6 knots (m/s).
    pub const MAX_SPEED: f64 = 6.0 * 0.5144;
    /// Sway and yaw time constants (s).
    pub const T_SWAY: f64 = 1.0;
    pub const T_YAW: f64 = 1.0;
    /// Pontoon beam and the propellers' (and pontoons') distance from the centre line (m).
    pub const PONTOON_BEAM: f64 = 0.25;
    pub const PROPELLER_Y: f64 = 0.395;
    /// Block coefficient of a pontoon, water density (kg/m³).
    pub const BLOCK: f64 = 0.4;
    pub const RHO: f64 = 1025.0;
    /// Bollard thrust coefficients of one propeller, forwards and astern.
    pub const K_POS: f64 = 0.02216 / 2.0;
    pub const K_NEG: f64 = 0.01289 / 2.0;
    /// Total bollard thrust forwards and astern (kgf).
    pub const THRUST_FORWARD_KGF: f64 = 24.4;
    pub const THRUST_ASTERN_KGF: f64 = 13.6;
    /// Propeller time constant (s).
    pub const T_PROPELLER: f64 = 0.1;
    /// Added mass as fractions (MSS "best practice"): X_u̇ = -0.1 m, Y_v̇ = -1.5 m,
    /// N_ṙ = -1.7 I_z.
    pub const ADDED_SURGE: f64 = 0.1;
    pub const ADDED_SWAY: f64 = 1.5;
    pub const ADDED_YAW: f64 = 1.7;
    /// Nonlinear yaw damping as a multiple of the linear one (N_rr = -10 N_r).
    pub const YAW_QUADRATIC: f64 = 10.0;
}

impl Hull {
    /// The Otter with its payload, every matrix derived from [`otter`]'s figures as MSS does.
    pub fn otter() -> Self {
        use otter::*;
        let total = MASS + PAYLOAD;
        // Centre of gravity with the payload; the inertia about it as `otter.py` computes
        // it (hull gyration plus both bodies' offsets from the origin in x).
        let xg = (MASS * HULL_CG_X + PAYLOAD * PAYLOAD_X) / total;
        let iz_g = MASS * R66 * R66 + MASS * xg * xg + PAYLOAD * PAYLOAD_X * PAYLOAD_X;
        // Rigid body at the origin: H(r_g)ᵀ M_CG H(r_g), its surge-sway-yaw block.
        let m_rb = Matrix3::new(
            total,
            0.0,
            0.0,
            0.0,
            total,
            total * xg,
            0.0,
            total * xg,
            iz_g + total * xg * xg,
        );
        let m_a = Matrix3::from_diagonal(&Vector3::new(
            ADDED_SURGE * MASS,
            ADDED_SWAY * MASS,
            ADDED_YAW * iz_g,
        ));
        let m = m_rb + m_a;
        let thrust_max = THRUST_FORWARD_KGF * G;
        let d = Matrix3::from_diagonal(&Vector3::new(
            thrust_max / MAX_SPEED,
            m[(1, 1)] / T_SWAY,
            m[(2, 2)] / T_YAW,
        ));
        let draft = total / RHO / (2.0 * BLOCK * PONTOON_BEAM * LENGTH);
        Self {
            m,
            m_inv: m
                .try_inverse()
                .expect("the Otter's inertia is positive definite"),
            d,
            yaw_quadratic: YAW_QUADRATIC * d[(2, 2)],
            cross_flow: Some(CrossFlow {
                length: LENGTH,
                draft,
                cd: hoerner(PONTOON_BEAM, draft),
                rho: 1026.0,
                hulls: 1.0,
            }),
            props: Propellers {
                y: PROPELLER_Y,
                k_pos: K_POS,
                k_neg: K_NEG,
                n_max: (0.5 * thrust_max / K_POS).sqrt(),
                n_min: -(0.5 * THRUST_ASTERN_KGF * G / K_NEG).sqrt(),
                time_constant: T_PROPELLER,
            },
        }
    }

    /// ν̇ (body, over ground) at body velocity `nu` with the current `current_body` (the
    /// current's velocity in the body frame), shaft speeds `n` (port, starboard) and an
    /// external body force `extra` (wind).
    pub fn acceleration(
        &self,
        nu: Vector3<f64>,
        current_body: (f64, f64),
        n: [f64; 2],
        extra: Vector3<f64>,
    ) -> Vector3<f64> {
        let (uc, vc) = current_body;
        let nr = Vector3::new(nu.x - uc, nu.y - vc, nu.z);
        let (port, stbd) = (self.props.thrust(n[0]), self.props.thrust(n[1]));
        let tau = Vector3::new(port + stbd, 0.0, self.props.y * (stbd - port));
        let mut damping = self.d * nr;
        damping.z += self.yaw_quadratic * nr.z.abs() * nr.z;
        if let Some(cf) = &self.cross_flow {
            let (y, n) = cf.force(nr.y, nr.z);
            damping.y -= y;
            damping.z -= n;
        }
        let coriolis = m2c(&self.m, nr) * nr;
        // d/dt of the current in the body frame, for a current fixed in the world.
        let current_rate = Vector3::new(nu.z * vc, -nu.z * uc, 0.0);
        current_rate + self.m_inv * (tau + extra - coriolis - damping)
    }

    /// The steady surge speed at equal shaft speeds `n` in still water (m/s).
    pub fn steady_surge(&self, n: f64) -> f64 {
        2.0 * self.props.thrust(n) / self.d[(0, 0)]
    }
}

/// Fossen's `m2c` for 3 DOF: the Coriolis and centripetal matrix of inertia `m` at `nu`.
pub fn m2c(m: &Matrix3<f64>, nu: Vector3<f64>) -> Matrix3<f64> {
    let s = 0.5 * (m + m.transpose());
    let c02 = -s[(1, 1)] * nu.y - s[(1, 2)] * nu.z;
    let c12 = s[(0, 0)] * nu.x;
    Matrix3::new(0.0, 0.0, c02, 0.0, 0.0, c12, -c02, -c12, 0.0)
}
