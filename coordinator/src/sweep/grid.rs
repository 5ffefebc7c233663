//! What a study varies: `--vary KEY=LIST|START:STOP:STEP`, `--seeds`, `--shard K/N`, the
//! grid of points they make, and which of its runs `--keep-runs` writes.

use anyhow::{bail, Context, Result};
use shared::run::scenario::overrides::Override;

/// One `--vary`: a key and the values (TOML texts) it takes.
#[derive(Debug, Clone, PartialEq)]
pub struct Vary {
    pub key: String,
    pub values: Vec<String>,
}

/// Keys that only a network run has: varying them in-process would change nothing.
const NETWORK_ONLY: [(&str, &str); 3] = [
    (
        "latency",
        "the in-process simulator delivers every message within its step",
    ),
    (
        "jitter",
        "the in-process simulator delivers every message within its step",
    ),
    (
        "lockstep_timeout",
        "the in-process simulator never waits for a message",
    ),
];

/// The most points one `--vary` may have.
const MAX_VALUES: usize = 10_000;

impl Vary {
    /// `KEY=V1,V2,...` (each a TOML value; commas inside brackets, braces or quotes do
    /// not split) or `KEY=START:STOP:STEP` (`START + i·STEP` up to and including STOP
    /// within half a step).
    pub fn parse(text: &str) -> Result<Self> {
        let what = || format!("--vary {text:?}");
        let (key, list) = text
            .split_once('=')
            .with_context(|| format!("{}: expected KEY=LIST or KEY=START:STOP:STEP", what()))?;
        let key = key.trim().to_string();
        // The key is checked as an override would be.
        format!("{key}=0").parse::<Override>().with_context(what)?;
        let last = key.rsplit('.').next().unwrap_or(&key);
        if let Some((_, why)) = NETWORK_ONLY.iter().find(|(k, _)| *k == last) {
            bail!("{}: `{key}` does nothing in a sweep: {why}", what());
        }
        if key == "seed" {
            bail!("{}: the seed is varied by --seeds", what());
        }
        let list = list.trim();
        let values = match range(list).with_context(what)? {
            Some(v) => v,
            None => split_top(list),
        };
        if values.is_empty() || values.iter().any(|v| v.is_empty()) {
            bail!("{}: a value is empty", what());
        }
        if values.len() > MAX_VALUES {
            bail!("{}: {} values, at most {MAX_VALUES}", what(), values.len());
        }
        Ok(Self { key, values })
    }
}

/// `START:STOP:STEP` as values, `None` if `text` is not of that form.
fn range(text: &str) -> Result<Option<Vec<String>>> {
    let parts: Vec<&str> = text.split(':').collect();
    if parts.len() != 3 || text.contains(['[', '{', '"', '\'', ',']) {
        return Ok(None);
    }
    let num = |s: &str, what: &str| -> Result<f64> {
        let v: f64 = s
            .trim()
            .parse()
            .with_context(|| format!("{what} {s:?} is not a number"))?;
        if !v.is_finite() {
            bail!("{what} {s:?} is not finite");
        }
        Ok(v)
    };
    let (start, stop, step) = (
        num(parts[0], "START")?,
        num(parts[1], "STOP")?,
        num(parts[2], "STEP")?,
    );
    if step <= 0.0 {
        bail!("STEP must be positive, got {step}");
    }
    if stop < start {
        bail!("STOP {stop} is below START {start}");
    }
    let n = ((stop - start) / step + 0.5).floor();
    if n >= MAX_VALUES as f64 {
        bail!("{} values, at most {MAX_VALUES}", n + 1.0);
    }
    // As many decimals as START and STEP are written with, so that 0.1 + 2 × 0.1 is
    // written 0.3, and integers stay integers.
    let decimals = |s: &str| s.trim().split_once('.').map_or(0, |(_, d)| d.len());
    let exponent = parts.iter().any(|p| p.contains(['e', 'E']));
    let places = decimals(parts[0]).max(decimals(parts[2]));
    let ints = places == 0 && !exponent;
    Ok(Some(
        (0..=n as usize)
            .map(|i| {
                let v = start + i as f64 * step;
                if ints {
                    format!("{}", v.round() as i64)
                } else if exponent {
                    // Written as Rust writes floats shortest, which TOML reads.
                    format!("{v:?}")
                } else {
                    let s = format!("{v:.places$}");
                    // A float, as TOML writes it: at least one decimal.
                    let s = s.trim_end_matches('0');
                    if s.ends_with('.') {
                        format!("{s}0")
                    } else {
                        s.to_string()
                    }
                }
            })
            .collect(),
    ))
}

