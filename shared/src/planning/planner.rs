//! Leader path planner: gradient descent on the total potential from start to goal with
//! trap detection, waypoint picking, PCHIP smoothing and re-timing at cruise speed.
//!
//! Differences from the thesis's MATLAB (E-2), chosen on purpose:
//! - the descent takes fixed-length steps along the negative gradient (E-2 steps by
//!   0.01·gradient, whose length shrinks towards the goal so it never arrives in its
//!   iteration budget);
//! - the smoothed curve is PCHIP in x(u), y(u) over the chord length u between waypoints,
//!   so paths that are not monotone in x work too;
//! - the leader moves along the curve at a constant cruise speed instead of one raw
//!   descent point per time step.

use std::sync::Arc;

use crate::geometry::field::Fields;
use crate::geometry::map::{GridMap, Vec2};
use crate::planning::navigation::{wavefront_path, NavError};
use crate::planning::pchip::Pchip;

/// The leg the leader plans (the validated `[leader]` section).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaderSpec {
    pub start: Vec2,
    pub goal: Vec2,
    /// Cruise speed in m/s.
    pub speed: f64,
    /// The leader has arrived within this distance of the goal (m).
    pub goal_tolerance: f64,
}

/// How the leader's raw path is found (`[planner] method`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PlanMethod {
    /// The thesis's potential field: gradient descent on the total potential.
    #[default]
    Pfm,
    /// A navigation function without local minima: a wavefront over a speed map from the
    /// distance field (`navigation`).
    Fm,
}

impl PlanMethod {
    pub fn name(self) -> &'static str {
        match self {
            PlanMethod::Pfm => "pfm",
            PlanMethod::Fm => "fm",
        }
    }
}

/// Planner parameters (scenario section `[planner]`).
///
/// Deserialised straight from its scenario section (`#[serde(default)]`: a missing key
/// takes the value of `Default`); `scenario` validates it.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerParams {
    /// Length of one descent step in metres.
    pub step: f64,
    /// The descent stops within this distance of the goal (thesis: 2 m).
    pub tolerance: f64,
    /// Distance along the raw path between picked waypoints, in metres.
    pub waypoint_spacing: f64,
    /// Window, in metres of travelled path, over which progress is judged: a descent whose
    /// net displacement over the window is under a quarter of it is trapped.
    pub trap_window: f64,
    /// `pfm` (the thesis, default) or `fm` (no local minima).
    pub method: PlanMethod,
    /// With `pfm`: when the descent is trapped (a bay, a pier), plan with `fm` instead and
    /// say so (default true).
    pub fallback: bool,
    /// The distance field's value (m, to land cell centres) the plan keeps where the water
    /// allows: `safety.min_clearance` plus half a cell's diagonal when the safety layer is
    /// on, so that the followers' filter lets them sail in the leader's wake; 0 otherwise
    /// (the plan only stays on water). Not a key of the file: set from `[safety]`.
    #[serde(skip)]
    pub clearance: f64,
}

impl Default for PlannerParams {
    fn default() -> Self {
        Self {
            step: 0.5,
            tolerance: 2.0,
            waypoint_spacing: 25.0,
            trap_window: 40.0,
            method: PlanMethod::Pfm,
            fallback: true,
            clearance: 0.0,
        }
    }
}

/// Why no path could be planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("gradient descent is trapped near ({x:.2}, {y:.2}), {dist:.1} m from the goal, after {iterations} steps: {reason}")]
    Trapped {
        x: f64,
        y: f64,
        dist: f64,
        iterations: usize,
        reason: &'static str,
    },
    #[error("gradient descent ran onto land or off the map at ({x:.2}, {y:.2}) after {iterations} steps")]
    LeftWater { x: f64, y: f64, iterations: usize },
    #[error("the smoothed path crosses land near ({x:.2}, {y:.2}) even with waypoints every {spacing:.1} m")]
    SmoothingHitsLand { x: f64, y: f64, spacing: f64 },
    #[error("the descent's path passes {clearance:.2} m from land, nearer than the {wanted:.2} m the followers' safety filter keeps (safety.min_clearance and half a cell's diagonal)")]
    TooNearLand { clearance: f64, wanted: f64 },
    #[error("the wavefront planner: {0}")]
    Unreachable(NavError),
    #[error("the plan received is not a path on this map: {0}")]
    Received(String),
}

