//! The planner's own ring of the newest disturbance samples, by step: the fallback holds the
//! newest, re-anchoring reads the newest [`SAMPLE_RING_LEN`].

use std::collections::VecDeque;

/// Samples the supervisor keeps for re-anchoring: the highest model order it accepts (the
/// wire's `MAX_RECURSION_ORDER`; the planner process checks that they agree).
pub const SAMPLE_RING_LEN: usize = 64;

/// Body-velocity axes of a sample.
pub(crate) const AXES: usize = 6;

/// The newest disturbance samples, by step (at most [`SAMPLE_RING_LEN`]).
#[derive(Debug, Clone, Default)]
pub(crate) struct SampleRing {
    samples: VecDeque<(u64, [f64; 6])>,
}

impl SampleRing {
    /// Takes a sample newer than the newest; returns whether it was taken.
    pub fn push(&mut self, step: u64, nu: [f64; 6]) -> bool {
        if self.samples.back().is_some_and(|(last, _)| step <= *last) {
            return false;
        }
        if self.samples.len() == SAMPLE_RING_LEN {
            self.samples.pop_front();
        }
        self.samples.push_back((step, nu));
        true
    }

    /// The newest sample and its step.
    pub fn newest(&self) -> Option<&(u64, [f64; 6])> {
        self.samples.back()
    }

    /// The index of the first of the `p` samples of consecutive steps ending at `end`, if the
    /// ring holds them all.
    pub fn window_start(&self, end: u64, p: usize) -> Option<usize> {
        let (newest, _) = self.newest()?;
        let back = usize::try_from(newest.checked_sub(end)?).ok()?;
        let last = self.samples.len().checked_sub(back + 1)?;
        let first = (last + 1).checked_sub(p).filter(|_| p > 0)?;
        // A gap (a sample that never arrived) breaks the run of steps.
        (first..=last)
            .all(|i| self.samples[i].0 == end - (last - i) as u64)
            .then_some(first)
    }

    /// Writes the `p` samples of consecutive steps ending at `end` into `out` (oldest first,
    /// `p * 6` values); `false` if the ring does not hold them all.
    pub fn window(&self, end: u64, p: usize, out: &mut [f64]) -> bool {
        let Some(first) = self.window_start(end, p).filter(|_| out.len() == p * AXES) else {
            return false;
        };
        for (row, (_, nu)) in out.chunks_exact_mut(AXES).zip(self.samples.range(first..)) {
            row.copy_from_slice(nu);
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nu(step: u64) -> [f64; 6] {
        [step as f64; 6]
    }

    #[test]
    fn only_newer_samples_are_taken_and_the_oldest_make_room() {
        let mut r = SampleRing::default();
        assert_eq!(r.newest(), None);
        assert!(r.push(3, nu(3)));
        assert!(!r.push(3, nu(9)), "a resent sample is the same sample");
        assert!(!r.push(2, nu(2)), "an older one is ignored");
        assert_eq!(r.newest(), Some(&(3, nu(3))));
        for s in 4..4 + SAMPLE_RING_LEN as u64 {
            r.push(s, nu(s));
        }
        assert_eq!(r.samples.len(), SAMPLE_RING_LEN);
        assert_eq!(r.samples.front().map(|s| s.0), Some(4), "step 3 made room");
    }

    #[test]
    fn a_window_is_consecutive_steps_the_ring_holds_oldest_first() {
        let mut r = SampleRing::default();
        for s in [0, 1, 2, 4, 5, 6] {
            r.push(s, nu(s));
        }
        let mut out = [0.0; 12];
        assert!(r.window(6, 2, &mut out));
        assert_eq!((out[0], out[6]), (5.0, 6.0));
        assert!(r.window(5, 2, &mut out), "ending before the newest");
        assert_eq!((out[0], out[6]), (4.0, 5.0));
        assert!(!r.window(4, 2, &mut out), "3 never arrived");
        assert!(!r.window(7, 2, &mut out), "7 is not there yet");
        assert!(!r.window(2, 4, &mut [0.0; 24]), "before the first sample");
        assert!(!r.window(6, 2, &mut [0.0; 6]), "the wrong output length");
        assert_eq!(r.window_start(6, 0), None, "an empty window");
        assert_eq!(
            r.window_start(2, 3),
            None,
            "a gap after the window: not found, never a wrong window"
        );
        assert_eq!(r.window_start(6, 3), Some(3));
    }
}
