//! `[comms]`: how ships treat their links (max age, hold time, lockstep patience) and
//! the seeded fault plan, validated against the graph.

use std::sync::Arc;

use crate::control::faults::{FaultPlan, GilbertElliott, LinkFaults, Outage, Scope};
use crate::control::graph::{Graph, ShipId};
use crate::control::ship::LinkPolicy;

use super::raw::{RawBurst, RawComms, RawLink, RawOutage};
use super::values::{at_most, invalid, non_negative, positive, probability, required, Result};

/// Communication settings (`[comms]`).
#[derive(Debug, Clone, PartialEq)]
pub struct CommsSpec {
    /// A neighbour state older than this (simulated s) leaves the law.
    pub max_age: f64,
    /// A follower without a live path to the leader holds on the planned reference this
    /// long (simulated s), then stops.
    pub hold_time: f64,
    /// Lockstep over a network: wall seconds a ship waits for a neighbour's message
    /// before counting it missing and stepping without it.
    pub lockstep_timeout: f64,
    /// Realtime: a ship whose coordinator is gone ends its run this long (simulated s)
    /// after the leader's planned arrival.
    pub linger: f64,
    /// Injected faults, seeded from the scenario's `seed`.
    pub faults: FaultPlan,
}

impl Default for CommsSpec {
    /// The defaults of the file's `[comms]`, with no faults.
    fn default() -> Self {
        let RawComms {
            max_age,
            hold_time,
            lockstep_timeout,
            linger,
            ..
        } = RawComms::default();
        let faults = FaultPlan::none(0);
        Self {
            max_age,
            hold_time,
            lockstep_timeout,
            linger,
            faults,
        }
    }
}

fn burst(key: &str, b: RawBurst) -> Result<GilbertElliott> {
    let p = |name: &str, v: f64| probability(&format!("{key}.{name}"), v);
    Ok(GilbertElliott {
        p_enter: p(
            "p_enter",
            required(&format!("{key}.p_enter"), None, b.p_enter)?,
        )?,
        p_leave: p(
            "p_leave",
            required(&format!("{key}.p_leave"), None, b.p_leave)?,
        )?,
        loss_good: p("loss_good", b.loss_good)?,
        loss_bad: p("loss_bad", b.loss_bad)?,
    })
}

/// A ship id of the fleet.
fn ship(key: &str, id: ShipId, graph: &Graph) -> Result<ShipId> {
    let n = graph.ships() as ShipId;
    if (1..=n).contains(&id) {
        Ok(id)
    } else {
        Err(invalid(
            key,
            None,
            format!("ship {id} does not exist (ships are 1..={n})"),
        ))
    }
}

fn link(
    i: usize,
    l: &RawLink,
    fleet: &LinkFaults,
    graph: &Graph,
) -> Result<((ShipId, ShipId), LinkFaults)> {
    let key = format!("comms.links[{i}]");
    let (from, to) = (ship(&key, l.from, graph)?, ship(&key, l.to, graph)?);
    if !graph.in_links(to).iter().any(|(j, _)| *j == from) {
        return Err(invalid(
            key,
            None,
            format!("{from} -> {to} is not a link of the adjacency matrix (a[{to}][{from}] = 0)"),
        ));
    }
    let faults = LinkFaults {
        drop: probability(&format!("{key}.drop"), l.drop.unwrap_or(fleet.drop))?,
        burst: match l.burst {
            Some(b) => Some(burst(&format!("{key}.burst"), b)?),
            None => fleet.burst,
        },
        latency: non_negative(
            &format!("{key}.latency"),
            l.latency.unwrap_or(fleet.latency),
        )?,
        jitter: non_negative(&format!("{key}.jitter"), l.jitter.unwrap_or(fleet.jitter))?,
    };
    Ok(((from, to), faults))
}

fn outage(i: usize, o: &RawOutage, graph: &Graph) -> Result<Outage> {
    let key = format!("comms.outages[{i}]");
    let scope = match (o.ship, o.link) {
        (Some(_), Some(_)) => return Err(invalid(key, None, "give `ship` or `link`, not both")),
        (Some(s), None) => Scope::Ship(ship(&key, s, graph)?),
        (None, Some([f, t])) => Scope::Link {
            from: ship(&key, f, graph)?,
            to: ship(&key, t, graph)?,
        },
        (None, None) => Scope::Fleet,
    };
    if !(o.from.is_finite() && o.to.is_finite() && o.from < o.to) {
        return Err(invalid(
            key,
            None,
            format!(
                "needs from < to (simulated seconds), got {} .. {}",
                o.from, o.to
            ),
        ));
    }
    Ok(Outage {
        scope,
        from: o.from,
        to: o.to,
    })
}

impl CommsSpec {
    pub(super) fn validate(c: RawComms, seed: u64, graph: &Graph) -> Result<Self> {
        let fleet = LinkFaults {
            drop: probability("comms.drop", c.drop)?,
            burst: c.burst.map(|b| burst("comms.burst", b)).transpose()?,
            latency: non_negative("comms.latency", c.latency)?,
            jitter: non_negative("comms.jitter", c.jitter)?,
        };
        let links = (c.links.iter().enumerate())
            .map(|(i, l)| link(i, l, &fleet, graph))
            .collect::<Result<_>>()?;
        let outages = (c.outages.iter().enumerate())
            .map(|(i, o)| outage(i, o, graph))
            .collect::<Result<_>>()?;
        Ok(Self {
            max_age: at_most("comms.max_age", positive("comms.max_age", c.max_age)?, 1e6)?,
            hold_time: at_most(
                "comms.hold_time",
                non_negative("comms.hold_time", c.hold_time)?,
                1e6,
            )?,
            lockstep_timeout: at_most(
                "comms.lockstep_timeout",
                positive("comms.lockstep_timeout", c.lockstep_timeout)?,
                3600.0,
            )?,
            linger: at_most("comms.linger", non_negative("comms.linger", c.linger)?, 1e6)?,
            faults: FaultPlan {
                seed,
                default: fleet,
                links,
                outages,
                range: c.range.map(|r| positive("comms.range", r)).transpose()?,
            },
        })
    }
}

impl From<&CommsSpec> for LinkPolicy {
    fn from(c: &CommsSpec) -> Self {
        Self {
            max_age: c.max_age,
            hold_time: c.hold_time,
            faults: Arc::new(c.faults.clone()),
            max_speed: f64::INFINITY,
        }
    }
}

impl Default for LinkPolicy {
    /// The defaults of `[comms]`, without faults.
    fn default() -> Self {
        Self::from(&CommsSpec::default())
    }
}
