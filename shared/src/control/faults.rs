//! Seeded, reproducible communication faults, applied where a ship receives: random loss,
//! Gilbert-Elliott bursts, scheduled outages, a range limit, latency (realtime), and live
//! commands that cut or restore links while a fleet runs.
//!
//! Every random draw is a pure function of (seed, sender, receiver, step, stream), so a
//! verdict does not depend on arrival order or timing: the simulator and a lockstep run
//! over the network drop exactly the same messages.

use std::collections::BTreeSet;

use serde::{Deserialize, Serialize};

use crate::control::graph::ShipId;
use crate::geometry::map::Vec2;

/// Two-state burst loss model (per directed link).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GilbertElliott {
    /// Probability per step of going from the good to the bad state.
    pub p_enter: f64,
    /// Probability per step of going from the bad to the good state.
    pub p_leave: f64,
    /// Loss probability in the good state.
    pub loss_good: f64,
    /// Loss probability in the bad state.
    pub loss_bad: f64,
}

/// Faults of one directed link.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkFaults {
    /// Independent loss probability per message.
    pub drop: f64,
    pub burst: Option<GilbertElliott>,
    /// Realtime only: fixed delay in simulated seconds.
    pub latency: f64,
    /// Realtime only: extra delay uniform in [0, jitter] seconds.
    pub jitter: f64,
}

/// What an outage cuts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scope {
    /// One directed link.
    Link { from: ShipId, to: ShipId },
    /// Every link into and out of a ship.
    Ship(ShipId),
    /// Every link.
    Fleet,
}

impl Scope {
    fn covers(&self, from: ShipId, to: ShipId) -> bool {
        match *self {
            Scope::Link { from: f, to: t } => f == from && t == to,
            Scope::Ship(s) => s == from || s == to,
            Scope::Fleet => true,
        }
    }
}

/// A scheduled blackout in simulated time `[from, to)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outage {
    pub scope: Scope,
    pub from: f64,
    pub to: f64,
}

/// The scenario's fault plan (`[comms]`).
#[derive(Debug, Clone, PartialEq)]
pub struct FaultPlan {
    pub seed: u64,
    pub default: LinkFaults,
    /// Per directed link overrides, (from, to).
    pub links: Vec<((ShipId, ShipId), LinkFaults)>,
    pub outages: Vec<Outage>,
    /// Links exist only while the ships are within this many metres.
    pub range: Option<f64>,
}

impl FaultPlan {
    /// No faults at all.
    pub fn none(seed: u64) -> Self {
        Self {
            seed,
            default: LinkFaults::default(),
            links: Vec::new(),
            outages: Vec::new(),
            range: None,
        }
    }

    /// Whether the plan never drops anything (the common case: judging is then free).
    pub fn drops_nothing(&self) -> bool {
        let none = |l: &LinkFaults| l.drop == 0.0 && l.burst.is_none();
        none(&self.default)
            && self.links.iter().all(|(_, l)| none(l))
            && self.outages.is_empty()
            && self.range.is_none()
    }

    /// The faults of link `from -> to`.
    pub fn link(&self, from: ShipId, to: ShipId) -> &LinkFaults {
        self.links
            .iter()
            .find(|((f, t), _)| *f == from && *t == to)
            .map(|(_, l)| l)
            .unwrap_or(&self.default)
    }

    /// Realtime delay of message `step` on `from -> to`, in simulated seconds.
    pub fn delay(&self, from: ShipId, to: ShipId, step: u64) -> f64 {
        let l = self.link(from, to);
        l.latency + l.jitter * uniform(self.seed, from, to, step, Stream::Jitter)
    }

