//! The safety filter between the law and the model: it changes a follower's commanded
//! velocity as little as possible so that the ship keeps `min_clearance` from land and
//! the map's edge, and `min_separation` from the ships it knows, as discrete-time control
//! barrier functions solved as a small quadratic programme ([`qp::nearest`]).
//!
//! For the point model (`ξ(k+1) = ξ(k) + u dt`) each barrier is a half-plane of
//! velocities. With `h = n·(ξ - q) - D` for a land point `q`, `n` the unit vector from `q`
//! to the ship and `0 < γ <= 1` the barrier gain, the plane `-n·u dt <= γ h` gives
//! `n·(ξ(k+1) - q) - D >= (1 - γ) h >= 0`, and `|ξ(k+1) - q| >= n·(ξ(k+1) - q)`: a ship
//! that starts clear stays clear of every point it has a plane for. Land is the land
//! cells: one plane per cell centre within reach, at `D = min_clearance + h_cell/√2` (the
//! farthest a cell's square reaches from its centre), so the ship keeps `min_clearance`
//! from the land squares themselves. A cell farther than `D + reach/γ` (`reach`, the
//! farthest the ship can move in a step) cannot be reached in one step and needs no
//! plane. A ship does not leave the map: a plane per edge near it. Every land, edge and
//! shared plane holds `u = 0`, so against them the programme is feasible whenever the
//! ship is clear now.
//!
//! Two followers that hear each other share a barrier: each takes half of the allowed
//! closing, `-n·u_i dt <= γ (d - S) / 2`, from the same step-k positions, so together they
//! close by at most `γ (d - S)`. A ship that does not hear this one is a moving obstacle
//! and the follower takes the whole barrier on the relative velocity,
//! `-n·(u - u_o) dt <= γ (d - S)`: for the leader `u_o` is its plan's next velocity
//! (exact: a point leader follows its plan), for a follower that does not hear this one
//! the worst case, its top speed straight at this ship. Such a plane does not hold
//! `u = 0` within `S + reach/γ`: there the follower moves away, and only land, the
//! command's bound or a disc wider than the gap can make that infeasible; then it keeps
//! clear of land and breaks the ships' barriers least. A follower knows every ship within `sensing_range`, heard or not
//! ([`crate::control::sensing`]); one sensed at the current step filters against it too
//! and shares the barrier, one known from an older state is a disc that grows with its age.
//!
//! A filter that does not act returns its input bit for bit, so runs where it never acts
//! (every thesis configuration) are unchanged.

pub mod backstop;
pub mod qp;

use crate::geometry::field::Fields;
use crate::geometry::map::{Corners, GridMap, Vec2};

use qp::HalfPlane;

/// `[safety]` as the ships use it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyParams {
    /// Whether the filter runs at all (`false` gives the thesis's law alone).
    pub enabled: bool,
    /// The least distance (m) a ship keeps from land and the map's edge.
    pub min_clearance: f64,
    /// Ships closer than this (m) count as a collision, and the filter keeps them apart.
    pub min_separation: f64,
    /// γ in (0, 1]: the share of the distance to a barrier a ship may close in one step.
    pub barrier_gain: f64,
    /// Metres of the leader's path between two followers falling in behind it: follower i
    /// trails `i * trail_spacing` behind the leader.
    pub trail_spacing: f64,
    /// A follower senses every ship within this distance (m), heard over the
    /// communication graph or not, as radar or AIS would show it.
    pub sensing_range: f64,
}

impl Default for SafetyParams {
    fn default() -> Self {
        Self {
            enabled: true,
            min_clearance: 3.0,
            min_separation: 2.0,
            barrier_gain: 0.5,
            trail_spacing: 8.0,
            sensing_range: 50.0,
        }
    }
}

/// The ships' barriers keep `min_separation` plus this (m), for rounding and for the
/// change of a moving obstacle's velocity within a step.
pub const SEPARATION_MARGIN: f64 = 0.01;

