//! A ship under a kinetic model: the law's command (or, for the leader, its timed path)
//! through the guidance and the model, in place of the point model's Euler step.

use std::sync::Arc;

use crate::control::dynamics::{Body, DynamicsSpec, Environment, Motion};
use crate::control::safety::backstop::Backstop;
use crate::control::safety::SafetyParams;
use crate::geometry::field::Fields;
use crate::geometry::map::{GridMap, Vec2};

use super::state::{Command, ShipState};

/// The model, the disturbance it moves in, and the ship's part of the motion that is not
/// on the wire.
#[derive(Debug, Clone)]
pub(super) struct Kinetic {
    spec: Arc<DynamicsSpec>,
    env: Environment,
    body: Body,
}

fn motion(s: &ShipState) -> Motion {
    Motion {
        pos: s.pos,
        vel: s.vel,
        psi: s.psi,
        r: s.r,
    }
}

/// A follower's state at k+1: the hull's motion and the deviation it publishes.
fn followed(own: &ShipState, m: Motion, (dev, dev_rate): (Vec2, Vec2), dt: f64) -> ShipState {
    ShipState {
        step: own.step + 1,
        t: (own.step + 1) as f64 * dt,
        pos: m.pos,
        vel: m.vel,
        psi: m.psi,
        r: m.r,
        dev,
        dev_rate,
        ..*own
    }
}

impl Kinetic {
    pub fn new(spec: Arc<DynamicsSpec>, env: Environment) -> Self {
        Self {
            spec,
            env,
            body: Body::default(),
        }
    }

    fn advance(&mut self, own: &ShipState, cmd: Option<Vec2>, dt: f64) -> Motion {
        let s = &self.spec;
        s.model
            .step(&s.gains, motion(own), &mut self.body, cmd, &self.env, dt)
    }

    /// A follower's step k -> k+1 from its state at k and the law's command.
    pub fn follow(&mut self, own: &ShipState, c: Command, dt: f64) -> ShipState {
        let m = self.advance(own, c.u, dt);
        followed(own, m, (c.dev, c.dev_rate), dt)
    }

    /// The hull's top speed through the water (m/s).
    pub fn top_speed(&self) -> f64 {
        self.spec.model.max_speed().unwrap_or(f64::INFINITY)
    }

    /// A backstop for this hull in its water.
    pub fn backstop(&self, params: &SafetyParams, resolution: f64, dt: f64) -> Backstop {
        Backstop::new(params, resolution, &self.spec, &self.env, dt)
    }

    /// A filtered follower's step k -> k+1 under the filter's velocity `cmd`, through the
    /// backstop; the command the hull was given is returned with the state.
    #[allow(clippy::too_many_arguments)]
    pub fn follow_guarded(
        &mut self,
        own: &ShipState,
        cmd: Vec2,
        (dev, dev_rate): (Vec2, Vec2),
        backstop: &mut Backstop,
        map: &GridMap,
        fields: &Fields,
        dt: f64,
    ) -> (ShipState, Vec2) {
        let (m, given) = backstop.step(
            &self.spec,
            &self.env,
            motion(own),
            &mut self.body,
            cmd,
            map,
            fields,
            dt,
        );
        (followed(own, m, (dev, dev_rate), dt), given)
    }

    /// The leader's step k -> k+1 towards its timed path: `target` is the path's state at
    /// k+1, `at_k` the path's position at k. The command is the path's velocity plus
    /// `path_gain` times the distance from the path's point of the moment.
    pub fn lead(&mut self, own: &ShipState, target: &ShipState, at_k: Vec2, dt: f64) -> ShipState {
        let cmd = target.vel + (at_k - own.pos) * self.spec.path_gain;
        let m = self.advance(own, Some(cmd), dt);
        ShipState {
            pos: m.pos,
            vel: m.vel,
            psi: m.psi,
            r: m.r,
            ..*target
        }
    }

    /// Continue from a state received from elsewhere: the body velocities from its
    /// velocity over ground and heading, the shafts and the guidance started afresh.
    pub fn resume(&mut self, s: &ShipState) {
        let (c, sn) = (s.psi.cos(), s.psi.sin());
        self.body = Body {
            u: c * s.vel.x + sn * s.vel.y,
            v: -sn * s.vel.x + c * s.vel.y,
            ..Body::default()
        };
    }
}
