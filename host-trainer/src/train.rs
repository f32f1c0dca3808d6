//! The training loop: shuffled batches of 50 + `H` windows (`H` the frames one forward pass
//! predicts: 10 for the paper's predictor and the classifier, 25 for a one-shot predictor, see
//! [`TrainConfig::horizon`]), random time reversal of the whole window, Adam with L2 weight decay
//! (PyTorch `Adam(weight_decay)` semantics) and a cosine learning rate with an optional linear
//! warm-up.
//!
//! Deterministic: the batch order, the reversal coins and (through [`crate::init`]) the initial
//! weights all come from the seed, unless a [`BatchPlan`] gives the batches and reversals
//! ([`BatchOrder::Planned`]) or a weight file the initial weights; candle's CPU kernels are
//! deterministic for a fixed thread count, so the same command gives the same weights.

use std::fmt;
use std::time::Instant;

use candle_core::{Device, Tensor, Var};
use indicatif::{ProgressBar, ProgressStyle};
use intentmotion_core::backbone::HEADING_FRAMES;
use intentmotion_core::heading::{Heading, pelvis};
use intentmotion_core::{
    ClassifierWeights, FEATURES, FRAMES_IN, Frame, GRIPPER_PATH_COLUMNS, Horizon, INTENTIONS, InputFrame,
    PredictorWeights,
};
use rand::Rng;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::augment::{Augment, FloorMove};
use crate::data::{WindowSpec, Windows};
use crate::loss::{self, LossConfig, Normalisers, Targets, Terms};
use crate::model::{Classifier, Predictor};

/// Adam's hyper-parameters (PyTorch defaults).
pub const BETA1: f32 = 0.9;
/// Second-moment decay.
pub const BETA2: f32 = 0.999;
/// Denominator epsilon.
pub const ADAM_EPS: f32 = 1e-8;

/// Which point the hand should reach in `L_c`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EndEffectorFrame {
    /// The end effector at the window's last target frame (the paper's `L_r`).
    LastTarget,
    /// At the last observed frame (causal; see [`Windows::end_effectors`]).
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
    /// with a [`BatchPlan`]).
    pub seed: u64,
    /// Probability of reversing a 50 + `H`-frame window in time (unused with a [`BatchPlan`],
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
    /// windows. [`Horizon::Rollout`] (10, the paper) for a classifier. [`train_predictor`] builds
    /// the model and windows with it; [`train`] takes the horizon of the network it is given.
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
    /// A predictor of [`InputFrame::GripperPath`]: only a classifier reads the gripper's path.
    GripperPathPredictor,
    /// Fine-tuning a model of another horizon than the run's.
    InitHorizon {
        /// The horizon of the initial weights.
        init: Horizon,
        /// The run's horizon ([`TrainConfig::horizon`]).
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
    /// A [`BatchPlan`] of another batch size than the run's, or with fewer iterations.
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
    /// A [`BatchPlan`] window index beyond the training windows (in any of its iterations).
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

/// Adam with PyTorch's `Adam(weight_decay)` update, on host copies of the parameters:
/// `g += wd·p; m = β1 m + (1−β1) g; v = β2 v + (1−β2) g²;`
/// `p −= lr/(1−β1ᵗ) · m / (sqrt(v)/sqrt(1−β2ᵗ) + eps)`.
#[derive(Clone, Debug)]
pub struct Adam {
    /// Weight decay.
    pub weight_decay: f32,
    step: i32,
    /// Per parameter: (value, first moment, second moment).
    state: Vec<(Vec<f32>, Vec<f32>, Vec<f32>)>,
}

impl Adam {
    /// State for `vars` (their current values are the starting point).
    ///
    /// # Errors
    /// candle's.
    pub fn new(vars: &[&Var], weight_decay: f32) -> candle_core::Result<Self> {
        let state = vars
            .iter()
            .map(|v| {
                let p = v.as_tensor().flatten_all()?.to_vec1::<f32>()?;
                let n = p.len();
                Ok((p, vec![0.0; n], vec![0.0; n]))
            })
            .collect::<candle_core::Result<_>>()?;
        Ok(Self { weight_decay, step: 0, state })
    }

    /// One update of every parameter with its gradient (`grads[i]` flat, as `vars[i]`; a
    /// parameter without a gradient is left alone, as in PyTorch).
    ///
    /// # Errors
    /// candle's, or a gradient of the wrong length.
    pub fn step(&mut self, vars: &[&Var], grads: &[Option<Vec<f32>>], lr: f64) -> candle_core::Result<()> {
        self.step += 1;
        let bias1 = 1.0 - BETA1.powi(self.step);
        let bias2_sqrt = (1.0 - BETA2.powi(self.step)).sqrt();
        let step_size = lr as f32 / bias1;
        for ((var, grad), (p, m, v)) in vars.iter().zip(grads).zip(&mut self.state) {
            let Some(grad) = grad else { continue };
            if grad.len() != p.len() {
                return Err(candle_core::Error::Msg(format!("gradient of {} values for {}", grad.len(), p.len())));
            }
            for (((p, m), v), &g) in p.iter_mut().zip(m.iter_mut()).zip(v.iter_mut()).zip(grad) {
                let g = g + self.weight_decay * *p;
                *m = BETA1 * *m + (1.0 - BETA1) * g;
                *v = BETA2 * *v + (1.0 - BETA2) * g * g;
                *p -= step_size * *m / (v.sqrt() / bias2_sqrt + ADAM_EPS);
            }
            var.set(&Tensor::from_slice(p, var.shape(), var.device())?)?;
        }
        Ok(())
    }
}

/// The network being trained.
#[derive(Clone, Debug)]
pub enum Net {
    /// A motion predictor.
    Predictor(Predictor),
    /// An intention classifier.
    Classifier(Classifier),
}

impl Net {
    /// The trainable parameters.
    pub fn vars(&self) -> Vec<&Var> {
        match self {
            Self::Predictor(p) => p.vars(),
            Self::Classifier(c) => c.vars(),
        }
    }

    /// The frames one forward pass predicts: the predictor's horizon, 10 for the classifier.
    pub fn horizon(&self) -> Horizon {
        match self {
            Self::Predictor(p) => p.horizon(),
            Self::Classifier(_) => Horizon::Rollout,
        }
    }

    /// The loss terms of one batch (`inputs` `[B, 50, 27]`, `targets.frames` `[B, H, 27]`).
    ///
    /// # Errors
    /// candle's.
    pub fn terms(&self, losses: &LossConfig, inputs: &Tensor, targets: &Targets) -> candle_core::Result<Terms> {
        match self {
            Self::Predictor(p) => loss::motion_terms(losses, &p.forward(inputs, &targets.labels)?, targets),
            Self::Classifier(c) => {
                let (logits, motion) = c.forward(inputs)?;
                let mut terms = loss::motion_terms(losses, &motion, targets)?;
                terms.push(("ce", loss::cross_entropy(&logits, targets)?));
                Ok(terms)
            }
        }
    }
}

/// The loss history of a run: one row per iteration.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct History {
    /// Names of the terms, in column order (the total is not among them).
    pub terms: Vec<&'static str>,
    /// Per iteration: total loss.
    pub total: Vec<f32>,
    /// Per iteration: each term's value, in `terms` order.
    pub values: Vec<Vec<f32>>,
    /// Per iteration: the learning rate used.
    pub lr: Vec<f64>,
    /// Wall-clock seconds of the whole run.
    pub seconds: f64,
}

