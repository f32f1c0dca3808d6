//! Evaluation: 25-frame rollouts of `core`'s forward pass (f32 or int8 weights, see [`Models`];
//! `PredictorWeights::rollout`, which for a one-shot predictor is one 25-frame forward pass)
//! over every 50 + 25 window of a set of trials, per fold, with the true intention and with the
//! classifier's, and the zero- and constant-velocity baselines through the same metric code
//! ([`crate::metrics`]).
//!
//! A window's true intention is the mode of its first 10 target frames' labels, a tie giving 0
//! ([`crate::data::windows`](mod@crate::data::windows)); the classifier's is the mode of its 3 rollout-step labels
//! (`ClassifierWeights::rollout_with`). Windows are split over threads in contiguous chunks and
//! the per-thread sums are merged in chunk order, so the result does not depend on timing.

use std::fmt;

use intentmotion_core::{
    ClassifierWeights, Element, EndEffector, EndEffectorError, Frame, Intention, JOINTS, PredictorWeights,
    RolloutScratch, Scratch, Window, WindowError,
};

use crate::data::{Trial, WindowSpec, Windows, windows};
use crate::metrics::{Confusion, IntentionMetrics, MotionAccumulator, MotionMetrics, constant_velocity, zero_velocity};

/// What to evaluate, with weights stored as `E` (`f32`, or `i8` for the quantized models).
pub struct Models<'a, E: Element = f32> {
    /// The predictor (rolled out with the true intention, and with the classifier's).
    pub predictor: Option<&'a PredictorWeights<E>>,
    /// The classifier (its intention metrics; without a predictor it is rolled out on its own
    /// motion output).
    pub classifier: Option<&'a ClassifierWeights<E>>,
}

impl<E: Element> Clone for Models<'_, E> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<E: Element> Copy for Models<'_, E> {}

/// Evaluation settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EvalConfig {
    /// The hand joint of the right-hand metrics.
    pub hand: usize,
    /// Frames between windows.
    pub stride: usize,
    /// Threads.
    pub threads: usize,
    /// Windows per fold whose hand trajectories are kept for plots.
    pub keep_trajectories: usize,
    /// The observed-window intention as a stream sees it with
    /// `Session::with_classifier_every(k)`: the window ending at frame `t` gets the label of the
    /// window ending at the last multiple of `k` frames into its trial (1: every window its own).
    pub classifier_every: usize,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self { hand: intentmotion_core::RIGHT_WRIST, stride: 1, threads: 2, keep_trajectories: 4, classifier_every: 1 }
    }
}

/// One window's hand path, for plots: observed, true and predicted (true intention), metres.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// The trial's name.
    pub trial: String,
    /// First input frame in the trial.
    pub start: usize,
    /// The hand over the 50 input frames.
    pub observed: Vec<[f32; 3]>,
    /// The hand over the 25 target frames.
    pub truth: Vec<[f32; 3]>,
    /// The predicted hand (true-intention rollout; the constant-velocity baseline without a
    /// predictor).
    pub predicted: Vec<[f32; 3]>,
}

/// The results of one fold.
#[derive(Clone, Debug, PartialEq)]
pub struct FoldReport {
    /// The fold.
    pub fold: usize,
    /// Windows evaluated.
    pub windows: usize,
    /// The predictor rolled out with the true intention.
    pub true_intention: Option<MotionMetrics>,
    /// The predictor rolled out with the classifier's labels.
    pub classifier_intention: Option<MotionMetrics>,
    /// The classifier's label of the observed window (the first rollout step) against the true one.
    pub intention: Option<IntentionMetrics>,
    /// The mode of the classifier's 3 rollout-step labels (steps 2 and 3 see predicted frames)
    /// against the true one.
    pub rollout_intention: Option<IntentionMetrics>,
    /// The zero-velocity baseline.
    pub zero_velocity: MotionMetrics,
    /// The constant-velocity baseline.
    pub constant_velocity: MotionMetrics,
    /// A few windows' hand paths.
    pub trajectories: Vec<Trajectory>,
}

