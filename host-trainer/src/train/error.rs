//! [`TrainError`]: why training stopped.

use std::fmt;

use intentmotion_core::{FRAMES_IN, Horizon};

/// Why training stopped.
#[derive(Debug)]
pub enum TrainError {
    /// A tensor operation failed.
    Candle(candle_core::Error),
    /// No training window (every trial shorter than a window).
    NoWindows {
        /// Frames of a training window (50 + `H`).
        frames: usize,
    },
    /// Training windows whose target length is not the frames the network predicts.
    WindowsDoNotFit {
        /// Target frames of the windows.
        target: usize,
        /// The network's horizon.
        horizon: Horizon,
    },
    /// A classifier with a one-shot (25-frame) horizon: its head and motion output are 10 frames.
    OneShotClassifier,
    /// A predictor of [`InputFrame::GripperPath`](intentmotion_core::InputFrame::GripperPath): only a classifier reads the gripper's path.
    GripperPathPredictor,
    /// Fine-tuning a model of another horizon than the run's.
    InitHorizon {
        /// The horizon of the initial weights.
        init: Horizon,
        /// The run's horizon ([`TrainConfig::horizon`](super::TrainConfig::horizon)).
        requested: Horizon,
    },
    /// Every loss term is switched off.
    NoLoss,
    /// The classifier's training windows hold no sample of one intention: it could not learn to tell them apart.
    MissingClass {
        /// The intention label without samples.
        class: usize,
        /// Training windows (all of the other class).
        windows: usize,
    },
    /// A [`BatchPlan`](super::BatchPlan) of another batch size than the run's, or with fewer iterations.
    PlanDoesNotFit {
        /// Iterations in the plan.
        plan_iterations: usize,
        /// Windows per batch in the plan.
        plan_batch: usize,
        /// Iterations of the run.
        iterations: usize,
        /// Windows per batch of the run.
        batch: usize,
    },
    /// A [`BatchPlan`](super::BatchPlan) window index beyond the training windows (in any of its iterations).
    PlanIndexOutOfRange {
        /// The largest index in the plan.
        index: usize,
        /// Training windows.
        windows: usize,
    },
    /// The loss became NaN or infinite; training never continues past it.
    NonFinite {
        /// The iteration (0-based).
        iteration: usize,
        /// The terms and their values.
        terms: String,
    },
}

impl fmt::Display for TrainError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Candle(e) => write!(f, "tensor error: {e}"),
            Self::NoWindows { frames } => {
                write!(f, "no training windows: every training trial is shorter than {frames} frames")
            }
            Self::WindowsDoNotFit { target, horizon } => write!(
                f,
                "training windows of {FRAMES_IN} + {target} frames for a model that predicts {} frames per forward pass",
                horizon.frames()
            ),
            Self::GripperPathPredictor => f.write_str(
                "only a classifier reads the gripper's path (--input-frame gripper-path): a predictor would predict \
                 the gripper in the left wrist's slot",
            ),
            Self::OneShotClassifier => write!(
                f,
                "a classifier predicts {} frames per forward pass (its head pools DCT rows 0..10): a {}-frame \
                 horizon is for predictors only",
                Horizon::Rollout.frames(),
                Horizon::OneShot.frames()
            ),
            Self::InitHorizon { init, requested } => write!(
                f,
                "the initial weights predict {} frames per forward pass, the run {}: fine-tuning keeps the horizon",
                init.frames(),
                requested.frames()
            ),
            Self::NoLoss => write!(f, "every loss term is switched off"),
            Self::MissingClass { class, windows } => {
                write!(f, "none of the {windows} training windows has intention {class}: cannot train a classifier")
            }
            Self::PlanDoesNotFit { plan_iterations, plan_batch, iterations, batch } => write!(
                f,
                "batch order: the plan has {plan_iterations} iteration(s) of {plan_batch} windows; the run needs \
                 {iterations} iteration(s) of {batch}"
            ),
            Self::PlanIndexOutOfRange { index, windows } => {
                write!(f, "batch order: window index {index}, but there are {windows} training windows")
            }
            Self::NonFinite { iteration, terms } => {
                write!(f, "loss is not finite at iteration {iteration} ({terms}); stopping (try a lower --lr)")
            }
        }
    }
}

impl std::error::Error for TrainError {}

impl From<candle_core::Error> for TrainError {
    fn from(e: candle_core::Error) -> Self {
        Self::Candle(e)
    }
}
