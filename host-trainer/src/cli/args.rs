//! The argument groups several subcommands share: where the trials come from ([`DataArgs`]),
//! the training recipe ([`RecipeArgs`]) and what to evaluate ([`EvalArgs`]).

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use intentmotion_core::{Horizon, InputFrame, PredictorWeights};
use intentmotion_trainer::augment::Augment;
use intentmotion_trainer::loss::LossConfig;
use intentmotion_trainer::train::{ClassTarget, ClassWeighting, EndEffectorFrame, TrainConfig};

use super::output::note;

/// Where the trials come from and which fold is held out.
#[derive(Args, Clone, Debug)]
pub struct DataArgs {
    /// A folder of trial CSVs (generic layout), or the authors' root with `--format iri`.
    #[arg(long, required_unless_present = "synthetic", conflicts_with = "synthetic")]
    pub data: Option<PathBuf>,
    /// Use the built-in synthetic handover trials instead of `--data`.
    #[arg(long)]
    pub synthetic: bool,
    /// Synthetic trials to generate (10 folds).
    #[arg(long, default_value_t = 200)]
    pub synthetic_trials: usize,
    /// Layout of `--data`.
    #[arg(long, value_enum, default_value_t = Format::Csv)]
    pub format: Format,
    /// `file,fold` CSV (generic layout; default: DIR/folds.csv or DIR/../folds.csv if present).
    #[arg(long)]
    pub folds: Option<PathBuf>,
    /// Hold this fold out (train: on the others; eval: on it).
    #[arg(long)]
    pub test_fold: Option<usize>,
    /// Leave these folds out altogether (comma-separated), e.g. `--exclude-folds 9 --test-fold 8`
    /// to cross-validate inside folds 0–8 without ever reading the final test fold 9.
    #[arg(long, value_delimiter = ',', value_name = "FOLDS")]
    pub exclude_folds: Vec<usize>,
}

/// What to evaluate and where the report goes.
#[derive(Args, Clone, Debug)]
pub struct EvalArgs {
    /// Predictor weight file (without it, only the baselines and the classifier are evaluated).
    #[arg(long)]
    pub predictor: Option<PathBuf>,
    /// Classifier weight file: intention accuracy / macro-F1, and the rollout with its labels.
    #[arg(long)]
    pub classifier: Option<PathBuf>,
    /// Write the JSON report here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write the markdown table here (it is printed too).
    #[arg(long)]
    pub markdown: Option<PathBuf>,
    /// Write PNG plots (error vs horizon, hand trajectories) into this folder.
    #[arg(long)]
    pub plots: Option<PathBuf>,
    /// Hand joint of the right-hand metrics.
    #[arg(long, default_value_t = intentmotion_core::RIGHT_WRIST, value_parser = parse_joint)]
    pub hand: usize,
    /// Frames between evaluation windows.
    #[arg(long, default_value_t = 1)]
    pub stride: usize,
    /// Threads.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Evaluate on int8 tables: an f32 file quantized exactly as `INTENTMOTION_WEIGHT_STORAGE=int8`
    /// quantizes it for the firmware, an int8 file (`export --int8`) as it is.
    #[arg(long)]
    pub int8: bool,
    /// Score the observed-window intention as a stream classifying every K-th frame sees it
    /// (`Session::with_classifier_every`): each window gets the label of the window ending at the
    /// last multiple of K frames into its trial, and the streamed verdict's timing
    /// (--intention-holds) holds each verdict for K frames. Needs --stride 1.
    #[arg(long, default_value_t = 1)]
    pub classifier_every: usize,
    /// With --classifier: stream every trial frame by frame through it and report the verdict's
    /// timing (detection delay against the labelled release, flips per trial) once per hold of the
    /// verdict filter (`VerdictFilter`: a new verdict counts after this many in a row; 1 = raw).
    #[arg(long, value_delimiter = ',', default_value = "1,2,3,5", value_name = "HOLDS")]
    pub intention_holds: Vec<u8>,
    /// Evaluate on the test trials moved rigidly on the floor, as a robot whose frame is turned by
    /// YAW degrees about the vertical axis (z) through the origin and shifted by DX, DY metres
    /// would see them (joints and end effector): how much the model depends on where the
    /// recording was made.
    #[arg(long, value_delimiter = ',', value_name = "YAW,DX,DY", allow_negative_numbers = true)]
    pub move_scene: Option<Vec<f32>>,
    /// Evaluate again on the test trials moved over a grid, yaw 0°, 30°, 90°, 180° about the
    /// vertical axis through the origin × shift (0, 0) and (1, −1) m (1.41 m), and print the
    /// errors of each cell beside the unmoved ones (in the JSON report as `move_grid`).
    #[arg(long, conflicts_with = "move_scene")]
    pub move_grid: bool,
}

