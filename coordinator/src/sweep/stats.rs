//! A study's rows and what is computed from them: one row per run as `sweep.csv` writes
//! it (and `--merge` reads it back), and per grid point the success rate with its 95 %
//! Wilson interval and the mean, standard deviation and worst of every metric.

use anyhow::{bail, Context, Result};
use serde::Serialize;
use shared::control::ship::ShipEvent;
use shared::run::metrics::{EndRule, Summary};

/// What one run gave.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub success: bool,
    pub end: String,
    pub reached: bool,
    pub arrival_time_s: Option<f64>,
    pub min_clearance_m: f64,
    pub min_separation_m: f64,
    pub ship_collisions: u64,
    pub obstacle_collisions: u64,
    pub final_formation_error_m: f64,
    /// Summed over the ships.
    pub degraded_s: f64,
    pub longest_hold_s: f64,
    pub safe_stops: u64,
    /// Summed over the ships.
    pub safety_s: f64,
    /// Injected drops and messages detected missing, over every link.
    pub messages_lost: u64,
}

/// One run of a study.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub point: usize,
    pub values: Vec<String>,
    pub seed: u64,
    /// The run's figures, or why the point could not run.
    pub outcome: Result<Outcome, String>,
}

/// How a run ended, as `summary.json`'s `end` names it.
fn end_name(end: EndRule) -> &'static str {
    match end {
        EndRule::Settled => "settled",
        EndRule::SafeStop => "safe_stop",
        EndRule::MaxSteps => "max_steps",
    }
}

impl Outcome {
    /// The figures of a run from its summary and the longest hold and safe stops its
    /// events gave.
    pub fn new(s: &Summary, holds: &Holds) -> Self {
        let collisions = s.ship_collisions + s.obstacle_collisions;
        Self {
            success: s.end() == EndRule::Settled && collisions == 0,
            end: end_name(s.end()).to_string(),
            reached: s.reached_goal,
            arrival_time_s: s.arrival_time_s,
            min_clearance_m: s.min_clearance_m,
            min_separation_m: s.min_separation_m,
            ship_collisions: s.ship_collisions,
            obstacle_collisions: s.obstacle_collisions,
            final_formation_error_m: s.final_formation_error_m,
            degraded_s: s.ships.iter().map(|x| x.degraded_s).sum(),
            longest_hold_s: holds.longest(s.sim_time_s),
            safe_stops: holds.safe_stops,
            safety_s: s.ships.iter().map(|x| x.safety_s).sum(),
            messages_lost: s.links.iter().map(|l| l.dropped_injected + l.missing).sum(),
        }
    }
}

/// Each ship's holds (from losing its path to the leader until it regains it or stops),
/// and the safe stops.
#[derive(Debug, Default)]
pub struct Holds {
    open: std::collections::BTreeMap<u32, f64>,
    longest: f64,
    pub safe_stops: u64,
}

impl Holds {
    /// An event of ship `ship` at time `t`.
    pub fn event(&mut self, ship: u32, t: f64, event: &ShipEvent) {
        match event {
            ShipEvent::LeaderPathLost => {
                self.open.entry(ship).or_insert(t);
            }
            ShipEvent::LeaderPathRegained | ShipEvent::SafeStop => {
                if let Some(t0) = self.open.remove(&ship) {
                    self.longest = self.longest.max(t - t0);
                }
                if matches!(event, ShipEvent::SafeStop) {
                    self.safe_stops += 1;
                }
            }
            _ => {}
        }
    }

    /// The longest hold, one still open at `end` counted to it.
    pub fn longest(&self, end: f64) -> f64 {
        self.open
            .values()
            .fold(self.longest, |m, &t0| m.max(end - t0))
    }
}

/// The columns after the varied keys and the seed.
pub const COLUMNS: [&str; 15] = [
    "success",
    "end",
    "reached",
    "arrival_time_s",
    "min_clearance_m",
    "min_separation_m",
    "ship_collisions",
    "obstacle_collisions",
    "final_formation_error_m",
    "degraded_s",
    "longest_hold_s",
    "safe_stops",
    "safety_s",
    "messages_lost",
    "error",
];