/// A received plan's longest path, in half perimeters of its map (the descent's own
/// budget is fifty), and its most waypoints.
const MAX_PATH_PERIMETERS: f64 = 50.0;
const MAX_WAYPOINTS: usize = 1 << 20;
/// The most samples a plan from outside is smoothed into (134 MB of points): with a
/// map's own resolution, fifty perimeters of a 10 km square map take 2 M.
const MAX_SAMPLES: f64 = (1u64 << 23) as f64;

/// A planned leader path: the raw descent, the waypoints, and the smoothed timed curve.
#[derive(Debug, Clone)]
pub struct PlannedPath {
    pub raw: Vec<Vec2>,
    pub waypoints: Vec<Vec2>,
    /// Shared by every ship of an in-process fleet.
    pub timed: Arc<TimedPath>,
    /// The method that planned it.
    pub method: PlanMethod,
    /// Why the potential field's descent was given up for the wavefront, if it was.
    pub fallback: Option<String>,
}

impl PlannedPath {
    /// The least value of the distance field along the timed curve (m).
    pub fn min_clearance(&self, fields: &Fields) -> f64 {
        (self.timed.samples.iter())
            .map(|q| fields.clearance(*q))
            .fold(f64::INFINITY, f64::min)
    }

    /// The path another process planned, from its waypoints and cruise speed: the same
    /// PCHIP and timing as [`plan`]'s, so the same samples bit for bit (without the raw
    /// descent, which only the planner's outputs show). Refused unless it is a path of
    /// finite waypoints whose smoothed curve stays on this map's water.
    pub fn from_waypoints(
        map: &GridMap,
        waypoints: Vec<Vec2>,
        speed: f64,
        method: PlanMethod,
        fallback: Option<String>,
    ) -> Result<Self, PlanError> {
        let bad = |m: String| Err(PlanError::Received(m));
        if waypoints.len() < 2 {
            return bad(format!("{} waypoints", waypoints.len()));
        }
        if let Some(w) = waypoints
            .iter()
            .find(|w| !(w.x.is_finite() && w.y.is_finite()))
        {
            return bad(format!("waypoint ({}, {}) is not finite", w.x, w.y));
        }
        if !(speed.is_finite() && speed > 0.0) {
            return bad(format!("cruise speed {speed} m/s"));
        }
        // Checked before smoothing, which samples every half cell of the curve: a plan
        // can hold no more than a map-sized path.
        if let Some(w) = waypoints.iter().find(|w| !map.is_water(**w)) {
            return bad(format!("waypoint ({:.2}, {:.2}) is not on water", w.x, w.y));
        }
        let (width, height) = map.size();
        let longest = MAX_PATH_PERIMETERS * (width + height);
        let length: f64 = waypoints.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        if waypoints.len() > MAX_WAYPOINTS || length > longest {
            return bad(format!(
                "{} waypoints, {length:.0} m: more than this map's paths ({MAX_WAYPOINTS}, {longest:.0} m)",
                waypoints.len()
            ));
        }
        // A resolution so small that half of it is zero, or one that makes the samples
        // too many for memory, is refused here (found by the wire fuzzer: a map message
        // at 5e-324 m per cell asked for usize::MAX samples).
        let ds = map.resolution().min(1.0) / 2.0;
        let samples = (length / ds).ceil();
        if !(ds > 0.0 && samples <= MAX_SAMPLES) {
            return bad(format!(
                "{length:.3} m at {} m per cell would be {samples} samples (at most {MAX_SAMPLES})",
                map.resolution()
            ));
        }
        let timed = TimedPath::smooth(&waypoints, speed, ds);
        if let Some(p) = timed.samples.iter().find(|p| !map.is_water(**p)) {
            return bad(format!(
                "it crosses land or leaves the map at ({:.2}, {:.2})",
                p.x, p.y
            ));
        }
        Ok(Self {
            raw: Vec::new(),
            waypoints,
            timed: Arc::new(timed),
            method,
            fallback,
        })
    }