    /// Decide the fate of the message of `step` (time `t`) on `from -> to`: `None` means
    /// delivered. `chain` is the receiver's burst state for the link.
    #[allow(clippy::too_many_arguments)]
    pub fn judge(
        &self,
        live: &LiveFaults,
        chain: &mut BurstChain,
        from: ShipId,
        to: ShipId,
        step: u64,
        t: f64,
        sender: Vec2,
        receiver: Vec2,
    ) -> Option<Cause> {
        let l = self.link(from, to);
        if live.is_empty() && self.outages.is_empty() && self.range.is_none() && l.burst.is_none() {
            // The common case, judged without the checks that cannot apply (no live
            // fault, outage, range or burst): the link's loss rate alone, the same verdict
            // as below.
            let lost = l.drop > 0.0 && uniform(self.seed, from, to, step, Stream::Drop) < l.drop;
            return lost.then_some(Cause::Random);
        }
        if live.cuts(from, to) {
            return Some(Cause::Cut);
        }
        if self
            .outages
            .iter()
            .any(|o| o.scope.covers(from, to) && t >= o.from && t < o.to)
        {
            return Some(Cause::Outage);
        }
        if self.range.is_some_and(|r| (sender - receiver).norm() > r) {
            return Some(Cause::Range);
        }
        if let Some(ge) = &l.burst {
            let bad = chain.state_at(self.seed, from, to, step, ge);
            let loss = if bad { ge.loss_bad } else { ge.loss_good };
            if uniform(self.seed, from, to, step, Stream::BurstLoss) < loss {
                return Some(Cause::Burst);
            }
        }
        let drop = live.drop.unwrap_or(l.drop);
        if drop > 0.0 && uniform(self.seed, from, to, step, Stream::Drop) < drop {
            return Some(Cause::Random);
        }
        None
    }
}

/// Why a message was not delivered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Cause {
    Random,
    Burst,
    Outage,
    Range,
    /// A live fault command.
    Cut,
}

/// Live fault commands, sent over the control key to a running fleet.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultCommand {
    /// Cut the directed link from -> to.
    Cut { from: ShipId, to: ShipId },
    /// Restore a cut link.
    Restore { from: ShipId, to: ShipId },
    /// Cut every link into and out of a ship.
    Isolate { ship: ShipId },
    /// Override the random loss of every link (`None` clears the override).
    Drop { probability: Option<f64> },
    /// Clear every live command.
    RestoreAll,
}

/// Why the words of a fault command are not one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct FaultCommandError(String);

impl FaultCommand {
    /// A command from its words, as `coordinator fault` takes them: `cut 5->3`,
    /// `restore 5->3`, `kill-link-of 2` (or `isolate 2`), `drop 0.2`, `drop off`,
    /// `restore-all`.
    pub fn parse(words: &[&str]) -> Result<Self, FaultCommandError> {
        fn fail<T>(m: String) -> Result<T, FaultCommandError> {
            Err(FaultCommandError(m))
        }
        let link = |w: Option<&&str>| -> Result<(ShipId, ShipId), FaultCommandError> {
            let Some(w) = w else {
                return fail("expected a link like 5->3".into());
            };
            let Some((a, b)) = w.split_once("->") else {
                return fail(format!("{w:?} is not a link like 5->3"));
            };
            let ship = |x: &str| {
                x.trim()
                    .parse::<ShipId>()
                    .map_err(|_| FaultCommandError(format!("{x:?} in {w:?} is not a ship id")))
            };
            Ok((ship(a)?, ship(b)?))
        };
        let verb = words.first().copied().unwrap_or_default();
        let cmd = match verb {
            "cut" => {
                let (from, to) = link(words.get(1))?;
                Self::Cut { from, to }
            }
            "restore" => {
                let (from, to) = link(words.get(1))?;
                Self::Restore { from, to }
            }
            "kill-link-of" | "isolate" => {
                let Some(w) = words.get(1) else {
                    return fail(format!("{verb} needs a ship id"));
                };
                match w.parse() {
                    Ok(ship) => Self::Isolate { ship },
                    Err(_) => return fail(format!("{w:?} is not a ship id")),
                }
            }
            "drop" => {
                let Some(w) = words.get(1) else {
                    return fail("drop needs a probability or `off`".into());
                };
                let probability = if *w == "off" {
                    None
                } else {
                    match w.parse::<f64>() {
                        Ok(p) if (0.0..=1.0).contains(&p) => Some(p),
                        _ => return fail(format!("{w:?} is not a probability in [0, 1]")),
                    }
                };
                Self::Drop { probability }
            }
            "restore-all" => Self::RestoreAll,
            other => {
                return fail(format!(
                    "unknown fault command {other:?} (cut A->B, restore A->B, kill-link-of S, \
                     drop P, restore-all)"
                ))
            }
        };
        let expected = if matches!(cmd, Self::RestoreAll) {
            1
        } else {
            2
        };
        if words.len() != expected {
            return fail(format!(
                "fault command {:?}: unexpected words after it",
                words.join(" ")
            ));
        }
        Ok(cmd)
    }
}