/// Why a set of trials could not be evaluated.
#[derive(Debug)]
pub enum EvalError {
    /// No trial is long enough for a 75-frame window.
    NoWindows,
    /// The hand joint is not one of the 9.
    BadHand(usize),
    /// `classifier_every` above 1 with windows more than one frame apart.
    CadenceNeedsStride1 {
        /// The classifier's cadence.
        every: usize,
        /// Frames between windows.
        stride: usize,
    },
    /// A window is not a valid model input (a coordinate beyond ±20 m).
    BadWindow {
        /// The trial.
        trial: String,
        /// The window's first frame.
        start: usize,
        /// What is wrong.
        error: WindowError,
    },
    /// A model could not run on a window (its end effector is not a plausible point).
    EndEffector {
        /// The trial.
        trial: String,
        /// The window's first frame.
        start: usize,
        /// What is wrong.
        error: EndEffectorError,
    },
}

impl fmt::Display for EvalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NoWindows => write!(f, "no evaluation windows: every trial is shorter than 75 frames"),
            Self::BadHand(j) => write!(f, "hand joint {j} is not one of the {JOINTS} joints"),
            Self::CadenceNeedsStride1 { every, stride } => {
                write!(f, "a classifier every {every} frames needs windows 1 frame apart (--stride 1), not {stride}")
            }
            Self::BadWindow { trial, start, error } => write!(f, "{trial}: window at frame {start}: {error}"),
            Self::EndEffector { trial, start, error } => write!(f, "{trial}: window at frame {start}: {error}"),
        }
    }
}

impl std::error::Error for EvalError {}

/// Per-thread sums.
#[derive(Default)]
struct Sums {
    true_intention: MotionAccumulator,
    classifier_intention: MotionAccumulator,
    observed_confusion: Confusion,
    rollout_confusion: Confusion,
    zero_velocity: MotionAccumulator,
    constant_velocity: MotionAccumulator,
}

impl Sums {
    fn merge(&mut self, other: &Self) {
        self.true_intention.merge(&other.true_intention);
        self.classifier_intention.merge(&other.classifier_intention);
        self.observed_confusion.merge(&other.observed_confusion);
        self.rollout_confusion.merge(&other.rollout_confusion);
        self.zero_velocity.merge(&other.zero_velocity);
        self.constant_velocity.merge(&other.constant_velocity);
    }
}

/// Evaluates every fold present in `trials`, in ascending fold order.
///
/// # Errors
/// No windows at all, an invalid window, or a hand joint ≥ 9.
pub fn evaluate<E: Element>(
    trials: &[Trial],
    models: Models<'_, E>,
    cfg: &EvalConfig,
) -> Result<Vec<FoldReport>, EvalError> {
    if cfg.hand >= JOINTS {
        return Err(EvalError::BadHand(cfg.hand));
    }
    if cfg.classifier_every > 1 && cfg.stride != 1 {
        return Err(EvalError::CadenceNeedsStride1 { every: cfg.classifier_every, stride: cfg.stride });
    }
    let mut folds: Vec<usize> = trials.iter().map(|t| t.fold).collect();
    folds.sort_unstable();
    folds.dedup();
    let mut reports = Vec::new();
    for fold in folds {
        let fold_trials: Vec<Trial> = trials.iter().filter(|t| t.fold == fold).cloned().collect();
        let w = windows(&fold_trials, WindowSpec { stride: cfg.stride, ..WindowSpec::EVAL });
        if !w.is_empty() {
            reports.push(evaluate_windows(fold, &fold_trials, &w, models, cfg)?);
        }
    }
    if reports.is_empty() { Err(EvalError::NoWindows) } else { Ok(reports) }
}

