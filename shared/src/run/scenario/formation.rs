//! `[formation]` and the `[[follower]]` tables: the graph, the shapes and the law's
//! parameters, validated together (the followers must match the adjacency matrix).

use std::collections::BTreeMap;

use crate::control::formation::{AdaptParams, Frame};
use crate::control::graph::{Graph, ShipId};
use crate::geometry::map::Vec2;

use super::raw::{RawFormation, RawPoint};
use super::values::{invalid, non_negative, point, position, positive, required, Result, Text};
use crate::geometry::chart::Georef;

#[derive(Debug, Clone, PartialEq)]
pub struct FormationSpec {
    pub graph: Graph,
    /// Name of the normal shape (S1).
    pub normal: String,
    /// Name of the safe shape (S2).
    pub safe: String,
    /// Every shape name defined, in file order of the first follower.
    pub shapes: Vec<String>,
    pub adapt: AdaptParams,
    pub gamma: f64,
    pub max_speed: f64,
    /// Followers have settled when their formation error and speed are below this (m, m/s).
    pub settle_tolerance: f64,
    /// The frame the shapes are written in.
    pub frame: Frame,
}

#[derive(Debug, Clone, PartialEq)]
pub struct FollowerSpec {
    pub start: Vec2,
    /// Deviation per shape name.
    pub shapes: BTreeMap<String, Vec2>,
    /// Line of the `start` key, for later messages.
    pub line: Option<usize>,
}

type RawFollower = BTreeMap<String, RawPoint>;

impl FormationSpec {
    pub(super) fn validate(
        raw: RawFormation,
        followers: Vec<RawFollower>,
        section: Option<usize>,
        dt: f64,
        text: Text,
        geo: Option<&Georef>,
    ) -> Result<(Self, Vec<FollowerSpec>)> {
        let adjacency = required("formation.adjacency", section, raw.adjacency)?;
        let adj_line = text.line_of(&adjacency);
        let graph = Graph::new(adjacency.get_ref())
            .map_err(|e| invalid("formation.adjacency", adj_line, e.to_string()))?;
        if followers.len() != graph.followers() {
            return Err(invalid(
                "follower",
                adj_line,
                format!(
                    "the adjacency matrix is {size}x{size}, i.e. {n} followers and the leader, but there are {got} [[follower]] tables",
                    size = graph.ships(),
                    n = graph.followers(),
                    got = followers.len()
                ),
            ));
        }
        let followers = followers
            .into_iter()
            .enumerate()
            .map(|(i, table)| follower(i as ShipId + 1, table, text, geo))
            .collect::<Result<Vec<_>>>()?;
        let shapes = same_shapes(&followers)?;
        let normal = shape_name("formation.normal", section, raw.normal, &shapes)?;
        let safe = shape_name("formation.safe", section, raw.safe, &shapes)?;
        let spec = Self {
            graph,
            normal,
            safe,
            shapes,
            adapt: AdaptParams {
                gain: non_negative("formation.gain", raw.gain)?,
                max_rate: positive("formation.max_deviation_rate", raw.max_deviation_rate)?,
                adaptive: raw.adaptive,
            },
            gamma: positive("formation.gamma", raw.gamma)?,
            max_speed: positive("formation.max_speed", raw.max_speed)?,
            settle_tolerance: positive("formation.settle_tolerance", raw.settle_tolerance)?,
            frame: match raw.frame.as_str() {
                "world" => Frame::World,
                "path" => Frame::Path,
                other => {
                    return Err(invalid(
                        "formation.frame",
                        section,
                        format!("{other:?}: one of \"world\", \"path\""),
                    ))
                }
            },
        };
        if spec.gamma * dt >= 1.0 {
            return Err(invalid(
                "formation.gamma",
                None,
                format!("gamma * dt = {} must be below 1 for the discrete law to converge without overshoot", spec.gamma * dt),
            ));
        }
        Ok((spec, followers))
    }
}

/// One `[[follower]]` table: its start and one deviation per shape name.
fn follower(
    id: ShipId,
    table: RawFollower,
    text: Text,
    geo: Option<&Georef>,
) -> Result<FollowerSpec> {
    let key = format!("follower[{id}]");
    let Some(start) = table.get("start") else {
        let first = table.values().map(|v| text.line(v.span().start)).min();
        return Err(invalid(
            format!("{key}.start"),
            first,
            "missing (every follower needs a start position)",
        ));
    };
    let line = text.line_of(start);
    let start = position(&format!("{key}.start"), text, start, geo)?;
    let shapes = table
        .iter()
        .filter(|(name, _)| *name != "start")
        .map(|(name, v)| Ok((name.clone(), point(&format!("{key}.{name}"), text, v)?)))
        .collect::<Result<_>>()?;
    Ok(FollowerSpec {
        start,
        shapes,
        line,
    })
}

/// Every follower defines the same shape names: those of follower 1.
fn same_shapes(followers: &[FollowerSpec]) -> Result<Vec<String>> {
    let names = |f: &FollowerSpec| f.shapes.keys().cloned().collect::<Vec<String>>();
    let Some(expected) = followers.first().map(names) else {
        return Ok(Vec::new());
    };
    for (i, f) in followers.iter().enumerate().skip(1) {
        let got = names(f);
        if got != expected {
            let missing: Vec<&String> = expected.iter().filter(|n| !got.contains(n)).collect();
            let extra: Vec<&String> = got.iter().filter(|n| !expected.contains(n)).collect();
            return Err(invalid(
                format!("follower[{}]", i + 1),
                f.line,
                format!(
                    "defines shapes {got:?} but follower 1 defines {expected:?} (missing {missing:?}, unexpected {extra:?}); every follower needs one [x, y] per shape"
                ),
            ));
        }
    }
    Ok(expected)
}

fn shape_name(
    key: &str,
    section: Option<usize>,
    name: Option<String>,
    shapes: &[String],
) -> Result<String> {
    let name = required(key, section, name)?;
    if shapes.contains(&name) {
        Ok(name)
    } else {
        Err(invalid(
            key,
            None,
            format!("shape {name:?} is not defined by the followers (they define {shapes:?})"),
        ))
    }
}