/// How far (m) inside the map's edges a ship stays.
const EDGE: f64 = 1e-6;

/// How long (s) the filter must leave a command untouched before it counts as released.
pub const RELEASE_AFTER: f64 = 1.0;

/// Ships farther than this (m) get no plane, for ships that move at most `reach` m in a
/// step: together they close by at most `2 reach`, and a plane of share one half binds
/// only within `S + 2 reach / (γ/2)`.
pub fn ships_window(params: &SafetyParams, reach: f64) -> f64 {
    params.min_separation + SEPARATION_MARGIN + 4.0 * reach / params.barrier_gain
}

/// How a known ship's barrier is shared.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Share {
    /// It hears this ship and filters too: each keeps half of the barrier.
    Half,
    /// It does not hear this ship and its next velocity is known (the leader, by its
    /// plan): this ship keeps all of the barrier, on the relative velocity.
    Full,
    /// It does not hear this ship and its next velocity is not known: this ship keeps all
    /// of the barrier against the other coming straight at it at its top speed (m/s).
    Blind { speed: f64 },
}

/// A ship this one knows at step k.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Other {
    pub pos: Vec2,
    pub vel: Vec2,
    pub share: Share,
    /// Metres added to the separation it is kept at: a ship not heard for a while may
    /// be anywhere within this of where it was last seen.
    pub grow: f64,
}

/// A change of the filter's state, for the ship's events.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Change {
    /// It changed a command, after [`RELEASE_AFTER`] or more without.
    Engaged,
    /// It left every command untouched for [`RELEASE_AFTER`]; the largest correction of
    /// the episode (m/s).
    Released { max_correction: f64 },
    /// No velocity met every barrier: the ship kept clear of land and broke the ships'
    /// barriers least, or stopped.
    Infeasible,
}

/// Totals over a run, for the summary.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SafetyStats {
    /// Steps in which the filter changed the command.
    pub acting_steps: u64,
    /// The largest correction |u - u_law| (m/s).
    pub max_correction: f64,
}

/// One ship's filter: its parameters, its map and its state (engaged or not).
#[derive(Debug, Clone)]
pub struct Guard {
    params: SafetyParams,
    /// A land cell's centre is kept this far: `min_clearance + h/√2`.
    land_distance: f64,
    /// Cells nearer than this to the ship get a plane.
    window: f64,
    /// The fastest any ship moves in a step (m), for the ships' window.
    other_reach: f64,
    planes: Vec<HalfPlane>,
    cache: Corners<f64>,
    /// The last sample of the field's clearance, and where.
    land_sample: Option<(Vec2, f64)>,
    engaged: bool,
    /// The last time it acted.
    acted_at: f64,
    episode_max: f64,
    infeasible: bool,
    stats: SafetyStats,
}

impl Guard {
    /// A filter for a ship whose command is bounded by `max_axis` per axis (m/s), in a
    /// fleet whose fastest ship moves `fastest` m/s, stepped every `dt` s on cells of
    /// `resolution` m.
    pub fn new(
        params: SafetyParams,
        resolution: f64,
        max_axis: f64,
        fastest: f64,
        dt: f64,
    ) -> Self {
        let reach = max_axis * std::f64::consts::SQRT_2 * dt;
        let land_distance = params.min_clearance + resolution * std::f64::consts::FRAC_1_SQRT_2;
        Self {
            params,
            land_distance,
            window: land_distance + reach / params.barrier_gain,
            other_reach: fastest.max(max_axis * std::f64::consts::SQRT_2) * dt,
            planes: Vec::new(),
            cache: Corners::default(),
            land_sample: None,
            engaged: false,
            acted_at: f64::NEG_INFINITY,
            episode_max: 0.0,
            infeasible: false,
            stats: SafetyStats::default(),
        }
    }

    pub fn params(&self) -> &SafetyParams {
        &self.params
    }

