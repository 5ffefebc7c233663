//! Reassembly of fleet steps from per-ship state messages that arrive interleaved: a step
//! is released, in step order, once the state of every ship required for it is held. A
//! ship that died or fell silent stops being required from a given step on, and is
//! required again from the step it is next heard at, so the others' telemetry has no gap.

use std::collections::BTreeMap;

use crate::control::graph::ShipId;
use crate::control::ship::ShipState;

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
    /// Per ship: required for steps in `[from, until)`.
    required: Vec<(u64, Option<u64>)>,
}

impl Assembler {
    pub fn new(n: usize) -> Self {
        Self {
            n,
            next: 0,
            pending: BTreeMap::new(),
            required: vec![(0, None); n],
        }
    }

    fn is_required(&self, idx: usize, step: u64) -> bool {
        let (from, until) = self.required[idx];
        step >= from && until.is_none_or(|u| step < u)
    }

    /// Ship `ship` is no longer required from the next unreleased step on (dead, silent).
    pub fn release_ship(&mut self, ship: ShipId) {
        if let Some(r) = self.required.get_mut(ship as usize - 1) {
            if r.1.is_none() {
                r.1 = Some(self.next);
            }
        }
    }

    /// Ship `ship` is required again from `step` on (heard again).
    pub fn require_ship(&mut self, ship: ShipId, step: u64) {
        if let Some(r) = self.required.get_mut(ship as usize - 1) {
            *r = (step.max(self.next), None);
        }
    }

    /// How many ships are required for the next unreleased step.
    pub fn required_count(&self) -> usize {
        (0..self.n)
            .filter(|&i| self.is_required(i, self.next))
            .count()
    }

    /// Whether the ship is required for the next unreleased step.
    pub fn requires(&self, ship: ShipId) -> bool {
        ship >= 1 && (ship as usize) <= self.n && self.is_required(ship as usize - 1, self.next)
    }

    /// Whether ship `ship`'s state of `step` is held.
    pub fn holds(&self, ship: ShipId, step: u64) -> bool {
        let i = (ship as usize).wrapping_sub(1);
        (self.pending.get(&step))
            .is_some_and(|(_, slots)| slots.get(i).is_some_and(Option::is_some))
    }

    /// The next step to be released.
    pub fn next_step(&self) -> u64 {
        self.next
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

    /// When no ship is required for the next step but some ship is for a later one (every
    /// ship was lost, then some came back), move on to the first such step. Returns the
    /// states held for the steps passed over, which the caller keeps apart.
    pub fn skip_unrequired(&mut self) -> Vec<ShipState> {
        if self.required_count() > 0 {
            return Vec::new();
        }
        let Some(from) = (self.required.iter())
            .filter(|(_, until)| until.is_none())
            .map(|(from, _)| *from)
            .min()
            .filter(|&f| f > self.next)
        else {
            return Vec::new();
        };
        let later = self.pending.split_off(&from);
        let passed = std::mem::replace(&mut self.pending, later);
        self.next = from;
        passed
            .into_values()
            .flat_map(|(_, slots)| slots.into_iter().flatten())
            .collect()
    }

    /// The next step's states, ship 1 first, once every required ship's state is held
    /// (a step that no ship is required for and none sent is never released).
    pub fn pop_complete(&mut self) -> Option<Vec<ShipState>> {
        let k = self.next;
        let (count, slots) = self.pending.get(&k)?;
        let all = (0..self.n).all(|i| slots[i].is_some() || !self.is_required(i, k));
        if !all || *count == 0 {
            return None;
        }
        let (_, slots) = self.pending.remove(&k)?;
        self.next += 1;
        Some(slots.into_iter().flatten().collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::map::Vec2;

    fn st(ship: ShipId, step: u64) -> ShipState {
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

    #[test]
    fn a_released_ship_stops_holding_steps_back_and_rejoins_later() {
        let mut a = Assembler::new(2);
        a.push(st(1, 0));
        a.push(st(2, 0));
        assert_eq!(a.pop_complete().unwrap().len(), 2);
        // Ship 2 dies before its step 1.
        a.push(st(1, 1));
        assert!(a.pop_complete().is_none());
        a.release_ship(2);
        assert!(!a.requires(2));
        assert_eq!(
            a.pop_complete()
                .unwrap()
                .iter()
                .map(|s| s.ship)
                .collect::<Vec<_>>(),
            vec![1]
        );
        a.push(st(1, 2));
        assert_eq!(a.pop_complete().unwrap().len(), 1);
        // Ship 2 is back from step 4: step 3 goes without it, step 4 waits for it.
        a.require_ship(2, 4);
        a.push(st(1, 3));
        a.push(st(1, 4));
        assert_eq!(a.pop_complete().unwrap().len(), 1);
        assert!(a.pop_complete().is_none());
        a.push(st(2, 4));
        assert_eq!(a.pop_complete().unwrap().len(), 2);
        // Nobody required and nothing sent: nothing is released.
        a.release_ship(1);
        a.release_ship(2);
        assert!(a.pop_complete().is_none());
        assert!(
            a.skip_unrequired().is_empty(),
            "nobody is required later either"
        );
        // Ship 2 comes back at step 9: steps 5..=8 are passed over, with what was held.
        a.push(st(1, 6));
        a.require_ship(2, 9);
        let passed = a.skip_unrequired();
        assert_eq!((passed.len(), passed[0].step), (1, 6));
        assert_eq!(a.next_step(), 9);
        a.push(st(2, 9));
        assert_eq!(a.pop_complete().unwrap()[0].ship, 2);
    }
}
