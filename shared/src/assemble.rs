//! Reassembly of fleet steps from per-ship state messages that arrive interleaved: a step
//! is released, in step order, once every ship's state for it is held.

use std::collections::BTreeMap;

use crate::ship::ShipState;

/// What happened to a state handed to [`Assembler::push`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pushed {
    Held,
    /// For a step already released.
    Late,
    Duplicate,
    /// A ship id outside 1..=n.
    UnknownShip,
}

/// Collects states of `n` ships (ids 1..=n) into complete steps.
#[derive(Debug, Clone)]
pub struct Assembler {
    n: usize,
    next: u64,
    pending: BTreeMap<u64, (usize, Vec<Option<ShipState>>)>,
}

impl Assembler {
    pub fn new(n: usize) -> Self {
        Self {
            n,
            next: 0,
            pending: BTreeMap::new(),
        }
    }

    /// The next step to be released.
    pub fn next_step(&self) -> u64 {
        self.next
    }

    /// Steps held but not complete.
    pub fn pending_steps(&self) -> usize {
        self.pending.len()
    }

    pub fn push(&mut self, s: ShipState) -> Pushed {
        let idx = s.ship as usize;
        if idx == 0 || idx > self.n {
            return Pushed::UnknownShip;
        }
        if s.step < self.next {
            return Pushed::Late;
        }
        let n = self.n;
        let (count, slots) = self
            .pending
            .entry(s.step)
            .or_insert_with(|| (0, vec![None; n]));
        if slots[idx - 1].is_some() {
            return Pushed::Duplicate;
        }
        slots[idx - 1] = Some(s);
        *count += 1;
        Pushed::Held
    }

    /// The next step, ship 1 first, once all its states are held.
    pub fn pop_complete(&mut self) -> Option<Vec<ShipState>> {
        let complete = self
            .pending
            .get(&self.next)
            .is_some_and(|(c, _)| *c == self.n);
        if !complete {
            return None;
        }
        let (_, slots) = self.pending.remove(&self.next)?;
        self.next += 1;
        Some(slots.into_iter().flatten().collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::Vec2;

    fn st(ship: u32, step: u64) -> ShipState {
        ShipState {
            step,
            ..ShipState::at_rest(ship, Vec2::zeros(), Vec2::zeros())
        }
    }

    #[test]
    fn steps_are_released_in_order_once_complete() {
        let mut a = Assembler::new(2);
        assert_eq!(a.push(st(2, 1)), Pushed::Held);
        assert_eq!(a.push(st(1, 0)), Pushed::Held);
        assert!(a.pop_complete().is_none());
        assert_eq!(a.push(st(1, 1)), Pushed::Held);
        assert!(a.pop_complete().is_none(), "step 0 is not complete yet");
        assert_eq!(a.push(st(2, 0)), Pushed::Held);
        let s0 = a.pop_complete().unwrap();
        assert_eq!((s0[0].ship, s0[1].ship, s0[0].step), (1, 2, 0));
        assert_eq!(a.pop_complete().unwrap()[0].step, 1);
        assert!(a.pop_complete().is_none());
        assert_eq!(a.push(st(1, 0)), Pushed::Late);
        assert_eq!(a.push(st(3, 5)), Pushed::UnknownShip);
        assert_eq!(a.push(st(1, 4)), Pushed::Held);
        assert_eq!(a.push(st(1, 4)), Pushed::Duplicate);
    }
}
