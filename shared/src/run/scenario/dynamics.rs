//! `[dynamics]` and `[environment]`: how the ships move, and what disturbs them.

use nalgebra::Matrix3;

use crate::control::dynamics::guidance::Gains;
use crate::control::dynamics::hull::{Hull, Propellers};
use crate::control::dynamics::{DynamicsSpec, Environment, Model, Unicycle, Wind};
use crate::geometry::map::Vec2;

use super::raw::{RawDynamics, RawEnvironment};
use super::values::{invalid, non_negative, positive, required, Result};

/// Which optional keys a model takes.
const UNICYCLE_KEYS: &[&str] = &["max_speed", "max_accel", "max_yaw_rate"];
const HULL_KEYS: &[&str] = &[
    "inertia",
    "damping",
    "yaw_quadratic",
    "propeller_arm",
    "k_forward",
    "k_astern",
    "n_max",
    "n_min",
    "propeller_time_constant",
];
/// A unicycle's guidance has no yaw-rate or speed loop (it takes the rates it is given).
const UNICYCLE_GUIDANCE_KEYS: &[&str] = &["heading_gain", "velocity_integral", "path_gain"];
const GUIDANCE_KEYS: &[&str] = &[
    "heading_gain",
    "yaw_rate_gain",
    "speed_gain",
    "velocity_integral",
    "turn_rate",
    "path_gain",
];

/// The names of the optional keys given.
fn given(raw: &RawDynamics) -> Vec<&'static str> {
    let set = [
        ("max_speed", raw.max_speed.is_some()),
        ("max_accel", raw.max_accel.is_some()),
        ("max_yaw_rate", raw.max_yaw_rate.is_some()),
        ("inertia", raw.inertia.is_some()),
        ("damping", raw.damping.is_some()),
        ("yaw_quadratic", raw.yaw_quadratic.is_some()),
        ("propeller_arm", raw.propeller_arm.is_some()),
        ("k_forward", raw.k_forward.is_some()),
        ("k_astern", raw.k_astern.is_some()),
        ("n_max", raw.n_max.is_some()),
        ("n_min", raw.n_min.is_some()),
        (
            "propeller_time_constant",
            raw.propeller_time_constant.is_some(),
        ),
        ("heading_gain", raw.heading_gain.is_some()),
        ("yaw_rate_gain", raw.yaw_rate_gain.is_some()),
        ("speed_gain", raw.speed_gain.is_some()),
        ("velocity_integral", raw.velocity_integral.is_some()),
        ("turn_rate", raw.turn_rate.is_some()),
        ("path_gain", raw.path_gain.is_some()),
    ];
    set.into_iter()
        .filter(|(_, g)| *g)
        .map(|(k, _)| k)
        .collect()
}

impl DynamicsSpec {
    pub fn validate(raw: RawDynamics) -> Result<Self> {
        let allowed: Vec<&str> = match raw.model.as_str() {
            "point" => vec![],
            "unicycle" => [UNICYCLE_KEYS, UNICYCLE_GUIDANCE_KEYS].concat(),
            "otter" => GUIDANCE_KEYS.to_vec(),
            "fossen3dof" => [HULL_KEYS, GUIDANCE_KEYS].concat(),
            other => {
                return Err(invalid(
                    "dynamics.model",
                    None,
                    format!(
                        "unknown model {other:?}: one of \"point\", \"unicycle\", \"otter\", \
                         \"fossen3dof\""
                    ),
                ))
            }
        };
        if let Some(k) = given(&raw).into_iter().find(|k| !allowed.contains(k)) {
            return Err(invalid(
                format!("dynamics.{k}"),
                None,
                format!("does not apply to model = {:?}", raw.model),
            ));
        }
        let model = match raw.model.as_str() {
            "point" => Model::Point,
            "unicycle" => Model::Unicycle(Unicycle {
                max_speed: positive_key("max_speed", raw.max_speed)?,
                max_accel: positive_key("max_accel", raw.max_accel)?,
                max_yaw_rate: positive_key("max_yaw_rate", raw.max_yaw_rate)?,
            }),
            "otter" => Model::Hull(Box::new(Hull::otter())),
            _ => Model::Hull(Box::new(hull(&raw)?)),
        };
        let d = Gains::default();
        let gain = |k: &str, v: Option<f64>, default: f64| {
            v.map_or(Ok(default), |v| positive(&format!("dynamics.{k}"), v))
        };
        let gains = Gains {
            heading: gain("heading_gain", raw.heading_gain, d.heading)?,
            yaw_rate: gain("yaw_rate_gain", raw.yaw_rate_gain, d.yaw_rate)?,
            speed: gain("speed_gain", raw.speed_gain, d.speed)?,
            speed_integral: raw.velocity_integral.map_or(Ok(d.speed_integral), |v| {
                non_negative("dynamics.velocity_integral", v)
            })?,
            max_yaw_rate: gain("turn_rate", raw.turn_rate, d.max_yaw_rate)?,
            min_speed: d.min_speed,
        };
        Ok(Self {
            model,
            gains,
            path_gain: gain("path_gain", raw.path_gain, Self::default().path_gain)?,
        })
    }