    /// What `summary.json` says about the plan.
    pub fn report(&self) -> PlanReport {
        PlanReport {
            method: self.method,
            fallback_from_pfm: self.fallback.clone(),
        }
    }
}

/// How the leader's path was planned, for `summary.json`.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct PlanReport {
    pub method: PlanMethod,
    /// The potential field's failure, when the wavefront planned instead.
    pub fallback_from_pfm: Option<String>,
}

/// Plan the leader's path from its start to its goal.
///
/// The inputs are trusted: the scenario validated the parameters, and `World::prepare`
/// checked that start and goal are on water inside the map.
pub fn plan(
    map: &GridMap,
    fields: &Fields,
    leader: &LeaderSpec,
    params: &PlannerParams,
) -> Result<PlannedPath, PlanError> {
    let (start, goal) = (leader.start, leader.goal);
    let fm = || -> Result<PlannedPath, PlanError> {
        let raw = wavefront_path(map, fields, start, goal, params.clearance)
            .map_err(PlanError::Unreachable)?;
        smooth_raw(map, fields, raw, leader, params, PlanMethod::Fm)
    };
    match params.method {
        PlanMethod::Fm => fm(),
        PlanMethod::Pfm => {
            let pfm = descend(map, fields, start, goal, params)
                .and_then(|raw| smooth_raw(map, fields, raw, leader, params, PlanMethod::Pfm))
                .and_then(|path| {
                    // A descent that grazes the shore leaves the followers' filter no
                    // wake to trail in: the wavefront keeps the clearance where it can.
                    let c = path.min_clearance(fields);
                    if c < params.clearance && params.fallback {
                        Err(PlanError::TooNearLand {
                            clearance: c,
                            wanted: params.clearance,
                        })
                    } else {
                        Ok(path)
                    }
                });
            match pfm {
                Err(e) if params.fallback => {
                    let mut path = fm()?;
                    path.fallback = Some(e.to_string());
                    Ok(path)
                }
                other => other,
            }
        }
    }
}

/// Waypoints on the raw path, PCHIP through them, re-timed at the cruise speed; waypoints
/// closer together while the curve cuts land, or comes nearer to it than
/// `params.clearance` where the raw path itself does not.
fn smooth_raw(
    map: &GridMap,
    fields: &Fields,
    raw: Vec<Vec2>,
    leader: &LeaderSpec,
    params: &PlannerParams,
    method: PlanMethod,
) -> Result<PlannedPath, PlanError> {
    let (goal, speed) = (leader.goal, leader.speed);
    let mut spacing = params.waypoint_spacing;
    // The clearance the curve must keep: what was asked, where the raw path itself has it
    // (sampled once; nothing when nothing was asked).
    let keep = if params.clearance > 0.0 {
        (raw.iter())
            .map(|q| fields.clearance(*q))
            .fold(params.clearance, f64::min)
    } else {
        0.0
    };
    loop {
        let waypoints = pick_waypoints(&raw, goal, spacing);
        let timed = TimedPath::smooth(&waypoints, speed, map.resolution().min(1.0) / 2.0);
        let near =
            |p: &Vec2| !map.is_water(*p) || (keep > 0.0 && fields.clearance(*p) < keep - 1e-9);
        let hit = timed.samples.iter().find(|p| near(p)).copied();
        let hit = match hit {
            // Only too near (on water): at the finest spacing that is the best there is.
            Some(p) if map.is_water(p) && spacing <= 2.0 * params.step => None,
            other => other,
        };
        match hit {
            None => {
                return Ok(PlannedPath {
                    raw,
                    waypoints,
                    timed: Arc::new(timed),
                    method,
                    fallback: None,
                })
            }
            Some(p) if spacing <= 2.0 * params.step => {
                return Err(PlanError::SmoothingHitsLand {
                    x: p.x,
                    y: p.y,
                    spacing,
                })
            }
            Some(_) => spacing /= 2.0,
        }
    }
}