/// `text` split at commas outside brackets, braces and quotes.
fn split_top(text: &str) -> Vec<String> {
    let (mut out, mut cur, mut depth, mut quote) = (Vec::new(), String::new(), 0i32, None);
    for c in text.chars() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '"' | '\'') => quote = Some(c),
            (None, '[' | '{') => depth += 1,
            (None, ']' | '}') => depth -= 1,
            (None, ',') if depth == 0 => {
                out.push(cur.trim().to_string());
                cur.clear();
                continue;
            }
            _ => {}
        }
        cur.push(c);
    }
    out.push(cur.trim().to_string());
    out
}

/// `--seeds`: `A..=B` (inclusive) or a list `1,5,9`.
pub fn seeds(text: &str) -> Result<Vec<u64>> {
    let what = || format!("--seeds {text:?}");
    let text = text.trim();
    let num = |s: &str| -> Result<u64> {
        s.trim()
            .parse()
            .with_context(|| format!("{}: {s:?} is not a seed (0 to 2^64 - 1)", what()))
    };
    let seeds: Vec<u64> = if let Some((a, b)) = text.split_once("..=") {
        let (a, b) = (num(a)?, num(b)?);
        if b < a {
            bail!("{}: the range is empty", what());
        }
        if b - a >= 1_000_000 {
            bail!("{}: more than a million seeds", what());
        }
        (a..=b).collect()
    } else if text.contains("..") {
        bail!(
            "{}: write an inclusive range, as 1..=50, or a list, as 1,2,3",
            what()
        );
    } else {
        text.split(',').map(num).collect::<Result<_>>()?
    };
    // In order, so that rows are sorted by point and seed whatever order they were given.
    let mut seeds = seeds;
    seeds.sort_unstable();
    if let Some(w) = seeds.windows(2).find(|w| w[0] == w[1]) {
        bail!("{}: seed {} is given twice", what(), w[0]);
    }
    Ok(seeds)
}

/// `--shard K/N`: the K-th (0-based) of N interleaved shares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Shard {
    pub k: usize,
    pub n: usize,
}

impl Shard {
    pub const WHOLE: Shard = Shard { k: 0, n: 1 };

    pub fn parse(text: &str) -> Result<Self> {
        let what = || format!("--shard {text:?}: expected K/N with 0 <= K < N");
        let (k, n) = text.split_once('/').with_context(what)?;
        let (k, n): (usize, usize) = (
            k.trim().parse().with_context(what)?,
            n.trim().parse().with_context(what)?,
        );
        if n == 0 || k >= n {
            bail!("{}", what());
        }
        Ok(Self { k, n })
    }

    /// Whether run `index` (of the whole study, in point-then-seed order) is this shard's.
    pub fn owns(&self, index: usize) -> bool {
        index % self.n == self.k
    }
}

/// Which runs one `--keep-runs` writes: `failed`, `all`, or the runs of chosen points
/// and seeds, `KEY=VALUE[,KEY=VALUE...]` over varied keys and `seed` (every condition
/// holds).
#[derive(Debug, Clone, PartialEq)]
pub enum Keep {
    Failed,
    All,
    Where(Vec<(String, String)>),
}

/// Two values of a key as the same value: as TOML values, numbers equal as numbers
/// (`0.10` is `0.1`, `1` is `1.0`, NaN is NaN), arrays and tables element by element;
/// texts that are not TOML values equal as texts.
fn same(a: &str, b: &str) -> bool {
    let value = |t: &str| {
        format!("v = {t}")
            .parse::<toml::Table>()
            .ok()
            .and_then(|mut table| table.remove("v"))
    };
    match (value(a), value(b)) {
        (Some(x), Some(y)) => same_value(&x, &y),
        _ => a.trim() == b.trim(),
    }
}

fn same_value(a: &toml::Value, b: &toml::Value) -> bool {
    use toml::Value::{Array, Float, Integer, Table};
    let number = |v: &toml::Value| match v {
        Integer(i) => Some(*i as f64),
        Float(f) => Some(*f),
        _ => None,
    };
    match (a, b) {
        (Array(x), Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| same_value(p, q))
        }
        (Table(x), Table(y)) => {
            x.len() == y.len()
                && x.iter()
                    .all(|(k, v)| y.get(k).is_some_and(|w| same_value(v, w)))
        }
        _ => match (number(a), number(b)) {
            (Some(x), Some(y)) => x == y || (x.is_nan() && y.is_nan()),
            _ => a == b,
        },
    }
}