    /// Keep land cell centres at least `distance` (m) away, if that is farther than now:
    /// a hull's filter keeps it where its backstop can still anchor
    /// ([`backstop::Backstop::shore`]).
    pub fn keep_land(&mut self, distance: f64) {
        if distance > self.land_distance {
            self.window += distance - self.land_distance;
            self.land_distance = distance;
        }
    }

    pub fn stats(&self) -> SafetyStats {
        self.stats
    }

    /// The distance field's value (m) a way must keep for the filter to let a ship sail it:
    /// its distance from land cell centres and half a metre.
    pub fn way_clearance(&self) -> f64 {
        self.land_distance + 0.5
    }

    /// Ships farther than this (m) get no plane: none can close the gap in one step.
    pub fn ships_window(&self) -> f64 {
        ships_window(&self.params, self.other_reach)
    }

    /// The velocity nearest to `want` that keeps every barrier, for a ship at `pos` at
    /// time `t` whose command is bounded by `max_axis` per axis; `on` receives the
    /// changes of state. `want` itself, bit for bit, when it keeps them all.
    #[allow(clippy::too_many_arguments)]
    pub fn filter(
        &mut self,
        pos: Vec2,
        want: Vec2,
        max_axis: f64,
        map: &GridMap,
        fields: &Fields,
        others: &[Other],
        dt: f64,
        t: f64,
        mut on: impl FnMut(Change),
    ) -> Vec2 {
        let got = self.propose(pos, want, max_axis, map, fields, others, dt, &mut on);
        self.record(want, got, t, &mut on);
        got
    }

    /// [`Guard::filter`]'s velocity, without counting it: a hull's backstop may change it
    /// further ([`Guard::record`] then counts the step once).
    #[allow(clippy::too_many_arguments)]
    pub fn propose(
        &mut self,
        pos: Vec2,
        want: Vec2,
        max_axis: f64,
        map: &GridMap,
        fields: &Fields,
        others: &[Other],
        dt: f64,
        on: &mut impl FnMut(Change),
    ) -> Vec2 {
        let land = self.land_near(pos, map, fields);
        if !land && self.clear_of_edges_and_ships(pos, map, others) {
            // No plane could bind: the law's command as it is.
            self.infeasible = false;
            return want;
        }
        let ship_planes = self.planes_for(pos, max_axis, map, land, others, dt);
        if self.planes.iter().all(|p| p.excess(want) <= qp::EPS) {
            // Every barrier kept: nothing to change (nor to turn for; a ship not heard
            // for a while is a wide disc that need not bind).
            self.infeasible = false;
            return want;
        }
        let wish = self.starboard(pos, want, others);
        match qp::nearest(wish, &self.planes) {
            Some(v) => {
                self.infeasible = false;
                v
            }
            None => {
                if !self.infeasible {
                    self.infeasible = true;
                    on(Change::Infeasible);
                }
                self.least_violating(wish, ship_planes)
            }
        }
    }

    /// Count a step in which the command `want` became `got` at time `t` (the filter's
    /// or, for a hull, its backstop's: [`backstop`]).
    pub fn record(&mut self, want: Vec2, got: Vec2, t: f64, on: &mut impl FnMut(Change)) {
        if got != want {
            let correction = (got - want).norm();
            self.stats.acting_steps += 1;
            self.stats.max_correction = self.stats.max_correction.max(correction);
            if !self.engaged {
                self.engaged = true;
                self.episode_max = 0.0;
                on(Change::Engaged);
            }
            self.episode_max = self.episode_max.max(correction);
            self.acted_at = t;
        } else {
            self.release_if_quiet(t, on);
        }
    }

