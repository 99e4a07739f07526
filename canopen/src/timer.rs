//! Timers are data: each composite names its reasons in a `Timer` enum that indexes a
//! [`TimerTable`] of optional deadlines (quinn's `TimerTable`). Nothing here reads a clock.

use tether_hal::Instant;

/// `N` optional deadlines, indexed by a caller's timer enum.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TimerTable<const N: usize> {
    deadlines: [Option<Instant>; N],
}

impl<const N: usize> Default for TimerTable<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> TimerTable<N> {
    /// All timers stopped.
    pub const fn new() -> Self {
        TimerTable {
            deadlines: [None; N],
        }
    }

    /// Arm timer `i` for `at` (an out-of-range index is ignored).
    pub fn set(&mut self, i: usize, at: Instant) {
        if let Some(d) = self.deadlines.get_mut(i) {
            *d = Some(at);
        }
    }

    /// Stop timer `i`.
    pub fn stop(&mut self, i: usize) {
        if let Some(d) = self.deadlines.get_mut(i) {
            *d = None;
        }
    }

    /// Deadline of timer `i`.
    pub fn get(&self, i: usize) -> Option<Instant> {
        self.deadlines.get(i).copied().flatten()
    }

    /// True if timer `i` is armed and due at `now`; stops it when so.
    pub fn take_expired(&mut self, i: usize, now: Instant) -> bool {
        match self.deadlines.get_mut(i) {
            Some(d) if d.is_some_and(|t| t <= now) => {
                *d = None;
                true
            }
            _ => false,
        }
    }

    /// The earliest armed deadline.
    pub fn next(&self) -> Option<Instant> {
        self.deadlines.iter().flatten().min().copied()
    }
}

/// The earlier of two optional deadlines.
pub fn earliest(a: Option<Instant>, b: Option<Instant>) -> Option<Instant> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, None) => a,
        (None, b) => b,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn earliest_deadline_and_expiry() {
        let mut t: TimerTable<3> = TimerTable::new();
        assert_eq!(t.next(), None);
        t.set(0, Instant::from_micros(30));
        t.set(2, Instant::from_micros(10));
        t.set(9, Instant::from_micros(1)); // ignored
        assert_eq!(t.next(), Some(Instant::from_micros(10)));
        assert!(!t.take_expired(2, Instant::from_micros(9)));
        assert!(t.take_expired(2, Instant::from_micros(10)));
        assert!(!t.take_expired(2, Instant::from_micros(11)), "fires once");
        assert_eq!(t.next(), Some(Instant::from_micros(30)));
        assert_eq!(earliest(None, Some(Instant::ZERO)), Some(Instant::ZERO));
    }
}
