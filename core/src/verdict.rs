//! Hysteresis for the classifier's verdict: a robot should not see the intention flicker.
//!
//! Streamed frame by frame, the classifier labels every new window; near the release its verdict
//! can alternate for a few frames before it settles. A [`VerdictFilter`] adopts a new intention
//! only once the classifier has given it `hold` times in a row, so a flicker shorter than `hold`
//! verdicts never reaches the robot, and a real change reaches it `hold − 1` verdicts late.
//! `hold` ≤ 1 passes every verdict through unchanged.
//!
//! ```
//! use intentmotion_core::Intention::{Collaborative as C, NonCollaborative as N};
//! use intentmotion_core::verdict::VerdictFilter;
//!
//! let mut filter = VerdictFilter::new(3);
//! let seen: Vec<_> = [C, N, C, N, N, N, C, N].into_iter().map(|raw| filter.update(raw)).collect();
//! assert_eq!(seen, [C, C, C, C, C, N, N, N]);
//! ```

use crate::window::Intention;

/// Debounces a sequence of verdicts (see the [module docs](self)).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct VerdictFilter {
    /// Consecutive verdicts a new intention needs.
    hold: u8,
    /// The intention passed on, once there is one.
    current: Option<Intention>,
    /// Consecutive verdicts against `current` so far.
    streak: u8,
}

impl VerdictFilter {
    /// A filter that adopts a new intention after `hold` consecutive verdicts for it (0 counts as
    /// 1: no filtering). The first verdict is adopted as it is.
    pub const fn new(hold: u8) -> Self {
        Self { hold: if hold == 0 { 1 } else { hold }, current: None, streak: 0 }
    }

    /// The `hold` of this filter (1: no filtering).
    pub const fn hold(&self) -> u8 {
        self.hold
    }

    /// Takes the classifier's verdict `raw`, returns the intention to act on.
    pub fn update(&mut self, raw: Intention) -> Intention {
        match self.current {
            Some(current) if current == raw => self.streak = 0,
            Some(current) => {
                self.streak = self.streak.saturating_add(1);
                if self.streak < self.hold {
                    return current;
                }
                self.streak = 0;
                self.current = Some(raw);
            }
            None => self.current = Some(raw),
        }
        raw
    }

    /// The intention passed on last, if any.
    pub const fn current(&self) -> Option<Intention> {
        self.current
    }

    /// Forgets the verdicts (a new stream starts).
    pub fn reset(&mut self) {
        *self = Self::new(self.hold);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Intention::{Collaborative as C, NonCollaborative as N};

    fn filtered(hold: u8, raw: &[Intention]) -> Vec<Intention> {
        let mut f = VerdictFilter::new(hold);
        raw.iter().map(|&r| f.update(r)).collect()
    }

    #[test]
    fn hold_one_or_zero_passes_every_verdict() {
        let raw = [C, N, C, C, N, N, C];
        assert_eq!(filtered(1, &raw), raw);
        assert_eq!(filtered(0, &raw), raw);
        assert_eq!(VerdictFilter::new(0).hold(), 1);
    }

    #[test]
    fn a_change_needs_hold_verdicts_in_a_row_and_a_flicker_is_dropped() {
        assert_eq!(filtered(2, &[N, C, N, C, C, N]), [N, N, N, N, C, C]);
        assert_eq!(filtered(3, &[C, N, N, C, N, N, N, N]), [C, C, C, C, C, C, N, N]);
        // a streak broken by the current intention starts again
        assert_eq!(filtered(2, &[C, N, C, N, C]), [C; 5]);
    }

    #[test]
    fn reset_forgets_the_current_intention_but_keeps_hold() {
        let mut f = VerdictFilter::new(4);
        f.update(N);
        f.update(C);
        f.reset();
        assert_eq!(f.current(), None);
        assert_eq!(f.update(C), C);
        assert_eq!(f.hold(), 4);
    }
}
