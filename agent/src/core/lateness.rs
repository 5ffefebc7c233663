//! How late the realtime steps come against their schedule (the counters' "tick
//! lateness"): a log-scale histogram with bounded memory, read as median, 99th percentile
//! and worst. The schedule is the one the core set up: a ship that joined (or rejoined)
//! after its first step's time starts its schedule at once, and that first offset is not
//! counted here.

use std::time::Duration;

/// Buckets of 1/8 octave from 1 us: 2^(i/8) us, up to about 2^32 us (71 minutes).
const PER_OCTAVE: usize = 8;
const BUCKETS: usize = 32 * PER_OCTAVE + 1;

#[derive(Debug, Clone)]
pub struct Lateness {
    counts: Vec<u64>,
    n: u64,
    max_us: u64,
}

impl Default for Lateness {
    fn default() -> Self {
        Self {
            counts: vec![0; BUCKETS],
            n: 0,
            max_us: 0,
        }
    }
}

impl Lateness {
    /// Count one step that came `late` after its scheduled instant.
    pub fn record(&mut self, late: Duration) {
        let us = late.as_micros().min(u64::MAX as u128) as u64;
        self.counts[bucket(us)] += 1;
        self.n += 1;
        self.max_us = self.max_us.max(us);
    }

    /// The `q` quantile (0..=1) in microseconds: the upper edge of its bucket (at most
    /// 9 % above the true value), never above the worst seen; 0 with no step.
    pub fn quantile_us(&self, q: f64) -> u64 {
        if self.n == 0 {
            return 0;
        }
        let rank = ((q * self.n as f64).ceil() as u64).clamp(1, self.n);
        let mut seen = 0;
        for (i, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return upper(i).min(self.max_us);
            }
        }
        self.max_us
    }

    pub fn max_us(&self) -> u64 {
        self.max_us
    }
}

fn bucket(us: u64) -> usize {
    if us <= 1 {
        return 0;
    }
    let b = ((us as f64).log2() * PER_OCTAVE as f64).ceil() as usize;
    b.min(BUCKETS - 1)
}

fn upper(i: usize) -> u64 {
    2f64.powf(i as f64 / PER_OCTAVE as f64).round() as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_come_within_a_bucket_of_the_true_values() {
        let mut l = Lateness::default();
        assert_eq!((l.quantile_us(0.5), l.max_us()), (0, 0));
        // 1..=1000 us, once each: median 500, p99 990, worst 1000.
        for us in 1..=1000 {
            l.record(Duration::from_micros(us));
        }
        let (p50, p99) = (l.quantile_us(0.5), l.quantile_us(0.99));
        assert!((500..=545).contains(&p50), "{p50}");
        assert!((990..=1000).contains(&p99), "{p99}");
        assert_eq!(l.max_us(), 1000);
        // One very late step moves the worst, not the median.
        l.record(Duration::from_secs(3));
        assert_eq!(l.max_us(), 3_000_000);
        assert!((500..=545).contains(&l.quantile_us(0.5)));
    }
}
