//! Scenario files: the TOML schema as serde types that mirror the file
//! (`deny_unknown_fields`), and one validation step into the types the code uses.
//!
//! No file is read here: callers pass the text, and the map image bytes (see
//! [`Scenario::build_map`]); paths in the file are returned as written.

use std::collections::BTreeMap;

use serde::Deserialize;
use toml::Spanned;

use crate::faults::{FaultPlan, GilbertElliott, LinkFaults, Outage, Scope};
use crate::field::PotentialParams;
use crate::formation::AdaptParams;
use crate::graph::{Graph, ShipId};
use crate::map::{GridMap, MapError, Obstacle, Vec2};
use crate::planner::PlannerParams;
use crate::ship::FollowerParams;

/// A scenario problem, naming where it is.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// TOML syntax, a type mismatch or an unknown key (toml's message names the key and
    /// its line).
    #[error("{0}")]
    Parse(String),
    /// A value that parses but makes no sense.
    #[error("{key}{}: {message}", line.map(|l| format!(" (line {l})")).unwrap_or_default())]
    Invalid {
        key: String,
        line: Option<usize>,
        message: String,
    },
    #[error("map: {0}")]
    Map(#[from] MapError),
}

fn invalid(
    key: impl Into<String>,
    line: Option<usize>,
    message: impl Into<String>,
) -> ScenarioError {
    ScenarioError::Invalid {
        key: key.into(),
        line,
        message: message.into(),
    }
}

// ---------------------------------------------------------------- file types

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: String,
    dt: f64,
    max_steps: u64,
    #[serde(default)]
    seed: u64,
    map: RawMap,
    #[serde(default)]
    potential: RawPotential,
    #[serde(default)]
    planner: RawPlanner,
    leader: RawLeader,
    formation: RawFormation,
    #[serde(default)]
    follower: Vec<BTreeMap<String, Spanned<Vec<f64>>>>,
    #[serde(default)]
    safety: RawSafety,
    #[serde(default)]
    comms: RawComms,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMap {
    image: Option<String>,
    resolution: Option<f64>,
    size: Option<[f64; 2]>,
    obstacles: Option<Vec<RawObstacle>>,
}