    /// No velocity keeps every barrier: land first, and of the velocities that keep it,
    /// the one nearest to `wish` that breaks the ships' barriers least (each relaxed by
    /// the same, smallest amount, found by bisection: a ship inside another's disc moves
    /// out of it as fast as it can, rather than forget it). Not clear of land (it cannot
    /// be, from a clear start): it stands still.
    fn least_violating(&mut self, wish: Vec2, ship_planes: usize) -> Vec2 {
        let land = self.planes.len() - ship_planes;
        // Land alone: the nearest to the wish (none if the ship is not clear: stand still).
        let Some(clear) = qp::nearest(wish, &self.planes[..land]) else {
            return Vec2::zeros();
        };
        // Relaxed by how far `clear` breaks them, the ships' planes all hold it.
        let worst = (self.planes[land..].iter())
            .map(|p| p.excess(clear))
            .fold(0.0_f64, f64::max);
        if worst <= 0.0 {
            return clear;
        }
        let mut relaxed = self.planes.clone();
        let mut solve = |by: f64| {
            for (r, p) in relaxed[land..].iter_mut().zip(&self.planes[land..]) {
                r.b = p.b + by;
            }
            qp::nearest(wish, &relaxed)
        };
        let (mut lo, mut hi) = (0.0, worst);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if solve(mid).is_some() {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        solve(hi).unwrap_or(clear)
    }

    /// An engaged filter that has left the commands untouched for [`RELEASE_AFTER`] is
    /// released, with the episode's largest correction.
    fn release_if_quiet(&mut self, t: f64, on: &mut impl FnMut(Change)) {
        if self.engaged && t - self.acted_at >= RELEASE_AFTER - 1e-9 {
            self.engaged = false;
            on(Change::Released {
                max_correction: self.episode_max,
            });
        }
    }

    /// Whether land cells may lie within the barrier's window: one sample of the field
    /// (which the law has just read there), and none while an earlier sample still
    /// proves the land far: the field's clearance changes by at most 1.5 times the
    /// distance moved (see `metrics::stays_above`).
    fn land_near(&mut self, pos: Vec2, map: &GridMap, fields: &Fields) -> bool {
        // The distance field (between cell centres, bilinear) is within about two cells
        // of the distance from the ship to the nearest land centre.
        let slack = |c: f64| c - 2.2 * map.resolution() - self.window;
        if let Some((at, c)) = self.land_sample {
            if slack(c) > 1.5 * (pos - at).norm() {
                return false;
            }
        }
        let c = fields.clearance_near(pos, &mut self.cache);
        self.land_sample = Some((pos, c));
        slack(c) < 0.0
    }

    /// Whether the ship is farther than any barrier's window from the map's edges and
    /// every ship it knows.
    fn clear_of_edges_and_ships(&self, pos: Vec2, map: &GridMap, others: &[Other]) -> bool {
        let (w, h) = map.size();
        let window = self.window;
        let edges = pos.x < window || pos.y < window || w - pos.x < window || h - pos.y < window;
        !edges && self.near_ships(pos, others).next().is_none()
    }

    /// The ships within the ships' window, with their distance and the unit vector from
    /// them to this ship.
    fn near_ships<'a>(
        &self,
        pos: Vec2,
        others: &'a [Other],
    ) -> impl Iterator<Item = (&'a Other, f64, Vec2)> {
        let far = self.ships_window();
        others.iter().filter_map(move |o| {
            let off = pos - o.pos;
            let d = off.norm();
            (d < far + o.grow && d >= 1e-9).then(|| (o, d, off / d))
        })
    }

    /// Two ships heading into each other would stop face to face, each holding its half
    /// of the barrier: a command that breaks a barrier and closes on a ship within the
    /// ships' window gains a turn to starboard as large as its closing speed, so both
    /// pass port to port (rule 14's way). The barriers still bound the result; a wish
    /// that closes on no ship is returned as it is.
    fn starboard(&self, pos: Vec2, want: Vec2, others: &[Other]) -> Vec2 {
        let mut wish = want;
        for (_, _, n) in self.near_ships(pos, others) {
            let closing = -n.dot(&want);
            if closing > 0.0 {
                // Starboard of the way towards the other, -n turned clockwise.
                wish += Vec2::new(-n.y, n.x) * closing;
            }
        }
        wish
    }

