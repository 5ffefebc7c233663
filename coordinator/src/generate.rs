//! `coordinator generate`: a valid scenario for any fleet size. The followers take a
//! shape behind the leader (a V, a line abreast, a filled wedge, a grid) as S1 and a file
//! behind it as S2; the graph is a spanning tree rooted at the leader, in which each
//! follower hears the nearest ship ahead of it (a tree of bounded out-degree, or one
//! chain through the fleet); the map narrows in its middle so that the fleet shrinks from
//! S1 to S2 and expands back (`channel`), adds piers, a bay, a mole and rocks to it
//! (`harbour`), puts islands on the leader's straight way (`islands`), makes a winding
//! strait of capes from either shore (`strait`), or is open water (`open`). The land that
//! is drawn at random comes from `--seed`. The result is parsed and planned before it is
//! written; a drawn map is drawn again until every start keeps clear of land and the
//! leader's plan keeps `safety.min_clearance` and a cell from it.

use std::fmt::Write as _;

use anyhow::{bail, Context, Result};
use clap::ValueEnum;
use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shared::run::scenario::Scenario;
use shared::run::world::World;

/// Spacing between neighbouring ships in either shape, metres (the safety distance is
/// 2 m by default: five times that).
const SPACING: f64 = 10.0;

/// Draws of a map from one seed before the generator gives up.
const MAX_DRAWS: u64 = 64;