/// Evaluates the 50 + 25 windows `w` cut from `trials` as fold `fold`.
fn evaluate_windows<E: Element>(
    fold: usize,
    trials: &[Trial],
    w: &Windows,
    models: Models<'_, E>,
    cfg: &EvalConfig,
) -> Result<FoldReport, EvalError> {
    let n = w.len();
    let chunk = n.div_ceil(cfg.threads.max(1)).max(1);
    let ranges: Vec<std::ops::Range<usize>> = (0..n).step_by(chunk).map(|s| s..(s + chunk).min(n)).collect();
    let results: Vec<Result<Sums, EvalError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = ranges
            .iter()
            .map(|range| {
                let range = range.clone();
                scope.spawn(move || evaluate_range(trials, w, range, models, cfg))
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|payload| std::panic::resume_unwind(payload))).collect()
    });
    let mut sums = Sums::default();
    for r in results {
        sums.merge(&r?);
    }
    let keep = cfg.keep_trajectories.min(n);
    let trajectories = (0..keep)
        .map(|k| {
            let i = (2 * k + 1) * n / (2 * keep);
            trajectory(trials, w, i, models.predictor, cfg.hand)
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(FoldReport {
        fold,
        windows: n,
        true_intention: models.predictor.map(|_| sums.true_intention.finish()),
        classifier_intention: models.predictor.and(models.classifier).map(|_| sums.classifier_intention.finish()),
        intention: models.classifier.map(|_| sums.observed_confusion.finish()),
        rollout_intention: models.classifier.map(|_| sums.rollout_confusion.finish()),
        zero_velocity: sums.zero_velocity.finish(),
        constant_velocity: sums.constant_velocity.finish(),
        trajectories,
    })
}

/// Window `i`'s trial name and first frame, as its errors name it.
fn place(trials: &[Trial], w: &Windows, i: usize) -> (String, usize) {
    (trials.get(w.trial_indices()[i]).map(|t| t.name.clone()).unwrap_or_default(), w.starts()[i])
}

/// The model input of window `i`, or an error naming it.
fn window(trials: &[Trial], w: &Windows, i: usize) -> Result<Window, EvalError> {
    Window::from_flat(w.input(i).as_flattened()).map_err(|error| {
        let (trial, start) = place(trials, w, i);
        EvalError::BadWindow { trial, start, error }
    })
}

/// The end effector at window `i`'s last input frame (the point a model of the end effector's
/// frame sees it from) and in each of its input frames (the path a classifier of the gripper's
/// path reads).
fn end_effector(w: &Windows, i: usize) -> EndEffector<'_> {
    let path = w.input_end_effector_path(i).try_into().ok();
    EndEffector { last: w.input_end_effectors().get(i).copied(), path }
}

/// `result`, or an error naming window `i`.
fn named<T>(trials: &[Trial], w: &Windows, i: usize, result: Result<T, EndEffectorError>) -> Result<T, EvalError> {
    result.map_err(|error| {
        let (trial, start) = place(trials, w, i);
        EvalError::EndEffector { trial, start, error }
    })
}

/// The intention of a window label (0 collaborative, 1 not).
pub(crate) fn intention_of(label: u8) -> Intention {
    if label == 1 { Intention::NonCollaborative } else { Intention::Collaborative }
}

fn evaluate_range<E: Element>(
    trials: &[Trial],
    w: &Windows,
    range: std::ops::Range<usize>,
    models: Models<'_, E>,
    cfg: &EvalConfig,
) -> Result<Sums, EvalError> {
    let hand = cfg.hand;
    let every = cfg.classifier_every.max(1);
    let mut sums = Sums::default();
    let mut scratch = Box::new(RolloutScratch::new());
    let mut forward = Box::new(Scratch::new());
    for i in range {
        let (input, truth) = (w.input(i), w.target(i));
        let label = w.intentions()[i];
        sums.zero_velocity.add(&zero_velocity(input, truth.len()), truth, hand);
        sums.constant_velocity.add(&constant_velocity(input, truth.len()), truth, hand);
        if models.predictor.is_none() && models.classifier.is_none() {
            continue;
        }
        let (win, ee) = (window(trials, w, i)?, end_effector(w, i));
        if let Some(p) = models.predictor {
            let predicted = named(trials, w, i, p.rollout(&win, intention_of(label), ee, &mut scratch))?;
            sums.true_intention.add(&predicted, truth, hand);
        }
        if let Some(c) = models.classifier {
            let labelled = match models.predictor {
                Some(p) => {
                    let labelled = named(trials, w, i, c.rollout_with(p, &win, ee, &mut scratch))?;
                    sums.classifier_intention.add(&labelled.frames, truth, hand);
                    labelled
                }
                None => named(trials, w, i, c.self_rollout(&win, ee, &mut scratch))?,
            };
            let [mut observed, ..] = labelled.steps;
            // With a cadence, the label of the window `start % every` frames earlier, in the
            // same trial (windows of a trial are consecutive, one frame apart).
            let held = w.starts()[i] % every;
            if held > 0 {
                let earlier = c.classify(&window(trials, w, i - held)?, end_effector(w, i - held), &mut forward);
                observed = named(trials, w, i - held, earlier)?;
            }
            sums.observed_confusion.add(usize::from(label), observed.intention.label());
            sums.rollout_confusion.add(usize::from(label), labelled.intention.label());
        }
    }
    Ok(sums)
}