/// Layout of `--data`.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Format {
    /// Generic CSV layout (`t`, 27 joints, `ree_x..z`, `intention`).
    Csv,
    /// The authors' `S<k>/<scenario>/*.txt` layout; subjects are the folds.
    Iri,
}

/// The training recipe: `--recipe` sets the defaults (the best measured one unless `--recipe
/// paper` or `simlpe`), every other flag overrides its own setting.
#[derive(Args, Clone, Debug)]
pub struct RecipeArgs {
    /// The model to train: a `predictor`, or the intention `classifier` (L_re + L_v + cross-entropy).
    #[arg(long, value_enum, default_value_t = ModelArg::Predictor)]
    pub model: ModelArg,
    /// Frames one forward pass is trained to predict: 10 (the paper; 25 by a 3-step rollout) or 25
    /// (one-shot: a 25-frame prediction is one forward pass). Predictors only; default: the
    /// recipe's (25 for `intentmotion`, 10 for `paper` and `simlpe`), or the horizon of the
    /// --init file, which fine-tuning keeps.
    #[arg(long, value_name = "FRAMES", value_parser = parse_horizon)]
    pub horizon: Option<Horizon>,
    /// Residual blocks of the fresh model's backbone, 1 to 48. Default: the recipe's
    /// (`intentmotion`: 12 for the classifier and 12 for the predictor, chosen by
    /// cross-validation for the microcontroller's cycle budget; 48, the paper's, for `paper` and
    /// `simlpe`). Fine-tuning keeps the depth of the --init file.
    #[arg(long, value_parser = parse_blocks, conflicts_with = "init")]
    pub blocks: Option<usize>,
    /// Recipe: `intentmotion` (the best measured by cross-validation: embedding, L_re + L_v + L_rer +
    /// L_vr, a warm-up over 5 % of the iterations, no reversed windows, each window seen from the
    /// end effector turned to the person; its classifier with a decision offset of 0.5), `paper`
    /// (as the paper trains it: all five losses, no warm-up, reversed windows, no offset, in the
    /// world frame; `full` is its former name) or `simlpe` (the paper's siMLPe: no embedding,
    /// L_re + L_v, no warm-up).
    #[arg(long, value_enum, default_value_t = Recipe::IntentMotion)]
    pub recipe: Recipe,
    /// Override the recipe's loss terms: comma-separated from re, v, rer, vr, c; `none` alone (a
    /// classifier only) trains on the cross-entropy alone.
    #[arg(long, value_delimiter = ',')]
    pub losses: Option<Vec<LossTerm>>,
    /// Override the recipe's intention embedding.
    #[arg(long)]
    pub embedding: Option<bool>,
    /// L_c's reach term only where the true last hand is within this many metres of the end
    /// effector (default: everywhere, the paper's; needs L_c in the run: `--recipe paper`, or c
    /// in `--losses`).
    #[arg(long, value_name = "METRES", value_parser = parse_gate)]
    pub reach_gate: Option<f32>,
    /// Hand joint of L_rer / L_vr / L_c (9-joint order; the authors' code uses 5).
    #[arg(long, default_value_t = intentmotion_core::RIGHT_WRIST, value_parser = parse_joint)]
    pub hand: usize,
    /// The frame whose end effector L_c measures the hand against: `target` (the last predicted
    /// frame's, the paper) or `input` (the last observed frame's).
    #[arg(long, value_enum, default_value_t = EeFrame::Target)]
    pub lc_end_effector: EeFrame,
    /// Classifier cross-entropy class weights.
    #[arg(long, value_enum, default_value_t = ClassWeights::None)]
    pub class_weights: ClassWeights,
    /// Classifier only: the cross-entropy's target for a window: `mode` (its label, the mode of the
    /// 10 frames after it: the paper's) or `share` (the share of those frames past the release, a
    /// soft target that teaches the release's timing). Default: the recipe's.
    #[arg(long, value_enum)]
    pub class_target: Option<ClassTargetArg>,
    /// Classifier only: added to the non-collaborative logit's bias after training, so the verdict
    /// turns when p(non-collaborative) > 1 / (1 + e^offset) (0.38 for 0.5) instead of 0.5.
    /// Default: the recipe's (0.5 for `intentmotion`, chosen by cross-validation on folds 0–7,
    /// validated on 8, README; 0, the trained bias, for `paper` and `simlpe`).
    #[arg(long, value_name = "LOGIT")]
    pub intention_offset: Option<f32>,
    /// The frame the model sees each window in: `world` (the tracker's, the paper's),
    /// `end-effector` (every joint minus the end effector at the window's last frame; the robot
    /// then sends its end effector with the frames) or, for a classifier, `gripper-path` (the
    /// same, with the end effector's path over the window in the left wrist's slot; the robot
    /// sends its end effector with every frame) or `body` (the person's own: every joint minus
    /// the pelvis at the window's last frame, turned about the vertical axis to the person's
    /// heading; the same answer wherever the handover happens on the floor) or
    /// `end-effector-body` (every joint minus the end effector, turned to the person's heading:
    /// the relation to the robot and the same answer anywhere on the floor). Default: the recipe's (`intentmotion`:
    /// `end-effector-body` for both models, docs/results.md; `world` for `paper` and `simlpe`).
    #[arg(long, value_enum)]
    pub input_frame: Option<FrameArg>,
    /// Iterations.
    #[arg(long, default_value_t = 5000)]
    pub iters: usize,
    /// Batch size.
    #[arg(long, default_value_t = 256)]
    pub batch: usize,
    /// Peak learning rate (at iteration 0, or after --warmup; cosine-annealed to --lr-min).
    #[arg(long, default_value_t = 1e-2)]
    pub lr: f64,
    /// Final learning rate.
    #[arg(long, default_value_t = 1e-5)]
    pub lr_min: f64,
    /// Linear learning-rate warm-up over this many iterations (0: none, the paper's). Default: the
    /// recipe's (`--iters` / 20 for `intentmotion`, 0 for `paper`, `simlpe` and the classifier).
    #[arg(long)]
    pub warmup: Option<usize>,
    /// Adam L2 weight decay.
    #[arg(long, default_value_t = 1e-4)]
    pub weight_decay: f32,
    /// Probability of reversing a training window in time (unused with --batch-order). Default: the
    /// recipe's (0.5, the paper's; 0 for `intentmotion`, docs/training.md).
    #[arg(long)]
    pub reverse: Option<f64>,
    /// Floor-plane augmentation: rotate each training window (and its end effector) about the
    /// vertical axis (z) through its pelvis by up to this many degrees either way (0: none).
    #[arg(long, default_value_t = 0.0, value_name = "DEG")]
    pub augment_yaw: f32,
    /// Floor-plane augmentation: shift each training window along x and along y by up to this many
    /// metres either way (0: none).
    #[arg(long, default_value_t = 0.0, value_name = "M")]
    pub augment_shift: f32,
    /// Seed of the initial weights (unless --init) and of the batch order (unless --batch-order).
    #[arg(long, default_value_t = 888)]
    pub seed: u64,
    /// Frames between training windows.
    #[arg(long, default_value_t = 1)]
    pub stride: usize,
    /// Threads (each computes a shard of every batch).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Start from this weight file instead of the siMLPe initialisation (fine-tuning).
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// `--recipe`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Recipe {
    /// IntentMotion (intention embedding, L_re + L_v + L_rer + L_vr; without the paper's L_c) with
    /// a learning-rate warm-up over 5 % of the iterations (250 of 5000): the best measured by
    /// cross-validation (folds 0–7, validated on 8).
    #[value(name = "intentmotion")]
    IntentMotion,
    /// IntentMotion as the paper trains it (no warm-up, all five losses; a classifier on reversed
    /// windows, without a decision offset).
    #[value(alias = "full")]
    Paper,
    /// siMLPe as the paper trains it: no embedding, L_re + L_v, no warm-up.
    Simlpe,
}

