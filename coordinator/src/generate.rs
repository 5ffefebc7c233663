//! `coordinator generate`: a valid scenario for any fleet size. The followers take a
//! shape behind the leader (a V, a line abreast, a filled wedge, a grid) as S1 and a file
//! behind it as S2; the graph is a spanning tree rooted at the leader, in which each
//! follower hears the nearest ship ahead of it (a tree of bounded out-degree, or one
//! chain through the fleet); the map narrows in its middle so that the fleet shrinks from
//! S1 to S2 and expands back (`channel`), adds piers and a bay to it (`harbour`), or is
//! open water (`open`). The result is parsed and planned before it is written.

use std::fmt::Write as _;

use anyhow::{bail, Context, Result};
use clap::ValueEnum;

/// Spacing between neighbouring ships in either shape, metres (the safety distance is
/// 2 m by default: five times that).
const SPACING: f64 = 10.0;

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
    /// The narrows, with piers along both shores and a bay beside the leader's start.
    Harbour,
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
    let obstacles = obstacles(req.map, &fleet, &area);
    let t = toml_text(req, &fleet, &area, &obstacles);
    // What is written must run: parse and plan it here.
    let s = shared::run::scenario::Scenario::parse(&t).context("the generated scenario")?;
    let map = s.build_map(None).context("the generated map")?;
    shared::run::world::World::prepare(&s, map).context("the generated scenario")?;
    Ok(t)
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
fn obstacles(kind: MapKind, fleet: &Fleet, area: &Area) -> Vec<String> {
    let mut obstacles = Vec::new();
    if kind == MapKind::Open {
        return obstacles;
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
    }
    obstacles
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
fn toml_text(req: &Request, fleet: &Fleet, area: &Area, obstacles: &[String]) -> String {
    let (width, height, start, goal) = (area.width, area.height, area.start, area.goal);
    let speed = 2.5;
    let steps = ((goal.0 - start.0) / speed * 1.6 / 0.05 + 4000.0).ceil() as u64;
    let mut t = header(req, fleet.n, width, height);
    let _ = writeln!(
        t,
        "name = {}\ndt = 0.05\nmax_steps = {steps}\nseed = 1\n",
        toml_str(&req.name)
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
fn header(req: &Request, n: usize, width: f64, height: f64) -> String {
    let mut t = String::new();
    let shape = format!("{:?}", req.shape).to_lowercase();
    let map = format!("{:?}", req.map).to_lowercase();
    let graph = match req.graph {
        GraphKind::Tree => format!("a tree of out-degree at most {}", req.degree),
        GraphKind::Chain => "one chain".to_string(),
    };
    let _ = writeln!(
        t,
        "# Generated by `coordinator generate`: {} ships ({n} followers in a {shape}, the\n\
         # leader {}), {graph} rooted at the leader, a {map} map of {width:.0} x {height:.0} m.\n\
         # S1 is the {shape}, S2 a file behind the leader; ships are {SPACING} m apart in both.",
        req.ships, req.ships
    );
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

    #[test]
    fn sizes_parse_and_bad_ones_are_named() {
        assert_eq!(parse_size("2400x900"), Ok((2400.0, 900.0)));
        assert!(parse_size("2400").unwrap_err().contains("WIDTHxHEIGHT"));
        assert!(parse_size("10x900").unwrap_err().contains("\"10\""));
    }
}
