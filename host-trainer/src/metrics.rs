//! Evaluation metrics, as plain functions and mergeable accumulators (no model code here).
//!
//! Motion, for predicted and true frames `[T][27]` of one window (T = 25 for the rollout):
//! - per frame, the *mean joint error* `e_t` = mean over the 9 joints of the joint's L2 distance;
//! - body L2 = mean of `e_t` over frames and windows; the per-horizon curve = mean over windows
//!   of `e_t`; "% under x" = share of (window, frame) pairs with `e_t ≤ x`, in percent;
//! - right-hand L2 = mean over frames and windows of the hand joint's L2 distance;
//! - final-frame body L2 = mean over windows of `e_{T−1}`; `horizon_10` = the same over the
//!   first 10 frames.
//!
//! Intention: accuracy and macro-F1 over windows. F1 of a class is `2·TP / (2·TP + FP + FN)`;
//! macro-F1 averages it over the classes that occur in the truth or the predictions (the
//! scikit-learn rule): a class that is true somewhere but never predicted scores 0, a class
//! that occurs nowhere is left out.

use intentmotion_core::{Frame, INTENTIONS, JOINTS};
use serde::Serialize;

/// Thresholds of the "% of frames with mean joint error ≤ x" metric, metres.
pub const THRESHOLDS_M: [f64; 5] = [0.10, 0.20, 0.30, 0.35, 0.40];
/// Frames of the short-horizon summary.
pub const SHORT_HORIZON: usize = 10;

/// The larger of two errors, a NaN counting as infinitely large: `worst(0.0, NaN)` is `∞`,
/// where `f64::max(0.0, NaN)` is 0 and would let a model that returns NaN pass any tolerance.
pub fn worst(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() { f64::INFINITY } else { a.max(b) }
}

/// The largest `|a − b|` over `pairs` ([`worst`]: NaN on either side counts as infinite; 0 for
/// no pairs). Comparisons of a model's output with a reference fold their errors with it.
pub fn max_abs_difference(pairs: impl IntoIterator<Item = (f64, f64)>) -> f64 {
    pairs.into_iter().map(|(a, b)| (a - b).abs()).fold(0.0, worst)
}

/// L2 distance of joint `j` between two frames.
pub fn joint_error(a: &Frame, b: &Frame, j: usize) -> f64 {
    (0..3).map(|axis| f64::from(a[3 * j + axis] - b[3 * j + axis]).powi(2)).sum::<f64>().sqrt()
}

/// Mean over the 9 joints of [`joint_error`].
pub fn mean_joint_error(a: &Frame, b: &Frame) -> f64 {
    (0..JOINTS).map(|j| joint_error(a, b, j)).sum::<f64>() / JOINTS as f64
}

/// Sums over windows of the motion metrics, per horizon frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MotionAccumulator {
    windows: usize,
    /// Per frame: Σ over windows of `e_t`.
    body: Vec<f64>,
    /// Per frame: Σ over windows of the hand's error.
    hand: Vec<f64>,
    /// Per threshold: (window, frame) pairs with `e_t ≤ threshold`.
    under: [usize; THRESHOLDS_M.len()],
}

impl MotionAccumulator {
    /// Adds one window: `pred` and `truth` have the same number of frames.
    pub fn add(&mut self, pred: &[Frame], truth: &[Frame], hand: usize) {
        let frames = pred.len().min(truth.len());
        if self.body.len() < frames {
            self.body.resize(frames, 0.0);
            self.hand.resize(frames, 0.0);
        }
        for (t, (p, y)) in pred.iter().zip(truth).enumerate() {
            let e = mean_joint_error(p, y);
            self.body[t] += e;
            self.hand[t] += joint_error(p, y, hand);
            for (count, &x) in self.under.iter_mut().zip(&THRESHOLDS_M) {
                *count += usize::from(e <= x);
            }
        }
        self.windows += 1;
    }

    /// Adds another accumulator's windows.
    pub fn merge(&mut self, other: &Self) {
        if self.body.len() < other.body.len() {
            self.body.resize(other.body.len(), 0.0);
            self.hand.resize(other.hand.len(), 0.0);
        }
        for (a, b) in self.body.iter_mut().zip(&other.body) {
            *a += b;
        }
        for (a, b) in self.hand.iter_mut().zip(&other.hand) {
            *a += b;
        }
        for (a, b) in self.under.iter_mut().zip(&other.under) {
            *a += b;
        }
        self.windows += other.windows;
    }