impl Recipe {
    /// The recipe's learning-rate warm-up for a run of `iters` iterations: 5 % of them for an
    /// `intentmotion` predictor (250 of the paper's 5000), none for the paper's recipes and for
    /// every classifier (the warm-up did not change its cross-validated macro-F1: 0.810 against
    /// 0.807, README).
    pub const fn warmup(self, iters: usize, classifier: bool) -> usize {
        match (self, classifier) {
            (Self::IntentMotion, false) => iters / 20,
            _ => 0,
        }
    }

    /// Whether the recipe's predictor has the intention embedding.
    pub const fn intentmotion(self) -> bool {
        !matches!(self, Self::Simlpe)
    }

    /// The probability of reversing a training window in time: the paper's 0.5, but 0 for the
    /// `intentmotion` recipe. A reversed window keeps its label, so the paper's classifier also
    /// learns retreats played backwards as "non-collaborative"; and seen from the end effector
    /// turned to the person, a window played backwards is a person walking backwards. Without
    /// them the cross-validated macro-F1 and the predictor's errors improved on both tracks
    /// (docs/results.md).
    pub const fn reverse(self) -> f64 {
        match self {
            Self::IntentMotion => 0.0,
            Self::Paper | Self::Simlpe => 0.5,
        }
    }

    /// The classifier's decision offset (`--intention-offset`): 0.5 for `intentmotion`, chosen by
    /// cross-validation; 0 (the trained bias) for the paper's recipes.
    pub const fn intention_offset(self) -> f32 {
        match self {
            Self::IntentMotion => 0.5,
            Self::Paper | Self::Simlpe => 0.0,
        }
    }

