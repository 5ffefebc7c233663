//! `[potential]`, `[planner]` and `[leader]`: what the leader's path is planned with,
//! validated.

use crate::geometry::chart::Georef;
use crate::geometry::field::PotentialParams;
use crate::planning::planner::{LeaderSpec, PlannerParams};

use super::raw::RawLeader;
use super::values::{invalid, position, positive, required, Result, Text};

/// Lines of the leader's positions, for errors found against the map later.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LeaderLines {
    pub start: Option<usize>,
    pub goal: Option<usize>,
}

pub(super) fn potential(p: PotentialParams) -> Result<PotentialParams> {
    positive("potential.k_att", p.k_att)?;
    positive("potential.k_rep", p.k_rep)?;
    positive("potential.scale", p.scale)?;
    if !(p.d0.is_finite() && p.d0 > 1.0) {
        return Err(invalid(
            "potential.d0",
            None,
            format!(
                "must be greater than 1 (influence distance = scale * (d0 - 1)), got {}",
                p.d0
            ),
        ));
    }
    Ok(p)
}

pub(super) fn planner(p: PlannerParams) -> Result<PlannerParams> {
    positive("planner.step", p.step)?;
    positive("planner.tolerance", p.tolerance)?;
    positive("planner.waypoint_spacing", p.waypoint_spacing)?;
    positive("planner.trap_window", p.trap_window)?;
    Ok(p)
}

impl LeaderSpec {
    pub(super) fn validate(
        raw: &RawLeader,
        section: Option<usize>,
        text: Text,
        geo: Option<&Georef>,
    ) -> Result<(Self, LeaderLines)> {
        let start = required("leader.start", section, raw.start.as_ref())?;
        let goal = required("leader.goal", section, raw.goal.as_ref())?;
        let lines = LeaderLines {
            start: text.line_of(start),
            goal: text.line_of(goal),
        };
        let spec = LeaderSpec {
            start: position("leader.start", text, start, geo)?,
            goal: position("leader.goal", text, goal, geo)?,
            speed: positive(
                "leader.speed",
                required("leader.speed", section, raw.speed)?,
            )?,
            goal_tolerance: positive("leader.goal_tolerance", raw.goal_tolerance)?,
        };
        Ok((spec, lines))
    }
}