impl History {
    /// Mean total loss over the first `n` iterations.
    pub fn head_mean(&self, n: usize) -> f32 {
        mean(self.total.iter().take(n))
    }

    /// Mean total loss over the last `n` iterations.
    pub fn tail_mean(&self, n: usize) -> f32 {
        mean(self.total.iter().rev().take(n))
    }
}

fn mean<'a>(values: impl Iterator<Item = &'a f32>) -> f32 {
    let (sum, n) = values.fold((0.0f64, 0usize), |(s, n), &v| (s + f64::from(v), n + 1));
    if n == 0 { f32::NAN } else { (sum / n as f64) as f32 }
}

/// Epoch-shuffled window indices and the reversal coins, from one seeded generator.
struct Sampler {
    rng: ChaCha8Rng,
    order: Vec<usize>,
    next: usize,
}

impl Sampler {
    fn new(seed: u64, n: usize) -> Self {
        // A separate stream from the weight init's (which uses `seed` directly).
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(1);
        Self { rng, order: (0..n).collect(), next: n }
    }

    fn batch(&mut self, size: usize) -> Vec<usize> {
        let mut out = Vec::with_capacity(size);
        while out.len() < size {
            if self.next >= self.order.len() {
                self.order.shuffle(&mut self.rng);
                self.next = 0;
            }
            let take = (size - out.len()).min(self.order.len() - self.next);
            out.extend_from_slice(&self.order[self.next..self.next + take]);
            self.next += take;
        }
        out
    }

    fn coin(&mut self, p: f64) -> bool {
        p > 0.0 && self.rng.random_bool(p.min(1.0))
    }
}

/// Which windows each iteration trains on, and which of them are reversed in time.
#[derive(Clone, Copy, Debug)]
pub enum BatchOrder<'a> {
    /// Epoch-shuffled from [`TrainConfig::seed`], reversal coins with [`TrainConfig::reverse_p`]
    /// (the recipe).
    Seeded,
    /// Fixed in advance, e.g. shared with another implementation for a lockstep comparison
    /// (`host-trainer/tools/pytorch_lockstep.py`); `reverse_p` is not used.
    Planned(&'a BatchPlan),
}

/// A fixed batch order: for each iteration, `batch` window indices and a reversal flag for each.
///
/// File layout (`intentmotion train --batch-order FILE`), per iteration: `batch` window indices
/// (u32 LE, into the run's 50 + `H`-frame training windows in trial order, then start order),
/// then `batch` bytes (1 = reverse the whole 50 + `H`-frame window, 0 = keep it). The indices
/// depend on `H`: a plan for 60-frame windows (`H` = 10) does not fit a one-shot run's 75-frame
/// ones.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BatchPlan {
    batch: usize,
    indices: Vec<usize>,
    reversed: Vec<bool>,
}

