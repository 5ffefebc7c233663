//! The scenario file as serde types that mirror it (`deny_unknown_fields`). Every default
//! is written once, in its section's `Default`, and applied through `#[serde(default)]`;
//! a required key inside a section is an `Option` here, reported as missing (with the
//! section's line) by validation.

use std::collections::BTreeMap;

use serde::Deserialize;
use toml::Spanned;

use crate::control::formation::AdaptParams;
use crate::control::graph::ShipId;
use crate::geometry::field::PotentialParams;
use crate::planning::planner::PlannerParams;

/// A `[x, y]` pair as written, with its position in the file.
pub type RawPoint = Spanned<RawPos>;

/// A point as written: `[x, y]` in metres, or `{ lon = .., lat = .. }` in degrees on a
/// chart's map. Deserialised by hand: `#[serde(untagged)]` buffers its input, which loses
/// the span that `Spanned` needs for line numbers.
#[derive(Debug, Clone, PartialEq)]
pub enum RawPos {
    Xy(Vec<f64>),
    LonLat { lon: f64, lat: f64 },
}

impl<'de> Deserialize<'de> for RawPos {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::{Error, MapAccess, SeqAccess, Visitor};
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = RawPos;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("[x, y] in metres or { lon = ..., lat = ... } in degrees")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<RawPos, A::Error> {
                let mut v = Vec::new();
                while let Some(x) = seq.next_element::<f64>()? {
                    v.push(x);
                }
                Ok(RawPos::Xy(v))
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<RawPos, A::Error> {
                let (mut lon, mut lat) = (None, None);
                while let Some(k) = map.next_key::<String>()? {
                    match k.as_str() {
                        "lon" if lon.is_none() => lon = Some(map.next_value::<f64>()?),
                        "lat" if lat.is_none() => lat = Some(map.next_value::<f64>()?),
                        "lon" | "lat" => return Err(A::Error::duplicate_field("lon or lat")),
                        other => return Err(A::Error::unknown_field(other, &["lon", "lat"])),
                    }
                }
                match (lon, lat) {
                    (Some(lon), Some(lat)) => Ok(RawPos::LonLat { lon, lat }),
                    (None, _) => Err(A::Error::missing_field("lon")),
                    (_, None) => Err(A::Error::missing_field("lat")),
                }
            }
        }
        d.deserialize_any(V)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawScenario {
    pub name: String,
    pub dt: f64,
    pub max_steps: u64,
    #[serde(default)]
    pub seed: u64,
    pub map: Spanned<RawMap>,
    #[serde(default)]
    pub potential: PotentialParams,
    #[serde(default)]
    pub planner: PlannerParams,
    pub leader: Spanned<RawLeader>,
    pub formation: Spanned<RawFormation>,
    /// `[[follower]]` tables: `start` and one `[x, y]` per shape name.
    #[serde(default)]
    pub follower: Vec<BTreeMap<String, RawPoint>>,
    #[serde(default)]
    pub safety: RawSafety,
    #[serde(default)]
    pub comms: RawComms,
    #[serde(default)]
    pub dynamics: RawDynamics,
    #[serde(default)]
    pub environment: RawEnvironment,
}

#[derive(Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RawMap {
    pub image: Option<String>,
    /// A GeoJSON chart of land in WGS 84 lon/lat, with `bbox`.
    pub chart: Option<String>,
    /// `[lon_min, lat_min, lon_max, lat_max]` of a chart.
    pub bbox: Option<[f64; 4]>,
    /// Metres per cell.
    pub resolution: f64,
    pub size: Option<[f64; 2]>,
    pub obstacles: Option<Vec<RawObstacle>>,
}

