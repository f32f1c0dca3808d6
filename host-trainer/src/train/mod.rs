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
//!
//! One file per concern: `config.rs` (the run's settings, the learning-rate schedule), `adam.rs`
//! (the optimiser), `batches.rs` (the sampler, the batch plan and a batch's tensors), `error.rs`;
//! this file holds the network being trained, the loss history and the loop.

mod adam;
mod batches;
mod config;
mod error;

use std::time::Instant;

use candle_core::{Device, Tensor, Var};
use indicatif::{ProgressBar, ProgressStyle};
use intentmotion_core::{ClassifierWeights, FEATURES, FRAMES_IN, Horizon, INTENTIONS, InputFrame, PredictorWeights};

use crate::augment::FloorMove;
use crate::data::{WindowSpec, Windows};
use crate::loss::{self, LossConfig, Normalisers, Targets, Terms};
use crate::model::{Classifier, Predictor};

pub use adam::{ADAM_EPS, Adam, BETA1, BETA2};
pub use batches::{BatchOrder, BatchPlan, BatchPlanError, write_gripper_path};
use batches::{Sampler, class_weights, host_batch, targets};
pub use config::{ClassTarget, ClassWeighting, EndEffectorFrame, TrainConfig, learning_rate};
pub use error::TrainError;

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
    use intentmotion_core::GRIPPER_PATH_COLUMNS;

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
