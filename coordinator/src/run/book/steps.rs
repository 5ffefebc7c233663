//! A set of steps as a bitmap: which rows of a ship the telemetry has.

/// Steps `0..` as bits.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct StepSet {
    words: Vec<u64>,
}

impl StepSet {
    /// Add a step; false if it was there already.
    pub fn insert(&mut self, step: u64) -> bool {
        let (w, b) = ((step / 64) as usize, step % 64);
        if self.words.len() <= w {
            self.words.resize(w + 1, 0);
        }
        let had = self.words[w] & (1 << b) != 0;
        self.words[w] |= 1 << b;
        !had
    }

    pub fn contains(&self, step: u64) -> bool {
        let (w, b) = ((step / 64) as usize, step % 64);
        self.words.get(w).is_some_and(|x| x & (1 << b) != 0)
    }

    /// The first step held, if any.
    pub fn first(&self) -> Option<u64> {
        let w = self.words.iter().position(|&x| x != 0)?;
        Some(w as u64 * 64 + self.words[w].trailing_zeros() as u64)
    }

    /// The ranges of steps in `from..=to` that are missing, in order.
    pub fn gaps(&self, from: u64, to: u64) -> Vec<(u64, u64)> {
        let mut out = Vec::new();
        let mut open: Option<u64> = None;
        let mut k = from;
        while k <= to {
            // Skip whole words that are full.
            if k.is_multiple_of(64)
                && k + 63 <= to
                && self.words.get((k / 64) as usize) == Some(&u64::MAX)
            {
                if let Some(a) = open.take() {
                    out.push((a, k - 1));
                }
                k += 64;
                continue;
            }
            match (self.contains(k), open) {
                (false, None) => open = Some(k),
                (true, Some(a)) => {
                    out.push((a, k - 1));
                    open = None;
                }
                _ => {}
            }
            k += 1;
        }
        if let Some(a) = open {
            out.push((a, to));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_the_missing_ranges() {
        let mut s = StepSet::default();
        for k in (0..300).filter(|k| !(100..=150).contains(k) && *k != 7) {
            assert!(s.insert(k));
        }
        assert!(!s.insert(0));
        assert_eq!(s.gaps(0, 299), vec![(7, 7), (100, 150)]);
        assert_eq!(s.gaps(0, 310), vec![(7, 7), (100, 150), (300, 310)]);
        assert_eq!(s.gaps(120, 130), vec![(120, 130)]);
        assert_eq!(s.first(), Some(0));
        assert_eq!(StepSet::default().first(), None);
    }
}