/// Fixed-step descent along the total force until within `tolerance` of the goal.
fn descend(
    map: &GridMap,
    fields: &Fields,
    start: Vec2,
    goal: Vec2,
    p: &PlannerParams,
) -> Result<Vec<Vec2>, PlanError> {
    let (w, h) = map.size();
    // A generous budget: fifty times the map's half perimeter in steps.
    let max_iterations = ((w + h) * 50.0 / p.step).ceil() as usize;
    let window = ((p.trap_window / p.step).ceil() as usize).max(4);
    let mut path = vec![start];
    let mut q = start;
    let trapped = |q: Vec2, iterations, reason| PlanError::Trapped {
        x: q.x,
        y: q.y,
        dist: (goal - q).norm(),
        iterations,
        reason,
    };
    for it in 1..=max_iterations {
        if (goal - q).norm() <= p.tolerance {
            return Ok(path);
        }
        let f = fields.total_force(q, goal);
        let len = f.norm();
        if len.is_nan() || len <= 1e-12 {
            return Err(trapped(
                q,
                it,
                "the potential is flat here (a local minimum or saddle)",
            ));
        }
        q += f * (p.step / len);
        if !map.is_water(q) {
            return Err(PlanError::LeftWater {
                x: q.x,
                y: q.y,
                iterations: it,
            });
        }
        path.push(q);
        if path.len() > window {
            let back = path[path.len() - 1 - window];
            if (q - back).norm() < 0.25 * window as f64 * p.step {
                return Err(trapped(
                    q,
                    it,
                    "it oscillates without progress (a local minimum of the potential)",
                ));
            }
        }
    }
    Err(trapped(q, max_iterations, "the iteration budget ran out"))
}

/// Waypoints every `spacing` metres of arc length along `raw`, its last point, and the
/// goal itself (the descent stops within tolerance, in open water).
fn pick_waypoints(raw: &[Vec2], goal: Vec2, spacing: f64) -> Vec<Vec2> {
    let mut out = vec![raw[0]];
    let mut since = 0.0;
    for pair in raw.windows(2) {
        since += (pair[1] - pair[0]).norm();
        if since >= spacing {
            out.push(pair[1]);
            since = 0.0;
        }
    }
    let last = *raw.last().unwrap_or(&raw[0]);
    if (last - *out.last().unwrap_or(&last)).norm() > 1e-9 {
        out.push(last);
    }
    if (goal - last).norm() > 1e-9 {
        // Replace a final waypoint that is too close to the goal to give a clean tangent.
        if out.len() > 2 && (goal - last).norm() < spacing / 4.0 {
            out.pop();
        }
        out.push(goal);
    }
    out
}

/// The length of path over which [`TimedPath::heading`] takes its direction (m).
pub const HEADING_SPAN: f64 = 20.0;

/// A curve re-timed at constant speed: position as a function of time.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedPath {
    /// Dense samples of the smoothed curve.
    pub samples: Vec<Vec2>,
    /// Cumulative arc length at each sample.
    arclen: Vec<f64>,
    speed: f64,
}

impl TimedPath {
    /// PCHIP through `waypoints` parameterised by chord length, sampled every `ds` metres
    /// of chord, then timed at `speed` m/s.
    pub fn smooth(waypoints: &[Vec2], speed: f64, ds: f64) -> Self {
        let mut u = vec![0.0];
        let mut pts = vec![waypoints[0]];
        for w in &waypoints[1..] {
            let d = (*w - *pts.last().unwrap_or(w)).norm();
            if d > 1e-9 {
                u.push(u.last().copied().unwrap_or(0.0) + d);
                pts.push(*w);
            }
        }
        let samples = if pts.len() < 2 {
            pts
        } else {
            let xs: Vec<f64> = pts.iter().map(|p| p.x).collect();
            let ys: Vec<f64> = pts.iter().map(|p| p.y).collect();
            match (Pchip::new(&u, &xs), Pchip::new(&u, &ys)) {
                (Ok(px), Ok(py)) => {
                    let total = *u.last().unwrap_or(&0.0);
                    let n = (total / ds).ceil().max(1.0) as usize;
                    (0..=n)
                        .map(|k| {
                            let s = total * k as f64 / n as f64;
                            Vec2::new(px.eval(s), py.eval(s))
                        })
                        .collect()
                }
                // Unreachable with strictly increasing u; fall back to the polyline.
                _ => pts,
            }
        };
        Self::from_polyline(samples, speed)
    }

