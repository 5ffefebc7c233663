//! Scenario files: the TOML schema as serde types that mirror the file
//! (`deny_unknown_fields`, `raw.rs`), and one validation step per section into the types the
//! code uses. What is validated here is trusted afterwards; the positions against the map
//! are checked once, by [`Scenario::check_map`] (through `World::prepare`).
//!
//! No file is read here: callers pass the text, and the map image bytes (see
//! [`MapSpec::build`]); paths in the file are returned as written.

mod comms;
mod dynamics;
mod formation;
mod leader;
mod map;
pub mod overrides;
mod raw;
mod values;

pub use crate::control::dynamics::DynamicsSpec;
pub use crate::planning::planner::LeaderSpec;
pub use comms::CommsSpec;
pub use formation::{FollowerSpec, FormationSpec};
pub use map::MapSpec;
pub use values::ScenarioError;

use crate::control::dynamics::Environment;
use crate::control::graph::ShipId;
use crate::control::safety::SafetyParams;
use crate::control::ship::FollowerParams;
use crate::geometry::field::PotentialParams;
use crate::geometry::map::{GridMap, Vec2};
use crate::planning::planner::PlannerParams;

use leader::LeaderLines;
use raw::RawScenario;
use values::{invalid, positive, probability, Result, Text};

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
    /// `[safety]`: the filter's parameters; `min_separation` also counts collisions.
    pub safety: SafetyParams,
    pub comms: CommsSpec,
    /// How the ships move (`[dynamics]`, the thesis's point by default).
    pub dynamics: DynamicsSpec,
    /// Current and wind (`[environment]`), which no ship is told of.
    pub environment: Environment,
    /// `[environment] current_file` as written (relative to the scenario file); the
    /// caller reads it and gives its text to [`Scenario::set_current_csv`].
    pub current_file: Option<String>,
    leader_lines: LeaderLines,
}

/// `[safety]` validated: distances positive, the gain in (0, 1].
fn safety(raw: &raw::RawSafety) -> Result<SafetyParams> {
    let gain = raw.barrier_gain;
    if !(gain > 0.0 && gain <= 1.0) {
        return Err(invalid(
            "safety.barrier_gain",
            None,
            format!("must be in (0, 1], got {gain}"),
        ));
    }
    Ok(SafetyParams {
        enabled: raw.enabled,
        min_clearance: positive("safety.min_clearance", raw.min_clearance)?,
        min_separation: positive("safety.min_separation", raw.min_separation)?,
        barrier_gain: gain,
        trail_spacing: positive("safety.trail_spacing", raw.trail_spacing)?,
        sensing_range: positive("safety.sensing_range", raw.sensing_range)?,
    })
}

/// The most cells the potential's influence may span: the fields keep squared distances
/// in cells as `u32` up to twice the influence plus two cells.
pub const MAX_INFLUENCE_CELLS: f64 = 16_384.0;

impl Scenario {
    /// Parse and validate a scenario from its TOML text.
    pub fn parse(text: &str) -> Result<Self> {
        let raw: RawScenario =
            toml::from_str(text).map_err(|e| ScenarioError::Parse(e.to_string()))?;
        let text = Text(text);
        if raw.name.trim().is_empty() {
            return Err(invalid("name", None, "must not be empty"));
        }
        let dt = positive("dt", raw.dt)?;
        if raw.max_steps == 0 {
            return Err(invalid("max_steps", None, "must be at least 1"));
        }
        let map_line = text.line_of(&raw.map);
        let map = MapSpec::validate(raw.map.into_inner(), map_line)?;
        let georef = map.georef();
        let (leader, leader_lines) = LeaderSpec::validate(
            raw.leader.get_ref(),
            text.line_of(&raw.leader),
            text,
            georef.as_ref(),
        )?;
        let formation_line = text.line_of(&raw.formation);
        let (formation, followers) = FormationSpec::validate(
            raw.formation.into_inner(),
            raw.follower,
            formation_line,
            dt,
            text,
            georef.as_ref(),
        )?;
        let comms = CommsSpec::validate(raw.comms, raw.seed, &formation.graph)?;
        let dynamics = DynamicsSpec::validate(raw.dynamics)?;
        let environment = dynamics::environment(&raw.environment, &dynamics.model)?;
        let safety = safety(&raw.safety)?;
        let mut planner = leader::planner(raw.planner)?;
        if safety.enabled {
            // The followers' filter keeps min_clearance from land squares: the plan keeps
            // as much from the cell centres the field measures, where the water allows.
            planner.clearance =
                safety.min_clearance + map.resolution() * std::f64::consts::FRAC_1_SQRT_2;
        }
        let scenario = Self {
            name: raw.name,
            dt,
            max_steps: raw.max_steps,
            seed: raw.seed,
            map,
            potential: leader::potential(raw.potential)?,
            planner,
            leader,
            formation,
            followers,
            safety,
            comms,
            dynamics,
            current_file: raw.environment.current_file.clone(),
            environment,
            leader_lines,
        };
        scenario.check_sensing()?;
        Ok(scenario)
    }

    /// A follower must sense every ship its filter may need a barrier against.
    fn check_sensing(&self) -> Result<()> {
        let s = &self.safety;
        let window = crate::control::safety::ships_window(s, self.fastest_ship() * self.dt);
        if s.enabled && s.sensing_range < window {
            return Err(invalid(
                "safety.sensing_range",
                None,
                format!(
                    "must be at least {window:.2} m, the distance within which the filter \
                     keeps ships apart at these speeds (min_separation + 4 x the fastest \
                     ship's step / barrier_gain), got {}",
                    s.sensing_range
                ),
            ));
        }
        Ok(())
    }