/// The leader's speed (m/s) and the step (s).
const LEADER_SPEED: f64 = 2.5;
const DT: f64 = 0.05;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Shape {
    /// Two wings behind the leader.
    V,
    /// Abreast of the leader, alternating sides.
    Line,
    /// A filled triangle behind the leader, row after row.
    Wedge,
    /// A square block behind the leader.
    Grid,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MapKind {
    /// No land.
    Open,
    /// A narrows in the middle third: S1 -> S2 -> S1.
    Channel,
    /// The narrows, with piers along both shores, a bay beside the leader's start, and
    /// a mole and rocks beside the leader's way, where the wings pass (drawn).
    Harbour,
    /// Two to five islands, circles and irregular polygons, on the leader's straight way
    /// (drawn).
    Islands,
    /// A winding strait: two or three capes from alternate shores, each reaching past the
    /// middle line (drawn).
    Strait,
}

impl MapKind {
    /// Whether part of the map is drawn from the seed.
    pub fn is_drawn(self) -> bool {
        matches!(self, Self::Harbour | Self::Islands | Self::Strait)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum GraphKind {
    /// Each follower hears the nearest ship ahead of it that has fewer than `--degree`
    /// followers hearing it already.
    Tree,
    /// One chain: each follower hears the one before it, nearest to the leader first.
    Chain,
}

/// What to generate.
pub struct Request {
    /// Ships in all, the leader included.
    pub ships: usize,
    pub shape: Shape,
    pub map: MapKind,
    pub graph: GraphKind,
    pub degree: usize,
    /// Width and height in metres; `None` fits the fleet.
    pub size: Option<(f64, f64)>,
    pub name: String,
    /// Where the drawn land comes from; also the scenario's `seed`.
    pub seed: u64,
}

/// `WxH` in metres.
pub fn parse_size(s: &str) -> Result<(f64, f64), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("{s:?}: expected WIDTHxHEIGHT in metres, e.g. 2400x900"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite() && *x >= 100.0 && *x <= 100_000.0)
            .ok_or_else(|| format!("{s:?}: {v:?} is not a size between 100 and 100000 m"))
    };
    Ok((num(w)?, num(h)?))
}

type Xy = (f64, f64);

/// S1 offsets from the leader (x behind is negative, y to port), follower by follower.
fn normal_shape(shape: Shape, n: usize) -> Vec<Xy> {
    let s = SPACING;
    match shape {
        Shape::V => (0..n)
            .map(|i| {
                let (rank, side) = ((i / 2 + 1) as f64, if i % 2 == 0 { 1.0 } else { -1.0 });
                (-s * rank, side * s * rank)
            })
            .collect(),
        Shape::Line => (0..n)
            .map(|i| {
                let (rank, side) = ((i / 2 + 1) as f64, if i % 2 == 0 { 1.0 } else { -1.0 });
                (0.0, side * s * rank)
            })
            .collect(),
        Shape::Wedge => {
            let mut out = Vec::with_capacity(n);
            let mut row = 1usize;
            while out.len() < n {
                // Row r holds r + 1 ships from -r/2 to r/2 spacings across.
                for k in 0..=row {
                    if out.len() < n {
                        let across = k as f64 - row as f64 / 2.0;
                        out.push((-s * row as f64, s * across));
                    }
                }
                row += 1;
            }
            out
        }
        Shape::Grid => {
            let cols = (n as f64).sqrt().ceil() as usize;
            (0..n)
                .map(|i| {
                    let (r, c) = (i / cols, i % cols);
                    (
                        -s * (r + 1) as f64,
                        s * (c as f64 - (cols - 1) as f64 / 2.0),
                    )
                })
                .collect()
        }
    }
}

/// S2: a file behind the leader, nearest first in S1 order.
fn safe_shape(normal: &[Xy]) -> Vec<Xy> {
    let mut order: Vec<usize> = (0..normal.len()).collect();
    order.sort_by(|&a, &b| dist(normal[a], (0.0, 0.0)).total_cmp(&dist(normal[b], (0.0, 0.0))));
    let mut out = vec![(0.0, 0.0); normal.len()];
    for (place, &i) in order.iter().enumerate() {
        out[i] = (-SPACING * (place + 1) as f64, 0.0);
    }
    out
}

fn dist(a: Xy, b: Xy) -> f64 {
    ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
}

/// For every follower, the ship it hears: 0-based follower index, or `None` for the
/// leader.
fn tree(normal: &[Xy], graph: GraphKind, degree: usize) -> Vec<Option<usize>> {
    let n = normal.len();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| dist(normal[a], (0.0, 0.0)).total_cmp(&dist(normal[b], (0.0, 0.0))));
    let mut parent = vec![None; n];
    let mut children = vec![0usize; n];
    let mut leader_children = 0usize;
    for (k, &i) in order.iter().enumerate() {
        match graph {
            GraphKind::Chain => parent[i] = k.checked_sub(1).map(|p| order[p]),
            GraphKind::Tree => {
                // The nearest ship already placed (or the leader) with room for a child.
                let mut best: Option<(f64, Option<usize>)> = None;
                if leader_children < degree {
                    best = Some((dist(normal[i], (0.0, 0.0)), None));
                }
                for &j in &order[..k] {
                    if children[j] < degree {
                        let d = dist(normal[i], normal[j]);
                        if best.is_none_or(|(bd, _)| d < bd) {
                            best = Some((d, Some(j)));
                        }
                    }
                }
                // Degree >= 1 and one new slot per placed ship: there is always room.
                let (_, p) = best.unwrap_or((0.0, None));
                match p {
                    Some(j) => children[j] += 1,
                    None => leader_children += 1,
                }
                parent[i] = p;
            }
        }
    }
    parent
}

/// The scenario's TOML text.
pub fn generate(req: &Request) -> Result<String> {
    check_request(req)?;
    let fleet = Fleet::new(req);
    let area = Area::fit(req, &fleet)?;
    // Time for 1.6 times the straight way and 200 s more.
    let straight = (area.goal.0 - area.start.0) / LEADER_SPEED;
    let mut steps = (straight * 1.6 / DT + 4000.0).ceil() as u64;
    let draws = if req.map.is_drawn() { MAX_DRAWS } else { 1 };
    let mut why = String::new();
    for draw in 0..draws {
        let mut rng = Draw::new(req.seed, draw);
        let obstacles = obstacles(req.map, &fleet, &area, &mut rng);
        let mut t = toml_text(req, &fleet, &area, &obstacles, steps, draw);
        // What is written must run: parse and plan it here.
        let s = Scenario::parse(&t).context("the generated scenario")?;
        let map = s.build_map(None).context("the generated map")?;
        let world = match World::prepare(&s, map) {
            Ok(world) => world,
            Err(e) if !req.map.is_drawn() => {
                return Err(e).context("the generated scenario");
            }
            Err(e) => {
                why = e.to_string();
                continue;
            }
        };
        match refusal(&s, &world) {
            Some(reason) if !req.map.is_drawn() => bail!("the generated scenario: {reason}"),
            Some(reason) => why = reason,
            None => {
                // A long way round: leave the leader 200 s beyond its planned time.
                let planned = world.path.timed.duration();
                if planned / DT + 4000.0 > steps as f64 {
                    steps = (planned * 1.6 / DT + 4000.0).ceil() as u64;
                    t = toml_text(req, &fleet, &area, &obstacles, steps, draw);
                    Scenario::parse(&t).context("the generated scenario")?;
                }
                return Ok(t);
            }
        }
    }
    bail!(
        "--map {} --seed {}: none of {MAX_DRAWS} draws of the map keeps every start and the \
         leader's plan clear of land (the last: {why}); try another --seed or a larger --size",
        map_name(req.map),
        req.seed
    )
}