    /// The cruise speed, m/s.
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// Time a polyline at constant speed.
    pub fn from_polyline(samples: Vec<Vec2>, speed: f64) -> Self {
        let mut arclen = Vec::with_capacity(samples.len());
        let mut acc = 0.0;
        for (i, p) in samples.iter().enumerate() {
            if i > 0 {
                acc += (p - samples[i - 1]).norm();
            }
            arclen.push(acc);
        }
        Self {
            samples,
            arclen,
            speed,
        }
    }

    pub fn length(&self) -> f64 {
        self.arclen.last().copied().unwrap_or(0.0)
    }
    /// Time to reach the end.
    pub fn duration(&self) -> f64 {
        self.length() / self.speed
    }
    pub fn start(&self) -> Vec2 {
        self.samples[0]
    }
    pub fn end(&self) -> Vec2 {
        self.samples[self.samples.len() - 1]
    }

    /// The path's heading at time `t` (rad, counter-clockwise from +x): the direction
    /// from `HEADING_SPAN / 2` metres of path behind the point of the moment to as far
    /// ahead (the first or last span beyond the ends), so that a path's small wiggles and
    /// the corners of its smoothing do not jerk a frame that turns with it. 0 for a path
    /// without length.
    pub fn heading(&self, t: f64) -> f64 {
        let half = 0.5 * HEADING_SPAN / self.speed;
        // The window stays on the path: beyond the ends it is the first or last span.
        let t = t.clamp(half, (self.duration() - half).max(half));
        let (a, b) = (self.position(t - half), self.position(t + half));
        let d = if b != a {
            b - a
        } else {
            self.end() - self.start()
        };
        if d.norm() == 0.0 {
            0.0
        } else {
            d.y.atan2(d.x)
        }
    }

    /// Position at time `t` (clamped to the ends).
    pub fn position(&self, t: f64) -> Vec2 {
        self.position_from(t, &mut 0)
    }

    /// [`TimedPath::position`] (the same value), searching first just after `cursor`, the
    /// sample the caller's previous call ended at, and leaving it at this one's: a ship
    /// steps a sample or two along the path, so most calls do not search at all.
    pub fn position_from(&self, t: f64, cursor: &mut usize) -> Vec2 {
        let s = (t * self.speed).clamp(0.0, self.length());
        let a = &self.arclen;
        // The first sample beyond s, as partition_point finds it: i such that every
        // sample before it is at or before s and it (if any) is beyond.
        let first_beyond = |i: usize| (i == 0 || a[i - 1] <= s) && (i == a.len() || a[i] > s);
        let from = (*cursor).min(a.len());
        let i = (from..(from + 4).min(a.len() + 1))
            .find(|&i| first_beyond(i))
            .unwrap_or_else(|| a.partition_point(|&x| x <= s));
        *cursor = i;
        if i == 0 {
            return self.samples[0];
        }
        if i >= self.samples.len() {
            return self.end();
        }
        let (a0, a1) = (self.arclen[i - 1], self.arclen[i]);
        let w = if a1 > a0 { (s - a0) / (a1 - a0) } else { 0.0 };
        self.samples[i - 1] * (1.0 - w) + self.samples[i] * w
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::field::PotentialParams;
    use crate::geometry::map::Obstacle;

    /// A cursor kept along the path, moved forwards, backwards and by jumps, finds the
    /// position a fresh search finds, bit for bit.
    #[test]
    fn positions_from_a_cursor_equal_fresh_positions() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        // Uneven samples, some repeated (zero-length spans).
        let mut p = Vec2::zeros();
        let pts: Vec<Vec2> = (0..500)
            .map(|i| {
                if i % 50 != 7 {
                    p += Vec2::new(rng.gen_range(0.0..2.0), rng.gen_range(-1.0..1.0));
                }
                p
            })
            .collect();
        let path = TimedPath::from_polyline(pts, 1.5);
        let mut cursor = 0;
        let mut t = -1.0;
        for i in 0..20_000 {
            t += match i % 1000 {
                0 => rng.gen_range(-200.0..200.0),
                1..=100 => -0.03,
                _ => rng.gen_range(0.0..0.4),
            };
            let (a, b) = (path.position(t), path.position_from(t, &mut cursor));
            assert_eq!(
                (a.x.to_bits(), a.y.to_bits()),
                (b.x.to_bits(), b.y.to_bits()),
                "{t}"
            );
        }
    }