/// Why bytes are not a [`BatchPlan`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum BatchPlanError {
    /// The length is not a positive multiple of one iteration's `5 · batch` bytes.
    Length {
        /// Bytes given.
        len: usize,
        /// Windows per batch.
        batch: usize,
    },
    /// A reversal flag that is neither 0 nor 1.
    Flag {
        /// Its byte offset.
        offset: usize,
        /// Its value.
        value: u8,
    },
}

impl fmt::Display for BatchPlanError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Length { len, batch } => {
                write!(
                    f,
                    "{len} bytes is not a whole number of iterations of {batch} windows ({} bytes each)",
                    5 * batch
                )
            }
            Self::Flag { offset, value } => write!(f, "reversal flag {value} at byte {offset} is neither 0 nor 1"),
        }
    }
}

impl std::error::Error for BatchPlanError {}

impl BatchPlan {
    /// Parses the file layout above for batches of `batch` windows.
    ///
    /// # Errors
    /// A length that is not a whole number of iterations, or a flag other than 0 and 1.
    pub fn from_bytes(bytes: &[u8], batch: usize) -> Result<Self, BatchPlanError> {
        let record = 5 * batch;
        if record == 0 || bytes.is_empty() || !bytes.len().is_multiple_of(record) {
            return Err(BatchPlanError::Length { len: bytes.len(), batch });
        }
        let mut plan = Self { batch, indices: Vec::new(), reversed: Vec::new() };
        for (k, iteration) in bytes.chunks_exact(record).enumerate() {
            let (indices, flags) = iteration.split_at(4 * batch);
            plan.indices.extend(indices.chunks_exact(4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize));
            for (j, &value) in flags.iter().enumerate() {
                match value {
                    0 | 1 => plan.reversed.push(value == 1),
                    _ => return Err(BatchPlanError::Flag { offset: k * record + 4 * batch + j, value }),
                }
            }
        }
        Ok(plan)
    }

    /// Iterations in the plan.
    pub fn iterations(&self) -> usize {
        self.indices.len() / self.batch.max(1)
    }

    /// Iteration `i`'s window indices and reversal flags (empty beyond the plan, which
    /// [`BatchPlan::check`] rules out before a run).
    fn iteration(&self, i: usize) -> (&[usize], &[bool]) {
        let range = (i * self.batch).min(self.indices.len())..((i + 1) * self.batch).min(self.indices.len());
        (&self.indices[range.clone()], &self.reversed[range])
    }

    /// Checks the plan covers `cfg`'s iterations at its batch size, within `windows` windows.
    fn check(&self, cfg: &TrainConfig, windows: usize) -> Result<(), TrainError> {
        if self.batch != cfg.batch || self.iterations() < cfg.iters {
            return Err(TrainError::PlanDoesNotFit {
                plan_iterations: self.iterations(),
                plan_batch: self.batch,
                iterations: cfg.iters,
                batch: cfg.batch,
            });
        }
        match self.indices.iter().max() {
            Some(&index) if index >= windows => Err(TrainError::PlanIndexOutOfRange { index, windows }),
            _ => Ok(()),
        }
    }
}

/// A training batch on the host: flat `[B][50][27]` inputs and `[B][H][27]` targets.
struct HostBatch {
    inputs: Vec<f32>,
    targets: Vec<f32>,
    /// `H`, target frames per window.
    target_frames: usize,
    end_effector: Vec<f32>,
    labels: Vec<u32>,
    /// The cross-entropy's target `p(non-collaborative)` per window (see [`ClassTarget`]).
    non_collaborative: Vec<f32>,
}