/// Why a planned scenario is refused, if it is: a ship starting nearer land than
/// `safety.min_clearance`, or the leader's plan passing nearer than that and a cell (the
/// leader has no way round that keeps the followers' margin).
fn refusal(s: &Scenario, world: &World) -> Option<String> {
    let keep = s.safety.min_clearance;
    for (i, f) in s.followers.iter().enumerate() {
        let c = world.fields.clearance(f.start);
        if c < keep {
            return Some(format!(
                "follower {} starts {c:.1} m from land (safety.min_clearance {keep} m)",
                i + 1
            ));
        }
    }
    let need = keep + world.map.resolution();
    let timed = &world.path.timed;
    let end = timed.duration();
    let (at, closest) = (0..=(end / s.dt).ceil() as u64)
        .map(|k| {
            let t = (k as f64 * s.dt).min(end);
            (t, world.fields.clearance(timed.position(t)))
        })
        .fold(
            (0.0, f64::INFINITY),
            |best, x| if x.1 < best.1 { x } else { best },
        );
    (closest < need).then(|| {
        format!(
            "the leader's plan passes {closest:.1} m from land at t = {at:.0} s (at least \
             {need} m: safety.min_clearance and a cell)"
        )
    })
}

/// The name `--map` takes.
fn map_name(kind: MapKind) -> String {
    format!("{kind:?}").to_lowercase()
}

/// The random numbers of one draw: ChaCha8 from the seed, one stream per draw, turned
/// into floats here (so that a map depends on the seed and the generator alone).
struct Draw(ChaCha8Rng);