/// The metrics the statistics cover, and whether more is worse.
pub const METRICS: [(&str, bool); 11] = [
    ("arrival_time_s", true),
    ("min_clearance_m", false),
    ("min_separation_m", false),
    ("ship_collisions", true),
    ("obstacle_collisions", true),
    ("final_formation_error_m", true),
    ("degraded_s", true),
    ("longest_hold_s", true),
    ("safe_stops", true),
    ("safety_s", true),
    ("messages_lost", true),
];

impl Outcome {
    /// A metric's value (`None`: not defined for this run, as the arrival of a leader
    /// that did not arrive).
    pub fn metric(&self, name: &str) -> Option<f64> {
        Some(match name {
            "arrival_time_s" => return self.arrival_time_s,
            "min_clearance_m" => self.min_clearance_m,
            "min_separation_m" => self.min_separation_m,
            "ship_collisions" => self.ship_collisions as f64,
            "obstacle_collisions" => self.obstacle_collisions as f64,
            "final_formation_error_m" => self.final_formation_error_m,
            "degraded_s" => self.degraded_s,
            "longest_hold_s" => self.longest_hold_s,
            "safe_stops" => self.safe_stops as f64,
            "safety_s" => self.safety_s,
            "messages_lost" => self.messages_lost as f64,
            _ => return None,
        })
    }
}