/// The batch of windows `indices`, each reversed where `reversed` says, moved by its `moves`
/// entry (`moves` empty: none is moved) and, for a model of [`InputFrame::EndEffector`], seen
/// from the end effector at its last input frame (after the reversal and the move; every joint
/// and the end effector minus it). For one of [`InputFrame::GripperPath`], the left wrist's slot
/// of every frame first holds the end effector in that frame (before the reversal and the move:
/// it moves with the scene), as `core` reads it. For one of [`InputFrame::Body`], every point of
/// the window (input and target frames, end effector) is seen from the pelvis of its last input
/// frame and turned to the person's heading there, by `core`'s own [`Heading`].
fn host_batch(
    windows: &Windows,
    indices: &[usize],
    reversed: &[bool],
    moves: &[FloorMove],
    cfg: &TrainConfig,
) -> HostBatch {
    // Seen from the end effector, not turned: the origin is taken off here; turned, by `to_body_frame`.
    let relative = cfg.input.needs_end_effector() && !cfg.input.turns();
    let moves_origin = cfg.input.needs_end_effector();
    let (n, target_frames) = (indices.len(), windows.spec().target);
    let mut b = HostBatch {
        inputs: Vec::with_capacity(n * FRAMES_IN * FEATURES),
        targets: Vec::with_capacity(n * target_frames * FEATURES),
        target_frames,
        end_effector: Vec::with_capacity(n * 3),
        labels: Vec::with_capacity(n),
        non_collaborative: Vec::with_capacity(n),
    };
    let effectors = match cfg.end_effector {
        EndEffectorFrame::LastTarget => windows.end_effectors(),
        EndEffectorFrame::LastInput => windows.input_end_effectors(),
    };
    let (mut moved, mut with_path) = (Vec::new(), Vec::new());
    for (k, (&i, &reverse)) in indices.iter().zip(reversed).enumerate() {
        let mut frames = windows.frames(i); // 50 + H frames, reversed as a whole
        if cfg.input == InputFrame::GripperPath {
            with_path.clear();
            with_path.extend_from_slice(frames);
            write_gripper_path(&mut with_path, windows.end_effector_path(i));
            frames = &with_path;
        }
        let last_input = if reverse { windows.reversed_input_end_effectors() } else { windows.input_end_effectors() };
        // `points[1]`, the origin, exists and moves with the window only for a model that needs it.
        let mut points = [effectors[i], last_input[i]];
        let used = if moves_origin { &mut points[..] } else { &mut points[..1] };
        if let Some(m) = moves.get(k) {
            moved.clear();
            moved.extend_from_slice(frames);
            m.apply(&mut moved, used.as_flattened_mut());
            frames = &moved;
        }
        // Subtracting a zero origin is exact: without `relative` the batch is the window as it is.
        let [effector, origin] = if relative { points } else { [points[0], [0.0; 3]] };
        let mut push = |k: usize, frame: &[f32; FEATURES]| {
            let dst = if k < FRAMES_IN { &mut b.inputs } else { &mut b.targets };
            dst.extend(frame.iter().zip(origin.iter().cycle()).map(|(v, o)| v - o));
        };
        if reverse {
            frames.iter().rev().enumerate().for_each(|(k, f)| push(k, f));
        } else {
            frames.iter().enumerate().for_each(|(k, f)| push(k, f));
        }
        b.end_effector.extend(effector.iter().zip(&origin).map(|(v, o)| v - o));
        if cfg.input.turns() {
            to_body_frame(&mut b, k, (cfg.input == InputFrame::EndEffectorBody).then_some(points[1]));
        }
        let label = windows.intentions()[i];
        b.labels.push(u32::from(label));
        b.non_collaborative.push(match cfg.class_target {
            ClassTarget::Mode => f32::from(label),
            ClassTarget::Share => windows.intention_shares()[i],
        });
    }
    b
}

/// Window `k` of `b` (its input and target frames and its end effector) seen from `origin`
/// (`None`: the pelvis of its last input frame), turned to the person's heading in that frame
/// ([`InputFrame::Body`], [`InputFrame::EndEffectorBody`]).
fn to_body_frame(b: &mut HostBatch, k: usize, origin: Option<[f32; 3]>) {
    let input = &mut b.inputs[k * FRAMES_IN * FEATURES..(k + 1) * FRAMES_IN * FEATURES];
    let (frames, _) = input.as_chunks::<FEATURES>();
    let heading = Heading::of(&frames[HEADING_FRAMES]);
    let origin = origin.unwrap_or_else(|| pelvis(&frames[FRAMES_IN - 1]));
    let h = b.target_frames;
    let target = &mut b.targets[k * h * FEATURES..(k + 1) * h * FEATURES];
    let effector = &mut b.end_effector[k * 3..(k + 1) * 3];
    for p in input.chunks_exact_mut(3).chain(target.chunks_exact_mut(3)).chain(effector.chunks_exact_mut(3)) {
        let turned = heading.to_body([p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]]);
        p.copy_from_slice(&turned);
    }
}

/// Writes `path[t]` into the slot of [`GRIPPER_PATH_JOINT`](intentmotion_core::GRIPPER_PATH_JOINT)
/// of `frames[t]`.
pub fn write_gripper_path(frames: &mut [Frame], path: &[[f32; 3]]) {
    for (frame, point) in frames.iter_mut().zip(path) {
        frame[GRIPPER_PATH_COLUMNS].copy_from_slice(point);
    }
}

/// Cross-entropy weight of each class.
fn class_weights(windows: &Windows, weighting: ClassWeighting) -> [f32; INTENTIONS] {
    match weighting {
        ClassWeighting::None => [1.0; INTENTIONS],
        ClassWeighting::Balanced => {
            let counts = windows.class_counts();
            let n = windows.len() as f32;
            counts.map(|c| if c == 0 { 0.0 } else { n / (INTENTIONS as f32 * c as f32) })
        }
    }
}

fn targets(
    b: &HostBatch,
    weights: &[f32; INTENTIONS],
    norm: Normalisers,
    dev: &Device,
) -> candle_core::Result<Targets> {
    let n = b.labels.len();
    let collaborative: Vec<f32> = b.labels.iter().map(|&l| if l == 0 { 1.0 } else { 0.0 }).collect();
    let ce: Vec<f32> = b.labels.iter().map(|&l| weights.get(l as usize).copied().unwrap_or(0.0)).collect();
    Ok(Targets {
        frames: Tensor::from_slice(&b.targets, (n, b.target_frames, FEATURES), dev)?,
        end_effector: Tensor::from_slice(&b.end_effector, (n, 3), dev)?,
        collaborative: Tensor::from_vec(collaborative, n, dev)?,
        labels: Tensor::from_slice(&b.labels, n, dev)?,
        non_collaborative: Tensor::from_slice(&b.non_collaborative, n, dev)?,
        ce_weights: Tensor::from_vec(ce, n, dev)?,
        norm,
    })
}

