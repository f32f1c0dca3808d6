//! Fixed-size training / evaluation windows cut from trials.
//!
//! A window starting at frame `s` of a trial holds the `input` frames `s..s + input` and the
//! `target` frames after them. Its intention label is the **mode of the labels of the first
//! `min(10, target)` target frames, with a tie counting as 0** (collaborative). This is the rule
//! of the `dhd-handover` reference baselines: for 50 + 10 windows it is the mode of the last 10
//! frames, for 50 + 25 windows the mode of the first 10 target frames. A window with `target = 0`
//! is labelled 0. Its *share* is the fraction of those frames labelled 1 (the soft target of
//! `--class-target share`: the labels are monotone, so it says how many of the 10 frames lie past
//! the release). Each window records the end effector at its last frame and at its last input
//! frame.
//!
//! [`Windows`] keeps one copy of the trials' frames, concatenated, and per window the offset of
//! its first frame: a window's input and target frames are then contiguous slices of that buffer
//! (`input(i)` and `target(i)` are adjacent, `frames(i)` spans both), without the `span`-fold
//! duplication that copying every stride-1 window would cost (50 + 10 windows of all 900
//! `dhd-handover` trials: 12 MB instead of 340 MB). [`Windows::gather`] copies a batch into flat
//! buffers. `&[Frame]` flattens to `&[f32]` with `as_flattened()`.

use intentmotion_core::Horizon;
use intentmotion_core::dims::{FEATURES, FRAMES_IN, Frame, ROLLOUT_FRAMES};

use super::Trial;

/// Target frames whose labels decide a window's intention.
pub const LABEL_FRAMES: usize = 10;

/// Window shape: `input` observed frames, `target` frames to predict, a new window every
/// `stride` frames (a stride of 0 is taken as 1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WindowSpec {
    /// Observed frames ([`FRAMES_IN`]).
    pub input: usize,
    /// Predicted frames: the model's horizon `H` (10 or 25) for training, [`ROLLOUT_FRAMES`] for
    /// evaluation.
    pub target: usize,
    /// Frames between the starts of consecutive windows.
    pub stride: usize,
}

impl WindowSpec {
    /// Training windows of the paper's 10-frame predictor (and the classifier): 50 in, 10 out,
    /// stride 1.
    pub const TRAIN: Self = Self::train(Horizon::Rollout);
    /// Evaluation windows: 50 in, 25 out (the rollout), stride 1.
    pub const EVAL: Self = Self { input: FRAMES_IN, target: ROLLOUT_FRAMES, stride: 1 };

    /// Training windows of a model that predicts `horizon.frames()` (`H`) frames per forward
    /// pass: 50 in, `H` out, stride 1.
    pub const fn train(horizon: Horizon) -> Self {
        Self { input: FRAMES_IN, target: horizon.frames(), stride: 1 }
    }

    /// Frames a window spans (`input + target`).
    pub fn span(&self) -> usize {
        self.input + self.target
    }

    /// Windows cut from a trial of `len` frames.
    pub fn count(&self, len: usize) -> usize {
        match len.checked_sub(self.span()) {
            Some(rest) if self.span() > 0 => rest / self.stride.max(1) + 1,
            _ => 0,
        }
    }
}

impl Default for WindowSpec {
    fn default() -> Self {
        Self::TRAIN
    }
}

/// Windows cut from a list of trials; see the module docs for the layout and the label rule.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Windows {
    spec: WindowSpec,
    /// All trials' frames, concatenated.
    frames: Vec<Frame>,
    /// All trials' end effector per frame, concatenated, aligned with `frames`.
    end_effector_frames: Vec<[f32; 3]>,
    /// Per window: offset of its first frame in `frames`.
    offset: Vec<usize>,
    end_effector: Vec<[f32; 3]>,
    input_end_effector: Vec<[f32; 3]>,
    reversed_input_end_effector: Vec<[f32; 3]>,
    intention: Vec<u8>,
    share: Vec<f32>,
    trial: Vec<usize>,
    start: Vec<usize>,
    short_trials: usize,
}