    /// The classifier's cross-entropy target: the paper's (the window's label) for every recipe.
    /// The soft target (`--class-target share`) was measured on cross-validation and not kept: it
    /// gained on one track and fold and lost on another (README).
    pub const fn class_target(self) -> ClassTarget {
        ClassTarget::Mode
    }

    /// The frame the recipe's models see their windows in: for both `intentmotion` models the
    /// end effector's, turned to the person's heading: the same answer for a scene turned or moved
    /// anywhere on the floor (docs/results.md, "Input frame turned to the person"). On CV fold 8
    /// against the world frame the predictor's body / hand error is +0.4 % / −1.4 % (giver) and
    /// +0.6 % / +2.6 % (receiver), where the world frame's is +28 % to +56 % turned by 30°; the
    /// classifier's macro-F1 against the end effector's unturned frame is equal (giver) and −0.013
    /// (receiver), where the unturned one's falls to 0.18 and 0.57 turned by 180°. The world for
    /// the paper's recipes.
    pub const fn input(self) -> InputFrame {
        match self {
            Self::IntentMotion => InputFrame::EndEffectorBody,
            Self::Paper | Self::Simlpe => InputFrame::World,
        }
    }

    /// The recipe's frames per forward pass: one-shot (25) for an `intentmotion` predictor
    /// (cross-validated against the 3-step rollout; one forward pass instead of three on the
    /// microcontroller), the paper's 10 for `paper` and `simlpe` and for every classifier (its
    /// head pools DCT rows 0..10).
    pub const fn horizon(self, classifier: bool) -> Horizon {
        match (self, classifier) {
            (Self::IntentMotion, false) => Horizon::OneShot,
            _ => Horizon::Rollout,
        }
    }

    /// The recipe's backbone depth: [`INTENTMOTION_BLOCKS`] for both `intentmotion` models, the
    /// paper's 48 for `paper` and `simlpe`.
    pub const fn blocks(self) -> usize {
        match self {
            Self::IntentMotion => INTENTMOTION_BLOCKS,
            Self::Paper | Self::Simlpe => intentmotion_core::BLOCKS,
        }
    }

    /// The recipe's predictor loss terms. `intentmotion` leaves out L_c: on cross-validation it
    /// cost accuracy on both tracks (full length, fold 8: receiver −7 % / −12 % body / hand
    /// without it, giver −4 % / −11 %; the giver screening over 3 seeds: +7 % / +18 % with it).
    pub const fn losses(self) -> LossConfig {
        match self {
            Self::IntentMotion => LossConfig { c: false, ..LossConfig::FULL },
            Self::Paper => LossConfig::FULL,
            Self::Simlpe => LossConfig::SIMLPE,
        }
    }
}

/// The `intentmotion` recipe's depth of both models: 12 blocks. The 12-block classifier
/// matched the 48-block one on cross-validation; the predictor's depth study (folds 0–7,
/// validated on 8, 2 seeds, both tracks) is in the results document. A quarter of the paper's
/// 48 blocks is what lets a 25-frame pipeline command run on every frame of a 30 Hz stream on an
/// STM32F405.
pub const INTENTMOTION_BLOCKS: usize = 12;

/// One of `--losses`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum LossTerm {
    Re,
    V,
    Rer,
    Vr,
    C,
    /// No motion term: a classifier trained on its cross-entropy alone (a predictor refuses it).
    None,
}

