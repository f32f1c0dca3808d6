//! The intention signal as a robot feels it: every trial streamed frame by frame through the
//! classifier (one verdict per frame from the 50th on, through a [`VerdictFilter`]), scored
//! against the trial's labelled release.
//!
//! Per trial, with `t` the last observed frame of a window and `t*` the labelled release (the
//! first frame labelled 1, non-collaborative):
//!
//! | figure | meaning | ideal |
//! |---|---|---|
//! | detection delay | first `t` whose (filtered) verdict is 1, minus `t*`, in frames | about −5: a window's label is the mode of the next 10 frames' labels ([`crate::data::windows`](mod@crate::data::windows)), so it turns 1 five frames before `t*` |
//! | missed | trials with a release whose verdict never turns 1 | 0 |
//! | flips | changes of the verdict over the trial | 1 with a release in the streamed frames, 0 without |
//! | early alarms | trials whose verdict is 1 at some `t < t* − 15` (half a second early), or at all without a release | 0 |
//!
//! A trial labelled non-collaborative from before its first window's last frame has no release
//! the stream could see: it counts for flips (ideal 0) only.

use intentmotion_core::verdict::VerdictFilter;
use intentmotion_core::{ClassifierWeights, Element, EndEffector, FRAMES_IN, Intention, Scratch, Window};

use crate::data::Trial;

/// A verdict more than this many frames before the release is an early alarm (0.5 s at 30 Hz).
pub const EARLY_ALARM_FRAMES: usize = 15;

/// One trial's streamed verdicts, scored.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TrialTiming {
    /// The trial.
    pub trial: String,
    /// The labelled release `t*`: the first frame labelled non-collaborative, if any.
    pub release: Option<usize>,
    /// The first frame whose verdict is non-collaborative.
    pub first_detection: Option<usize>,
    /// Verdict changes over the trial.
    pub flips: usize,
}

impl TrialTiming {
    /// The release, if the stream sees it happen: after the first window's last frame (a trial
    /// labelled non-collaborative from its start has nothing to detect).
    pub fn streamed_release(&self) -> Option<usize> {
        self.release.filter(|&t| t >= FRAMES_IN)
    }

    /// `first_detection − release`, frames (negative: before the release), for a streamed release.
    pub fn delay(&self) -> Option<i64> {
        Some(self.first_detection? as i64 - self.streamed_release()? as i64)
    }

    /// Whether the verdict turned non-collaborative more than [`EARLY_ALARM_FRAMES`] before the
    /// release (or at all, in a trial without one).
    pub fn early_alarm(&self) -> bool {
        match (self.first_detection, self.release) {
            (Some(t), Some(release)) => t + EARLY_ALARM_FRAMES < release,
            (Some(_), None) => true,
            (None, _) => false,
        }
    }
}

/// The figures of [`TrialTiming`] over a set of trials.
#[derive(Clone, Debug, PartialEq)]
pub struct TimingReport {
    /// The filter's hold (1: the raw verdicts).
    pub hold: u8,
    /// Trials streamed.
    pub trials: usize,
    /// Trials with a streamed release ([`TrialTiming::streamed_release`]).
    pub with_release: usize,
    /// Of those, trials whose verdict never turned non-collaborative.
    pub missed: usize,
    /// Median detection delay, frames (over detected releases).
    pub delay_median: Option<f64>,
    /// 90th percentile of the detection delay, frames.
    pub delay_p90: Option<f64>,
    /// Mean verdict changes per trial.
    pub flips_mean: f64,
    /// Most verdict changes in one trial.
    pub flips_max: usize,
    /// Trials with more verdict changes than the ideal (1 with a release, 0 without).
    pub flickering: usize,
    /// Trials with an early alarm ([`TrialTiming::early_alarm`]).
    pub early_alarms: usize,
}