/// Flat copies of some windows, `[window][frame][feature]` row-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    /// Input frames, `len × spec.input × FEATURES` values.
    pub inputs: Vec<f32>,
    /// Target frames, `len × spec.target × FEATURES` values.
    pub targets: Vec<f32>,
    /// End effector at each window's last frame, `len × 3` values.
    pub end_effector: Vec<f32>,
    /// End effector at each window's last input frame, `len × 3` values.
    pub input_end_effector: Vec<f32>,
    /// Intention label per window.
    pub intention: Vec<u8>,
}

/// Cuts every trial into windows of shape `spec`, in trial order and then start order.
/// Trials shorter than `spec.span()` give none and are counted in [`Windows::short_trials`].
pub fn windows(trials: &[Trial], spec: WindowSpec) -> Windows {
    // A malformed trial (sequences of unequal length) is cut to its shortest sequence.
    let len = |t: &Trial| t.frames.len().min(t.end_effector.len()).min(t.intention.len());
    let n: usize = trials.iter().map(|t| spec.count(len(t))).sum();
    let mut w = Windows {
        spec,
        frames: Vec::with_capacity(trials.iter().map(len).sum()),
        end_effector_frames: Vec::with_capacity(trials.iter().map(len).sum()),
        offset: Vec::with_capacity(n),
        end_effector: Vec::with_capacity(n),
        input_end_effector: Vec::with_capacity(n),
        reversed_input_end_effector: Vec::with_capacity(n),
        intention: Vec::with_capacity(n),
        share: Vec::with_capacity(n),
        trial: Vec::with_capacity(n),
        start: Vec::with_capacity(n),
        short_trials: 0,
    };
    for (index, trial) in trials.iter().enumerate() {
        let (base, count) = (w.frames.len(), spec.count(len(trial)));
        w.frames.extend_from_slice(&trial.frames[..len(trial)]);
        w.end_effector_frames.extend_from_slice(&trial.end_effector[..len(trial)]);
        if count == 0 {
            w.short_trials += 1;
        }
        for start in (0..count).map(|k| k * spec.stride.max(1)) {
            let (split, end) = (start + spec.input, start + spec.span());
            w.offset.push(base + start);
            w.end_effector.push(trial.end_effector[end - 1]);
            w.input_end_effector.push(trial.end_effector[split.max(1) - 1]);
            w.reversed_input_end_effector.push(trial.end_effector[end - spec.input.max(1)]);
            w.intention.push(window_label(&trial.intention[split..end]));
            w.share.push(window_share(&trial.intention[split..end]));
            w.trial.push(index);
            w.start.push(start);
        }
    }
    w
}

/// The label of a window with target-frame labels `target`: the mode of the first
/// [`LABEL_FRAMES`] of them, a tie (or no frames) giving 0.
pub fn window_label(target: &[u8]) -> u8 {
    let (ones, frames) = label_ones(target);
    u8::from(2 * ones > frames)
}

/// The share of label-1 frames among the first [`LABEL_FRAMES`] of `target` (0 without frames):
/// the window's label is 1 exactly when its share exceeds 0.5.
pub fn window_share(target: &[u8]) -> f32 {
    let (ones, frames) = label_ones(target);
    if frames == 0 { 0.0 } else { ones as f32 / frames as f32 }
}

/// `(label-1 frames, frames)` among the first [`LABEL_FRAMES`] of `target`.
fn label_ones(target: &[u8]) -> (usize, usize) {
    let head = &target[..target.len().min(LABEL_FRAMES)];
    (head.iter().filter(|&&l| l == 1).count(), head.len())
}

impl Windows {
    /// The shape the windows were cut with.
    pub fn spec(&self) -> WindowSpec {
        self.spec
    }

    /// Number of windows.
    pub fn len(&self) -> usize {
        self.intention.len()
    }

    /// True if there are no windows.
    pub fn is_empty(&self) -> bool {
        self.intention.is_empty()
    }