    /// The fastest a ship moves over ground (m/s) in `env`, for the plausibility of
    /// received states; `None` for the point model (bounded by the law's saturation).
    pub fn fastest(&self, env: &Environment) -> Option<f64> {
        // A hull may outrun its steady speed a little in a following wind or a turn.
        let wind = env.wind.map_or(0.0, |w| w.velocity.norm());
        (self.model.max_speed()).map(|m| 1.25 * m + env.max_current() + 0.1 * wind)
    }
}

fn positive_key(key: &str, v: Option<f64>) -> Result<f64> {
    let k = format!("dynamics.{key}");
    positive(&k, required(&k, None, v)?)
}

/// A `fossen3dof` hull from the file's matrices and propellers.
fn hull(raw: &RawDynamics) -> Result<Hull> {
    let matrix = |key: &str, rows: Option<[[f64; 3]; 3]>| -> Result<Matrix3<f64>> {
        let k = format!("dynamics.{key}");
        let rows = required(&k, None, rows)?;
        if rows.iter().flatten().any(|v| !v.is_finite()) {
            return Err(invalid(k, None, "every entry must be finite"));
        }
        Ok(Matrix3::from_fn(|r, c| rows[r][c]))
    };
    let m = matrix("inertia", raw.inertia)?;
    let symmetric = (m - m.transpose()).abs().max() <= 1e-9 * m.abs().max();
    if !symmetric || m.cholesky().is_none() {
        return Err(invalid(
            "dynamics.inertia",
            None,
            "must be symmetric positive definite (rigid body plus added mass)",
        ));
    }
    let m_inv = m.try_inverse().ok_or_else(|| {
        invalid(
            "dynamics.inertia",
            None,
            "cannot be inverted (its determinant is 0)",
        )
    })?;
    let d = matrix("damping", raw.damping)?;
    if (0..3).any(|i| d[(i, i)] <= 0.0) {
        return Err(invalid(
            "dynamics.damping",
            None,
            "its diagonal must be positive (the hull must slow down by itself)",
        ));
    }
    let n_min = required("dynamics.n_min", None, raw.n_min)?;
    if !(n_min.is_finite() && n_min < 0.0) {
        return Err(invalid(
            "dynamics.n_min",
            None,
            "must be negative: the guidance turns the hull by running one propeller astern \
             as far as the other runs ahead",
        ));
    }
    let props = Propellers {
        y: positive_key("propeller_arm", raw.propeller_arm)?,
        k_pos: positive_key("k_forward", raw.k_forward)?,
        k_neg: positive_key("k_astern", raw.k_astern)?,
        n_max: positive_key("n_max", raw.n_max)?,
        n_min,
        time_constant: positive_key("propeller_time_constant", raw.propeller_time_constant)?,
    };
    Ok(Hull {
        m,
        m_inv,
        d,
        yaw_quadratic: raw
            .yaw_quadratic
            .map_or(Ok(0.0), |v| non_negative("dynamics.yaw_quadratic", v))?,
        cross_flow: None,
        props,
    })
}

/// `[environment]` for ships of `model`.
pub fn environment(raw: &RawEnvironment, model: &Model) -> Result<Environment> {
    let vec = |key: &str, v: Option<[f64; 2]>| -> Result<Option<Vec2>> {
        match v {
            Some([x, y]) if x.is_finite() && y.is_finite() => Ok(Some(Vec2::new(x, y))),
            Some(_) => Err(invalid(
                format!("environment.{key}"),
                None,
                "must be finite",
            )),
            None => Ok(None),
        }
    };
    let current = vec("current", raw.current)?;
    if current.is_some() && raw.current_file.is_some() {
        return Err(invalid(
            "environment.current_file",
            None,
            "give a uniform current or a current file, not both",
        ));
    }
    let wind = vec("wind", raw.wind)?;
    let area_keys = [
        ("wind_frontal_area", raw.wind_frontal_area),
        ("wind_lateral_area", raw.wind_lateral_area),
        ("wind_drag", raw.wind_drag),
    ];
    if wind.is_none() {
        if let Some((k, _)) = area_keys.iter().find(|(_, v)| v.is_some()) {
            return Err(invalid(
                format!("environment.{k}"),
                None,
                "needs environment.wind",
            ));
        }
    }
    if model.is_point() && (current.is_some() || raw.current_file.is_some() || wind.is_some()) {
        return Err(invalid(
            "environment",
            None,
            "the point model is the thesis's, undisturbed: choose a kinetic [dynamics] model \
             for a current or wind",
        ));
    }
    if matches!(model, Model::Unicycle(_)) && wind.is_some() {
        return Err(invalid(
            "environment.wind",
            None,
            "wind is a force on a hull: model = \"unicycle\" takes the current only",
        ));
    }
    let wind = match wind {
        None => None,
        Some(velocity) => {
            let area = |k: &str, v: Option<f64>| {
                let key = format!("environment.{k}");
                positive(&key, required(&key, None, v)?)
            };
            Some(Wind {
                velocity,
                frontal_area: area("wind_frontal_area", raw.wind_frontal_area)?,
                lateral_area: area("wind_lateral_area", raw.wind_lateral_area)?,
                cd: raw
                    .wind_drag
                    .map_or(Ok(1.0), |v| positive("environment.wind_drag", v))?,
            })
        }
    };
    Ok(Environment {
        current: current.unwrap_or_else(Vec2::zeros),
        grid: None,
        wind,
    })
}