/// `--input-frame`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum FrameArg {
    World,
    EndEffector,
    GripperPath,
    Body,
    EndEffectorBody,
}

/// `train --model`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ModelArg {
    /// A motion predictor.
    Predictor,
    /// The intention classifier.
    Classifier,
}

/// `--lc-end-effector`.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum EeFrame {
    Target,
    Input,
}

/// `--class-target`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ClassTargetArg {
    Mode,
    Share,
}

/// `--class-weights`.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ClassWeights {
    None,
    Balanced,
}

/// `--blocks`: 1 to [`intentmotion_core::BLOCKS`].
pub fn parse_blocks(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if (1..=intentmotion_core::BLOCKS).contains(&n) => Ok(n),
        _ => Err(format!("blocks must be 1..={}, not {s:?}", intentmotion_core::BLOCKS)),
    }
}

/// `--reach-gate`: a positive, finite distance in metres.
pub fn parse_gate(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(m) if m.is_finite() && m > 0.0 => Ok(m),
        _ => Err(format!("a reach gate is a positive distance in metres, not {s:?}")),
    }
}

/// `--end-effector`: a point `X,Y,Z` in metres.
pub fn parse_point(s: &str) -> Result<[f32; 3], String> {
    let values: Vec<f32> =
        s.split(',').map(|v| v.trim().parse::<f32>()).collect::<Result<_, _>>().map_err(|e| format!("{s:?}: {e}"))?;
    values.try_into().map_err(|_| format!("expected X,Y,Z (3 numbers, metres), not {s:?}"))
}

/// A model's `error` on a window, naming its weight `file` and the flag that gives the end
/// effector.
pub fn end_effector_error(file: &std::path::Path, error: intentmotion_core::EndEffectorError) -> String {
    let give = match error {
        intentmotion_core::EndEffectorError::NoEndEffectorPath => "a window CSV of 30 values per row",
        _ => "--end-effector X,Y,Z",
    };
    format!("{}: {error} ({give})", file.display())
}

/// What `predict` and `classify` know of the end effector: `--end-effector`, or the path of a window
/// CSV whose rows carry it (and its last row's point); not both, so that every model sees the
/// window from the same point.
///
/// # Errors
/// `--end-effector` given with such a window.
pub fn end_effector_of(
    csv: &intentmotion_trainer::model_file::WindowCsv,
    given: Option<[f32; 3]>,
) -> Result<intentmotion_core::EndEffector<'_>, String> {
    match (&csv.end_effector_path, given) {
        (Some(_), Some(_)) => {
            Err("the window's rows carry the end effector (30 values): leave out --end-effector".into())
        }
        (Some(path), None) => Ok(intentmotion_core::EndEffector::path(path)),
        (None, given) => Ok(intentmotion_core::EndEffector::at(given)),
    }
}

/// `--hand`: a joint index `0..9`.
pub fn parse_joint(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(j) if j < intentmotion_core::JOINTS => Ok(j),
        _ => Err(format!(
            "joint must be 0..{} (9-joint order, 6 = right wrist), not {s:?}",
            intentmotion_core::JOINTS - 1
        )),
    }
}

/// `--horizon`: `10` ([`Horizon::Rollout`]) or `25` ([`Horizon::OneShot`]).
pub fn parse_horizon(s: &str) -> Result<Horizon, String> {
    [Horizon::Rollout, Horizon::OneShot].into_iter().find(|h| s == h.frames().to_string()).ok_or_else(|| {
        format!("horizon must be 10 (the paper's, 25 frames by a 3-step rollout) or 25 (one-shot), not {s:?}")
    })
}

impl RecipeArgs {
    /// `--model classifier`.
    pub fn is_classifier(&self) -> bool {
        self.model == ModelArg::Classifier
    }

    /// Flags that contradict each other, refused before anything is read or trained.
    ///
    /// # Errors
    /// A classifier with `--horizon 25`, `--losses none` with another term, or `--reach-gate` without L_c.
    pub fn check(&self) -> Result<(), String> {
        if self.is_classifier() && self.horizon == Some(Horizon::OneShot) {
            return Err("--horizon 25 trains a one-shot predictor; the classifier predicts 10 frames per forward \
                        pass (its head pools DCT rows 0..10): leave out --horizon or --classifier"
                .into());
        }
        if self.losses.as_ref().is_some_and(|terms| terms.contains(&LossTerm::None) && terms.len() > 1) {
            return Err("--losses none trains on the cross-entropy alone: give it no other term".into());
        }
        if self.reach_gate.is_some() && !self.config().losses.c {
            return Err("--reach-gate gates L_c's reach term, and this run has no L_c: add c to --losses".into());
        }
        Ok(())
    }