/// The live state built from fault commands.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LiveFaults {
    cut: BTreeSet<(ShipId, ShipId)>,
    isolated: BTreeSet<ShipId>,
    drop: Option<f64>,
}

impl LiveFaults {
    pub fn apply(&mut self, cmd: FaultCommand) {
        match cmd {
            FaultCommand::Cut { from, to } => {
                self.cut.insert((from, to));
            }
            FaultCommand::Restore { from, to } => {
                self.cut.remove(&(from, to));
            }
            FaultCommand::Isolate { ship } => {
                self.isolated.insert(ship);
            }
            FaultCommand::Drop { probability } => {
                self.drop = probability.map(|p| p.clamp(0.0, 1.0));
            }
            FaultCommand::RestoreAll => *self = Self::default(),
        }
    }

    /// No live command in force.
    pub fn is_empty(&self) -> bool {
        self.cut.is_empty() && self.isolated.is_empty() && self.drop.is_none()
    }

    pub fn cuts(&self, from: ShipId, to: ShipId) -> bool {
        self.cut.contains(&(from, to))
            || self.isolated.contains(&from)
            || self.isolated.contains(&to)
    }
}

/// A receiver's Gilbert-Elliott state for one link: good at step 0, one transition per
/// step. Advanced forwards as steps are judged; recomputed from 0 if asked for the past.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BurstChain {
    step: u64,
    bad: bool,
}

impl BurstChain {
    fn state_at(
        &mut self,
        seed: u64,
        from: ShipId,
        to: ShipId,
        step: u64,
        ge: &GilbertElliott,
    ) -> bool {
        if step < self.step {
            *self = Self::default();
        }
        while self.step < step {
            self.step += 1;
            let u = uniform(seed, from, to, self.step, Stream::BurstState);
            self.bad = if self.bad {
                u >= ge.p_leave
            } else {
                u < ge.p_enter
            };
        }
        self.bad
    }
}

#[derive(Clone, Copy)]
enum Stream {
    Drop = 1,
    BurstState = 2,
    BurstLoss = 3,
    Jitter = 4,
}