    /// Override the seed (CLI `--seed`); the fault plan follows it.
    pub fn set_seed(&mut self, seed: u64) {
        self.seed = seed;
        self.comms.faults.seed = seed;
    }

    /// Override the random loss of every link (CLI `--drop`).
    pub fn set_drop(&mut self, drop: f64) -> Result<()> {
        let d = probability("--drop", drop)?;
        self.comms.faults.default.drop = d;
        for (_, l) in &mut self.comms.faults.links {
            l.drop = d;
        }
        Ok(())
    }

    /// The current grid of `current_file` from the file's text, read by the caller (no
    /// file is read here); its errors name the key, and the line in the file.
    pub fn set_current_csv(&mut self, text: &str) -> Result<()> {
        let grid = crate::control::dynamics::current::CurrentGrid::from_csv(text)
            .map_err(|e| invalid("environment.current_file", None, e.to_string()))?;
        self.environment.grid = Some(std::sync::Arc::new(grid));
        Ok(())
    }

    /// The width (m) of the sea-area tiles the followers sense through, `None` when none
    /// senses (no filter).
    pub fn sensing_width(&self) -> Option<f64> {
        self.safety.enabled.then_some(self.safety.sensing_range)
    }

    /// How the coordinator judges the steps a sea-area picture may stay quiet: the largest
    /// ships' window of any follower's filter (and a metre for rounding), the farthest any
    /// ship moves in a step.
    pub fn quiet(&self) -> crate::control::sensing::Quiet {
        let axis = (1..=self.followers.len() as ShipId)
            .map(|id| self.follower_params(id).max_speed)
            .fold(0.0, f64::max);
        let reach = self.fastest_ship().max(axis * std::f64::consts::SQRT_2) * self.dt;
        crate::control::sensing::Quiet {
            window: crate::control::safety::ships_window(&self.safety, reach) + 1.0,
            reach,
            leader: self.leader_id(),
        }
    }

    /// Whether the ships move under a kinetic model (telemetry then has `psi` and `r`).
    pub fn kinetic(&self) -> bool {
        !self.dynamics.model.is_point()
    }

    /// Number of ships, followers and leader.
    pub fn ships(&self) -> usize {
        self.followers.len() + 1
    }

    /// The fastest any ship of the scenario can move (m/s): a follower's input is
    /// saturated per axis at `formation.max_speed`, the leader cruises at `leader.speed`;
    /// a kinetic model moves at most its own top speed plus the current's.
    pub fn fastest_ship(&self) -> f64 {
        let point = (self.formation.max_speed * std::f64::consts::SQRT_2).max(self.leader.speed);
        match self.dynamics.fastest(&self.environment) {
            None => point,
            Some(kinetic) => kinetic.max(self.leader.speed),
        }
    }

    /// The leader's id, n + 1.
    pub fn leader_id(&self) -> ShipId {
        self.formation.graph.leader()
    }

    /// Control parameters of follower `id` (1-based).
    pub fn follower_params(&self, id: ShipId) -> FollowerParams {
        let f = &self.followers[id as usize - 1];
        FollowerParams::new(
            f.shapes[&self.formation.normal],
            f.shapes[&self.formation.safe],
            self.formation.adapt,
            self.formation.gamma,
            self.formation.max_speed,
            self.formation.frame,
        )
    }

    /// Build the map: from the image bytes for an image map (the caller reads the file),
    /// by rasterising obstacles otherwise.
    pub fn build_map(&self, image: Option<&[u8]>) -> Result<GridMap> {
        self.map.build(image)
    }

    /// A chart's map from its land already read ([`MapSpec::build_from_land`]).
    pub fn build_map_from_land(&self, land: &crate::geometry::chart::Land) -> Result<GridMap> {
        self.map.build_from_land(land)
    }

    /// Check the positions of the scenario against its map: every start and the goal on
    /// water inside the map.
    pub fn check_map(&self, map: &GridMap) -> Result<()> {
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
            self.leader_lines.start,
            self.leader.start,
        )?;
        check(
            "leader.goal".into(),
            self.leader_lines.goal,
            self.leader.goal,
        )?;
        for (i, f) in self.followers.iter().enumerate() {
            check(format!("follower[{}].start", i + 1), f.line, f.start)?;
        }
        // The fields keep squared distances in cells as u32 up to twice the influence.
        let cells = self.potential.influence_distance() / map.resolution();
        if cells > MAX_INFLUENCE_CELLS {
            return Err(invalid(
                "potential.scale",
                None,
                format!(
                    "the influence distance scale * (d0 - 1) = {} m is {cells:.0} cells of the map's {} m; at most {MAX_INFLUENCE_CELLS} cells",
                    self.potential.influence_distance(),
                    map.resolution()
                ),
            ));
        }
        // A hull's backstop reads the distance field as far as its anchors keep from land:
        // the field reads every distance from the band on as the band (twice the
        // influence and two cells), where no check could ever pass.
        if self.kinetic() && self.safety.enabled {
            let backstop = crate::control::safety::backstop::Backstop::new(
                &self.safety,
                map.resolution(),
                &self.dynamics,
                &self.environment,
                self.dt,
            );
            let band = 2.0 * self.potential.influence_distance() + 2.0 * map.resolution();
            if band <= backstop.shore() {
                return Err(invalid(
                    "potential.scale",
                    None,
                    format!(
                        "the distance field reads land only up to {band:.1} m (twice the influence distance scale * (d0 - 1) and two cells), but a hull's backstop needs {:.1} m for its anchors: raise potential.scale, or set [safety] enabled = false",
                        backstop.shore()
                    ),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