    /// The library's training configuration of these arguments (horizon: `--horizon`, else the
    /// recipe's; see [`RecipeArgs::predictor_horizon`] for fine-tuning).
    pub fn config(&self) -> TrainConfig {
        let mut losses = if self.is_classifier() { LossConfig::SIMLPE } else { self.recipe.losses() };
        if let Some(terms) = &self.losses {
            losses = LossConfig {
                re: terms.contains(&LossTerm::Re),
                v: terms.contains(&LossTerm::V),
                rer: terms.contains(&LossTerm::Rer),
                vr: terms.contains(&LossTerm::Vr),
                c: terms.contains(&LossTerm::C),
                ..losses
            };
        }
        losses.hand = self.hand;
        losses.reach_gate = self.reach_gate;
        TrainConfig {
            iters: self.iters,
            batch: self.batch,
            lr_max: self.lr,
            lr_min: self.lr_min,
            warmup: self.warmup.unwrap_or(self.recipe.warmup(self.iters, self.is_classifier())),
            weight_decay: self.weight_decay,
            seed: self.seed,
            reverse_p: self.reverse.unwrap_or(self.recipe.reverse()),
            losses,
            end_effector: match self.lc_end_effector {
                EeFrame::Target => EndEffectorFrame::LastTarget,
                EeFrame::Input => EndEffectorFrame::LastInput,
            },
            class_weighting: match self.class_weights {
                ClassWeights::None => ClassWeighting::None,
                ClassWeights::Balanced => ClassWeighting::Balanced,
            },
            class_target: match self.class_target {
                None => self.recipe.class_target(),
                Some(ClassTargetArg::Mode) => ClassTarget::Mode,
                Some(ClassTargetArg::Share) => ClassTarget::Share,
            },
            input: match self.input_frame {
                None => self.recipe.input(),
                Some(FrameArg::World) => InputFrame::World,
                Some(FrameArg::EndEffector) => InputFrame::EndEffector,
                Some(FrameArg::GripperPath) => InputFrame::GripperPath,
                Some(FrameArg::Body) => InputFrame::Body,
                Some(FrameArg::EndEffectorBody) => InputFrame::EndEffectorBody,
            },
            threads: self.threads,
            horizon: self.horizon.unwrap_or(self.recipe.horizon(self.is_classifier())),
            blocks: self.blocks.unwrap_or(self.recipe.blocks()),
            augment: Augment { yaw_deg: self.augment_yaw, shift_m: self.augment_shift },
        }
    }

    /// The horizon of a predictor trained from `init` (the `--init` file, if any): `--horizon`,
    /// else `init`'s (fine-tuning keeps it), else the recipe's.
    ///
    /// # Errors
    /// A `--horizon` other than `init`'s, naming both.
    pub fn predictor_horizon(&self, init: Option<&PredictorWeights<f32>>) -> Result<Horizon, String> {
        match (self.horizon, init) {
            (Some(asked), Some(w)) if asked != w.horizon => Err(format!(
                "--horizon {} disagrees with --init {}, which predicts {} frames per forward pass: fine-tuning keeps \
                 the horizon (leave out --horizon, or pass --horizon {})",
                asked.frames(),
                self.init.as_deref().map(|p| p.display().to_string()).unwrap_or_default(),
                w.horizon.frames(),
                w.horizon.frames()
            )),
            (Some(asked), _) => Ok(asked),
            (None, Some(w)) => Ok(w.horizon),
            (None, None) => Ok(self.recipe.horizon(self.is_classifier())),
        }
    }

    /// The weight file's note of a run trained with `cfg` (these arguments' configuration, with
    /// the horizon settled) on the trials `data` describes: what `eval` prints about the model.
    pub fn note(&self, cfg: &TrainConfig, data: &str) -> String {
        let recipe = self.recipe.to_possible_value().map(|v| v.get_name().to_string()).unwrap_or_default();
        let what = if self.is_classifier() {
            format!("--model classifier --recipe {recipe}")
        } else {
            format!("--recipe {recipe}, embedding {}", if self.conditioned() { "on" } else { "off" })
        };
        let init = self.init.as_deref().map_or("none".to_string(), |p| p.display().to_string());
        let offset = if self.is_classifier() {
            format!("; intention offset {}", self.intention_offset())
        } else {
            String::new()
        };
        note(&format!("train {what}: {}{offset}; init {init}; data {data}", cfg.summary(self.is_classifier())))
    }