    /// Trials that were too short for a single window.
    pub fn short_trials(&self) -> usize {
        self.short_trials
    }

    /// The input and target frames of window `i` (`spec.span()` frames). Panics if
    /// `i >= len()`.
    pub fn frames(&self, i: usize) -> &[Frame] {
        &self.frames[self.offset[i]..self.offset[i] + self.spec.span()]
    }

    /// The input frames of window `i` (`spec.input` frames). Panics if `i >= len()`.
    pub fn input(&self, i: usize) -> &[Frame] {
        &self.frames(i)[..self.spec.input]
    }

    /// The target frames of window `i` (`spec.target` frames). Panics if `i >= len()`.
    pub fn target(&self, i: usize) -> &[Frame] {
        &self.frames(i)[self.spec.input..]
    }

    /// The end effector in each frame of window `i` (`spec.span()` points, aligned with
    /// [`Windows::frames`]). Panics if `i >= len()`.
    pub fn end_effector_path(&self, i: usize) -> &[[f32; 3]] {
        &self.end_effector_frames[self.offset[i]..self.offset[i] + self.spec.span()]
    }

    /// The end effector in each input frame of window `i` (`spec.input` points): the gripper's
    /// path a model of [`InputFrame::GripperPath`](intentmotion_core::InputFrame) reads. Panics if
    /// `i >= len()`.
    pub fn input_end_effector_path(&self, i: usize) -> &[[f32; 3]] {
        &self.end_effector_path(i)[..self.spec.input]
    }

    /// Copies the windows `indices` (in that order) into flat buffers. Panics on an index
    /// `>= len()`.
    pub fn gather(&self, indices: &[usize]) -> Batch {
        let mut batch = Batch {
            inputs: Vec::with_capacity(indices.len() * self.spec.input * FEATURES),
            targets: Vec::with_capacity(indices.len() * self.spec.target * FEATURES),
            end_effector: Vec::with_capacity(indices.len() * 3),
            input_end_effector: Vec::with_capacity(indices.len() * 3),
            intention: Vec::with_capacity(indices.len()),
        };
        for &i in indices {
            batch.inputs.extend_from_slice(self.input(i).as_flattened());
            batch.targets.extend_from_slice(self.target(i).as_flattened());
            batch.end_effector.extend_from_slice(&self.end_effector[i]);
            batch.input_end_effector.extend_from_slice(&self.input_end_effector[i]);
            batch.intention.push(self.intention[i]);
        }
        batch
    }

    /// End effector at each window's last target frame.
    ///
    /// Careful with the `dhd-handover` receiver track: there `ree` is the object, which after
    /// the release travels in the receiver's hand, so a future `ree` reveals the future hand
    /// path. [`Windows::input_end_effectors`] is the causal alternative.
    pub fn end_effectors(&self) -> &[[f32; 3]] {
        &self.end_effector
    }

    /// End effector at each window's last input frame (the last observed one).
    pub fn input_end_effectors(&self) -> &[[f32; 3]] {
        &self.input_end_effector
    }

    /// End effector at the last input frame of each window reversed in time: its frame
    /// `span − input` (the reversed window's frame `input − 1`).
    pub fn reversed_input_end_effectors(&self) -> &[[f32; 3]] {
        &self.reversed_input_end_effector
    }

    /// Each window's intention label.
    pub fn intentions(&self) -> &[u8] {
        &self.intention
    }

    /// Each window's share of label-1 frames (see [`window_share`]).
    pub fn intention_shares(&self) -> &[f32] {
        &self.share
    }

    /// Each window's trial (index into the slice given to [`windows`]).
    pub fn trial_indices(&self) -> &[usize] {
        &self.trial
    }

    /// Each window's first input frame within its trial.
    pub fn starts(&self) -> &[usize] {
        &self.start
    }

    /// Windows per intention label, `[label 0, label 1]`.
    pub fn class_counts(&self) -> [usize; 2] {
        let ones = self.intention.iter().filter(|&&l| l == 1).count();
        [self.len() - ones, ones]
    }
}