/// A CSV field, quoted when it holds a comma, a quote or a line break.
fn field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// A CSV line's fields (quotes as [`field`] writes them).
fn fields(line: &str) -> Result<Vec<String>> {
    let (mut out, mut cur, mut quoted, mut chars) =
        (Vec::new(), String::new(), false, line.chars().peekable());
    while let Some(c) = chars.next() {
        match (quoted, c) {
            (true, '"') if chars.peek() == Some(&'"') => {
                chars.next();
                cur.push('"');
            }
            (true, '"') => quoted = false,
            (false, '"') if cur.is_empty() => quoted = true,
            (false, ',') => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    if quoted {
        bail!("an unclosed quote");
    }
    out.push(cur);
    Ok(out)
}

/// A float as Rust writes it shortest (it reads back to the same bits).
fn num(v: f64) -> String {
    format!("{v:?}")
}

/// The header of `sweep.csv` for the varied `keys`.
pub fn header(keys: &[String]) -> String {
    let mut cols = vec!["point".to_string()];
    cols.extend(keys.iter().map(|k| field(k)));
    cols.push("seed".into());
    cols.extend(COLUMNS.iter().map(|c| c.to_string()));
    cols.join(",")
}

impl Row {
    pub fn csv(&self) -> String {
        let mut f = vec![self.point.to_string()];
        f.extend(self.values.iter().map(|v| field(v)));
        f.push(self.seed.to_string());
        match &self.outcome {
            Ok(o) => f.extend([
                o.success.to_string(),
                o.end.clone(),
                o.reached.to_string(),
                o.arrival_time_s.map(num).unwrap_or_default(),
                num(o.min_clearance_m),
                num(o.min_separation_m),
                o.ship_collisions.to_string(),
                o.obstacle_collisions.to_string(),
                num(o.final_formation_error_m),
                num(o.degraded_s),
                num(o.longest_hold_s),
                o.safe_stops.to_string(),
                num(o.safety_s),
                o.messages_lost.to_string(),
                String::new(),
            ]),
            Err(e) => {
                f.push("false".into());
                f.extend(std::iter::repeat_n(String::new(), 13));
                f.push(field(e));
            }
        }
        f.join(",")
    }

    /// A line of `sweep.csv` with `keys` varied (as [`Row::csv`] writes it).
    pub fn parse(line: &str, keys: usize) -> Result<Self> {
        let f = fields(line)?;
        let want = keys + 2 + COLUMNS.len();
        if f.len() != want {
            bail!("{} fields, {want} expected", f.len());
        }
        let point = f[0].parse().context("point")?;
        let values = f[1..=keys].to_vec();
        let seed = f[keys + 1].parse().context("seed")?;
        let r = &f[keys + 2..];
        let outcome = if !r[14].is_empty() {
            Err(r[14].clone())
        } else {
            let float = |i: usize| -> Result<f64> {
                r[i].parse()
                    .with_context(|| format!("{}: {:?}", COLUMNS[i], r[i]))
            };
            let int = |i: usize| -> Result<u64> {
                r[i].parse()
                    .with_context(|| format!("{}: {:?}", COLUMNS[i], r[i]))
            };
            let boolean = |i: usize| -> Result<bool> {
                r[i].parse()
                    .with_context(|| format!("{}: {:?}", COLUMNS[i], r[i]))
            };
            Ok(Outcome {
                success: boolean(0)?,
                end: r[1].clone(),
                reached: boolean(2)?,
                arrival_time_s: match r[3].is_empty() {
                    true => None,
                    false => Some(float(3)?),
                },
                min_clearance_m: float(4)?,
                min_separation_m: float(5)?,
                ship_collisions: int(6)?,
                obstacle_collisions: int(7)?,
                final_formation_error_m: float(8)?,
                degraded_s: float(9)?,
                longest_hold_s: float(10)?,
                safe_stops: int(11)?,
                safety_s: float(12)?,
                messages_lost: int(13)?,
            })
        };
        Ok(Self {
            point,
            values,
            seed,
            outcome,
        })
    }

    pub fn success(&self) -> bool {
        matches!(&self.outcome, Ok(o) if o.success)
    }
}

/// The 95 % Wilson score interval of `k` successes in `n` trials.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let z = 1.959_963_984_540_054_f64;
    let (n, p) = (n as f64, k as f64 / n as f64);
    let denom = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denom;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / denom;
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// Mean, standard deviation (n - 1) and worst of a metric over a point's runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Spread {
    /// Runs where the metric is defined.
    pub n: usize,
    pub mean: Option<f64>,
    pub std: Option<f64>,
    pub worst: Option<f64>,
}

impl Spread {
    pub fn of(values: &[f64], more_is_worse: bool) -> Self {
        let n = values.len();
        if n == 0 {
            return Self {
                n,
                mean: None,
                std: None,
                worst: None,
            };
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let std = (n > 1).then(|| {
            (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        });
        let worst = values
            .iter()
            .copied()
            .fold(values[0], |w, v| match more_is_worse {
                true => w.max(v),
                false => w.min(v),
            });
        Self {
            n,
            mean: Some(mean),
            std,
            worst: Some(worst),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wilson_interval_matches_its_textbook_values() {
        // 8 of 10: (0.4902, 0.9433) (Wilson 1927; Newcombe 1998, table I).
        let (lo, hi) = wilson(8, 10);
        assert!(
            (lo - 0.4902).abs() < 1e-4 && (hi - 0.9433).abs() < 1e-4,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson(0, 20);
        assert!(lo == 0.0 && (hi - 0.1611).abs() < 1e-4, "{hi}");
        let (lo, hi) = wilson(20, 20);
        assert!(hi == 1.0 && (lo - 0.8389).abs() < 1e-4, "{lo}");
    }

    #[test]
    fn a_row_reads_back_as_it_was_written() {
        let o = Outcome {
            success: false,
            end: "max_steps".into(),
            reached: true,
            arrival_time_s: Some(161.35000000000002),
            min_clearance_m: 3.1,
            min_separation_m: f64::INFINITY,
            ship_collisions: 2,
            obstacle_collisions: 0,
            final_formation_error_m: 0.1 + 0.2,
            degraded_s: 12.5,
            longest_hold_s: 0.0,
            safe_stops: 1,
            safety_s: 3.0,
            messages_lost: 99,
        };
        for row in [
            Row {
                point: 3,
                values: vec!["0.2".into(), "[1, 2]".into()],
                seed: 7,
                outcome: Ok(o.clone()),
            },
            Row {
                point: 0,
                values: vec!["\"a\"".into(), "x".into()],
                seed: 1,
                outcome: Err("invalid: comms.drop = 2, must be in [0, 1]".into()),
            },
        ] {
            let line = row.csv();
            assert_eq!(Row::parse(&line, 2).unwrap(), row, "{line}");
        }
        assert!(Row::parse("1,2", 2).is_err());
    }

    #[test]
    fn a_spread_has_the_sample_deviation_and_the_worst_each_way() {
        let s = Spread::of(&[1.0, 2.0, 3.0, 4.0], true);
        assert_eq!(s.mean, Some(2.5));
        assert!((s.std.unwrap() - 1.2909944487358056).abs() < 1e-12);
        assert_eq!(s.worst, Some(4.0));
        assert_eq!(Spread::of(&[1.0, 2.0], false).worst, Some(1.0));
        assert_eq!(Spread::of(&[], false).mean, None);
        assert_eq!(Spread::of(&[5.0], false).std, None);
    }
}