    #[test]
    fn the_path_heading_follows_its_legs_and_holds_beyond_the_ends() {
        use std::f64::consts::FRAC_PI_2;
        // East for 100 m, then north for 100 m, at 1 m/s.
        let pts: Vec<Vec2> = (0..=200)
            .map(|i| {
                let i = i as f64;
                if i <= 100.0 {
                    Vec2::new(i, 0.0)
                } else {
                    Vec2::new(100.0, i - 100.0)
                }
            })
            .collect();
        let p = TimedPath::from_polyline(pts, 1.0);
        assert!(p.heading(20.0).abs() < 1e-9);
        assert!((p.heading(150.0) - FRAC_PI_2).abs() < 1e-9);
        // Halfway round the corner, and at both ends and beyond.
        assert!((p.heading(100.0) - FRAC_PI_2 / 2.0).abs() < 1e-6);
        assert!(p.heading(-5.0).abs() < 1e-9 && (p.heading(1e6) - FRAC_PI_2).abs() < 1e-9);
    }

    fn leg(start: Vec2, goal: Vec2, speed: f64) -> LeaderSpec {
        LeaderSpec {
            start,
            goal,
            speed,
            goal_tolerance: 2.0,
        }
    }

    fn open_water() -> (GridMap, Fields) {
        let map = GridMap::from_obstacles(200.0, 100.0, 1.0, &[]).unwrap();
        let f = Fields::new(&map, PotentialParams::default());
        (map, f)
    }

    #[test]
    fn open_water_path_is_a_straight_line_to_the_goal() {
        let (map, f) = open_water();
        let (start, goal) = (Vec2::new(10.0, 20.0), Vec2::new(190.0, 80.0));
        let p = plan(&map, &f, &leg(start, goal, 2.0), &PlannerParams::default()).unwrap();
        let dir = (goal - start).normalize();
        for q in p.raw.iter().chain(&p.timed.samples) {
            let off = (q - start).perp(&dir).abs();
            assert!(off < 1e-6, "point {q:?} is {off} m off the line");
        }
        assert!((p.timed.end() - goal).norm() < 1e-9);
        assert!((p.timed.length() - (goal - start).norm()).abs() < 1e-6);
        assert!((p.timed.duration() - p.timed.length() / 2.0).abs() < 1e-9);
    }

    #[test]
    fn timed_path_moves_at_cruise_speed() {
        let path = TimedPath::from_polyline(
            vec![
                Vec2::new(0.0, 0.0),
                Vec2::new(10.0, 0.0),
                Vec2::new(10.0, 10.0),
            ],
            2.0,
        );
        assert_eq!(path.position(0.0), Vec2::new(0.0, 0.0));
        assert!((path.position(2.5) - Vec2::new(5.0, 0.0)).norm() < 1e-12);
        assert!((path.position(7.5) - Vec2::new(10.0, 5.0)).norm() < 1e-12);
        assert_eq!(path.position(100.0), Vec2::new(10.0, 10.0));
        assert_eq!(path.duration(), 10.0);
    }