impl Draw {
    fn new(seed: u64, draw: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(draw);
        Self(rng)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.0.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform among lo..=hi.
    fn count(&mut self, lo: usize, hi: usize) -> usize {
        (lo + (self.unit() * (hi - lo + 1) as f64) as usize).min(hi)
    }

    fn coin(&mut self) -> bool {
        self.unit() < 0.5
    }
}

/// The limits on the fleet's size and the tree's degree.
fn check_request(req: &Request) -> Result<()> {
    if req.ships < 2 {
        bail!(
            "--ships {}: a fleet is a leader and at least one follower",
            req.ships
        );
    }
    if req.ships > 1000 {
        bail!("--ships {}: at most 1000", req.ships);
    }
    if req.degree == 0 {
        bail!("--degree 0: every ship must be heard by someone");
    }
    Ok(())
}

/// The followers' two shapes, who hears whom, and how far the shapes reach.
struct Fleet {
    /// Followers (the leader not counted).
    n: usize,
    normal: Vec<Xy>,
    safe: Vec<Xy>,
    parent: Vec<Option<usize>>,
    /// Half the width of S1 and of S2.
    half1: f64,
    half2: f64,
    /// How far behind the leader the deeper of the two shapes reaches.
    depth: f64,
}

impl Fleet {
    fn new(req: &Request) -> Self {
        let n = req.ships - 1;
        let normal = normal_shape(req.shape, n);
        let safe = safe_shape(&normal);
        let parent = tree(&normal, req.graph, req.degree);
        let (depth1, half1) = extent(&normal);
        let (depth2, half2) = extent(&safe);
        Self {
            n,
            normal,
            safe,
            parent,
            half1,
            half2,
            depth: depth1.max(depth2),
        }
    }
}

/// Depth behind the leader and half-width of a shape.
fn extent(shape: &[Xy]) -> (f64, f64) {
    shape
        .iter()
        .fold((0.0f64, 0.0f64), |(depth, half), &(x, y)| {
            (depth.max(-x), half.max(y.abs()))
        })
}

/// The map's size and the leader's start and goal on its middle line.
struct Area {
    width: f64,
    height: f64,
    mid: f64,
    start: Xy,
    goal: Xy,
}

impl Area {
    /// The requested size (or one fitted to the fleet), checked to hold the fleet.
    fn fit(req: &Request, fleet: &Fleet) -> Result<Self> {
        let (half1, depth) = (fleet.half1, fleet.depth);
        // Room beside the fleet for the shores' influence (50 m with the thesis potential).
        let margin = 120.0;
        let (width, height) = req.size.unwrap_or_else(|| {
            let h = (2.0 * (half1 + margin)).max(450.0).ceil();
            let w = (4.0 * depth + 1500.0).max(1200.0).ceil();
            (w, h)
        });
        let mid = height / 2.0;
        if 2.0 * half1 + 40.0 > height {
            bail!(
                "--size {width}x{height}: the normal shape is {:.0} m wide; the map must be taller",
                2.0 * half1
            );
        }
        let start = (depth + 40.0, mid);
        let goal = (width - 50.0, mid);
        if start.0 + 200.0 > goal.0 {
            bail!("--size {width}x{height}: too short for a fleet {depth:.0} m deep");
        }
        Ok(Self {
            width,
            height,
            mid,
            start,
            goal,
        })
    }
}

/// Where the narrows are: their ends along x, and the length of the ramps into them.
struct Narrows {
    a: f64,
    b: f64,
    ramp: f64,
}

/// The map's obstacles as TOML inline tables.
fn obstacles(kind: MapKind, fleet: &Fleet, area: &Area, rng: &mut Draw) -> Vec<String> {
    let mut obstacles = Vec::new();
    match kind {
        MapKind::Open => return obstacles,
        MapKind::Islands => return islands(fleet, area, rng),
        MapKind::Strait => return strait(area, rng),
        MapKind::Channel | MapKind::Harbour => {}
    }
    let narrows = Narrows {
        a: area.width / 3.0,
        b: 2.0 * area.width / 3.0,
        ramp: (area.width / 12.0).min(300.0),
    };
    obstacles.extend(shores(fleet, area, &narrows));
    if kind == MapKind::Harbour {
        obstacles.extend(piers(fleet, area, &narrows));
        obstacles.extend(bay(fleet, area));
        obstacles.extend(mole_and_rocks(fleet, area, &narrows, rng));
    }
    obstacles
}

/// Drawn land ends this far along x: the fleet's depth and 60 m before the goal, so that
/// where the fleet comes to rest is out of the land's potential (50 m by default) and its
/// adaptive deviation settles (near land it can alternate between two values for good).
fn rest_end(fleet: &Fleet, area: &Area) -> f64 {
    area.goal.0 - fleet.depth - 60.0
}

/// How large drawn land is against a 1200 x 450 m map with 1000 m from start to goal
/// (between a quarter and three times).
fn scale(area: &Area) -> f64 {
    (area.height / 450.0)
        .min((area.goal.0 - area.start.0) / 1000.0)
        .clamp(0.25, 3.0)
}

fn circle(x: f64, y: f64, r: f64) -> String {
    format!("{{ type = \"circle\", center = [{x:.1}, {y:.1}], radius = {r:.1} }}")
}

fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> String {
    format!("{{ type = \"rect\", min = [{x0:.1}, {y0:.1}], max = [{x1:.1}, {y1:.1}] }}")
}

fn polygon(points: &[Xy]) -> String {
    let pts: Vec<String> = (points.iter())
        .map(|(x, y)| format!("[{x:.1}, {y:.1}]"))
        .collect();
    format!("{{ type = \"polygon\", points = [{}] }}", pts.join(", "))
}

/// An irregular island round (x, y): 5 to 9 corners at even angles, each between 0.55 r
/// and r from the centre (so every line within 0.44 r of the centre crosses it).
fn blob(rng: &mut Draw, x: f64, y: f64, r: f64) -> String {
    let n = rng.count(5, 9);
    let points: Vec<Xy> = (0..n)
        .map(|i| {
            let a = i as f64 / n as f64 * std::f64::consts::TAU;
            let rr = rng.range(0.55 * r, r);
            (x + rr * a.cos(), y + rr * a.sin())
        })
        .collect();
    polygon(&points)
}

/// Two to five islands, circles or irregular polygons 20 to 60 m in radius at scale 1,
/// their centres between a fifth of the way and 85 % of it from start to goal and, where
/// the map is long enough, their edges out of the fleet's reach at rest ([`rest_end`]):
/// the first on the straight line from start to goal, the others within 18 % of the map's
/// height of it.
fn islands(fleet: &Fleet, area: &Area, rng: &mut Draw) -> Vec<String> {
    let s = scale(area);
    let (x0, len) = (area.start.0, area.goal.0 - area.start.0);
    (0..rng.count(2, 5))
        .map(|k| {
            let r = rng.range(20.0, 60.0) * s;
            let lo = x0 + 0.2 * len;
            let x = rng.range(lo, (x0 + 0.85 * len).min(rest_end(fleet, area) - r).max(lo));
            let dy = if k == 0 {
                rng.range(-0.4, 0.4) * r
            } else {
                rng.range(-0.18, 0.18) * area.height
            };
            if rng.coin() {
                circle(x, area.mid + dy, r)
            } else {
                blob(rng, x, area.mid + dy, r)
            }
        })
        .collect()
}

/// Two or three capes from alternate shores (the first from either), between a fifth of
/// the way and two thirds of it, each reaching 55 to 65 % of the map's height across: the
/// leader winds between them.
fn strait(area: &Area, rng: &mut Draw) -> Vec<String> {
    let s = scale(area);
    let (x0, len, h) = (area.start.0, area.goal.0 - area.start.0, area.height);
    let n = rng.count(2, 3);
    let top_first = rng.coin();
    (0..n)
        .map(|i| {
            let x = x0 + (0.22 + 0.4 * i as f64 / (n - 1) as f64 + rng.range(-0.03, 0.03)) * len;
            let reach = rng.range(0.55, 0.65) * h;
            let half = rng.range(15.0, 40.0) * s;
            let tip = rng.range(0.2, 0.5) * half;
            let lean = rng.range(-0.5, 0.5) * half;
            let (shore, end) = if (i % 2 == 0) == top_first {
                (h, h - reach)
            } else {
                (0.0, reach)
            };
            polygon(&[
                (x - half, shore),
                (x + lean - tip, end),
                (x + lean + tip, end),
                (x + half, shore),
            ])
        })
        .collect()
}

/// After the narrows, a mole from either shore whose head stops 10 m plus up to half the
/// normal shape's half-width short of the leader's straight way, and two to four rocks
/// (3 to 8 m in radius) in the open water before and after the narrows, their edges 10 m
/// or more from that way and their centres no farther from it than the normal shape's
/// wings and 10 m; both short of [`rest_end`]. The leader's way stays open, so that its
/// plan keeps to the potential field (the wavefront on an 8 km harbour takes ten times as
/// long and nine times the memory), while the wings meet the land.
fn mole_and_rocks(fleet: &Fleet, area: &Area, n: &Narrows, rng: &mut Draw) -> Vec<String> {
    let (mid, h) = (area.mid, area.height);
    let mut out = Vec::new();
    let (a, b) = (n.b + n.ramp, rest_end(fleet, area));
    if b - a >= 100.0 {
        let x = rng.range(a + 0.35 * (b - a), a + 0.6 * (b - a));
        let w = rng.range(8.0, 14.0);
        let short = 10.0 + rng.range(0.0, 0.5) * fleet.half1;
        out.push(if rng.coin() {
            rect(x, mid + short, x + w, h)
        } else {
            rect(x, 0.0, x + w, mid - short)
        });
    }
    let before = (area.start.0 + 60.0, n.a - n.ramp);
    let after = (n.b + n.ramp, rest_end(fleet, area) - 8.0);
    for _ in 0..rng.count(2, 4) {
        let (lo, hi) = if rng.coin() { before } else { after };
        let x = rng.range(lo, hi);
        let r = rng.range(3.0, 8.0);
        let off = rng.range(10.0 + r, (fleet.half1 + 10.0).max(10.0 + r));
        let y = if rng.coin() { mid + off } else { mid - off };
        if hi - lo >= 20.0 {
            out.push(circle(x, y, r));
        }
    }
    out
}

/// The two shores of the narrows.
fn shores(fleet: &Fleet, area: &Area, n: &Narrows) -> [String; 2] {
    // The narrows: as wide as S2 plus room for the shores' influence on each side, and
    // narrower than S1 plus that room, so the wings feel the shore.
    let half_gap = (fleet.half2 + 45.0).max(40.0).min(fleet.half1 + 40.0);
    let (a, b, ramp, height) = (n.a, n.b, n.ramp, area.height);
    let (top, bottom) = (area.mid + half_gap, area.mid - half_gap);
    [
        format!(
            "{{ type = \"polygon\", points = [[{:.1}, {height:.1}], [{:.1}, {top:.1}], [{:.1}, {top:.1}], [{:.1}, {height:.1}]] }}",
            a - ramp,
            a,
            b,
            b + ramp
        ),
        format!(
            "{{ type = \"polygon\", points = [[{:.1}, 0.0], [{:.1}, {bottom:.1}], [{:.1}, {bottom:.1}], [{:.1}, 0.0]] }}",
            a - ramp,
            a,
            b,
            b + ramp
        ),
    ]
}

/// Piers from both shores, in the open water before and after the narrows, reaching
/// half-way to the fleet's lane (none where that is under 10 m).
fn piers(fleet: &Fleet, area: &Area, n: &Narrows) -> Vec<String> {
    let height = area.height;
    let reach = ((height / 2.0 - fleet.half1 - 20.0) * 0.5).max(0.0);
    let pier = |x: f64, from_top: bool| {
        let (y0, y1) = if from_top {
            (height - reach, height)
        } else {
            (0.0, reach)
        };
        format!(
            "{{ type = \"rect\", min = [{:.1}, {y0:.1}], max = [{:.1}, {y1:.1}] }}",
            x - 4.0,
            x + 4.0
        )
    };
    let mut out = Vec::new();
    if reach >= 10.0 {
        let (start, goal) = (area.start.0, area.goal.0);
        for k in 1..=3 {
            let before = start + (n.a - n.ramp - start) * k as f64 / 4.0;
            let after = n.b + n.ramp + (goal - n.b - n.ramp) * k as f64 / 4.0;
            for x in [before, after] {
                out.push(pier(x, k % 2 == 0));
                out.push(pier(x + 30.0, k % 2 == 1));
            }
        }
    }
    out
}

/// A bay open towards the start beside the leader's lane: three quays (none where the map
/// has no room for it).
fn bay(fleet: &Fleet, area: &Area) -> Vec<String> {
    let height = area.height;
    let (bx, by) = (
        area.start.0 + 60.0,
        (area.mid + fleet.half1 + 30.0).min(height - 80.0),
    );
    if by + 60.0 < height {
        vec![
            format!(
                "{{ type = \"rect\", min = [{:.1}, {by:.1}], max = [{:.1}, {:.1}] }}",
                bx,
                bx + 80.0,
                by + 4.0
            ),
            format!(
                "{{ type = \"rect\", min = [{:.1}, {by:.1}], max = [{:.1}, {:.1}] }}",
                bx + 76.0,
                bx + 80.0,
                by + 50.0
            ),
            format!(
                "{{ type = \"rect\", min = [{:.1}, {:.1}], max = [{:.1}, {:.1}] }}",
                bx,
                by + 46.0,
                bx + 80.0,
                by + 50.0
            ),
        ]
    } else {
        Vec::new()
    }
}

/// The whole file: the header, the map, the leader, the formation, the followers.
fn toml_text(
    req: &Request,
    fleet: &Fleet,
    area: &Area,
    obstacles: &[String],
    steps: u64,
    draw: u64,
) -> String {
    let (width, height, start, goal) = (area.width, area.height, area.start, area.goal);
    let speed = LEADER_SPEED;
    let mut t = header(req, fleet.n, width, height, draw);
    let _ = writeln!(
        t,
        "name = {}\ndt = {DT}\nmax_steps = {steps}\nseed = {}\n",
        toml_str(&req.name),
        req.seed
    );
    let _ = writeln!(
        t,
        "[map]\nsize = [{width:.1}, {height:.1}]\nresolution = 1.0\nobstacles = ["
    );
    for o in obstacles {
        let _ = writeln!(t, "  {o},");
    }
    let _ = writeln!(t, "]\n");
    let _ = writeln!(
        t,
        "[leader]\nstart = [{:.1}, {:.1}]\ngoal = [{:.1}, {:.1}]\nspeed = {speed}\n",
        start.0, start.1, goal.0, goal.1
    );
    push_formation(&mut t, fleet);
    push_followers(&mut t, fleet, start);
    t
}

/// The comment at the top: what was asked for.
fn header(req: &Request, n: usize, width: f64, height: f64, draw: u64) -> String {
    let mut t = String::new();
    let shape = format!("{:?}", req.shape).to_lowercase();
    let map = match req.map {
        MapKind::Open | MapKind::Islands => format!("an {} map", map_name(req.map)),
        _ => format!("a {} map", map_name(req.map)),
    };
    let graph = match req.graph {
        GraphKind::Tree => format!("a tree of out-degree at most {}", req.degree),
        GraphKind::Chain => "one chain".to_string(),
    };
    let _ = writeln!(
        t,
        "# Generated by `coordinator generate`: {} ships ({n} followers in a {shape}, the\n\
         # leader {}), {graph} rooted at the leader, {map} of {width:.0} x {height:.0} m.\n\
         # S1 is the {shape}, S2 a file behind the leader; ships are {SPACING} m apart in both.",
        req.ships, req.ships
    );
    if req.map.is_drawn() {
        let _ = match draw {
            0 => writeln!(t, "# The map's drawn land comes from --seed {}.", req.seed),
            _ => writeln!(
                t,
                "# The map's drawn land is draw {draw} of --seed {} (the {draw} before it left \
                 land too near\n# a start or the leader's way).",
                req.seed
            ),
        };
    }
    t
}

/// The `[formation]` table: the shapes' names and the adjacency matrix, a row per ship.
fn push_formation(t: &mut String, fleet: &Fleet) {
    let n = fleet.n;
    let _ = writeln!(
        t,
        "[formation]\nnormal = \"S1\"\nsafe = \"S2\"\nadjacency = ["
    );
    for (i, p) in fleet.parent.iter().enumerate() {
        let heard = p.map_or(n, |j| j);
        let row: Vec<&str> = (0..=n)
            .map(|k| if k == heard { "1" } else { "0" })
            .collect();
        let _ = writeln!(t, "  [{}], # follower {}", row.join(", "), i + 1);
    }
    let _ = writeln!(t, "  [{}], # the leader\n]", vec!["0"; n + 1].join(", "));
}

/// One `[[follower]]` table per follower: its start in S1 and its two offsets.
fn push_followers(t: &mut String, fleet: &Fleet, start: Xy) {
    for (normal, safe) in fleet.normal.iter().zip(&fleet.safe) {
        let _ = writeln!(
            t,
            "\n[[follower]]\nstart = [{:.1}, {:.1}]\nS1 = [{:.1}, {:.1}]\nS2 = [{:.1}, {:.1}]",
            start.0 + normal.0,
            start.1 + normal.1,
            normal.0,
            normal.1,
            safe.0,
            safe.1
        );
    }
}

fn toml_str(s: &str) -> String {
    serde_json::to_string(s).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn min_gap(shape: &[Xy]) -> f64 {
        let with_leader: Vec<Xy> = std::iter::once((0.0, 0.0))
            .chain(shape.iter().copied())
            .collect();
        let mut m = f64::INFINITY;
        for (i, a) in with_leader.iter().enumerate() {
            for b in &with_leader[i + 1..] {
                m = m.min(dist(*a, *b));
            }
        }
        m
    }

    #[test]
    fn both_shapes_keep_every_ship_the_spacing_apart() {
        for shape in [Shape::V, Shape::Line, Shape::Wedge, Shape::Grid] {
            for n in [1, 2, 9, 49, 199] {
                let s1 = normal_shape(shape, n);
                let s2 = safe_shape(&s1);
                assert!(
                    min_gap(&s1) >= SPACING - 1e-9,
                    "{shape:?} {n}: {}",
                    min_gap(&s1)
                );
                assert!(min_gap(&s2) >= SPACING - 1e-9, "{shape:?} {n} S2");
            }
        }
    }

    #[test]
    fn the_graph_is_a_tree_rooted_at_the_leader_with_the_stated_degree() {
        let s1 = normal_shape(Shape::Wedge, 60);
        for (graph, degree) in [
            (GraphKind::Tree, 2),
            (GraphKind::Tree, 3),
            (GraphKind::Chain, 1),
        ] {
            let parent = tree(&s1, graph, degree);
            // Every follower reaches the leader, without a cycle.
            for start in 0..s1.len() {
                let (mut at, mut hops) = (Some(start), 0);
                while let Some(i) = at {
                    at = parent[i];
                    hops += 1;
                    assert!(hops <= s1.len(), "a cycle through follower {start}");
                }
            }
            let mut children = vec![0; s1.len() + 1];
            for p in &parent {
                children[p.unwrap_or(s1.len())] += 1;
            }
            assert!(
                children.iter().all(|&c| c <= degree),
                "{graph:?} {degree}: {children:?}"
            );
        }
    }

    /// A 400 x 100 m scenario with one follower and `obstacles`, planned.
    fn planned(follower: Xy, obstacles: &str) -> (Scenario, World) {
        let text = format!(
            "name = \"t\"\ndt = 0.05\nmax_steps = 100\nseed = 1\n\
             [map]\nsize = [400.0, 100.0]\nresolution = 1.0\nobstacles = [{obstacles}]\n\
             [leader]\nstart = [40.0, 50.0]\ngoal = [360.0, 50.0]\nspeed = 2.5\n\
             [formation]\nnormal = \"S1\"\nsafe = \"S1\"\nadjacency = [[0, 1], [0, 0]]\n\
             [[follower]]\nstart = [{:.1}, {:.1}]\nS1 = [-10.0, 0.0]\n",
            follower.0, follower.1
        );
        let s = Scenario::parse(&text).unwrap();
        let map = s.build_map(None).unwrap();
        let world = World::prepare(&s, map).unwrap();
        (s, world)
    }

    #[test]
    fn a_draw_is_kept_only_if_starts_and_the_plan_keep_clear_of_land() {
        // Open water: nothing to refuse.
        let (s, w) = planned((30.0, 50.0), "");
        assert_eq!(refusal(&s, &w), None);
        // A rock 2 m from the follower's start (min_clearance is 3 m).
        let (s, w) = planned((30.0, 50.0), &circle(30.0, 57.0, 5.0));
        let why = refusal(&s, &w).expect("refused");
        assert!(
            why.contains("follower 1 starts") && why.contains("m from land"),
            "{why}"
        );
        // A wall across the way with a gap of 6 m: the plan passes 3 m from land, under
        // min_clearance and a cell.
        let wall = format!(
            "{}, {}",
            rect(200.0, 0.0, 210.0, 47.0),
            rect(200.0, 53.0, 210.0, 100.0)
        );
        let (s, w) = planned((30.0, 50.0), &wall);
        let why = refusal(&s, &w).expect("refused");
        assert!(why.contains("the leader's plan passes"), "{why}");
    }

    #[test]
    fn the_same_seed_and_draw_give_the_same_land_and_others_differ() {
        let req = Request {
            ships: 9,
            shape: Shape::V,
            map: MapKind::Islands,
            graph: GraphKind::Tree,
            degree: 2,
            size: None,
            name: "t".into(),
            seed: 1,
        };
        let fleet = Fleet::new(&req);
        let area = Area::fit(&req, &fleet).unwrap();
        for kind in [MapKind::Harbour, MapKind::Islands, MapKind::Strait] {
            let land = |seed, draw| obstacles(kind, &fleet, &area, &mut Draw::new(seed, draw));
            assert_eq!(land(7, 0), land(7, 0), "{kind:?}");
            assert_ne!(land(7, 0), land(8, 0), "{kind:?}: another seed");
            assert_ne!(land(7, 0), land(7, 1), "{kind:?}: another draw");
        }
    }

    #[test]
    fn sizes_parse_and_bad_ones_are_named() {
        assert_eq!(parse_size("2400x900"), Ok((2400.0, 900.0)));
        assert!(parse_size("2400").unwrap_err().contains("WIDTHxHEIGHT"));
        assert!(parse_size("10x900").unwrap_err().contains("\"10\""));
    }
}