impl Default for RawMap {
    fn default() -> Self {
        Self {
            image: None,
            chart: None,
            bbox: None,
            resolution: 1.0,
            size: None,
            obstacles: None,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum RawObstacle {
    /// Corners in metres only: a rectangle is axis-aligned in the world frame.
    Rect {
        min: RawPos,
        max: RawPos,
    },
    /// `center` and `points` in metres, or in lon/lat on a chart's map (not spanned: an
    /// internally tagged enum buffers its input, so errors give the map's line).
    Circle {
        center: RawPos,
        radius: f64,
    },
    Polygon {
        points: Vec<RawPos>,
    },
}

#[derive(Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RawLeader {
    pub start: Option<RawPoint>,
    pub goal: Option<RawPoint>,
    /// Cruise speed, m/s (required).
    pub speed: Option<f64>,
    /// The leader has arrived within this distance of the goal (m).
    pub goal_tolerance: f64,
}

impl Default for RawLeader {
    fn default() -> Self {
        Self {
            start: None,
            goal: None,
            speed: None,
            goal_tolerance: 2.0,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RawFormation {
    pub adjacency: Option<Spanned<Vec<Vec<f64>>>>,
    pub normal: Option<String>,
    pub safe: Option<String>,
    pub gain: f64,
    pub gamma: f64,
    pub max_deviation_rate: f64,
    pub max_speed: f64,
    pub adaptive: bool,
    pub settle_tolerance: f64,
    /// "world" (the thesis) or "path" (x along the leader's path, y to port).
    pub frame: String,
}

impl Default for RawFormation {
    fn default() -> Self {
        let adapt = AdaptParams::default();
        Self {
            adjacency: None,
            normal: None,
            safe: None,
            gain: adapt.gain,
            gamma: 1.0,
            max_deviation_rate: adapt.max_rate,
            max_speed: 8.0,
            adaptive: adapt.adaptive,
            settle_tolerance: 0.1,
            frame: "world".to_string(),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RawSafety {
    /// Whether the safety filter runs.
    pub enabled: bool,
    /// The least distance (m) a follower keeps from land and the map's edge.
    pub min_clearance: f64,
    /// Ships closer than this (m) count as a ship collision; the filter keeps them apart.
    pub min_separation: f64,
    /// The barrier gain γ in (0, 1].
    pub barrier_gain: f64,
    /// Metres of path between followers falling in behind the leader.
    pub trail_spacing: f64,
    /// How far (m) a follower senses the other ships.
    pub sensing_range: f64,
}

impl Default for RawSafety {
    fn default() -> Self {
        let d = crate::control::safety::SafetyParams::default();
        Self {
            enabled: d.enabled,
            min_clearance: d.min_clearance,
            min_separation: d.min_separation,
            barrier_gain: d.barrier_gain,
            trail_spacing: d.trail_spacing,
            sensing_range: d.sensing_range,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RawComms {
    pub max_age: f64,
    pub hold_time: f64,
    pub lockstep_timeout: f64,
    pub linger: f64,
    pub drop: f64,
    pub burst: Option<RawBurst>,
    pub latency: f64,
    pub jitter: f64,
    pub range: Option<f64>,
    pub links: Vec<RawLink>,
    pub outages: Vec<RawOutage>,
}

impl Default for RawComms {
    fn default() -> Self {
        Self {
            max_age: 0.5,
            hold_time: 10.0,
            lockstep_timeout: 1.0,
            linger: 30.0,
            drop: 0.0,
            burst: None,
            latency: 0.0,
            jitter: 0.0,
            range: None,
            links: Vec::new(),
            outages: Vec::new(),
        }
    }
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RawBurst {
    pub p_enter: Option<f64>,
    pub p_leave: Option<f64>,
    pub loss_good: f64,
    pub loss_bad: f64,
}

impl Default for RawBurst {
    fn default() -> Self {
        Self {
            p_enter: None,
            p_leave: None,
            loss_good: 0.0,
            loss_bad: 1.0,
        }
    }
}

/// Overrides for one directed link; what is not given is the fleet-wide value.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLink {
    pub from: ShipId,
    pub to: ShipId,
    pub drop: Option<f64>,
    pub burst: Option<RawBurst>,
    pub latency: Option<f64>,
    pub jitter: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawOutage {
    pub ship: Option<ShipId>,
    pub link: Option<[ShipId; 2]>,
    pub from: f64,
    pub to: f64,
}

/// `[dynamics]`: the ships' motion model and its guidance. Which keys apply depends on
/// `model`; a key of another model is an error.
#[derive(Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RawDynamics {
    /// "point" (the thesis), "unicycle", "otter" or "fossen3dof".
    pub model: String,
    /// unicycle: surge speed through the water (m/s), acceleration (m/s²), yaw rate
    /// (rad/s) limits.
    pub max_speed: Option<f64>,
    pub max_accel: Option<f64>,
    pub max_yaw_rate: Option<f64>,
    /// fossen3dof: inertia (rigid body plus added mass) and linear damping, rows of
    /// surge, sway, yaw; nonlinear yaw damping `N = -yaw_quadratic |r| r`.
    pub inertia: Option<[[f64; 3]; 3]>,
    pub damping: Option<[[f64; 3]; 3]>,
    pub yaw_quadratic: Option<f64>,
    /// fossen3dof: the two propellers (lateral arm in m, thrust coefficients forwards
    /// and astern in N/(rad/s)², shaft speed limits in rad/s, time constant in s).
    pub propeller_arm: Option<f64>,
    pub k_forward: Option<f64>,
    pub k_astern: Option<f64>,
    pub n_max: Option<f64>,
    pub n_min: Option<f64>,
    pub propeller_time_constant: Option<f64>,
    /// Guidance, every model but the point: desired yaw rate per radian of heading error
    /// (1/s), yaw-rate and speed loop bandwidths (1/s), integral gain on the velocity
    /// error (1/s), the yaw rate asked of a hull at most (rad/s).
    pub heading_gain: Option<f64>,
    pub yaw_rate_gain: Option<f64>,
    pub speed_gain: Option<f64>,
    pub velocity_integral: Option<f64>,
    pub turn_rate: Option<f64>,
    /// The leader's gain on its distance from its timed path (1/s), kinetic models only.
    pub path_gain: Option<f64>,
}

impl Default for RawDynamics {
    fn default() -> Self {
        Self {
            model: "point".to_string(),
            max_speed: None,
            max_accel: None,
            max_yaw_rate: None,
            inertia: None,
            damping: None,
            yaw_quadratic: None,
            propeller_arm: None,
            k_forward: None,
            k_astern: None,
            n_max: None,
            n_min: None,
            propeller_time_constant: None,
            heading_gain: None,
            yaw_rate_gain: None,
            speed_gain: None,
            velocity_integral: None,
            turn_rate: None,
            path_gain: None,
        }
    }
}

/// `[environment]`: what disturbs every ship, unknown to their controllers.
#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RawEnvironment {
    /// Uniform current over ground, world frame (m/s).
    pub current: Option<[f64; 2]>,
    /// Or a CSV file of `x,y,vx,vy` on a regular lattice, relative to the scenario file.
    pub current_file: Option<String>,
    /// Wind velocity over ground, world frame (m/s), and the hull above water.
    pub wind: Option<[f64; 2]>,
    pub wind_frontal_area: Option<f64>,
    pub wind_lateral_area: Option<f64>,
    pub wind_drag: Option<f64>,
}