    #[test]
    fn u_shaped_obstacle_is_reported_as_a_trap_not_an_endless_loop() {
        // A U open towards the start: the goal is behind its bottom wall.
        let obstacles = [
            Obstacle::Rect {
                min: Vec2::new(100.0, 20.0),
                max: Vec2::new(110.0, 180.0),
            },
            Obstacle::Rect {
                min: Vec2::new(40.0, 170.0),
                max: Vec2::new(110.0, 180.0),
            },
            Obstacle::Rect {
                min: Vec2::new(40.0, 20.0),
                max: Vec2::new(110.0, 30.0),
            },
        ];
        let map = GridMap::from_obstacles(300.0, 200.0, 1.0, &obstacles).unwrap();
        let f = Fields::new(&map, PotentialParams::default());
        let leader = leg(Vec2::new(50.0, 100.0), Vec2::new(250.0, 100.0), 2.0);
        let pfm_only = PlannerParams {
            fallback: false,
            ..PlannerParams::default()
        };
        let err = plan(&map, &f, &leader, &pfm_only).unwrap_err();
        match err {
            PlanError::Trapped { x, y, dist, .. } => {
                assert!(
                    (60.0..100.0).contains(&x) && (30.0..170.0).contains(&y),
                    "{x} {y}"
                );
                assert!(dist > 140.0);
            }
            other => panic!("expected a trap, got {other}"),
        }
        // By default the wavefront takes over, and says why.
        let path = plan(&map, &f, &leader, &PlannerParams::default()).unwrap();
        assert_eq!(path.method, PlanMethod::Fm);
        assert!(path.fallback.as_deref().unwrap().contains("trapped"));
        let timed = &path.timed;
        assert!(timed.samples.iter().all(|p| map.is_water(*p)));
        assert!((timed.end() - leader.goal).norm() < 1e-9);
        // Round the U, with room: the narrowest passage here is the 20 m between the U
        // and the map's edge, so the curve keeps to its middle.
        let clearance = (timed.samples.iter())
            .map(|p| f.clearance(*p))
            .fold(f64::INFINITY, f64::min);
        assert!(clearance >= 1.5, "min clearance {clearance}");
    }

    #[test]
    fn the_wavefront_keeps_the_clearance_the_potential_asks_for_where_there_is_room() {
        // An island in open water: the potential's influence distance is 50 m.
        let map = GridMap::from_obstacles(
            600.0,
            400.0,
            1.0,
            &[Obstacle::Circle {
                center: Vec2::new(300.0, 200.0),
                radius: 40.0,
            }],
        )
        .unwrap();
        let f = Fields::new(&map, PotentialParams::default());
        let fm = PlannerParams {
            method: PlanMethod::Fm,
            ..PlannerParams::default()
        };
        let leader = leg(Vec2::new(30.0, 200.0), Vec2::new(570.0, 200.0), 2.0);
        let path = plan(&map, &f, &leader, &fm).unwrap();
        assert_eq!(
            (path.method, path.fallback.as_deref()),
            (PlanMethod::Fm, None)
        );
        let clearance = (path.timed.samples.iter())
            .map(|p| f.clearance(*p))
            .fold(f64::INFINITY, f64::min);
        let wanted = PotentialParams::default().influence_distance();
        assert!(clearance >= 0.9 * wanted, "{clearance} m of {wanted} m");
    }

    #[test]
    fn path_around_an_island_stays_on_water_and_reaches_the_goal() {
        let map = GridMap::from_obstacles(
            400.0,
            200.0,
            1.0,
            &[Obstacle::Circle {
                center: Vec2::new(200.0, 95.0),
                radius: 30.0,
            }],
        )
        .unwrap();
        let f = Fields::new(&map, PotentialParams::default());
        let p = plan(
            &map,
            &f,
            &leg(Vec2::new(20.0, 100.0), Vec2::new(380.0, 100.0), 3.0),
            &PlannerParams::default(),
        )
        .unwrap();
        assert!(p.timed.samples.iter().all(|q| map.is_water(*q)));
        let min_clear = p
            .timed
            .samples
            .iter()
            .map(|q| f.clearance(*q))
            .fold(f64::INFINITY, f64::min);
        assert!(min_clear > 5.0, "{min_clear}");
        assert!((p.timed.end() - Vec2::new(380.0, 100.0)).norm() < 1e-9);
    }
}