fn hand_path(frames: &[Frame], hand: usize) -> Vec<[f32; 3]> {
    frames.iter().map(|f| [f[3 * hand], f[3 * hand + 1], f[3 * hand + 2]]).collect()
}

fn trajectory<E: Element>(
    trials: &[Trial],
    w: &Windows,
    i: usize,
    predictor: Option<&PredictorWeights<E>>,
    hand: usize,
) -> Result<Trajectory, EvalError> {
    let (input, truth) = (w.input(i), w.target(i));
    let predicted = match predictor {
        Some(p) => {
            let (win, intention) = (window(trials, w, i)?, intention_of(w.intentions()[i]));
            let predicted = p.rollout(&win, intention, end_effector(w, i), &mut Box::new(RolloutScratch::new()));
            named(trials, w, i, predicted)?.to_vec()
        }
        None => constant_velocity(input, truth.len()),
    };
    Ok(Trajectory {
        trial: trials.get(w.trial_indices()[i]).map(|t| t.name.clone()).unwrap_or_default(),
        start: w.starts()[i],
        observed: hand_path(input, hand),
        truth: hand_path(truth, hand),
        predicted: hand_path(&predicted, hand),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::synthetic::{SyntheticConfig, generate};

    /// With a cadence longer than the trial, each window is scored with the label of the trial's
    /// first window; with 1, with its own (the default).
    #[test]
    fn a_classifier_cadence_holds_the_label_of_the_last_classified_window() {
        // One short trial: 12 windows (a debug-build forward is slow).
        let mut trials = generate(SyntheticConfig { trials: 1, ..SyntheticConfig::default() }).trials;
        for t in &mut trials {
            t.frames.truncate(86);
            t.end_effector.truncate(86);
            t.intention.truncate(86);
        }
        let mut classifier = crate::init::classifier(5, intentmotion_core::BLOCKS);
        // siMLPe's initial fc_out is near zero, which makes every window's logits the same.
        for (i, row) in classifier.backbone.fc_out.matrix.weight.iter_mut().enumerate() {
            row[i] = 1.0;
        }
        let w = windows(&trials, WindowSpec::EVAL);
        let mut scratch = Box::new(Scratch::new());
        let margin = |c: &ClassifierWeights<f32>, i: usize, s: &mut Scratch| {
            let logits = c.classify(&window(&trials, &w, i).unwrap(), EndEffector::UNKNOWN, s).unwrap().logits;
            logits[1] - logits[0]
        };
        // Centre the decision on the trial's windows, so that the label changes within it.
        let mut margins: Vec<f32> = (0..w.len()).map(|i| margin(&classifier, i, &mut scratch)).collect();
        margins.sort_by(f32::total_cmp);
        classifier.head.logits.bias[1] -= margins[margins.len() / 2];
        let (mut held, mut own) = ([[0usize; 2]; 2], [[0usize; 2]; 2]);
        let first = classifier
            .classify(&window(&trials, &w, 0).unwrap(), EndEffector::UNKNOWN, &mut scratch)
            .unwrap()
            .intention
            .label();
        for i in 0..w.len() {
            let label = usize::from(w.intentions()[i]);
            let class =
                classifier.classify(&window(&trials, &w, i).unwrap(), EndEffector::UNKNOWN, &mut scratch).unwrap();
            own[label][class.intention.label()] += 1;
            held[label][first] += 1;
        }
        assert_ne!(own, held, "the label must change within the trial");
        let models = Models::<f32> { predictor: None, classifier: Some(&*classifier) };
        let score = |every: usize| {
            let cfg = EvalConfig { classifier_every: every, keep_trajectories: 0, ..EvalConfig::default() };
            evaluate(&trials, models, &cfg).unwrap()[0].intention.as_ref().unwrap().confusion
        };
        assert_eq!(score(1), own);
        assert_eq!(score(1_000), held);
    }
}
