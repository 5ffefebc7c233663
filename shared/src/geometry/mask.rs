//! A land mask with one bit per cell: an 8 km x 8 km harbour at 1 m is 8 MB, not 64.

use std::ops::Index;

/// `len` cells, row-major, `true` = land.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LandMask {
    len: usize,
    words: Vec<u64>,
}

impl LandMask {
    /// `len` cells of water.
    pub fn water(len: usize) -> Self {
        Self {
            len,
            words: vec![0; len.div_ceil(64)],
        }
    }

    pub fn from_bools(cells: &[bool]) -> Self {
        let mut m = Self::water(cells.len());
        for (i, &l) in cells.iter().enumerate() {
            if l {
                m.set(i);
            }
        }
        m
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Whether cell `i` is land (`i < len`).
    pub fn get(&self, i: usize) -> bool {
        self.words[i / 64] >> (i % 64) & 1 == 1
    }

    /// Make cell `i` land.
    pub fn set(&mut self, i: usize) {
        self.words[i / 64] |= 1 << (i % 64);
    }

    /// Make cells `from..to` land.
    pub fn set_range(&mut self, from: usize, to: usize) {
        let mut i = from;
        while i < to {
            if i.is_multiple_of(64) && to - i >= 64 {
                self.words[i / 64] = u64::MAX;
                i += 64;
            } else {
                self.set(i);
                i += 1;
            }
        }
    }

    /// How many of cells `from..to` are land, a word at a time.
    pub fn count_range(&self, from: usize, to: usize) -> usize {
        let mut n = 0;
        let mut i = from;
        while i < to {
            let (w, bit) = (i / 64, i % 64);
            let take = (64 - bit).min(to - i);
            let mask = if take == 64 {
                u64::MAX
            } else {
                ((1u64 << take) - 1) << bit
            };
            n += (self.words[w] & mask).count_ones() as usize;
            i += take;
        }
        n
    }

    /// Every cell in order.
    pub fn iter(&self) -> impl Iterator<Item = bool> + '_ {
        (0..self.len).map(|i| self.get(i))
    }

    /// Append cells `from..to` to `out`, one `bool` each.
    pub fn extend_into(&self, from: usize, to: usize, out: &mut Vec<bool>) {
        out.extend((from..to).map(|i| self.get(i)));
    }

    /// The whole mask, one `bool` per cell.
    pub fn to_bools(&self) -> Vec<bool> {
        self.iter().collect()
    }

    /// How many cells are land.
    pub fn count(&self) -> usize {
        self.words.iter().map(|w| w.count_ones() as usize).sum()
    }
}

impl Index<usize> for LandMask {
    type Output = bool;

    fn index(&self, i: usize) -> &bool {
        if self.get(i) {
            &true
        } else {
            &false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_read_back_as_set_across_word_boundaries() {
        let cells: Vec<bool> = (0..300)
            .map(|i| i % 7 == 0 || (130..260).contains(&i))
            .collect();
        let m = LandMask::from_bools(&cells);
        assert_eq!(m.to_bools(), cells);
        assert_eq!(m.count(), cells.iter().filter(|&&l| l).count());
        let mut r = LandMask::water(300);
        for i in (0..300).filter(|i| i % 7 == 0) {
            r.set(i);
        }
        r.set_range(130, 260);
        assert_eq!(r, m);
        assert!(m[0] && !m[1] && m[259] && !m[260]);
        for (a, b) in [
            (0, 300),
            (1, 299),
            (64, 128),
            (63, 65),
            (130, 130),
            (5, 200),
        ] {
            let want = cells[a..b].iter().filter(|&&l| l).count();
            assert_eq!(m.count_range(a, b), want, "{a}..{b}");
        }
        let mut part = Vec::new();
        m.extend_into(125, 135, &mut part);
        assert_eq!(part, cells[125..135]);
    }
}