/// One shard's contribution: each term's value and each parameter's flat gradient.
type ShardResult = (Vec<(&'static str, f32)>, Vec<Option<Vec<f32>>>);

/// Forward and backward pass of one shard of a batch.
fn shard_step(net: &Net, cfg: &TrainConfig, windows: &Windows, shard: Shard<'_>) -> candle_core::Result<ShardResult> {
    let dev = Device::Cpu;
    let host = host_batch(windows, shard.indices, shard.reversed, shard.moves, cfg);
    let inputs = Tensor::from_slice(&host.inputs, (shard.indices.len(), FRAMES_IN, FEATURES), &dev)?;
    let terms = net.terms(&cfg.losses, &inputs, &targets(&host, shard.weights, shard.norm, &dev)?)?;
    let values = terms.iter().map(|(n, t)| Ok((*n, t.to_scalar::<f32>()?))).collect::<candle_core::Result<Vec<_>>>()?;
    let mut summed = terms.into_iter().map(|(_, t)| t);
    let Some(first) = summed.next() else { return Ok((values, Vec::new())) };
    let grads = summed.try_fold(first, |acc, t| acc + t)?.backward()?;
    let flat = net
        .vars()
        .iter()
        .map(|v| grads.get(v.as_tensor()).map(|g| g.flatten_all()?.to_vec1::<f32>()).transpose())
        .collect::<candle_core::Result<Vec<_>>>()?;
    Ok((values, flat))
}

/// What one shard computes on.
#[derive(Clone, Copy)]
struct Shard<'a> {
    indices: &'a [usize],
    reversed: &'a [bool],
    /// Empty, or one move per index.
    moves: &'a [FloorMove],
    weights: &'a [f32; INTENTIONS],
    norm: Normalisers,
}

/// Runs the shards (in parallel if more than one) and adds their results in shard order.
fn batch_step(
    net: &Net,
    cfg: &TrainConfig,
    windows: &Windows,
    shards: &[Shard<'_>],
) -> Result<ShardResult, TrainError> {
    let results: Vec<candle_core::Result<ShardResult>> = match shards {
        [one] => vec![shard_step(net, cfg, windows, *one)],
        _ => std::thread::scope(|scope| {
            let handles: Vec<_> =
                shards.iter().map(|&shard| scope.spawn(move || shard_step(net, cfg, windows, shard))).collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|_| Err(candle_core::Error::Msg("a training thread panicked".into()))))
                .collect()
        }),
    };
    let mut total: Option<ShardResult> = None;
    for result in results {
        let (values, grads) = result?;
        match &mut total {
            None => total = Some((values, grads)),
            Some((sum_values, sum_grads)) => {
                for ((_, s), (_, v)) in sum_values.iter_mut().zip(&values) {
                    *s += v;
                }
                for (s, g) in sum_grads.iter_mut().zip(grads) {
                    match (s.as_mut(), g) {
                        (Some(s), Some(g)) => s.iter_mut().zip(&g).for_each(|(s, g)| *s += g),
                        (None, g) => *s = g,
                        (Some(_), None) => {}
                    }
                }
            }
        }
    }
    total.ok_or(TrainError::NoLoss)
}

/// Progress display: an indicatif bar, or nothing with `quiet`.
fn progress(iters: usize, quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(iters as u64);
    let style = ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} {per_sec} ETA {eta} loss {msg}")
        .unwrap_or_else(|_| ProgressStyle::default_bar());
    bar.set_style(style.progress_chars("=> "));
    bar
}