impl Keep {
    pub fn parse(text: &str) -> Result<Self> {
        match text {
            "failed" => return Ok(Self::Failed),
            "all" => return Ok(Self::All),
            _ => {}
        }
        let mut conds = Vec::new();
        for c in split_top(text) {
            let Some((k, v)) = c.split_once('=') else {
                bail!(
                    "--keep-runs {text:?}: {c:?} is not KEY=VALUE; write failed, all, or \
                     KEY=VALUE[,KEY=VALUE...] over the varied keys and seed"
                );
            };
            let (k, v) = (k.trim(), v.trim());
            if k.is_empty() || v.is_empty() {
                bail!("--keep-runs {text:?}: {c:?} needs a key and a value");
            }
            if conds.iter().any(|(key, _)| key == k) {
                bail!(
                    "--keep-runs {text:?}: {k} is given twice (every condition must hold); \
                     repeat --keep-runs to keep either"
                );
            }
            if k == "seed" && v.parse::<u64>().is_err() {
                bail!("--keep-runs {text:?}: seed={v} is not a seed (0 to 2^64 - 1)");
            }
            conds.push((k.to_string(), v.to_string()));
        }
        Ok(Self::Where(conds))
    }

    /// A chosen point must be one of the study's: every key varied (or `seed`), every
    /// value one it takes.
    pub fn check(&self, vary: &[Vary], seeds: &[u64]) -> Result<()> {
        let Self::Where(conds) = self else {
            return Ok(());
        };
        for (k, v) in conds {
            if k == "seed" {
                if !seeds.iter().any(|s| v.parse() == Ok(*s)) {
                    bail!("--keep-runs {k}={v}: the study has no seed {v}");
                }
                continue;
            }
            let Some(vy) = vary.iter().find(|x| &x.key == k) else {
                let keys: Vec<&str> = vary.iter().map(|x| x.key.as_str()).collect();
                bail!(
                    "--keep-runs {k}={v}: {k} is not varied; the varied keys are {} (and seed)",
                    keys.join(", ")
                );
            };
            if !vy.values.iter().any(|x| same(x, v)) {
                bail!(
                    "--keep-runs {k}={v}: {k} takes {} in this study",
                    vy.values.join(", ")
                );
            }
        }
        Ok(())
    }

    /// Whether the run of `values` (of the keys `keys`) and `seed` is kept.
    pub fn keeps(&self, keys: &[String], values: &[String], seed: u64, success: bool) -> bool {
        match self {
            Self::Failed => !success,
            Self::All => true,
            Self::Where(conds) => conds.iter().all(|(k, v)| match k.as_str() {
                "seed" => v.parse() == Ok(seed),
                _ => (keys.iter().zip(values)).any(|(key, x)| key == k && same(x, v)),
            }),
        }
    }
}

