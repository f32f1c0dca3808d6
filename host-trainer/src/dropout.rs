//! How the deployed path degrades when the tracker loses joints or whole frames.
//!
//! Each test trial is streamed frame by frame through `core`'s [`FrameStream`] — the drop-out
//! policy the firmware runs: a missing joint holds its last value for up to 5 frames, a longer
//! loss makes the stream "not ready" — with seeded random losses. Every frame that ends one of
//! the evaluation's 50 + 25 windows (stride 1) asks the stream for its window and rolls the
//! predictor out 25 frames with the true intention, scored against the clean truth. A window
//! whose last frame was lost, or that the policy refuses, is counted as not ready, never scored.
//!
//! Without losses the stream's windows are the raw windows, so the 0 % row equals
//! `intentmotion eval` (tested).

use intentmotion_core::stream::{ALL_JOINTS, FrameStream, StreamConfig};
use intentmotion_core::{EndEffector, FRAMES_IN, JOINTS, PredictorWeights, ROLLOUT_FRAMES, RolloutScratch};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::data::Trial;
use crate::data::windows::window_label;
use crate::eval::{EvalError, intention_of};
use crate::metrics::{MotionAccumulator, MotionMetrics};

/// The tracker's frame period the trials are replayed at (30 Hz).
const PERIOD_MS: u64 = 33;

/// How joints and frames are lost.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Dropout {
    /// Probability that a joint is missing in a frame, independently per joint and frame.
    pub joint_rate: f64,
    /// Length of a whole-frame gap (frames never sent); 0 = no gaps.
    pub gap_frames: usize,
    /// Probability that a gap starts at a frame.
    pub gap_rate: f64,
}

impl Dropout {
    /// No losses.
    pub const NONE: Self = Self { joint_rate: 0.0, gap_frames: 0, gap_rate: 0.0 };
}

/// The result of one [`Dropout`] setting.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DropoutReport {
    /// The setting.
    pub dropout: Dropout,
    /// Evaluation windows.
    pub windows: usize,
    /// Windows the stream could predict from (their last frame arrived and the policy accepted them).
    pub ready: usize,
    /// Errors of the ready windows.
    pub motion: MotionMetrics,
}

impl DropoutReport {
    /// Percentage of windows that were ready.
    pub fn ready_pct(&self) -> f64 {
        if self.windows == 0 { 0.0 } else { 100.0 * self.ready as f64 / self.windows as f64 }
    }
}

/// Streams every trial with `dropout` (random losses seeded by `seed` and the trial's index)
/// and scores the predictions (see the module docs).
///
/// # Errors
/// [`EvalError::BadHand`], [`EvalError::NoWindows`] if no trial has a 75-frame window.
pub fn evaluate_dropout(
    trials: &[Trial],
    predictor: &PredictorWeights<f32>,
    dropout: Dropout,
    seed: u64,
    hand: usize,
) -> Result<DropoutReport, EvalError> {
    if hand >= JOINTS {
        return Err(EvalError::BadHand(hand));
    }
    let mut motion = MotionAccumulator::default();
    let (mut windows, mut ready) = (0, 0);
    let mut scratch = Box::new(RolloutScratch::new());
    for (k, trial) in trials.iter().enumerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(k as u64));
        let mut stream = FrameStream::new(StreamConfig::DEFAULT);
        let mut gap_left = 0;
        for (t, frame) in trial.frames.iter().enumerate() {
            let sent = if gap_left > 0 {
                gap_left -= 1;
                false
            } else if dropout.gap_frames > 0 && rng.random_bool(dropout.gap_rate) {
                gap_left = dropout.gap_frames - 1;
                false
            } else {
                let valid =
                    (0..JOINTS).filter(|_| !rng.random_bool(dropout.joint_rate)).fold(0u16, |mask, j| mask | 1 << j)
                        & ALL_JOINTS;
                // Timestamps increase by construction and the mask has only joint bits.
                stream.push(t as u64 * PERIOD_MS, frame, valid).is_ok()
            };
            let Some(truth) = (t + 1 >= FRAMES_IN).then(|| trial.frames.get(t + 1..t + 1 + ROLLOUT_FRAMES)).flatten()
            else {
                continue;
            };
            windows += 1;
            let (true, Ok(window)) = (sent, stream.window()) else { continue };
            let intention = intention_of(window_label(&trial.intention[t + 1..t + 1 + ROLLOUT_FRAMES]));
            // The robot's end effector is not lost with the tracker's joints.
            let ee = EndEffector::at(trial.end_effector.get(t).copied());
            let predicted = predictor.rollout(&window, intention, ee, &mut scratch).map_err(|error| {
                EvalError::EndEffector { trial: trial.name.clone(), start: t + 1 - FRAMES_IN, error }
            })?;
            motion.add(&predicted, truth, hand);
            ready += 1;
        }
    }
    if windows == 0 {
        return Err(EvalError::NoWindows);
    }
    Ok(DropoutReport { dropout, windows, ready, motion: motion.finish() })
}

/// The markdown table of a set of reports.
pub fn markdown(reports: &[DropoutReport]) -> String {
    let mut out = String::from(
        "| joint drop-out | frame gaps | windows ready | body L2 (m) | right hand L2 (m) | ≤ 0.20 m |\n|---|---|---|---|---|---|\n",
    );
    for r in reports {
        let gaps = if r.dropout.gap_frames == 0 {
            "none".to_string()
        } else {
            format!("{} frames, p = {:.3}/frame", r.dropout.gap_frames, r.dropout.gap_rate)
        };
        out.push_str(&format!(
            "| {:.0} % | {gaps} | {:.1} % | {:.4} | {:.4} | {:.1} % |\n",
            100.0 * r.dropout.joint_rate,
            r.ready_pct(),
            r.motion.body_l2,
            r.motion.right_hand_l2,
            r.motion.pct_under_0_20
        ));
    }
    out
}