/// The classifier's raw verdict on every window of `trial`, the window ending at frame
/// `FRAMES_IN − 1 + k` at index `k`.
///
/// # Errors
/// A window that is not a valid model input, or that the classifier cannot classify (the
/// window's last frame and the error).
pub fn raw_verdicts<E: Element>(
    trial: &Trial,
    classifier: &ClassifierWeights<E>,
    scratch: &mut Scratch,
) -> Result<Vec<Intention>, (usize, String)> {
    (FRAMES_IN - 1..trial.len())
        .map(|end| {
            let frames = &trial.frames[end + 1 - FRAMES_IN..=end];
            let window = Window::from_flat(frames.as_flattened()).map_err(|e| (end, e.to_string()))?;
            let path = trial.end_effector.get(end + 1 - FRAMES_IN..=end).and_then(|p| p.try_into().ok());
            let ee = EndEffector { last: trial.end_effector.get(end).copied(), path };
            Ok(classifier.classify(&window, ee, scratch).map_err(|e| (end, e.to_string()))?.intention)
        })
        .collect()
}

/// The verdicts of a classifier that runs on every `every`-th window only: window `k` gets
/// window `k − k % every`'s (every one its own for `every` ≤ 1).
pub fn held(raw: &[Intention], every: usize) -> Vec<Intention> {
    let every = every.max(1);
    (0..raw.len()).map(|k| raw[k - k % every]).collect()
}

/// Scores `trial`'s raw verdicts (see [`raw_verdicts`]) through the filter of `hold`.
pub fn score(trial: &Trial, raw: &[Intention], hold: u8) -> TrialTiming {
    let mut filter = VerdictFilter::new(hold);
    let release = trial.intention.iter().position(|&l| l == 1);
    let (mut first_detection, mut flips, mut last) = (None, 0, None);
    for (k, &r) in raw.iter().enumerate() {
        let verdict = filter.update(r);
        if verdict == Intention::NonCollaborative && first_detection.is_none() {
            first_detection = Some(FRAMES_IN - 1 + k);
        }
        if last.is_some_and(|l| l != verdict) {
            flips += 1;
        }
        last = Some(verdict);
    }
    TrialTiming { trial: trial.name.clone(), release, first_detection, flips }
}

/// The timing figures of `timings` (streamed with the filter of `hold`).
pub fn summarise(timings: &[TrialTiming], hold: u8) -> TimingReport {
    let mut delays: Vec<i64> = timings.iter().filter_map(TrialTiming::delay).collect();
    delays.sort_unstable();
    let percentile = |p: f64| -> Option<f64> {
        if delays.is_empty() {
            return None;
        }
        // Linear interpolation between the closest ranks.
        let rank = p * (delays.len() - 1) as f64;
        let (lo, hi) = (rank.floor() as usize, rank.ceil() as usize);
        Some(delays[lo] as f64 + (delays[hi] - delays[lo]) as f64 * (rank - lo as f64))
    };
    let with_release = timings.iter().filter(|t| t.streamed_release().is_some()).count();
    TimingReport {
        hold,
        trials: timings.len(),
        with_release,
        missed: timings.iter().filter(|t| t.streamed_release().is_some() && t.first_detection.is_none()).count(),
        delay_median: percentile(0.5),
        delay_p90: percentile(0.9),
        flips_mean: timings.iter().map(|t| t.flips as f64).sum::<f64>() / timings.len().max(1) as f64,
        flips_max: timings.iter().map(|t| t.flips).max().unwrap_or(0),
        flickering: timings.iter().filter(|t| t.flips > usize::from(t.streamed_release().is_some())).count(),
        early_alarms: timings.iter().filter(|t| t.early_alarm()).count(),
    }
}