    /// The classifier's decision offset: `--intention-offset`, else the recipe's.
    pub fn intention_offset(&self) -> f32 {
        self.intention_offset.unwrap_or(self.recipe.intention_offset())
    }

    /// Whether the predictor has an intention embedding (`--embedding`, else the recipe's).
    pub fn conditioned(&self) -> bool {
        self.embedding.unwrap_or(self.recipe.intentmotion())
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        recipe: RecipeArgs,
    }

    fn recipe(flags: &[&str]) -> RecipeArgs {
        Cli::parse_from(std::iter::once("train").chain(flags.iter().copied())).recipe
    }

    /// No flag: IntentMotion with the warm-up; `--recipe paper` (or its old name `full`): the
    /// paper's exactly; `simlpe`: no embedding, L_re + L_v; each flag overrides its own setting.
    #[test]
    fn the_default_is_the_measured_best_and_paper_is_one_flag_away() {
        let default = recipe(&[]);
        let cfg = default.config();
        let without_c = LossConfig { c: false, ..LossConfig::FULL };
        assert_eq!((cfg.warmup, cfg.losses, default.conditioned()), (250, without_c, true));
        for name in ["paper", "full"] {
            let paper = recipe(&["--recipe", name]);
            let cfg = paper.config();
            assert_eq!((cfg.warmup, cfg.losses, paper.conditioned()), (0, LossConfig::FULL, true), "{name}");
        }
        let simlpe = recipe(&["--recipe", "simlpe"]);
        let cfg = simlpe.config();
        assert_eq!((cfg.warmup, cfg.losses, simlpe.conditioned()), (0, LossConfig::SIMLPE, false));
        // the warm-up is 5 % of the iterations, and its own flag overrides it
        assert_eq!(recipe(&["--iters", "600"]).config().warmup, 30);
        assert_eq!(recipe(&["--warmup", "7"]).config().warmup, 7);
        assert_eq!(recipe(&["--recipe", "paper", "--warmup", "250"]).config().warmup, 250);
        // the classifier keeps the paper's schedule unless asked
        assert_eq!(recipe(&["--model", "classifier"]).config().warmup, 0);
        assert_eq!(recipe(&["--model", "classifier", "--warmup", "100"]).config().warmup, 100);
        // windows are reversed as in the paper, but not by the default recipe; the decision
        // offset is the default recipe's alone; each flag overrides it
        assert_eq!((recipe(&[]).config().reverse_p, recipe(&["--model", "classifier"]).config().reverse_p), (0.0, 0.0));
        assert_eq!(recipe(&["--recipe", "paper"]).config().reverse_p, 0.5);
        for paper in [
            recipe(&["--model", "classifier", "--recipe", "paper"]),
            recipe(&["--model", "classifier", "--recipe", "simlpe"]),
        ] {
            assert_eq!((paper.config().reverse_p, paper.intention_offset()), (0.5, 0.0));
        }
        assert_eq!(recipe(&["--model", "classifier"]).intention_offset(), 0.5);
        let asked = recipe(&["--model", "classifier", "--reverse", "0.25", "--intention-offset", "1"]);
        assert_eq!((asked.config().reverse_p, asked.intention_offset()), (0.25, 1.0));
        // the default recipe's models see their windows from the end effector turned to the person, the paper's in the world frame
        assert_eq!(recipe(&["--model", "classifier"]).config().input, InputFrame::EndEffectorBody);
        assert_eq!(recipe(&["--model", "classifier", "--recipe", "paper"]).config().input, InputFrame::World);
        assert_eq!(recipe(&[]).config().input, InputFrame::EndEffectorBody);
        assert_eq!(recipe(&["--recipe", "paper"]).config().input, InputFrame::World);
        assert_eq!(recipe(&["--input-frame", "body"]).config().input, InputFrame::Body);
        let world = recipe(&["--model", "classifier", "--input-frame", "world"]);
        assert_eq!(world.config().input, InputFrame::World);
        assert_eq!(recipe(&["--input-frame", "end-effector"]).config().input, InputFrame::EndEffector);
        let path = recipe(&["--model", "classifier", "--input-frame", "gripper-path"]);
        assert_eq!(path.config().input, InputFrame::GripperPath);
        // Contradicting flags are refused; the same flags apart are not.
        for bad in [
            &["--model", "classifier", "--horizon", "25"][..],
            &["--losses", "none,re"],
            &["--reach-gate", "0.4"],
            &["--losses", "re,v", "--reach-gate", "0.4"],
        ] {
            assert!(recipe(bad).check().is_err(), "{bad:?}");
        }
        for good in [
            &["--horizon", "25"][..],
            &["--model", "classifier", "--losses", "none"],
            &["--recipe", "paper", "--reach-gate", "0.4"],
        ] {
            assert_eq!(recipe(good).check(), Ok(()), "{good:?}");
        }
        // the cross-entropy's target is the label unless asked; `--losses none` leaves the classifier its
        // cross-entropy alone
        assert_eq!(recipe(&["--model", "classifier"]).config().class_target, ClassTarget::Mode);
        assert_eq!(
            recipe(&["--model", "classifier", "--class-target", "share"]).config().class_target,
            ClassTarget::Share
        );
        let alone = recipe(&["--model", "classifier", "--losses", "none"]).config().losses;
        assert!(!(alone.re || alone.v || alone.rer || alone.vr || alone.c), "{alone}");
    }

