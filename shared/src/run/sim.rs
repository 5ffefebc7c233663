//! In-process fleet simulator: every ship's [`Ship`] state machine over an in-memory bus,
//! one step at a time, all ships updating from step-k values (Jacobi). Faults are injected
//! by the ships themselves, exactly as in a networked run.

use crate::control::graph::ShipId;
use crate::control::sensing::Tiles;
use crate::control::ship::{EventAt, Ship, ShipEvent, ShipState};
use crate::protocol::events::Record;
use crate::protocol::telemetry::{link_sample_every, LinkSample};
use crate::run::metrics::{Monitor, ShipNetwork, Summary};
use crate::run::scenario::Scenario;
use crate::run::world::World;

/// Fleets up to this size find the ships near each other pair by pair, without tiles.
const BRUTE_FORCE: usize = 32;

/// What the simulator reports as it goes.
pub trait Observer {
    /// Every step's states (ship 1 first, leader last), step 0 included, and the events of
    /// the step that produced them.
    fn step(&mut self, states: &[ShipState], events: &[EventAt]);
    /// A ship's in-link counters, once per simulated second (as agents sample them).
    fn links(&mut self, _ship: ShipId, _sample: &LinkSample) {}
}

/// An observer of the steps only.
struct Steps<F>(F);

impl<F: FnMut(&[ShipState], &[EventAt])> Observer for Steps<F> {
    fn step(&mut self, states: &[ShipState], events: &[EventAt]) {
        (self.0)(states, events)
    }
}

/// Run the scenario to its end (arrived and settled, every follower stopped, or
/// `max_steps`), calling `on_step` with every step's states and events.
pub fn simulate(
    s: &Scenario,
    world: &World,
    on_step: impl FnMut(&[ShipState], &[EventAt]),
) -> Summary {
    simulate_observed(s, world, &mut Steps(on_step))
}

/// [`simulate`], reporting to an observer of the steps and the link counters.
pub fn simulate_observed(s: &Scenario, world: &World, observer: &mut dyn Observer) -> Summary {
    let mut ships: Vec<Ship> = (1..=s.ships() as ShipId)
        .map(|id| world.ship(s, id))
        .collect();
    let mut states: Vec<ShipState> = ships.iter().map(|sh| *sh.state()).collect();
    let mut events = Vec::new();
    // The filter's events, for the summary.
    let mut safety = Vec::new();
    let mut monitor = Monitor::new(s, &world.path.timed);
    let sample_every = link_sample_every(s.dt);
    // Steps until the next link sample (a countdown, not a division every step).
    let mut to_sample = 0;
    // Every follower with a filter senses the ships near it, heard or not (radar, not the
    // graph: the fault plan does not apply). Only those within the fleet's largest ships'
    // window can change a filter's command, so only those are handed over: the same
    // commands, bit for bit, as sensing all within `sensing_range` (as the agents do),
    // at a fraction of the cost.
    let range = ships.iter().find_map(Ship::sensing_range);
    let window = s.quiet().window;
    let mut tiles = range.map(|r| Tiles::new(r.max(window)));
    let mut near = Vec::new();
    loop {
        monitor.record(&world.map, &world.fields, &states);
        observer.step(&states, &events);
        events.clear();
        let k = states[0].step;
        if to_sample == 0 {
            to_sample = sample_every;
            for ship in ships.iter().filter(|sh| sh.in_degree() > 0) {
                let links = ship.link_stats();
                observer.links(
                    ship.id(),
                    &LinkSample {
                        step: k,
                        t: states[0].t,
                        links,
                    },
                );
            }
        }
        to_sample -= 1;
        if monitor.finished() {
            break;
        }
        for ship in ships.iter_mut() {
            for k in 0..ship.in_degree() {
                let j = ship.in_neighbour(k);
                ship.receive(states[j as usize - 1]);
            }
        }
        if let Some(tiles) = tiles.as_mut() {
            let small = states.len() <= BRUTE_FORCE;
            if !small {
                tiles.fill(states.iter().map(|s| s.pos));
            }
            for (i, ship) in ships.iter_mut().enumerate() {
                if ship.sensing_range().is_none() {
                    continue;
                }
                ship.clear_sensed();
                if small {
                    let p = states[i].pos;
                    near.clear();
                    near.extend(
                        (0..states.len())
                            .filter(|&j| j != i && (states[j].pos - p).norm() <= window),
                    );
                } else {
                    tiles.near(i, window, &mut near);
                }
                for &j in &near {
                    ship.sense(states[j]);
                }
            }
        }
        for ship in ships.iter_mut() {
            // The bus has just delivered every in-neighbour's state of this step.
            assert!(ship.try_step(), "every in-neighbour state was delivered");
            let from = events.len();
            events.extend(ship.take_events());
            safety.extend(
                events[from..]
                    .iter()
                    .filter(|e| {
                        matches!(
                            e.event,
                            ShipEvent::SafetyEngaged | ShipEvent::SafetyReleased { .. }
                        )
                    })
                    .map(|&e| Record::from(e)),
            );
        }
        for (ship, slot) in ships.iter().zip(states.iter_mut()) {
            *slot = *ship.state();
        }
    }
    let mut summary = monitor.summary(0.0);
    summary.planner = world.path.report();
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
    summary.add_safety(&safety);
    summary
}
