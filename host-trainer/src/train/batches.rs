//! The batches: epoch-shuffled window indices and reversal coins ([`BatchOrder`], [`BatchPlan`]),
//! and a batch's inputs and targets as the model sees them (its input frame, augmentation, class
//! weights).

use std::fmt;

use candle_core::{Device, Tensor};
use intentmotion_core::backbone::HEADING_FRAMES;
use intentmotion_core::heading::{Heading, pelvis};
use intentmotion_core::{FEATURES, FRAMES_IN, Frame, GRIPPER_PATH_COLUMNS, INTENTIONS, InputFrame};
use rand::Rng;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::augment::FloorMove;
use crate::data::Windows;
use crate::loss::{Normalisers, Targets};

use super::{ClassTarget, ClassWeighting, EndEffectorFrame, TrainConfig, TrainError};

/// Epoch-shuffled window indices and the reversal coins, from one seeded generator.
pub(super) struct Sampler {
    pub(super) rng: ChaCha8Rng,
    pub(super) order: Vec<usize>,
    pub(super) next: usize,
}

impl Sampler {
    pub(super) fn new(seed: u64, n: usize) -> Self {
        // A separate stream from the weight init's (which uses `seed` directly).
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(1);
        Self { rng, order: (0..n).collect(), next: n }
    }

    pub(super) fn batch(&mut self, size: usize) -> Vec<usize> {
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

    pub(super) fn coin(&mut self, p: f64) -> bool {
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
    pub(super) fn iteration(&self, i: usize) -> (&[usize], &[bool]) {
        let range = (i * self.batch).min(self.indices.len())..((i + 1) * self.batch).min(self.indices.len());
        (&self.indices[range.clone()], &self.reversed[range])
    }

    /// Checks the plan covers `cfg`'s iterations at its batch size, within `windows` windows.
    pub(super) fn check(&self, cfg: &TrainConfig, windows: usize) -> Result<(), TrainError> {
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
pub(super) struct HostBatch {
    pub(super) inputs: Vec<f32>,
    pub(super) targets: Vec<f32>,
    /// `H`, target frames per window.
    pub(super) target_frames: usize,
    pub(super) end_effector: Vec<f32>,
    pub(super) labels: Vec<u32>,
    /// The cross-entropy's target `p(non-collaborative)` per window (see [`ClassTarget`]).
    pub(super) non_collaborative: Vec<f32>,
}

/// The batch of windows `indices`, each reversed where `reversed` says, moved by its `moves`
/// entry (`moves` empty: none is moved) and, for a model of [`InputFrame::EndEffector`], seen
/// from the end effector at its last input frame (after the reversal and the move; every joint
/// and the end effector minus it). For one of [`InputFrame::GripperPath`], the left wrist's slot
/// of every frame first holds the end effector in that frame (before the reversal and the move:
/// it moves with the scene), as `core` reads it. For one of [`InputFrame::Body`], every point of
/// the window (input and target frames, end effector) is seen from the pelvis of its last input
/// frame and turned to the person's heading there, by `core`'s own [`Heading`].
pub(super) fn host_batch(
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
pub(super) fn class_weights(windows: &Windows, weighting: ClassWeighting) -> [f32; INTENTIONS] {
    match weighting {
        ClassWeighting::None => [1.0; INTENTIONS],
        ClassWeighting::Balanced => {
            let counts = windows.class_counts();
            let n = windows.len() as f32;
            counts.map(|c| if c == 0 { 0.0 } else { n / (INTENTIONS as f32 * c as f32) })
        }
    }
}

pub(super) fn targets(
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