/// Streams every trial of `trials` through `classifier` (on `threads` threads) and summarises
/// the verdicts once per hold of `holds`. With `every` above 1 the classifier runs once per
/// `every` frames, as `Session::with_classifier_every` runs it: the window starting at frame `s`
/// of its trial gets the verdict of the window starting at `s − s % every`.
///
/// # Errors
/// A window that is not a valid model input: the trial, its last frame, the error.
pub fn intention_timing<E: Element>(
    trials: &[Trial],
    classifier: &ClassifierWeights<E>,
    holds: &[u8],
    threads: usize,
    every: usize,
) -> Result<Vec<TimingReport>, String> {
    let chunk = trials.len().div_ceil(threads.max(1)).max(1);
    let raw: Vec<Vec<Intention>> = std::thread::scope(|scope| {
        let handles: Vec<_> = trials
            .chunks(chunk)
            .map(|part| {
                scope.spawn(move || {
                    let mut scratch = Box::new(Scratch::new());
                    part.iter()
                        .map(|t| {
                            raw_verdicts(t, classifier, &mut scratch)
                                .map_err(|(end, e)| format!("{}: window ending at frame {end}: {e}", t.name))
                        })
                        .collect::<Result<Vec<_>, _>>()
                })
            })
            .collect();
        let mut all = Vec::new();
        for h in handles {
            all.extend(h.join().unwrap_or_else(|payload| std::panic::resume_unwind(payload))?);
        }
        Ok::<_, String>(all)
    })?;
    let raw: Vec<Vec<Intention>> = raw.iter().map(|r| held(r, every)).collect();
    Ok(holds
        .iter()
        .map(|&hold| {
            let timings: Vec<TrialTiming> = trials.iter().zip(&raw).map(|(t, r)| score(t, r, hold)).collect();
            summarise(&timings, hold)
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn timing(release: Option<usize>, first_detection: Option<usize>, flips: usize) -> TrialTiming {
        TrialTiming { trial: "t".into(), release, first_detection, flips }
    }

    #[test]
    fn delays_percentiles_misses_flicker_and_alarms_are_counted() {
        let timings = [
            timing(Some(100), Some(95), 1),  // −5: the ideal
            timing(Some(100), Some(103), 3), // +3, flickers
            timing(Some(100), Some(80), 1),  // −20: early alarm
            timing(Some(100), None, 0),      // missed
            timing(None, None, 0),           // no release, quiet
            timing(None, Some(70), 2),       // no release, false alarm
            timing(Some(0), Some(49), 0),    // non-collaborative from the start: nothing to detect
        ];
        let r = summarise(&timings, 2);
        assert_eq!((r.hold, r.trials, r.with_release, r.missed), (2, 7, 4, 1));
        assert_eq!(r.delay_median, Some(-5.0)); // of −20, −5, 3
        assert_eq!(r.delay_p90, Some(-5.0 + 8.0 * 0.8));
        assert_eq!((r.flips_max, r.flickering, r.early_alarms), (3, 2, 2));
        assert!((r.flips_mean - 7.0 / 7.0).abs() < 1e-12);
    }

    #[test]
    fn a_flicker_before_the_release_is_a_flip_pair_the_filter_removes() {
        use Intention::{Collaborative as C, NonCollaborative as N};
        let trial = Trial {
            name: "t".into(),
            fold: 0,
            frames: vec![[0.0; intentmotion_core::FEATURES]; 60],
            end_effector: vec![[0.0; 3]; 60],
            intention: [vec![0; 55], vec![1; 5]].concat(),
        };
        // windows end at frames 49..60: a one-verdict flicker at 50, the release seen from 53
        let raw = [C, N, C, C, N, N, N, N, N, N, N];
        assert_eq!(score(&trial, &raw, 1), timing(Some(55), Some(50), 3));
        assert_eq!(score(&trial, &raw, 2), timing(Some(55), Some(54), 1));
        assert_eq!(score(&trial, &raw, 2).delay(), Some(-1));
    }

    #[test]
    fn a_verdict_is_held_between_the_classified_windows() {
        use Intention::{Collaborative as C, NonCollaborative as N};
        let raw = [C, N, N, C, N, N, N];
        assert_eq!(held(&raw, 1), raw);
        assert_eq!(held(&raw, 0), raw);
        assert_eq!(held(&raw, 3), [C, C, C, C, C, C, N]);
        assert_eq!(held(&raw, 2), [C, C, N, N, N, N, N]);
    }

    #[test]
    fn an_empty_set_has_no_delays() {
        let r = summarise(&[], 1);
        assert_eq!((r.delay_median, r.delay_p90, r.flips_mean), (None, None, 0.0));
    }
}