    /// `train` without flags trains the shape that ships and that the firmware is measured with:
    /// a one-shot 12-block predictor and a 12-block classifier; the paper's recipes keep the
    /// paper's 10 frames and 48 blocks; each flag overrides its own setting.
    #[test]
    fn no_flags_train_the_shipped_shape() {
        let shape = |flags: &[&str]| {
            let cfg = recipe(flags).config();
            (cfg.horizon, cfg.blocks)
        };
        assert_eq!(shape(&[]), (Horizon::OneShot, 12));
        assert_eq!(shape(&["--model", "classifier"]), (Horizon::Rollout, 12));
        assert_eq!(recipe(&[]).predictor_horizon(None), Ok(Horizon::OneShot));
        assert_eq!(recipe(&["--model", "classifier"]).check(), Ok(()));
        for paper in ["paper", "simlpe"] {
            assert_eq!(shape(&["--recipe", paper]), (Horizon::Rollout, intentmotion_core::BLOCKS), "{paper}");
            assert_eq!(
                shape(&["--recipe", paper, "--model", "classifier"]),
                (Horizon::Rollout, intentmotion_core::BLOCKS)
            );
        }
        assert_eq!(shape(&["--horizon", "10", "--blocks", "48"]), (Horizon::Rollout, 48));
        assert_eq!(shape(&["--recipe", "paper", "--horizon", "25", "--blocks", "6"]), (Horizon::OneShot, 6));
    }

    #[test]
    fn the_note_names_the_recipe_and_every_setting() {
        let default = recipe(&["--seed", "3"]);
        let note = default.note(&default.config(), "receiver: 900 trials");
        for part in ["train --recipe intentmotion, embedding on", "losses re+v+rer+vr, hand 6", "warm-up 250", "seed 3"]
        {
            assert!(note.contains(part), "{part:?} not in {note:?}");
        }
        assert!(note.ends_with("init none; data receiver: 900 trials"), "{note}");
        assert!(!note.contains("augment"), "{note}");
        let moved = recipe(&["--augment-yaw", "30", "--augment-shift", "0.5"]);
        assert!(moved.note(&moved.config(), "d").contains("reverse 0, augment ±30° ±0.5 m, seed 888"));
        let paper = recipe(&["--recipe", "full"]);
        assert!(paper.note(&paper.config(), "d").contains("--recipe paper, embedding on: losses re+v+rer+vr+c"));
        let simlpe = recipe(&["--recipe", "simlpe", "--losses", "re"]);
        assert!(simlpe.note(&simlpe.config(), "d").contains("--recipe simlpe, embedding off: losses re, hand 6"));
        let classifier = recipe(&["--model", "classifier", "--class-weights", "balanced"]);
        let note = classifier.note(&classifier.config(), "d");
        assert!(note.contains(
            "train --model classifier --recipe intentmotion: losses re+v, hand 6 + cross-entropy (class weights Balanced, \
             target Mode); input end-effector"
        ));
        assert!(note.contains("reverse 0, seed 888"), "{note}");
        assert!(note.contains("; intention offset 0.5; init none"), "{note}");
        assert!(!note.contains("horizon"), "{note}");
    }
}
