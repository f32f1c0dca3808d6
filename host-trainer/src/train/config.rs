//! What a training run does: [`TrainConfig`] and its choices, and the learning-rate schedule.

use intentmotion_core::{Horizon, InputFrame};

use crate::augment::Augment;
use crate::loss::LossConfig;

/// Which point the hand should reach in `L_c`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EndEffectorFrame {
    /// The end effector at the window's last target frame (the paper's `L_r`).
    LastTarget,
    /// At the last observed frame (causal; see [`Windows::end_effectors`](crate::data::Windows::end_effectors)).
    LastInput,
}

/// How the classifier's cross-entropy weighs the two classes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClassWeighting {
    /// Every sample weighs 1 (PyTorch's default).
    None,
    /// `w_c = N / (2 N_c)` over the training windows (scikit-learn's "balanced").
    Balanced,
}

/// What the classifier's cross-entropy is trained to give for a window.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClassTarget {
    /// The window's label, the mode of its first 10 target frames (the paper's, one-hot).
    Mode,
    /// The window's share of label-1 frames among them ([`crate::data::windows::window_share`])
    /// as a soft target: `p(non-collaborative)` is pulled to how far the release lies inside the
    /// 10 frames, so windows near it teach its timing and not only its side. The label (the
    /// mode) is still the verdict: share > 0.5.
    Share,
}

/// A training run's settings; [`TrainConfig::default`] is the paper's recipe.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainConfig {
    /// Iterations (batches).
    pub iters: usize,
    /// Windows per batch.
    pub batch: usize,
    /// Peak learning rate: at iteration 0, or at the end of the warm-up.
    pub lr_max: f64,
    /// Learning rate at the last iteration.
    pub lr_min: f64,
    /// Iterations over which the learning rate ramps up linearly to the cosine schedule (0 = none,
    /// the paper's recipe). See [`learning_rate`].
    pub warmup: usize,
    /// L2 weight decay, added to the gradient.
    pub weight_decay: f32,
    /// Seed of the initial weights, the batch order and the reversals (of the initial weights only
    /// with a [`BatchPlan`](super::BatchPlan)).
    pub seed: u64,
    /// Probability of reversing a 50 + `H`-frame window in time (unused with a [`BatchPlan`](super::BatchPlan),
    /// which gives each reversal).
    pub reverse_p: f64,
    /// The motion loss terms.
    pub losses: LossConfig,
    /// The point `L_c` pulls the hand to.
    pub end_effector: EndEffectorFrame,
    /// Classifier only: cross-entropy class weights.
    pub class_weighting: ClassWeighting,
    /// Classifier only: the cross-entropy's target.
    pub class_target: ClassTarget,
    /// The frame the model sees its windows in (the world, or the end effector at each window's
    /// last input frame).
    pub input: InputFrame,
    /// Threads: each computes the loss and gradients of one shard of the batch (the weights
    /// depend on this number only through f32 rounding of the gradient sum).
    pub threads: usize,
    /// Predictor only: the frames `H` one forward pass is trained to predict, on 50 + `H`
    /// windows. [`Horizon::Rollout`] (10, the paper) for a classifier. [`train_predictor`](super::train_predictor) builds
    /// the model and windows with it; [`train`](super::train) takes the horizon of the network it is given.
    pub horizon: Horizon,
    /// Blocks of a freshly initialised model's backbone (48, the paper); fine-tuning keeps the
    /// depth of the model it starts from.
    pub blocks: usize,
    /// Floor-plane moves of the training windows ([`Augment::OFF`]: none, the paper's).
    pub augment: Augment,
}

impl TrainConfig {
    /// Every setting on one line, as the trainer writes it into the weight file's note: `losses
    /// re+v+rer+vr+c, hand 6; end effector last target; horizon 10; iters 5000, batch 256, lr 0.01
    /// → 0.00001, warm-up 250, …, seed 888, threads 2, blocks 48`. A `classifier`'s line names
    /// its class weights instead of what only a predictor uses (`L_c`'s end effector, the horizon).
    pub fn summary(&self, classifier: bool) -> String {
        let input = match self.input {
            InputFrame::World => "world",
            InputFrame::EndEffector => "end-effector",
            InputFrame::GripperPath => "gripper-path",
            InputFrame::Body => "body",
            InputFrame::EndEffectorBody => "end-effector-body",
        };
        let head = if classifier {
            format!(
                "losses {} + cross-entropy (class weights {:?}, target {:?}); input {input}",
                self.losses, self.class_weighting, self.class_target
            )
        } else {
            let ee = match self.end_effector {
                EndEffectorFrame::LastTarget => "last target",
                EndEffectorFrame::LastInput => "last input",
            };
            format!("losses {}; end effector {ee}; horizon {}; input {input}", self.losses, self.horizon.frames())
        };
        let augment = if self.augment.is_on() {
            format!(", augment ±{}° ±{} m", self.augment.yaw_deg, self.augment.shift_m)
        } else {
            String::new()
        };
        format!(
            "{head}; iters {}, batch {}, lr {} → {}, warm-up {}, weight decay {}, reverse {}{augment}, seed {}, \
             threads {}, blocks {}",
            self.iters,
            self.batch,
            self.lr_max,
            self.lr_min,
            self.warmup,
            self.weight_decay,
            self.reverse_p,
            self.seed,
            self.threads,
            self.blocks
        )
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            iters: 5000,
            batch: 256,
            lr_max: 1e-2,
            lr_min: 1e-5,
            warmup: 0,
            weight_decay: 1e-4,
            seed: 888,
            reverse_p: 0.5,
            losses: LossConfig::FULL,
            end_effector: EndEffectorFrame::LastTarget,
            class_weighting: ClassWeighting::None,
            class_target: ClassTarget::Mode,
            input: InputFrame::World,
            threads: 2,
            horizon: Horizon::Rollout,
            blocks: intentmotion_core::BLOCKS,
            augment: Augment::OFF,
        }
    }
}

/// Cosine annealing from `lr_max` at iteration 0 to `lr_min` at iteration `iters − 1`, scaled by
/// `(iteration + 1) / warmup` during the first `warmup` iterations.
///
/// Why a warm-up: Adam's first update moves every weight by about `lr_max` whatever its gradient,
/// so at 1e-2 it turns the near-zero (1e-9) temporal layers of siMLPe's "repeat the last frame"
/// initialisation into ±1e-2 ones, and the loss jumps from 0.04 to 50–66 (giver track, seeds 3
/// and 888) before it recovers. A 250-iteration warm-up avoids that jump and trains far better
/// models (README, "Training and evaluation").
pub fn learning_rate(cfg: &TrainConfig, iteration: usize) -> f64 {
    let progress = if cfg.iters > 1 { iteration as f64 / (cfg.iters - 1) as f64 } else { 1.0 };
    let cosine = cfg.lr_min + 0.5 * (cfg.lr_max - cfg.lr_min) * (1.0 + (std::f64::consts::PI * progress).cos());
    let ramp = if iteration < cfg.warmup { (iteration + 1) as f64 / cfg.warmup as f64 } else { 1.0 };
    cosine * ramp
}