    /// Fill `self.planes`: the command's box, the map's edges, the land cells in reach
    /// (when `land` may be near), then the ships (their count is returned, as they come
    /// last).
    fn planes_for(
        &mut self,
        pos: Vec2,
        max_axis: f64,
        map: &GridMap,
        land: bool,
        others: &[Other],
        dt: f64,
    ) -> usize {
        let gain = self.params.barrier_gain;
        let mut planes = std::mem::take(&mut self.planes);
        planes.clear();
        for a in [
            Vec2::new(1.0, 0.0),
            Vec2::new(-1.0, 0.0),
            Vec2::new(0.0, 1.0),
            Vec2::new(0.0, -1.0),
        ] {
            planes.push(HalfPlane { a, b: max_axis });
        }
        let (w, h) = map.size();
        let window = self.window;
        // The edges, x = 0, x = w, y = 0, y = h, are not land (the thesis starts its
        // followers on the map's edge) but a ship does not leave the map: it stays
        // `EDGE` inside, for rounding (or where it is, if nearer).
        for (gap, a) in [
            (pos.x, Vec2::new(-1.0, 0.0)),
            (w - pos.x, Vec2::new(1.0, 0.0)),
            (pos.y, Vec2::new(0.0, -1.0)),
            (h - pos.y, Vec2::new(0.0, 1.0)),
        ] {
            if gap < window {
                planes.push(HalfPlane {
                    a,
                    b: (gap - EDGE).max(0.0) / dt,
                });
            }
        }
        if land {
            land_planes(&mut planes, map, pos, window, self.land_distance, gain / dt);
        }
        let before = planes.len();
        let sep = self.params.min_separation + SEPARATION_MARGIN;
        // Both ships move at most `2 reach` closer in a step: farther than
        // `sep + 2 reach / (γ share)` (the ships' window), no plane can bind.
        for (o, d, n) in self.near_ships(pos, others) {
            planes.push(match o.share {
                Share::Half => HalfPlane {
                    a: -n,
                    b: 0.5 * gain * (d - sep) / dt,
                },
                // n·(u - u_o) dt >= -γ (d - S), with u_o its next velocity.
                Share::Full => HalfPlane {
                    a: -n,
                    b: gain * (d - sep) / dt - n.dot(&o.vel),
                },
                // The same with u_o = -speed n.
                Share::Blind { speed } => HalfPlane {
                    a: -n,
                    b: gain * (d - sep - o.grow) / dt - speed,
                },
            });
        }
        let ships = planes.len() - before;
        self.planes = planes;
        ships
    }
}

/// A plane for every land cell whose centre is nearer than `window` to `pos`, keeping
/// the ship `distance` from it: `-n·u <= k (d - distance)` with `k = γ/dt`.
fn land_planes(
    planes: &mut Vec<HalfPlane>,
    map: &GridMap,
    pos: Vec2,
    window: f64,
    distance: f64,
    k: f64,
) {
    let (rows, cols, res) = (map.rows(), map.cols(), map.resolution());
    let span = |lo: f64, hi: f64, n: usize| {
        let a = (lo / res).floor().max(0.0) as usize;
        let b = ((hi / res).floor().max(-1.0) as isize).min(n as isize - 1);
        (a, b)
    };
    let (c0, c1) = span(pos.x - window, pos.x + window, cols);
    let (b0, b1) = span(pos.y - window, pos.y + window, rows);
    let land = map.land();
    for from_bottom in b0 as isize..=b1 {
        let row = rows - 1 - from_bottom as usize;
        for col in c0 as isize..=c1 {
            let col = col as usize;
            if !land.get(row * cols + col) {
                continue;
            }
            let c = map.centre(row, col);
            let off = pos - c;
            let d = off.norm();
            if d >= window || d < 1e-9 {
                continue;
            }
            planes.push(HalfPlane {
                a: -off / d,
                b: k * (d - distance),
            });
        }
    }
}

#[cfg(test)]
mod tests;