    /// The metrics (all zero for no windows).
    pub fn finish(&self) -> MotionMetrics {
        let n = self.windows.max(1) as f64;
        let per_horizon: Vec<f64> = self.body.iter().map(|s| s / n).collect();
        let hand_per_horizon: Vec<f64> = self.hand.iter().map(|s| s / n).collect();
        let mean = |v: &[f64]| if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 };
        let frames = (self.windows * self.body.len()).max(1) as f64;
        let pct = self.under.map(|c| 100.0 * c as f64 / frames);
        let short = SHORT_HORIZON.min(per_horizon.len());
        MotionMetrics {
            windows: self.windows,
            body_l2: mean(&per_horizon),
            right_hand_l2: mean(&hand_per_horizon),
            final_frame_body_l2: per_horizon.last().copied().unwrap_or(0.0),
            pct_under_0_10: pct[0],
            pct_under_0_20: pct[1],
            pct_under_0_30: pct[2],
            pct_under_0_35: pct[3],
            pct_under_0_40: pct[4],
            horizon_10: ShortHorizon {
                body_l2: mean(&per_horizon[..short]),
                right_hand_l2: mean(&hand_per_horizon[..short]),
            },
            per_horizon,
            right_hand_per_horizon: hand_per_horizon,
        }
    }
}

/// Motion metrics of a set of windows (see the module docs); metres and percent.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct MotionMetrics {
    /// Windows evaluated.
    pub windows: usize,
    /// Mean joint error over frames and windows.
    pub body_l2: f64,
    /// Hand-joint error over frames and windows.
    pub right_hand_l2: f64,
    /// Mean joint error of the last frame.
    pub final_frame_body_l2: f64,
    /// % of frames with mean joint error ≤ 0.10 m.
    pub pct_under_0_10: f64,
    /// ≤ 0.20 m.
    pub pct_under_0_20: f64,
    /// ≤ 0.30 m.
    pub pct_under_0_30: f64,
    /// ≤ 0.35 m.
    pub pct_under_0_35: f64,
    /// ≤ 0.40 m.
    pub pct_under_0_40: f64,
    /// The same errors over the first 10 frames.
    pub horizon_10: ShortHorizon,
    /// Mean joint error per frame.
    pub per_horizon: Vec<f64>,
    /// Hand error per frame.
    pub right_hand_per_horizon: Vec<f64>,
}

/// Errors over the first [`SHORT_HORIZON`] frames.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ShortHorizon {
    /// Mean joint error.
    pub body_l2: f64,
    /// Hand error.
    pub right_hand_l2: f64,
}

impl MotionMetrics {
    /// The unweighted mean over folds of every field (`windows` is summed).
    pub fn mean(folds: &[&Self]) -> Self {
        let n = folds.len().max(1) as f64;
        let avg = |f: &dyn Fn(&Self) -> f64| folds.iter().map(|m| f(m)).sum::<f64>() / n;
        let avg_vec = |f: &dyn Fn(&Self) -> &Vec<f64>| {
            let len = folds.iter().map(|m| f(m).len()).max().unwrap_or(0);
            (0..len).map(|t| folds.iter().map(|m| f(m).get(t).copied().unwrap_or(0.0)).sum::<f64>() / n).collect()
        };
        Self {
            windows: folds.iter().map(|m| m.windows).sum(),
            body_l2: avg(&|m| m.body_l2),
            right_hand_l2: avg(&|m| m.right_hand_l2),
            final_frame_body_l2: avg(&|m| m.final_frame_body_l2),
            pct_under_0_10: avg(&|m| m.pct_under_0_10),
            pct_under_0_20: avg(&|m| m.pct_under_0_20),
            pct_under_0_30: avg(&|m| m.pct_under_0_30),
            pct_under_0_35: avg(&|m| m.pct_under_0_35),
            pct_under_0_40: avg(&|m| m.pct_under_0_40),
            horizon_10: ShortHorizon {
                body_l2: avg(&|m| m.horizon_10.body_l2),
                right_hand_l2: avg(&|m| m.horizon_10.right_hand_l2),
            },
            per_horizon: avg_vec(&|m| &m.per_horizon),
            right_hand_per_horizon: avg_vec(&|m| &m.right_hand_per_horizon),
        }
    }
}