/// Trains `net` in place on `windows` (50 + `H` with `H` the net's horizon, see
/// [`WindowSpec::train`]), in batch order `order`.
///
/// # Errors
/// A predictor of the gripper's path ([`TrainError::GripperPathPredictor`]), no windows, windows
/// of another shape, a batch plan that does not fit, a non-finite loss (naming the iteration), or
/// a tensor error.
pub fn train(
    net: &Net,
    windows: &Windows,
    cfg: &TrainConfig,
    order: BatchOrder<'_>,
    quiet: bool,
) -> Result<History, TrainError> {
    let (spec, horizon) = (windows.spec(), net.horizon());
    if matches!(net, Net::Predictor(_)) && cfg.input == InputFrame::GripperPath {
        return Err(TrainError::GripperPathPredictor);
    }
    if spec.input != FRAMES_IN || spec.target != horizon.frames() {
        return Err(TrainError::WindowsDoNotFit { target: spec.target, horizon });
    }
    if windows.is_empty() {
        return Err(TrainError::NoWindows { frames: spec.span() });
    }
    if let BatchOrder::Planned(plan) = order {
        plan.check(cfg, windows.len())?;
    }
    let vars = net.vars();
    let mut adam = Adam::new(&vars, cfg.weight_decay)?;
    let mut sampler = Sampler::new(cfg.seed, windows.len());
    let weights = class_weights(windows, cfg.class_weighting);
    let mut history = History::default();
    let bar = progress(cfg.iters, quiet);
    let start = Instant::now();
    for iteration in 0..cfg.iters {
        let (indices, reversed) = match order {
            BatchOrder::Seeded => {
                let indices = sampler.batch(cfg.batch);
                let reversed: Vec<bool> = indices.iter().map(|_| sampler.coin(cfg.reverse_p)).collect();
                (indices, reversed)
            }
            BatchOrder::Planned(plan) => {
                let (indices, reversed) = plan.iteration(iteration);
                (indices.to_vec(), reversed.to_vec())
            }
        };
        let moves: Vec<FloorMove> = if cfg.augment.is_on() {
            indices.iter().map(|_| cfg.augment.draw(&mut sampler.rng)).collect()
        } else {
            Vec::new()
        };
        let labels = indices.iter().map(|&i| usize::from(windows.intentions()[i]));
        let norm = Normalisers {
            samples: indices.len(),
            collaborative: labels.clone().filter(|&l| l == 0).count(),
            ce_weight: labels.map(|l| f64::from(weights.get(l).copied().unwrap_or(0.0))).sum(),
        };
        let per_shard = indices.len().div_ceil(cfg.threads.max(1));
        let shards: Vec<Shard<'_>> = indices
            .chunks(per_shard)
            .zip(reversed.chunks(per_shard))
            .enumerate()
            .map(|(k, (indices, reversed))| {
                let moves = moves.get(k * per_shard..(k * per_shard + indices.len())).unwrap_or_default();
                Shard { indices, reversed, moves, weights: &weights, norm }
            })
            .collect();
        let (terms, flat) = batch_step(net, cfg, windows, &shards)?;
        if terms.is_empty() {
            return Err(TrainError::NoLoss);
        }
        let total: f32 = terms.iter().map(|(_, v)| v).sum();
        if !total.is_finite() {
            let terms = terms.iter().map(|(n, v)| format!("{n} = {v}")).collect::<Vec<_>>();
            return Err(TrainError::NonFinite { iteration, terms: terms.join(", ") });
        }
        let lr = learning_rate(cfg, iteration);
        adam.step(&vars, &flat, lr)?;
        if history.terms.is_empty() {
            history.terms = terms.iter().map(|(n, _)| *n).collect();
        }
        history.total.push(total);
        history.values.push(terms.iter().map(|(_, v)| *v).collect());
        history.lr.push(lr);
        if iteration % 10 == 0 || iteration + 1 == cfg.iters {
            bar.set_message(format!("{:.4}", history.tail_mean(10)));
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    history.seconds = start.elapsed().as_secs_f64();
    Ok(history)
}

/// A freshly initialised predictor ([`crate::init`]) of `horizon` with `depth` blocks, or `init`
/// (fine-tuning, at its own depth; a fresh embedding is added when fine-tuning a siMLPe model into
/// a conditioned one).
///
/// # Errors
/// `init` of another horizon ([`TrainError::InitHorizon`]), or candle's.
pub fn predictor_model(
    seed: u64,
    conditioned: bool,
    horizon: Horizon,
    depth: usize,
    init: Option<&PredictorWeights<f32>>,
) -> Result<Predictor, TrainError> {
    let fresh;
    let weights = match init {
        Some(w) if w.horizon != horizon => return Err(TrainError::InitHorizon { init: w.horizon, requested: horizon }),
        Some(w) => w,
        None => {
            let mut w = crate::init::predictor(seed, conditioned, depth);
            w.horizon = horizon;
            fresh = w;
            &fresh
        }
    };
    let mut p = Predictor::from_weights(weights, &Device::Cpu)?;
    if !conditioned {
        p.embedding = None;
    } else if p.embedding.is_none() {
        // Fine-tuning a siMLPe model into IntentMotion: a fresh embedding.
        let w = crate::init::predictor(seed, true, p.backbone.blocks.len());
        p.embedding = Some(Var::from_slice(w.embedding.as_flattened(), (INTENTIONS, FEATURES), &Device::Cpu)?);
    }
    Ok(p)
}

/// A freshly initialised classifier with `depth` blocks (or `init`, at its own depth).
///
/// # Errors
/// candle's.
pub fn classifier_model(
    seed: u64,
    depth: usize,
    init: Option<&ClassifierWeights<f32>>,
) -> candle_core::Result<Classifier> {
    match init {
        Some(w) => Classifier::from_weights(w, &Device::Cpu),
        None => Classifier::from_weights(&crate::init::classifier(seed, depth), &Device::Cpu),
    }
}

/// A trained model's weights and its loss history.
#[derive(Clone, Debug)]
pub struct Trained<W> {
    /// The weights, as core's struct.
    pub weights: Box<W>,
    /// The loss history.
    pub history: History,
    /// Training windows used.
    pub windows: usize,
}

/// Trains a predictor of horizon `cfg.horizon` (`H` frames per forward pass) on every trial of
/// `trials` (windows `50 + H`, `stride`), from the seeded initialisation or from `init`
/// (fine-tuning, which keeps the horizon: `init.horizon` must be `cfg.horizon`), in batch order
/// `order`.
///
/// # Errors
/// See [`train`] and [`predictor_model`].
pub fn train_predictor(
    trials: &[crate::data::Trial],
    stride: usize,
    conditioned: bool,
    init: Option<&PredictorWeights<f32>>,
    cfg: &TrainConfig,
    order: BatchOrder<'_>,
    quiet: bool,
) -> Result<Trained<PredictorWeights<f32>>, TrainError> {
    // The clone shares the parameters (`Var`s are shared handles) and so sees the updates.
    let model = predictor_model(cfg.seed, conditioned, cfg.horizon, cfg.blocks, init)?;
    let windows = crate::data::windows(trials, WindowSpec { stride, ..WindowSpec::train(cfg.horizon) });
    let history = train(&Net::Predictor(model.clone()), &windows, cfg, order, quiet)?;
    let mut weights = model.to_weights()?;
    weights.backbone.input = cfg.input;
    Ok(Trained { weights, history, windows: windows.len() })
}

/// Trains a classifier on every trial of `trials` (see [`train_predictor`]; windows `50 + 10`).
///
/// # Errors
/// A one-shot `cfg.horizon` ([`TrainError::OneShotClassifier`]), a class without windows, or see
/// [`train`].
pub fn train_classifier(
    trials: &[crate::data::Trial],
    stride: usize,
    init: Option<&ClassifierWeights<f32>>,
    cfg: &TrainConfig,
    order: BatchOrder<'_>,
    quiet: bool,
) -> Result<Trained<ClassifierWeights<f32>>, TrainError> {
    if cfg.horizon != Horizon::Rollout {
        return Err(TrainError::OneShotClassifier);
    }
    let windows = crate::data::windows(trials, WindowSpec { stride, ..WindowSpec::TRAIN });
    if let Some(class) = windows.class_counts().iter().position(|&count| count == 0).filter(|_| !windows.is_empty()) {
        return Err(TrainError::MissingClass { class, windows: windows.len() });
    }
    let model = classifier_model(cfg.seed, cfg.blocks, init)?;
    let history = train(&Net::Classifier(model.clone()), &windows, cfg, order, quiet)?;
    let mut weights = model.to_weights()?;
    weights.backbone.input = cfg.input;
    Ok(Trained { weights, history, windows: windows.len() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::synthetic::{SyntheticConfig, generate};

    /// A configuration whose `L_c` end effector is `ee`, seen in the world frame or, if
    /// `relative`, from the end effector.
    fn seen(ee: EndEffectorFrame, relative: bool) -> TrainConfig {
        let input = if relative { InputFrame::EndEffector } else { InputFrame::World };
        TrainConfig { end_effector: ee, input, ..TrainConfig::default() }
    }

    /// Without origins a batch is its windows as they are, bit for bit; with them (a classifier of
    /// the end effector's frame) every joint and the end effector are seen from the window's own
    /// end effector at its last input frame.
    #[test]
    fn a_batch_is_seen_from_its_origins() {
        let trials = generate(SyntheticConfig { trials: 1, ..SyntheticConfig::default() }).trials;
        let windows = crate::data::windows(&trials, WindowSpec::TRAIN);
        let (indices, reversed) = ([0usize, 7], [false, false]);
        let ee = EndEffectorFrame::LastInput;
        let world = host_batch(&windows, &indices, &reversed, &[], &seen(ee, false));
        let origins = windows.input_end_effectors();
        let relative = host_batch(&windows, &indices, &reversed, &[], &seen(ee, true));
        let input: Vec<f32> =
            indices.iter().flat_map(|&i| windows.frames(i)[..FRAMES_IN].as_flattened().to_vec()).collect();
        assert_eq!(world.inputs, input);
        for (k, &i) in indices.iter().enumerate() {
            let origin = origins[i];
            let frames = &relative.inputs[k * FRAMES_IN * FEATURES..(k + 1) * FRAMES_IN * FEATURES];
            for (n, (&v, &w)) in frames.iter().zip(&world.inputs[k * FRAMES_IN * FEATURES..]).enumerate() {
                assert_eq!(v, w - origin[n % 3]);
            }
            // The window's own end effector, seen from itself, is the origin.
            assert_eq!(&relative.end_effector[3 * k..3 * k + 3], &[0.0; 3]);
        }
    }

    /// A classifier of the gripper's path gets the batch of the end effector's frame with the left
    /// wrist's slot of every frame, input and target, holding the end effector in that frame
    /// (seen from the origin too), the input as `core` reads it.
    #[test]
    fn a_gripper_path_batch_holds_the_end_effector_in_the_left_wrists_slot() {
        let mut trials = generate(SyntheticConfig { trials: 1, ..SyntheticConfig::default() }).trials;
        for (t, e) in trials[0].end_effector.iter_mut().enumerate() {
            e[1] -= 0.02 * t as f32; // a gripper that moves
        }
        let windows = crate::data::windows(&trials, WindowSpec::TRAIN);
        let (indices, reversed) = ([3usize, 11], [false, false]);
        let relative = host_batch(&windows, &indices, &reversed, &[], &seen(EndEffectorFrame::LastInput, true));
        let cfg = TrainConfig { input: InputFrame::GripperPath, ..seen(EndEffectorFrame::LastInput, true) };
        let path = host_batch(&windows, &indices, &reversed, &[], &cfg);
        let slot = GRIPPER_PATH_COLUMNS;
        let frames = |values: &[f32]| values.chunks_exact(FEATURES).map(<[f32]>::to_vec).collect::<Vec<_>>();
        for (batch, (a, b)) in
            [(relative.inputs, path.inputs), (relative.targets, path.targets)].into_iter().enumerate()
        {
            let (a, b) = (frames(&a), frames(&b));
            let per_window = a.len() / indices.len();
            for (n, (a, b)) in a.iter().zip(&b).enumerate() {
                let (k, t) = (n / per_window, n % per_window + if batch == 0 { 0 } else { FRAMES_IN });
                let (i, origin) = (indices[k], windows.input_end_effectors()[indices[k]]);
                let ee = windows.end_effector_path(i)[t];
                assert_eq!(&b[slot.clone()], &[ee[0] - origin[0], ee[1] - origin[1], ee[2] - origin[2]], "{batch} {n}");
                assert_eq!((&a[..slot.start], &a[slot.end..]), (&b[..slot.start], &b[slot.end..]), "the other joints");
            }
        }
        assert_eq!(relative.end_effector, path.end_effector);
    }

    /// A window reversed in time is seen from the end effector of its new last input frame, the
    /// original frame `span − 50`, as `core` sees what it is given.
    #[test]
    fn a_reversed_window_is_seen_from_its_own_last_input_frame() {
        let mut trials = generate(SyntheticConfig { trials: 1, ..SyntheticConfig::default() }).trials;
        for (t, e) in trials[0].end_effector.iter_mut().enumerate() {
            e[0] += 0.01 * t as f32; // a robot hand that moves
        }
        let windows = crate::data::windows(&trials, WindowSpec::TRAIN);
        let (forward, backward) = (windows.input_end_effectors(), windows.reversed_input_end_effectors());
        let i = (0..windows.len()).find(|&i| forward[i] != backward[i]).expect("an end effector that moves");
        let ee = EndEffectorFrame::LastInput;
        let world = host_batch(&windows, &[i], &[true], &[], &seen(ee, false));
        let relative = host_batch(&windows, &[i], &[true], &[], &seen(ee, true));
        let origin = trials[0].end_effector[windows.starts()[i] + WindowSpec::TRAIN.span() - FRAMES_IN];
        assert_eq!(backward[i], origin);
        for (n, (&v, &w)) in relative.inputs.iter().zip(&world.inputs).enumerate() {
            assert_eq!(v, w - origin[n % 3]);
        }
    }

    /// Without the end effector's frame a moved window is exactly the move of the window: the
    /// origin is neither moved nor subtracted.
    #[test]
    fn a_moved_window_is_only_moved() {
        let trials = generate(SyntheticConfig { trials: 1, ..SyntheticConfig::default() }).trials;
        let windows = crate::data::windows(&trials, WindowSpec::TRAIN);
        let m = FloorMove::new(25.0, [0.4, -0.3]);
        let b = host_batch(&windows, &[5], &[false], &[m], &seen(EndEffectorFrame::LastTarget, false));
        let mut frames = windows.frames(5).to_vec();
        let mut effector = windows.end_effectors()[5];
        m.apply(&mut frames, &mut effector);
        assert_eq!(b.inputs, frames[..FRAMES_IN].as_flattened());
        assert_eq!(b.targets, frames[FRAMES_IN..].as_flattened());
        assert_eq!(b.end_effector, effector);
    }

    /// The cross-entropy's target is each window's label, or with [`ClassTarget::Share`] its share
    /// of label-1 frames, and the label stays the mode either way.
    #[test]
    fn the_class_target_is_the_label_or_the_share() {
        let trials = generate(SyntheticConfig { trials: 4, ..SyntheticConfig::default() }).trials;
        let mut trial = trials.into_iter().find(|t| t.intention.contains(&1)).expect("a non-collaborative trial");
        trial.intention.iter_mut().enumerate().for_each(|(t, l)| *l = u8::from(t >= 70)); // the release at frame 70
        let windows = crate::data::windows(&[trial], WindowSpec::TRAIN);
        let indices: Vec<usize> = (10..25).collect();
        let base = seen(EndEffectorFrame::LastTarget, false);
        let mode = host_batch(&windows, &indices, &[false; 15], &[], &base);
        let share = host_batch(
            &windows,
            &indices,
            &[false; 15],
            &[],
            &TrainConfig { class_target: ClassTarget::Share, ..base },
        );
        let labels: Vec<u32> = indices.iter().map(|&i| u32::from(windows.intentions()[i])).collect();
        assert_eq!((&mode.labels, &share.labels), (&labels, &labels));
        assert_eq!(mode.non_collaborative, labels.iter().map(|&l| l as f32).collect::<Vec<_>>());
        // window s holds target frames s + 50 .. s + 60, of which min(max(s − 10, 0), 10) are ≥ 70
        let shares: Vec<f32> = indices.iter().map(|&s| (s.saturating_sub(10).min(10)) as f32 / 10.0).collect();
        assert_eq!(share.non_collaborative, shares);
        assert!(shares.iter().any(|&q| q > 0.0 && q < 1.0));
    }
}
