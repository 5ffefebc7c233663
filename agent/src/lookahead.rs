//! The ship's fields computed ahead of it, on a thread of its own: a chunk of the lazy
//! fields computed inside a step would hold the step up by milliseconds (in realtime,
//! long enough for the ship's neighbours to count the link lost), and all of them at once
//! would make every ship of a fleet pay for the whole map at start-up.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use shared::control::graph::ShipId;
use shared::geometry::map::Vec2;
use shared::run::scenario::Scenario;
use shared::run::world::World;

/// Metres beyond the fields' band the thread keeps computed around the ship.
const AHEAD_M: f64 = 150.0;

/// How often the thread looks where the ship is.
const LOOK_EVERY: Duration = Duration::from_millis(20);

/// Where the ship is, for the thread, and whether it should stop (the [`Lookahead`] was
/// dropped).
struct Shared {
    x: AtomicU64,
    y: AtomicU64,
    stop: AtomicBool,
}

pub struct Lookahead {
    shared: Arc<Shared>,
}

impl Lookahead {
    /// Compute now the chunks the ship reads at its start (within the band of it), then
    /// keep those within the band and `AHEAD_M` of it computed on a thread of its own.
    pub fn start(world: &World, s: &Scenario, id: ShipId) -> Self {
        let at = match id == s.leader_id() {
            true => s.leader.start,
            false => s.followers[id as usize - 1].start,
        };
        let fields = world.fields.clone();
        for i in fields.chunks_near(&[at], fields.band(), at) {
            fields.ensure(i);
        }
        let shared = Arc::new(Shared {
            x: AtomicU64::new(at.x.to_bits()),
            y: AtomicU64::new(at.y.to_bits()),
            stop: AtomicBool::new(false),
        });
        let watched = shared.clone();
        let spawned = std::thread::Builder::new()
            .name("fields".into())
            .spawn(move || {
                let reach = fields.band() + AHEAD_M;
                while !watched.stop.load(Ordering::Relaxed) {
                    let q = Vec2::new(
                        f64::from_bits(watched.x.load(Ordering::Relaxed)),
                        f64::from_bits(watched.y.load(Ordering::Relaxed)),
                    );
                    for i in fields.chunks_near(&[q], reach, q) {
                        fields.ensure(i);
                    }
                    let (done, all) = fields.chunks_computed();
                    if done == all {
                        return;
                    }
                    std::thread::sleep(LOOK_EVERY);
                }
            });
        if let Err(e) = spawned {
            // The chunks are then computed as the ship reads them.
            tracing::warn!(ship = id, "cannot start the fields thread: {e}");
        }
        Self { shared }
    }

    /// The ship is at `pos`.
    pub fn at(&self, pos: Vec2) {
        self.shared.x.store(pos.x.to_bits(), Ordering::Relaxed);
        self.shared.y.store(pos.y.to_bits(), Ordering::Relaxed);
    }
}

impl Drop for Lookahead {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::protocol::wire::MapMsg;

    fn world() -> (Scenario, World) {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../configs/thesis-4-case1.toml"
        );
        let s = Scenario::parse(&std::fs::read_to_string(path).unwrap()).unwrap();
        let planned = World::prepare(&s, s.build_map(None).unwrap()).unwrap();
        let msg = MapMsg::new(&planned.map, &planned.path);
        let map = msg.to_map().unwrap();
        let plan = msg.plan.to_path(&map).unwrap();
        let world = World::with_plan(&s, map, plan).unwrap();
        // `with_plan` computes the chunks under the plan for its corridor (here, on the
        // thesis map, all of them); the lookahead's order is seen on fresh lazy fields.
        let fresh = shared::geometry::field::Fields::lazy(world.map.clone(), s.potential);
        let world = World {
            fields: std::sync::Arc::new(fresh),
            ..world
        };
        (s, world)
    }

    #[test]
    fn the_start_is_computed_at_once_and_the_water_ahead_follows_the_ship() {
        let (s, world) = world();
        let f = &world.fields;
        assert_eq!(f.chunks_computed().0, 0);
        let ahead = Lookahead::start(&world, &s, 1);
        // Ship 1 starts at the map's western end: its chunk is there before step 0.
        let start = s.followers[0].start;
        assert!(f.chunks_computed().0 >= 1);
        let far = Vec2::new(1150.0, 225.0);
        let wanted = f.chunks_near(&[far], f.band(), far);
        let around = f.chunks_near(&[start], f.band() + AHEAD_M, start);
        assert!(!around.contains(&wanted[0]));
        // The thread keeps to the water around the ship: once that is done, the far end
        // still waits.
        let waited = std::time::Instant::now();
        while f.chunks_computed().0 < around.len() {
            assert!(
                waited.elapsed() < Duration::from_secs(30),
                "the thread did not start"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        std::thread::sleep(LOOK_EVERY * 5);
        assert_eq!(f.chunks_computed().0, around.len());
        ahead.at(far);
        while f.chunks_computed().0 < f.chunks_computed().1 {
            assert!(
                waited.elapsed() < Duration::from_secs(30),
                "the thread did not follow"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}
