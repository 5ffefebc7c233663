//! When a waiting agent says again what it waits for: first after a short grace (a wait
//! that ends at once says nothing), then every few seconds at most.

use std::time::{Duration, Instant};

/// A wait this short says nothing.
const GRACE: Duration = Duration::from_secs(2);
/// Then it is said again at most this often.
const EVERY: Duration = Duration::from_secs(5);

/// Since when something has been awaited, and when that was last said.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Reminder {
    since: Instant,
    said: Option<Instant>,
}

impl Reminder {
    pub fn new(since: Instant) -> Self {
        Self { since, said: None }
    }

    /// Whether to say it now (and if so, it counts as said).
    pub fn due(&mut self, now: Instant) -> bool {
        let due = match self.said {
            None => now >= self.since + GRACE,
            Some(said) => now >= said + EVERY,
        };
        if due {
            self.said = Some(now);
        }
        due
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wait_is_said_after_its_grace_then_every_five_seconds_at_most() {
        let t0 = Instant::now();
        let at = |ms| t0 + Duration::from_millis(ms);
        let mut r = Reminder::new(t0);
        let said: Vec<u64> = (0..=13_000)
            .step_by(500)
            .filter(|&ms| r.due(at(ms)))
            .collect();
        assert_eq!(said, vec![2_000, 7_000, 12_000]);
    }
}