/// The grid: every combination of the varied values, the first `--vary` slowest.
pub fn points(vary: &[Vary]) -> Vec<Vec<String>> {
    let mut out = vec![Vec::new()];
    for v in vary {
        out = out
            .into_iter()
            .flat_map(|p| {
                v.values.iter().map(move |x| {
                    let mut q = p.clone();
                    q.push(x.clone());
                    q
                })
            })
            .collect();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keep_runs_chooses_points_by_value_and_seed_and_names_what_is_not_in_the_study() {
        let vary = vec![
            Vary::parse("comms.drop=0:0.2:0.1").unwrap(),
            Vary::parse("comms.max_age=0.5,1").unwrap(),
        ];
        let keys: Vec<String> = vary.iter().map(|v| v.key.clone()).collect();
        let v = |a: &str, b: &str| vec![a.to_string(), b.to_string()];
        let k = Keep::parse("comms.drop=0.10,seed=3").unwrap();
        k.check(&vary, &[1, 3]).unwrap();
        assert!(k.keeps(&keys, &v("0.1", "1"), 3, true));
        assert!(!k.keeps(&keys, &v("0.1", "1"), 1, false));
        assert!(!k.keeps(&keys, &v("0.2", "1"), 3, true));
        assert!(Keep::parse("failed")
            .unwrap()
            .keeps(&keys, &v("0", "1"), 1, false));
        assert!(!Keep::parse("failed")
            .unwrap()
            .keeps(&keys, &v("0", "1"), 1, true));
        let err = |t: &str| {
            Keep::parse(t)
                .and_then(|k| k.check(&vary, &[1, 3]))
                .unwrap_err()
                .to_string()
        };
        let e = err("comms.drop=0.33");
        assert!(e.contains("takes 0.0, 0.1, 0.2"), "{e}");
        assert!(err("leader.speed=2").contains("not varied"));
        assert!(err("seed=7").contains("no seed 7"));
        assert!(err("comms.drop").contains("not KEY=VALUE"));
        assert!(err("comms.drop=0,comms.drop=0.1").contains("given twice"));
        assert!(err("seed=1.5").contains("not a seed"));
        // Values as TOML values: arrays element by element, NaN, strings not numbers.
        assert!(same("[0.10, 1]", "[0.1,1.0]"));
        assert!(same("nan", "nan"));
        assert!(same("'a'", "\"a\""));
        assert!(!same("\"1\"", "1"));
        assert!(!same("[1, 2]", "[1, 2, 3]"));
    }

    #[test]
    fn a_range_ends_at_stop_whatever_the_float_error() {
        let v = Vary::parse("comms.drop=0:0.6:0.05").unwrap();
        assert_eq!(v.values.len(), 13);
        assert_eq!(v.values[0], "0.0");
        assert_eq!(v.values[3], "0.15");
        assert_eq!(v.values[12], "0.6");
        let v = Vary::parse("comms.drop=0.1:0.3:0.1").unwrap();
        assert_eq!(v.values, ["0.1", "0.2", "0.3"]);
        let v = Vary::parse("max_steps=100:400:100").unwrap();
        assert_eq!(v.values, ["100", "200", "300", "400"]);
        let v = Vary::parse("max_steps=1000:3000:1e3").unwrap();
        assert_eq!(v.values, ["1000.0", "2000.0", "3000.0"]);
        let v = Vary::parse("comms.drop=0:1e-1:5e-2").unwrap();
        assert_eq!(v.values, ["0.0", "0.05", "0.1"]);
    }

    #[test]
    fn a_list_splits_only_at_top_level_commas() {
        let v = Vary::parse("leader.start=[10, 20],[30, 40]").unwrap();
        assert_eq!(v.values, ["[10, 20]", "[30, 40]"]);
        let v = Vary::parse("formation.safe=\"S2\",'a,b'").unwrap();
        assert_eq!(v.values, ["\"S2\"", "'a,b'"]);
    }

    #[test]
    fn keys_a_sweep_cannot_vary_are_refused_with_the_reason() {
        for (text, want) in [
            ("comms.latency=0,1", "does nothing in a sweep"),
            ("comms.links.0.jitter=0,1", "does nothing in a sweep"),
            ("comms.lockstep_timeout=1,2", "never waits"),
            ("seed=1,2", "--seeds"),
            ("comms.drop", "expected KEY=LIST"),
            ("comms.drop=0:1:0", "STEP must be positive"),
            ("comms.drop=1:0:0.1", "below START"),
            ("comms.drop=0,,1", "empty"),
        ] {
            let err = format!("{:#}", Vary::parse(text).unwrap_err());
            assert!(err.contains(want), "{text}: {err}");
        }
    }

    #[test]
    fn seeds_are_an_inclusive_range_or_a_list() {
        assert_eq!(seeds("1..=4").unwrap(), [1, 2, 3, 4]);
        assert_eq!(seeds("7, 3,9").unwrap(), [3, 7, 9]);
        for bad in ["1..4", "4..=1", "1,1", "x", "-1"] {
            assert!(seeds(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn shards_interleave_and_cover_every_run_once() {
        let shards: Vec<Shard> = (0..3)
            .map(|k| Shard::parse(&format!("{k}/3")).unwrap())
            .collect();
        for i in 0..20 {
            assert_eq!(shards.iter().filter(|s| s.owns(i)).count(), 1);
        }
        assert!(shards[1].owns(1) && shards[1].owns(4));
        for bad in ["3/3", "1", "a/2", "0/0"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_grid_is_the_product_first_key_slowest() {
        let a = Vary {
            key: "a".into(),
            values: vec!["1".into(), "2".into()],
        };
        let b = Vary {
            key: "b".into(),
            values: vec!["x".into(), "y".into(), "z".into()],
        };
        let p = points(&[a, b]);
        assert_eq!(p.len(), 6);
        assert_eq!(p[0], ["1", "x"]);
        assert_eq!(p[3], ["2", "x"]);
        assert_eq!(points(&[]), vec![Vec::<String>::new()]);
    }
}