/// Counts of (true label, predicted label) over windows: `counts[truth][predicted]`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Confusion {
    /// `[truth][predicted]`.
    pub counts: [[usize; INTENTIONS]; INTENTIONS],
}

impl Confusion {
    /// Adds one window (labels ≥ 2 are ignored).
    pub fn add(&mut self, truth: usize, predicted: usize) {
        if let Some(cell) = self.counts.get_mut(truth).and_then(|row| row.get_mut(predicted)) {
            *cell += 1;
        }
    }

    /// Adds another confusion matrix.
    pub fn merge(&mut self, other: &Self) {
        for (a, b) in self.counts.as_flattened_mut().iter_mut().zip(other.counts.as_flattened()) {
            *a += b;
        }
    }

    /// The metrics (see the module docs).
    pub fn finish(&self) -> IntentionMetrics {
        let total: usize = self.counts.as_flattened().iter().sum();
        let correct: usize = (0..INTENTIONS).map(|c| self.counts[c][c]).sum();
        let f1: [Option<f64>; INTENTIONS] = std::array::from_fn(|c| {
            let tp = self.counts[c][c];
            let fn_ = self.counts[c].iter().sum::<usize>() - tp;
            let fp = (0..INTENTIONS).map(|t| self.counts[t][c]).sum::<usize>() - tp;
            // A class absent from truth and predictions has no F1.
            (tp + fn_ + fp > 0).then(|| 2.0 * tp as f64 / (2 * tp + fp + fn_) as f64)
        });
        let present: Vec<f64> = f1.iter().flatten().copied().collect();
        IntentionMetrics {
            windows: total,
            accuracy: if total == 0 { 0.0 } else { correct as f64 / total as f64 },
            f1_macro: if present.is_empty() { 0.0 } else { present.iter().sum::<f64>() / present.len() as f64 },
            f1_per_class: f1.map(|f| f.unwrap_or(0.0)),
            confusion: self.counts,
        }
    }
}

/// Intention metrics over windows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct IntentionMetrics {
    /// Windows classified.
    pub windows: usize,
    /// Share of windows classified correctly.
    pub accuracy: f64,
    /// Macro-averaged F1 (see the module docs).
    pub f1_macro: f64,
    /// F1 of class 0 and class 1 (0 for a class that occurs nowhere).
    pub f1_per_class: [f64; INTENTIONS],
    /// `[truth][predicted]` window counts.
    pub confusion: [[usize; INTENTIONS]; INTENTIONS],
}

impl IntentionMetrics {
    /// The unweighted mean over folds of accuracy and F1 (`windows` and `confusion` summed).
    pub fn mean(folds: &[&Self]) -> Self {
        let n = folds.len().max(1) as f64;
        let mut confusion = Confusion::default();
        for m in folds {
            confusion.merge(&Confusion { counts: m.confusion });
        }
        Self {
            windows: folds.iter().map(|m| m.windows).sum(),
            accuracy: folds.iter().map(|m| m.accuracy).sum::<f64>() / n,
            f1_macro: folds.iter().map(|m| m.f1_macro).sum::<f64>() / n,
            f1_per_class: std::array::from_fn(|c| folds.iter().map(|m| m.f1_per_class[c]).sum::<f64>() / n),
            confusion: confusion.counts,
        }
    }
}

/// The zero-velocity baseline: the last observed frame, repeated.
pub fn zero_velocity(input: &[Frame], frames: usize) -> Vec<Frame> {
    let last = input.last().copied().unwrap_or([0.0; intentmotion_core::FEATURES]);
    vec![last; frames]
}

/// The constant-velocity baseline: the last frame-to-frame velocity, extrapolated:
/// `x̂_{T+k} = x_T + k · (x_T − x_{T−1})`, k = 1, 2, … (the definition that reproduces the
/// `dhd-handover` reference baselines).
pub fn constant_velocity(input: &[Frame], frames: usize) -> Vec<Frame> {
    let [.., before, last] = input else { return zero_velocity(input, frames) };
    (1..=frames).map(|k| std::array::from_fn(|f| last[f] + k as f32 * (last[f] - before[f]))).collect()
}