#[derive(Debug, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
enum RawObstacle {
    Rect { min: [f64; 2], max: [f64; 2] },
    Circle { center: [f64; 2], radius: f64 },
    Polygon { points: Vec<[f64; 2]> },
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPotential {
    k_att: Option<f64>,
    k_rep: Option<f64>,
    scale: Option<f64>,
    d0: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPlanner {
    step: Option<f64>,
    tolerance: Option<f64>,
    waypoint_spacing: Option<f64>,
    trap_window: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLeader {
    start: Spanned<Vec<f64>>,
    goal: Spanned<Vec<f64>>,
    speed: f64,
    goal_tolerance: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFormation {
    adjacency: Spanned<Vec<Vec<f64>>>,
    normal: String,
    safe: String,
    gain: Option<f64>,
    gamma: Option<f64>,
    max_deviation_rate: Option<f64>,
    max_speed: Option<f64>,
    adaptive: Option<bool>,
    settle_tolerance: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSafety {
    min_separation: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawComms {
    max_age: Option<f64>,
    hold_time: Option<f64>,
    lockstep_timeout: Option<f64>,
    drop: Option<f64>,
    burst: Option<RawBurst>,
    latency: Option<f64>,
    jitter: Option<f64>,
    range: Option<f64>,
    #[serde(default)]
    links: Vec<RawLink>,
    #[serde(default)]
    outages: Vec<RawOutage>,
}

#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBurst {
    p_enter: f64,
    p_leave: f64,
    #[serde(default)]
    loss_good: f64,
    #[serde(default = "one")]
    loss_bad: f64,
}

fn one() -> f64 {
    1.0
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLink {
    from: u32,
    to: u32,
    drop: Option<f64>,
    burst: Option<RawBurst>,
    latency: Option<f64>,
    jitter: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOutage {
    ship: Option<u32>,
    link: Option<[u32; 2]>,
    from: f64,
    to: f64,
}

// ---------------------------------------------------------------- validated types

/// Where the map comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum MapSpec {
    /// A PNG or BMP, path relative to the scenario file.
    Image { path: String, resolution: f64 },
    /// Vector obstacles on a `width` x `height` metre map.
    Obstacles {
        width: f64,
        height: f64,
        resolution: f64,
        obstacles: Vec<Obstacle>,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaderSpec {
    pub start: Vec2,
    pub goal: Vec2,
    /// Cruise speed in m/s.
    pub speed: f64,
    /// The leader has arrived within this distance of the goal (m).
    pub goal_tolerance: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct FormationSpec {
    pub graph: Graph,
    /// Name of the normal shape (S1).
    pub normal: String,
    /// Name of the safe shape (S2).
    pub safe: String,
    /// Every shape name defined, in file order of the first follower.
    pub shapes: Vec<String>,
    pub adapt: AdaptParams,
    pub gamma: f64,
    pub max_speed: f64,
    /// Followers have settled when their formation error and speed are below this (m, m/s).
    pub settle_tolerance: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct FollowerSpec {
    pub start: Vec2,
    /// Deviation per shape name.
    pub shapes: BTreeMap<String, Vec2>,
    /// Line of the `start` key, for later messages.
    pub line: Option<usize>,
}

/// Communication settings (`[comms]`).
#[derive(Debug, Clone, PartialEq)]
pub struct Comms {
    /// A neighbour state older than this (simulated s) leaves the law (default 0.5).
    pub max_age: f64,
    /// A follower without a live path to the leader holds on the planned reference this
    /// long (simulated s), then stops (default 10).
    pub hold_time: f64,
    /// Lockstep over a network: wall seconds a ship waits for a neighbour's message
    /// before counting it missing and stepping without it (default 1).
    pub lockstep_timeout: f64,
    /// Injected faults, seeded from the scenario's `seed`.
    pub faults: FaultPlan,
}

/// A validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub name: String,
    pub dt: f64,
    pub max_steps: u64,
    pub seed: u64,
    pub map: MapSpec,
    pub potential: PotentialParams,
    pub planner: PlannerParams,
    pub leader: LeaderSpec,
    pub formation: FormationSpec,
    pub followers: Vec<FollowerSpec>,
    /// Ships closer than this (m) count as a ship collision.
    pub min_separation: f64,
    pub comms: Comms,
    /// Line of each key that later checks report: leader.start, leader.goal.
    lines: BTreeMap<&'static str, usize>,
}

fn probability(key: &str, v: f64) -> Result<f64, ScenarioError> {
    if (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(invalid(
            key,
            None,
            format!("must be a probability in [0, 1], got {v}"),
        ))
    }
}

fn non_negative(key: &str, v: f64) -> Result<f64, ScenarioError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(invalid(
            key,
            None,
            format!("must be a finite number >= 0, got {v}"),
        ))
    }
}

fn burst(key: &str, b: RawBurst) -> Result<GilbertElliott, ScenarioError> {
    Ok(GilbertElliott {
        p_enter: probability(&format!("{key}.p_enter"), b.p_enter)?,
        p_leave: probability(&format!("{key}.p_leave"), b.p_leave)?,
        loss_good: probability(&format!("{key}.loss_good"), b.loss_good)?,
        loss_bad: probability(&format!("{key}.loss_bad"), b.loss_bad)?,
    })
}

fn parse_comms(c: RawComms, seed: u64, graph: &Graph) -> Result<Comms, ScenarioError> {
    let n = graph.ships() as u32;
    let ship = |key: &str, id: u32| {
        if (1..=n).contains(&id) {
            Ok(id)
        } else {
            Err(invalid(
                key,
                None,
                format!("ship {id} does not exist (ships are 1..={n})"),
            ))
        }
    };
    let default = LinkFaults {
        drop: probability("comms.drop", c.drop.unwrap_or(0.0))?,
        burst: c.burst.map(|b| burst("comms.burst", b)).transpose()?,
        latency: non_negative("comms.latency", c.latency.unwrap_or(0.0))?,
        jitter: non_negative("comms.jitter", c.jitter.unwrap_or(0.0))?,
    };
    let mut links = Vec::new();
    for (i, l) in c.links.iter().enumerate() {
        let key = format!("comms.links[{i}]");
        let (from, to) = (ship(&key, l.from)?, ship(&key, l.to)?);
        if !graph.in_links(to).iter().any(|(j, _)| *j == from) {
            return Err(invalid(
                key,
                None,
                format!(
                    "{from} -> {to} is not a link of the adjacency matrix (a[{to}][{from}] = 0)"
                ),
            ));
        }
        links.push((
            (from, to),
            LinkFaults {
                drop: probability(&format!("{key}.drop"), l.drop.unwrap_or(default.drop))?,
                burst: match l.burst {
                    Some(b) => Some(burst(&format!("{key}.burst"), b)?),
                    None => default.burst,
                },
                latency: non_negative(
                    &format!("{key}.latency"),
                    l.latency.unwrap_or(default.latency),
                )?,
                jitter: non_negative(&format!("{key}.jitter"), l.jitter.unwrap_or(default.jitter))?,
            },
        ));
    }
    let mut outages = Vec::new();
    for (i, o) in c.outages.iter().enumerate() {
        let key = format!("comms.outages[{i}]");
        let scope = match (o.ship, o.link) {
            (Some(_), Some(_)) => {
                return Err(invalid(key, None, "give `ship` or `link`, not both"))
            }
            (Some(s), None) => Scope::Ship(ship(&key, s)?),
            (None, Some([f, t])) => Scope::Link {
                from: ship(&key, f)?,
                to: ship(&key, t)?,
            },
            (None, None) => Scope::Fleet,
        };
        if !(o.from.is_finite() && o.to.is_finite() && o.from < o.to) {
            return Err(invalid(
                key,
                None,
                format!(
                    "needs from < to (simulated seconds), got {} .. {}",
                    o.from, o.to
                ),
            ));
        }
        outages.push(Outage {
            scope,
            from: o.from,
            to: o.to,
        });
    }
    let at_most = |key: &str, v: f64, max: f64| {
        if v <= max {
            Ok(v)
        } else {
            Err(invalid(
                key,
                None,
                format!("must be at most {max}, got {v}"),
            ))
        }
    };
    Ok(Comms {
        max_age: at_most(
            "comms.max_age",
            positive("comms.max_age", c.max_age.unwrap_or(0.5))?,
            1e6,
        )?,
        hold_time: at_most(
            "comms.hold_time",
            non_negative("comms.hold_time", c.hold_time.unwrap_or(10.0))?,
            1e6,
        )?,
        lockstep_timeout: at_most(
            "comms.lockstep_timeout",
            positive("comms.lockstep_timeout", c.lockstep_timeout.unwrap_or(1.0))?,
            3600.0,
        )?,
        faults: FaultPlan {
            seed,
            default,
            links,
            outages,
            range: c.range.map(|r| positive("comms.range", r)).transpose()?,
        },
    })
}

impl Scenario {
    /// Override the seed (CLI `--seed`); the fault plan follows it.
    pub fn set_seed(&mut self, seed: u64) {
        self.seed = seed;
        self.comms.faults.seed = seed;
    }

    /// Override the random loss of every link (CLI `--drop`).
    pub fn set_drop(&mut self, drop: f64) -> Result<(), ScenarioError> {
        let d = probability("--drop", drop)?;
        self.comms.faults.default.drop = d;
        for (_, l) in &mut self.comms.faults.links {
            l.drop = d;
        }
        Ok(())
    }
}

fn line_of(text: &str, offset: usize) -> usize {
    text.get(..offset)
        .map(|s| s.bytes().filter(|&b| b == b'\n').count() + 1)
        .unwrap_or(1)
}

fn positive(key: &str, v: f64) -> Result<f64, ScenarioError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(
            key,
            None,
            format!("must be a positive finite number, got {v}"),
        ))
    }
}

fn vec2(a: [f64; 2]) -> Vec2 {
    Vec2::new(a[0], a[1])
}

fn finite_point(key: &str, line: Option<usize>, a: &[f64]) -> Result<Vec2, ScenarioError> {
    if a.len() != 2 {
        return Err(invalid(
            key,
            line,
            format!("expected one [x, y] pair, got {} numbers {a:?}", a.len()),
        ));
    }
    if a.iter().all(|v| v.is_finite()) {
        Ok(Vec2::new(a[0], a[1]))
    } else {
        Err(invalid(
            key,
            line,
            format!("coordinates must be finite, got {a:?}"),
        ))
    }
}

impl Scenario {
    /// Parse and validate a scenario from its TOML text.
    pub fn parse(text: &str) -> Result<Self, ScenarioError> {
        let raw: RawScenario =
            toml::from_str(text).map_err(|e| ScenarioError::Parse(e.to_string()))?;
        let line = |s: &std::ops::Range<usize>| Some(line_of(text, s.start));

        if raw.name.trim().is_empty() {
            return Err(invalid("name", None, "must not be empty"));
        }
        let dt = positive("dt", raw.dt)?;
        if raw.max_steps == 0 {
            return Err(invalid("max_steps", None, "must be at least 1"));
        }

        let map = match (raw.map.image, raw.map.size) {
            (Some(_), Some(_)) => {
                return Err(invalid(
                    "map",
                    None,
                    "give either `image` or `size` (with `obstacles`), not both",
                ))
            }
            (None, None) => return Err(invalid("map", None, "needs `image` or `size`")),
            (Some(path), None) => {
                if raw.map.obstacles.is_some() {
                    return Err(invalid(
                        "map.obstacles",
                        None,
                        "obstacles go with `size`, not with `image`",
                    ));
                }
                let resolution = positive("map.resolution", raw.map.resolution.unwrap_or(1.0))?;
                MapSpec::Image { path, resolution }
            }
            (None, Some([width, height])) => MapSpec::Obstacles {
                width: positive("map.size[0]", width)?,
                height: positive("map.size[1]", height)?,
                resolution: positive("map.resolution", raw.map.resolution.unwrap_or(1.0))?,
                obstacles: raw
                    .map
                    .obstacles
                    .unwrap_or_default()
                    .into_iter()
                    .map(|o| match o {
                        RawObstacle::Rect { min, max } => Obstacle::Rect {
                            min: vec2(min),
                            max: vec2(max),
                        },
                        RawObstacle::Circle { center, radius } => Obstacle::Circle {
                            center: vec2(center),
                            radius,
                        },
                        RawObstacle::Polygon { points } => Obstacle::Polygon {
                            points: points.into_iter().map(vec2).collect(),
                        },
                    })
                    .collect(),
            },
        };

        let d = PotentialParams::default();
        let potential = PotentialParams {
            k_att: positive("potential.k_att", raw.potential.k_att.unwrap_or(d.k_att))?,
            k_rep: positive("potential.k_rep", raw.potential.k_rep.unwrap_or(d.k_rep))?,
            scale: positive("potential.scale", raw.potential.scale.unwrap_or(d.scale))?,
            d0: raw.potential.d0.unwrap_or(d.d0),
        };
        if !(potential.d0.is_finite() && potential.d0 > 1.0) {
            return Err(invalid(
                "potential.d0",
                None,
                format!(
                    "must be greater than 1 (influence distance = scale * (d0 - 1)), got {}",
                    potential.d0
                ),
            ));
        }
        let pd = PlannerParams::default();
        let planner = PlannerParams {
            step: positive("planner.step", raw.planner.step.unwrap_or(pd.step))?,
            tolerance: positive(
                "planner.tolerance",
                raw.planner.tolerance.unwrap_or(pd.tolerance),
            )?,
            waypoint_spacing: positive(
                "planner.waypoint_spacing",
                raw.planner.waypoint_spacing.unwrap_or(pd.waypoint_spacing),
            )?,
            trap_window: positive(
                "planner.trap_window",
                raw.planner.trap_window.unwrap_or(pd.trap_window),
            )?,
        };

        let mut lines = BTreeMap::new();
        lines.insert("leader.start", line(&raw.leader.start.span()).unwrap_or(1));
        lines.insert("leader.goal", line(&raw.leader.goal.span()).unwrap_or(1));
        let leader = LeaderSpec {
            start: finite_point(
                "leader.start",
                line(&raw.leader.start.span()),
                raw.leader.start.get_ref(),
            )?,
            goal: finite_point(
                "leader.goal",
                line(&raw.leader.goal.span()),
                raw.leader.goal.get_ref(),
            )?,
            speed: positive("leader.speed", raw.leader.speed)?,
            goal_tolerance: positive(
                "leader.goal_tolerance",
                raw.leader.goal_tolerance.unwrap_or(2.0),
            )?,
        };

        let f = raw.formation;
        let adj_line = line(&f.adjacency.span());
        let graph = Graph::new(f.adjacency.get_ref())
            .map_err(|e| invalid("formation.adjacency", adj_line, e.to_string()))?;
        if raw.follower.len() != graph.followers() {
            return Err(invalid(
                "follower",
                adj_line,
                format!(
                    "the adjacency matrix is {size}x{size}, i.e. {n} followers and the leader, but there are {got} [[follower]] tables",
                    size = graph.ships(),
                    n = graph.followers(),
                    got = raw.follower.len()
                ),
            ));
        }
        let da = AdaptParams::default();
        let adapt = AdaptParams {
            gain: f.gain.unwrap_or(da.gain),
            max_rate: positive(
                "formation.max_deviation_rate",
                f.max_deviation_rate.unwrap_or(da.max_rate),
            )?,
            adaptive: f.adaptive.unwrap_or(true),
        };
        if !(adapt.gain.is_finite() && adapt.gain >= 0.0) {
            return Err(invalid(
                "formation.gain",
                None,
                format!("must be finite and non-negative, got {}", adapt.gain),
            ));
        }

        let mut followers = Vec::with_capacity(raw.follower.len());
        let mut shape_names: Option<Vec<String>> = None;
        for (i, table) in raw.follower.into_iter().enumerate() {
            let id = i + 1;
            let key = format!("follower[{id}]");
            let first_line = table.values().map(|v| line_of(text, v.span().start)).min();
            let Some(start) = table.get("start") else {
                return Err(invalid(
                    format!("{key}.start"),
                    first_line,
                    "missing (every follower needs a start position)",
                ));
            };
            let start_line = line(&start.span());
            let start = finite_point(&format!("{key}.start"), start_line, start.get_ref())?;
            let mut shapes = BTreeMap::new();
            for (name, v) in &table {
                if name != "start" {
                    shapes.insert(
                        name.clone(),
                        finite_point(&format!("{key}.{name}"), line(&v.span()), v.get_ref())?,
                    );
                }
            }
            let names: Vec<String> = shapes.keys().cloned().collect();
            match &shape_names {
                None => shape_names = Some(names),
                Some(expected) if *expected != names => {
                    let missing: Vec<&String> =
                        expected.iter().filter(|n| !names.contains(n)).collect();
                    let extra: Vec<&String> =
                        names.iter().filter(|n| !expected.contains(n)).collect();
                    return Err(invalid(
                        key,
                        first_line,
                        format!(
                            "defines shapes {names:?} but follower 1 defines {expected:?} (missing {missing:?}, unexpected {extra:?}); every follower needs one [x, y] per shape"
                        ),
                    ));
                }
                Some(_) => {}
            }
            followers.push(FollowerSpec {
                start,
                shapes,
                line: start_line,
            });
        }
        let shapes = shape_names.unwrap_or_default();
        for (which, name) in [("formation.normal", &f.normal), ("formation.safe", &f.safe)] {
            if !shapes.contains(name) {
                return Err(invalid(
                    which,
                    None,
                    format!(
                        "shape {name:?} is not defined by the followers (they define {shapes:?})"
                    ),
                ));
            }
        }
        let formation = FormationSpec {
            graph,
            normal: f.normal,
            safe: f.safe,
            shapes,
            adapt,
            gamma: positive("formation.gamma", f.gamma.unwrap_or(1.0))?,
            max_speed: positive("formation.max_speed", f.max_speed.unwrap_or(8.0))?,
            settle_tolerance: positive(
                "formation.settle_tolerance",
                f.settle_tolerance.unwrap_or(0.1),
            )?,
        };
        if formation.gamma * dt >= 1.0 {
            return Err(invalid(
                "formation.gamma",
                None,
                format!("gamma * dt = {} must be below 1 for the discrete law to converge without overshoot", formation.gamma * dt),
            ));
        }
        let comms = parse_comms(raw.comms, raw.seed, &formation.graph)?;
        Ok(Self {
            name: raw.name,
            dt,
            max_steps: raw.max_steps,
            seed: raw.seed,
            map,
            potential,
            planner,
            leader,
            formation,
            followers,
            min_separation: positive(
                "safety.min_separation",
                raw.safety.min_separation.unwrap_or(2.0),
            )?,
            comms,
            lines,
        })
    }

    /// Number of ships, followers and leader.
    pub fn ships(&self) -> usize {
        self.followers.len() + 1
    }
    /// The leader's id, n + 1.
    pub fn leader_id(&self) -> ShipId {
        self.formation.graph.leader()
    }

    /// Control parameters of follower `id` (1-based).
    pub fn follower_params(&self, id: ShipId) -> FollowerParams {
        let f = &self.followers[id as usize - 1];
        FollowerParams {
            normal: f.shapes[&self.formation.normal],
            safe: f.shapes[&self.formation.safe],
            adapt: self.formation.adapt,
            gamma: self.formation.gamma,
            max_speed: self.formation.max_speed,
        }
    }

    /// Build the map: from the image bytes for an image map (the caller reads the file),
    /// by rasterising obstacles otherwise.
    pub fn build_map(&self, image: Option<&[u8]>) -> Result<GridMap, ScenarioError> {
        match (&self.map, image) {
            (MapSpec::Image { resolution, .. }, Some(bytes)) => {
                Ok(GridMap::from_image_bytes(bytes, *resolution)?)
            }
            (MapSpec::Image { path, .. }, None) => Err(invalid(
                "map.image",
                None,
                format!("the image {path:?} was not provided"),
            )),
            (
                MapSpec::Obstacles {
                    width,
                    height,
                    resolution,
                    obstacles,
                },
                _,
            ) => Ok(GridMap::from_obstacles(
                *width,
                *height,
                *resolution,
                obstacles,
            )?),
        }
    }

    /// Check the positions of the scenario against its map: every start and the goal on
    /// water inside the map.
    pub fn check_map(&self, map: &GridMap) -> Result<(), ScenarioError> {
        let (w, h) = map.size();
        let check = |key: String, line: Option<usize>, p: Vec2| match map.is_land(p) {
            None => Err(invalid(
                key,
                line,
                format!("({}, {}) is outside the {w} m x {h} m map", p.x, p.y),
            )),
            Some(true) => Err(invalid(key, line, format!("({}, {}) is on land", p.x, p.y))),
            Some(false) => Ok(()),
        };
        check(
            "leader.start".into(),
            self.lines.get("leader.start").copied(),
            self.leader.start,
        )?;
        check(
            "leader.goal".into(),
            self.lines.get("leader.goal").copied(),
            self.leader.goal,
        )?;
        for (i, f) in self.followers.iter().enumerate() {
            check(format!("follower[{}].start", i + 1), f.line, f.start)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) const SMALL: &str = r#"
name = "small"
dt = 0.1
max_steps = 100
seed = 3

[map]
size = [200, 100]
resolution = 1.0
obstacles = [
  { type = "rect", min = [90, 0], max = [110, 20] },
  { type = "circle", center = [150, 80], radius = 5 },
]

[leader]
start = [20, 50]
goal = [180, 50]
speed = 2.0

[formation]
adjacency = [[0, 1], [0, 0]]
normal = "S1"
safe = "S2"

[[follower]]
start = [10, 50]
S1 = [-10, 0]
S2 = [-5, 0]
"#;

    #[test]
    fn small_scenario_parses_with_thesis_defaults() {
        let s = Scenario::parse(SMALL).unwrap();
        assert_eq!(s.name, "small");
        assert_eq!(s.ships(), 2);
        assert_eq!(s.leader_id(), 2);
        assert_eq!(s.formation.adapt, AdaptParams::default());
        assert_eq!(s.potential, PotentialParams::default());
        assert_eq!(s.formation.gamma, 1.0);
        assert_eq!(s.formation.max_speed, 8.0);
        assert_eq!(s.min_separation, 2.0);
        assert_eq!(s.comms.max_age, 0.5);
        assert_eq!(s.comms.hold_time, 10.0);
        assert_eq!(s.comms.faults, FaultPlan::none(3));
        let p = s.follower_params(1);
        assert_eq!(p.normal, Vec2::new(-10.0, 0.0));
        assert_eq!(p.safe, Vec2::new(-5.0, 0.0));
        let map = s.build_map(None).unwrap();
        assert_eq!((map.rows(), map.cols()), (100, 200));
        s.check_map(&map).unwrap();
    }

    #[test]
    fn unknown_key_is_named_with_its_line() {
        let text = SMALL.replace("speed = 2.0", "speed = 2.0\nsped = 3.0");
        let err = Scenario::parse(&text).unwrap_err().to_string();
        assert!(err.contains("sped") && err.contains("line 19"), "{err}");
    }

    #[test]
    fn wrong_deviation_count_is_an_error() {
        let text = SMALL.replace("S2 = [-5, 0]", "S2 = [-5, 0, 1]");
        let err = Scenario::parse(&text).unwrap_err().to_string();
        assert!(
            err.contains("follower[1].S2 (line 28)") && err.contains("3 numbers"),
            "{err}"
        );
        let text = SMALL.replace("S2 = [-5, 0]\n", "");
        let err = Scenario::parse(&text).unwrap_err().to_string();
        assert!(
            err.contains("formation.safe") && err.contains("S2"),
            "{err}"
        );
        let text = SMALL.replace(
            "adjacency = [[0, 1], [0, 0]]",
            "adjacency = [[0, 0, 1], [0, 0, 1], [0, 0, 0]]",
        );
        let err = Scenario::parse(&text).unwrap_err().to_string();
        assert!(
            err.contains("2 followers") && err.contains("1 [[follower]]"),
            "{err}"
        );
    }

    #[test]
    fn follower_with_a_different_set_of_shapes_is_named() {
        let text =
            format!("{SMALL}\n[[follower]]\nstart = [10, 60]\nS1 = [-10, 10]\nS3 = [0, 0]\n")
                .replace(
                    "adjacency = [[0, 1], [0, 0]]",
                    "adjacency = [[0, 0, 1], [0, 0, 1], [0, 0, 0]]",
                );
        let err = Scenario::parse(&text).unwrap_err().to_string();
        assert!(
            err.starts_with("follower[2]") && err.contains("S3"),
            "{err}"
        );
    }

    #[test]
    fn start_on_land_is_named() {
        let text = SMALL.replace("start = [10, 50]", "start = [100, 10]");
        let s = Scenario::parse(&text).unwrap();
        let err = s
            .check_map(&s.build_map(None).unwrap())
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("follower[1].start") && err.contains("on land") && err.contains("line 26"),
            "{err}"
        );
    }

    #[test]
    fn graph_errors_carry_the_adjacency_line() {
        let text = SMALL.replace(
            "adjacency = [[0, 1], [0, 0]]",
            "adjacency = [[0, 0], [1, 0]]",
        );
        let err = Scenario::parse(&text).unwrap_err().to_string();
        assert!(
            err.contains("formation.adjacency (line 21)") && err.contains("leader"),
            "{err}"
        );
    }

    #[test]
    fn unknown_obstacle_type_and_field_are_errors() {
        let text = SMALL.replace("type = \"circle\"", "type = \"blob\"");
        assert!(Scenario::parse(&text)
            .unwrap_err()
            .to_string()
            .contains("blob"));
        let text = SMALL.replace("radius = 5", "radius = 5, colour = 1");
        assert!(Scenario::parse(&text)
            .unwrap_err()
            .to_string()
            .contains("colour"));
    }

    #[test]
    fn comms_section_builds_the_fault_plan() {
        let text = format!(
            "{SMALL}\n[comms]\nmax_age = 0.4\ndrop = 0.1\nburst = {{ p_enter = 0.01, p_leave = 0.3 }}\nrange = 150\nlinks = [{{ from = 2, to = 1, drop = 0.3 }}]\noutages = [{{ ship = 1, from = 4.0, to = 9.0 }}, {{ link = [2, 1], from = 1.0, to = 2.0 }}, {{ from = 20.0, to = 21.0 }}]\n"
        );
        let s = Scenario::parse(&text).unwrap();
        let f = &s.comms.faults;
        assert_eq!(f.seed, 3);
        assert_eq!(f.default.drop, 0.1);
        assert_eq!(f.default.burst.unwrap().loss_bad, 1.0);
        assert_eq!(f.link(2, 1).drop, 0.3);
        assert_eq!(f.range, Some(150.0));
        assert_eq!(f.outages[0].scope, Scope::Ship(1));
        assert_eq!(f.outages[1].scope, Scope::Link { from: 2, to: 1 });
        assert_eq!(f.outages[2].scope, Scope::Fleet);
        for (bad, needle) in [
            ("drop = 1.5", "comms.drop"),
            ("links = [{ from = 1, to = 2 }]", "not a link"),
            ("links = [{ from = 9, to = 1 }]", "ship 9 does not exist"),
            ("outages = [{ from = 5.0, to = 1.0 }]", "from < to"),
            ("burst = { p_enter = 2.0, p_leave = 0.1 }", "p_enter"),
            ("dorp = 0.1", "dorp"),
        ] {
            let text = format!("{SMALL}\n[comms]\n{bad}\n");
            let err = Scenario::parse(&text).unwrap_err().to_string();
            assert!(err.contains(needle), "{bad}: {err}");
        }
    }

    #[test]
    fn map_needs_exactly_one_source() {
        let text = SMALL.replace("size = [200, 100]", "size = [200, 100]\nimage = \"x.png\"");
        assert!(Scenario::parse(&text)
            .unwrap_err()
            .to_string()
            .contains("not both"));
    }
}
