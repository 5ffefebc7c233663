//! What a run is set up with: the map checked against the scenario, its fields, the
//! leader's planned path, and each ship built from them. The simulator and the agent
//! both set up through here.

use crate::control::corridor::Corridor;
use crate::control::safety::Guard;
use std::sync::Arc;

use crate::control::graph::ShipId;
use crate::control::ship::{FollowerSetup, LinkPolicy, Ship};
use crate::geometry::field::Fields;
use crate::geometry::map::GridMap;
use crate::planning::planner::{plan, PlanError, PlannedPath};
use crate::run::scenario::{Scenario, ScenarioError};

/// Why a scenario cannot be run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetupError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The planner's message is part of this one (not a separate cause).
    #[error("planning the leader's path: {0}")]
    Plan(PlanError),
}

impl From<PlanError> for SetupError {
    fn from(e: PlanError) -> Self {
        Self::Plan(e)
    }
}

/// The scenario's positions against the map, and its current file read.
fn check(s: &Scenario, map: &GridMap) -> Result<(), SetupError> {
    s.check_map(map)?;
    if s.current_file.is_some() && s.environment.grid.is_none() {
        return Err(SetupError::Scenario(ScenarioError::Invalid {
            key: "environment.current_file".into(),
            line: None,
            message: "the file was not read (Scenario::set_current_csv)".into(),
        }));
    }
    Ok(())
}

/// Everything computed once per run from the map: fields and the leader's path.
#[derive(Debug, Clone)]
pub struct World {
    pub map: Arc<GridMap>,
    pub fields: Arc<Fields>,
    pub path: Arc<PlannedPath>,
    /// The plan's clearance along it, for the followers' trail.
    pub corridor: Arc<Corridor>,
}

impl World {
    /// Check the scenario's positions against the map (the one place this is done), build
    /// the fields, plan the leader's path. The coordinator and the simulator plan; ships
    /// take the coordinator's plan ([`World::with_plan`]): the leader follows it, followers
    /// hold on it when they lose their path to the leader.
    pub fn prepare(s: &Scenario, map: GridMap) -> Result<Self, SetupError> {
        check(s, &map)?;
        let fields = Fields::new(&map, s.potential);
        let path = plan(&map, &fields, &s.leader, &s.planner)?;
        let corridor = Corridor::new(&path.timed, &fields, map.resolution());
        Ok(Self {
            map: Arc::new(map),
            fields: Arc::new(fields),
            path: Arc::new(path),
            corridor: Arc::new(corridor),
        })
    }

    /// The scenario's positions against the map, as [`World::prepare`] checks them
    /// before it plans.
    pub fn check(s: &Scenario, map: &GridMap) -> Result<(), SetupError> {
        check(s, map)
    }

    /// A world made of parts computed once for many runs of variants of one scenario (a
    /// sweep): the scenario's positions are checked against the map as in
    /// [`World::prepare`]; the caller answers for the parts being what `prepare` would
    /// compute for `s` (the same map, potential, leader and planner).
    pub fn from_parts(
        s: &Scenario,
        map: Arc<GridMap>,
        fields: Arc<Fields>,
        path: Arc<PlannedPath>,
        corridor: Arc<Corridor>,
    ) -> Result<Self, SetupError> {
        check(s, &map)?;
        Ok(Self {
            map,
            fields,
            path,
            corridor,
        })
    }

    /// A ship's world from the map and the plan the coordinator made on it: the scenario's
    /// positions checked as in [`World::prepare`], the plan taken as it is (no ship plans
    /// again), and the fields computed as the ship reads them ([`Fields::lazy`]), so that
    /// a ship pays at start-up for no more than the water around it.
    pub fn with_plan(s: &Scenario, map: GridMap, path: PlannedPath) -> Result<Self, SetupError> {
        check(s, &map)?;
        // The plan must be this scenario's leader's: from its start, at its speed.
        let start = path.waypoints.first().copied().unwrap_or(s.leader.start);
        let (away, speed) = ((start - s.leader.start).norm(), path.timed.speed());
        if away > map.resolution() || speed != s.leader.speed {
            return Err(SetupError::Plan(PlanError::Received(format!(
                "it starts at ({:.2}, {:.2}) at {speed} m/s; this scenario's leader starts at \
                 ({:.2}, {:.2}) at {} m/s (the coordinator runs another scenario?)",
                start.x, start.y, s.leader.start.x, s.leader.start.y, s.leader.speed
            ))));
        }
        let map = Arc::new(map);
        let fields = Fields::lazy(map.clone(), s.potential);
        // (The fields along the plan, computed here once rather than inside a step.)
        let corridor = Corridor::new(&path.timed, &fields, map.resolution());
        Ok(Self {
            fields: Arc::new(fields),
            map,
            path: Arc::new(path),
            corridor: Arc::new(corridor),
        })
    }

    /// Realtime: the step at which a ship whose coordinator is gone ends its run,
    /// `comms.linger` after the leader's planned arrival (at most `max_steps`). Every ship
    /// and the coordinator compute the same step from the same plan.
    pub fn orphan_end(&self, s: &Scenario) -> u64 {
        let end = (self.path.timed.duration() + s.comms.linger) / s.dt;
        (end.ceil() as u64).min(s.max_steps)
    }

    /// Ship `id` of the scenario: the leader on the timed path; a follower on its fields,
    /// with the same path as the reference it holds on when cut off from the leader.
    pub fn ship(&self, s: &Scenario, id: ShipId) -> Ship {
        let path = self.path.timed.clone();
        let policy = LinkPolicy {
            max_speed: s.fastest_ship(),
            ..LinkPolicy::from(&s.comms)
        };
        let ship = if id == s.leader_id() {
            Ship::leader(id, path, s.dt, policy)
        } else {
            self.follower(s, id, path, policy)
        };
        if s.dynamics.model.is_point() {
            return ship;
        }
        // A kinetic ship starts at rest pointing along the leader's first leg.
        let timed = &self.path.timed;
        let first = timed.position(s.dt.max(1.0)) - timed.position(0.0);
        let heading = if first.norm() > 0.0 {
            first.y.atan2(first.x)
        } else {
            0.0
        };
        ship.with_dynamics(Arc::new(s.dynamics.clone()), s.environment.clone(), heading)
    }

    fn follower(
        &self,
        s: &Scenario,
        id: ShipId,
        path: Arc<crate::planning::planner::TimedPath>,
        policy: LinkPolicy,
    ) -> Ship {
        let setup = FollowerSetup {
            id,
            start: s.followers[id as usize - 1].start,
            params: s.follower_params(id),
            links: s.formation.graph.in_links(id).to_vec(),
            fields: self.fields.clone(),
            reference: path,
            leader: s.leader_id(),
        };
        let graph = &s.formation.graph;
        // The in-neighbours that hear this ship too share its barriers.
        let mutual = graph
            .in_links(id)
            .iter()
            .map(|&(j, _)| j)
            .filter(|&j| graph.in_links(j).iter().any(|&(k, _)| k == id))
            .collect();
        let guard = Guard::new(
            s.safety,
            self.map.resolution(),
            setup.params.max_speed,
            s.fastest_ship(),
            s.dt,
        );
        // Ship i trails i stations of `trail_spacing` behind the leader.
        let behind = id as f64 * s.safety.trail_spacing;
        Ship::follower(setup, s.dt, policy).with_safety(
            guard,
            self.map.clone(),
            mutual,
            self.corridor.clone(),
            behind,
        )
    }
}