fn mix(mut z: u64) -> u64 {
    // splitmix64
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A uniform number in [0, 1) determined by its arguments alone.
fn uniform(seed: u64, from: ShipId, to: ShipId, step: u64, stream: Stream) -> f64 {
    let h = mix(mix(mix(mix(seed ^ stream as u64) ^ from as u64) ^ ((to as u64) << 32)) ^ step);
    (h >> 11) as f64 / (1u64 << 53) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn losses(plan: &FaultPlan, from: ShipId, to: ShipId, steps: u64) -> Vec<bool> {
        let mut chain = BurstChain::default();
        let live = LiveFaults::default();
        (0..steps)
            .map(|k| {
                plan.judge(
                    &live,
                    &mut chain,
                    from,
                    to,
                    k,
                    k as f64 * 0.1,
                    Vec2::zeros(),
                    Vec2::zeros(),
                )
                .is_some()
            })
            .collect()
    }

    #[test]
    fn random_loss_matches_its_probability_and_is_reproducible() {
        let mut plan = FaultPlan::none(42);
        plan.default.drop = 0.3;
        let a = losses(&plan, 1, 2, 20_000);
        assert_eq!(a, losses(&plan, 1, 2, 20_000), "same seed, same losses");
        let rate = a.iter().filter(|l| **l).count() as f64 / a.len() as f64;
        // Binomial: sd = sqrt(0.3 * 0.7 / 20000) = 0.0032; 5 sd.
        assert!((rate - 0.3).abs() < 0.017, "{rate}");
        plan.seed = 43;
        assert_ne!(a, losses(&plan, 1, 2, 20_000), "another seed, other losses");
        // Links are independent streams.
        plan.seed = 42;
        assert_ne!(a, losses(&plan, 2, 1, 20_000));
    }

    #[test]
    fn bursts_come_in_runs_with_the_stationary_loss_rate() {
        let mut plan = FaultPlan::none(7);
        plan.default.burst = Some(GilbertElliott {
            p_enter: 0.02,
            p_leave: 0.2,
            loss_good: 0.0,
            loss_bad: 1.0,
        });
        let l = losses(&plan, 3, 1, 50_000);
        let rate = l.iter().filter(|x| **x).count() as f64 / l.len() as f64;
        // Stationary bad fraction p_enter / (p_enter + p_leave) = 0.0909.
        assert!((rate - 0.0909).abs() < 0.02, "{rate}");
        let runs = l.windows(2).filter(|w| w[0] && !w[1]).count() as f64;
        let mean_run = l.iter().filter(|x| **x).count() as f64 / runs;
        // Mean bad sojourn 1 / p_leave = 5 steps, versus 1.1 for independent loss.
        assert!((mean_run - 5.0).abs() < 1.0, "{mean_run}");
        // Asking for an earlier step recomputes the chain instead of going wrong.
        let mut chain = BurstChain::default();
        let live = LiveFaults::default();
        let late = plan.judge(
            &live,
            &mut chain,
            3,
            1,
            900,
            0.0,
            Vec2::zeros(),
            Vec2::zeros(),
        );
        let early = plan.judge(
            &live,
            &mut chain,
            3,
            1,
            10,
            0.0,
            Vec2::zeros(),
            Vec2::zeros(),
        );
        assert_eq!(late.is_some(), l[900]);
        assert_eq!(early.is_some(), l[10]);
    }

    #[test]
    fn outages_range_and_live_cuts_drop_exactly_what_they_cover() {
        let mut plan = FaultPlan::none(1);
        plan.outages.push(Outage {
            scope: Scope::Ship(2),
            from: 4.0,
            to: 5.5,
        });
        plan.range = Some(100.0);
        let live = LiveFaults::default();
        let mut c = BurstChain::default();
        let near = (Vec2::zeros(), Vec2::new(50.0, 0.0));
        let far = (Vec2::zeros(), Vec2::new(150.0, 0.0));
        assert_eq!(
            plan.judge(&live, &mut c, 1, 2, 40, 4.0, near.0, near.1),
            Some(Cause::Outage)
        );
        assert_eq!(
            plan.judge(&live, &mut c, 2, 3, 54, 5.4, near.0, near.1),
            Some(Cause::Outage)
        );
        assert_eq!(
            plan.judge(&live, &mut c, 1, 3, 45, 4.5, near.0, near.1),
            None
        );
        assert_eq!(
            plan.judge(&live, &mut c, 1, 2, 55, 5.5, near.0, near.1),
            None
        );
        assert_eq!(
            plan.judge(&live, &mut c, 1, 3, 1, 0.1, far.0, far.1),
            Some(Cause::Range)
        );
        let mut live = LiveFaults::default();
        live.apply(FaultCommand::Cut { from: 5, to: 3 });
        assert_eq!(
            plan.judge(&live, &mut c, 5, 3, 1, 0.1, near.0, near.1),
            Some(Cause::Cut)
        );
        assert_eq!(
            plan.judge(&live, &mut c, 3, 5, 1, 0.1, near.0, near.1),
            None
        );
        live.apply(FaultCommand::Restore { from: 5, to: 3 });
        assert_eq!(
            plan.judge(&live, &mut c, 5, 3, 1, 0.1, near.0, near.1),
            None
        );
        live.apply(FaultCommand::Isolate { ship: 4 });
        assert!(live.cuts(4, 1) && live.cuts(1, 4) && !live.cuts(1, 2));
        live.apply(FaultCommand::Drop {
            probability: Some(1.0),
        });
        assert_eq!(
            plan.judge(&live, &mut c, 1, 2, 1, 0.1, near.0, near.1),
            Some(Cause::Random)
        );
        live.apply(FaultCommand::RestoreAll);
        assert_eq!(live, LiveFaults::default());
    }

    /// `judge` with every check in order and no shortcut, as it was written before the
    /// shortcut for the common case.
    #[allow(clippy::too_many_arguments)]
    fn judge_in_full(
        plan: &FaultPlan,
        live: &LiveFaults,
        chain: &mut BurstChain,
        (from, to): (ShipId, ShipId),
        step: u64,
        t: f64,
        sender: Vec2,
        receiver: Vec2,
    ) -> Option<Cause> {
        if live.is_empty() && plan.drops_nothing() {
            return None;
        }
        if live.cuts(from, to) {
            return Some(Cause::Cut);
        }
        if (plan.outages.iter()).any(|o| o.scope.covers(from, to) && t >= o.from && t < o.to) {
            return Some(Cause::Outage);
        }
        if plan.range.is_some_and(|r| (sender - receiver).norm() > r) {
            return Some(Cause::Range);
        }
        let l = plan.link(from, to);
        if let Some(ge) = &l.burst {
            let bad = chain.state_at(plan.seed, from, to, step, ge);
            let loss = if bad { ge.loss_bad } else { ge.loss_good };
            if uniform(plan.seed, from, to, step, Stream::BurstLoss) < loss {
                return Some(Cause::Burst);
            }
        }
        let drop = live.drop.unwrap_or(l.drop);
        if drop > 0.0 && uniform(plan.seed, from, to, step, Stream::Drop) < drop {
            return Some(Cause::Random);
        }
        None
    }

    /// The shortcut for plans without live faults, outages, range or bursts gives every
    /// message the verdict the full checks give, on plans with and without each of them.
    #[test]
    fn the_shortcut_judges_every_message_as_the_full_checks_do() {
        let burst = GilbertElliott {
            p_enter: 0.05,
            p_leave: 0.3,
            loss_good: 0.05,
            loss_bad: 0.9,
        };
        let drop = |p: f64| LinkFaults {
            drop: p,
            ..LinkFaults::default()
        };
        let mut plans = Vec::new();
        for default in [
            drop(0.0),
            drop(0.2),
            LinkFaults {
                burst: Some(burst),
                ..drop(0.1)
            },
        ] {
            for links in [
                vec![],
                vec![((1, 2), drop(0.5))],
                vec![(
                    (2, 1),
                    LinkFaults {
                        burst: Some(burst),
                        ..drop(0.0)
                    },
                )],
            ] {
                let mut p = FaultPlan::none(11);
                p.default = default;
                p.links = links;
                plans.push(p.clone());
                p.outages.push(Outage {
                    scope: Scope::Ship(3),
                    from: 10.0,
                    to: 20.0,
                });
                plans.push(p.clone());
                p.outages.clear();
                p.range = Some(30.0);
                plans.push(p);
            }
        }
        let mut lives = vec![
            LiveFaults::default(),
            LiveFaults::default(),
            LiveFaults::default(),
        ];
        lives[1].apply(FaultCommand::Cut { from: 2, to: 3 });
        lives[2].drop = Some(0.4);
        let mut judged = 0;
        for plan in &plans {
            for live in &lives {
                for link in [(1, 2), (2, 1), (2, 3), (3, 1)] {
                    let (mut a, mut b) = (BurstChain::default(), BurstChain::default());
                    for k in 0..600 {
                        let t = k as f64 * 0.05;
                        let far = Vec2::new(k as f64 * 0.1, 0.0);
                        let (s, r) = (Vec2::zeros(), far);
                        let quick = plan.judge(live, &mut a, link.0, link.1, k, t, s, r);
                        let full = judge_in_full(plan, live, &mut b, link, k, t, s, r);
                        assert_eq!(quick, full, "{plan:?} {live:?} {link:?} step {k}");
                        judged += 1;
                    }
                }
            }
        }
        assert_eq!(judged, plans.len() * 3 * 4 * 600);
    }

    #[test]
    fn jittered_delay_stays_in_its_band() {
        let mut plan = FaultPlan::none(9);
        plan.default.latency = 0.05;
        plan.default.jitter = 0.02;
        for k in 0..1000 {
            let d = plan.delay(1, 2, k);
            assert!((0.05..0.07).contains(&d), "{d}");
        }
    }
}
