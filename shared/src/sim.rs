//! In-process fleet simulator: every ship's [`Ship`] state machine over an in-memory bus,
//! one step at a time, all ships updating from step-k values (Jacobi). Faults are injected
//! by the ships themselves, exactly as in a networked run.

use std::sync::Arc;

use crate::field::Fields;
use crate::graph::ShipId;
use crate::map::GridMap;
use crate::metrics::{Monitor, ShipNetwork, Summary};
use crate::planner::{plan, PlanError, PlannedPath, TimedPath};
use crate::scenario::{Scenario, ScenarioError};
use crate::ship::{Comms, EventAt, Ship, ShipState};

/// Why a scenario cannot be run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error("planning the leader's path: {0}")]
    Plan(#[from] PlanError),
}

/// Everything computed once per run from the map: fields and the leader's path.
#[derive(Debug, Clone)]
pub struct World {
    pub map: Arc<GridMap>,
    pub fields: Arc<Fields>,
    pub path: Arc<PlannedPath>,
}

impl World {
    /// Check positions against the map, build the fields, plan the leader's path.
    pub fn prepare(s: &Scenario, map: GridMap) -> Result<Self, SimError> {
        s.check_map(&map)?;
        let fields = Fields::new(&map, s.potential);
        let path = plan(
            &map,
            &fields,
            s.leader.start,
            s.leader.goal,
            s.leader.speed,
            &s.planner,
        )?;
        Ok(Self {
            map: Arc::new(map),
            fields: Arc::new(fields),
            path: Arc::new(path),
        })
    }
}

/// A ship's communication behaviour from the scenario's `[comms]`.
pub fn ship_comms(s: &Scenario) -> Comms {
    Comms {
        max_age: s.comms.max_age,
        hold_time: s.comms.hold_time,
        faults: Arc::new(s.comms.faults.clone()),
    }
}

/// Build ship `id` of a scenario: the leader on the timed path; a follower on its fields,
/// with the same path as the reference it holds on when cut off from the leader.
pub fn build_ship(
    s: &Scenario,
    id: ShipId,
    fields: Arc<Fields>,
    path: Arc<TimedPath>,
    comms: Comms,
) -> Ship {
    if id == s.leader_id() {
        Ship::leader(id, path, s.dt, comms)
    } else {
        Ship::follower(
            id,
            fields,
            s.follower_params(id),
            s.formation.graph.in_links(id),
            s.followers[id as usize - 1].start,
            s.dt,
            path,
            s.leader_id(),
            comms,
        )
    }
}

/// Run the scenario to its end (arrived and settled, every follower stopped, or
/// `max_steps`), calling `on_step` with every step's states (ship 1 first, leader last),
/// step 0 included, and the events of the step that produced them.
pub fn simulate(
    s: &Scenario,
    world: &World,
    mut on_step: impl FnMut(&[ShipState], &[EventAt]),
) -> Summary {
    let timed = Arc::new(world.path.timed.clone());
    let comms = ship_comms(s);
    let mut ships: Vec<Ship> = (1..=s.ships() as ShipId)
        .map(|id| build_ship(s, id, world.fields.clone(), timed.clone(), comms.clone()))
        .collect();
    let mut states: Vec<ShipState> = ships.iter().map(|sh| *sh.state()).collect();
    let mut events = Vec::new();
    let mut monitor = Monitor::new(s);
    loop {
        monitor.record(&world.map, &world.fields, &states);
        on_step(&states, &events);
        events.clear();
        if monitor.finished() || states[0].step >= s.max_steps {
            break;
        }
        for ship in ships.iter_mut() {
            for k in 0..ship.in_degree() {
                let j = ship.in_neighbour(k);
                ship.receive(states[j as usize - 1]);
            }
        }
        for (ship, slot) in ships.iter_mut().zip(states.iter_mut()) {
            // The bus has just delivered every in-neighbour's state of this step.
            *slot = ship.step().expect("every in-neighbour state was delivered");
            events.extend(ship.take_events());
        }
    }
    let mut summary = monitor.summary(0.0);
    let sent = states[0].step + 1;
    let network: Vec<ShipNetwork> = ships
        .iter()
        .map(|sh| ShipNetwork {
            ship: sh.id(),
            sent,
            links: sh.link_stats(),
            degraded_s: sh.degraded_time(),
        })
        .collect();
    summary.add_network(&network);
    summary
}
