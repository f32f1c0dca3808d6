//! Validated model inputs: a [`Window`] of 50 frames and an [`Intention`].

use crate::dims::{FEATURES, FRAMES_IN, Frame};
use crate::error::WindowError;

/// Coordinates beyond this many metres from the tracker origin are treated as tracker faults.
pub const PLAUSIBLE_LIMIT_M: f32 = 20.0;

/// 50 consecutive frames, oldest first, every coordinate finite and within ±[`PLAUSIBLE_LIMIT_M`].
///
/// The only way to build one is through a check, so the forward pass never sees NaN or a
/// wild value and cannot fail.
#[derive(Clone, Debug, PartialEq)]
pub struct Window {
    frames: [Frame; FRAMES_IN],
}

impl Window {
    /// Checks `frames` and wraps them.
    ///
    /// # Errors
    /// [`WindowError::NonFinite`] or [`WindowError::Implausible`] naming the first bad value.
    pub fn new(frames: [Frame; FRAMES_IN]) -> Result<Self, WindowError> {
        let window = Self { frames };
        window.check()?;
        Ok(window)
    }

    /// 50 frames of zeros.
    pub(crate) const ZEROS: Self = Self { frames: [[0.0; FEATURES]; FRAMES_IN] };

    /// The frames, to change in place: for the [`FrameStream`](crate::stream::FrameStream),
    /// which keeps its history in a window so that a command can borrow it instead of copying
    /// 5.4 KB. Whoever writes through it writes checked values, and the window is
    /// [checked](Window::check) again before it is used.
    pub(crate) fn frames_mut(&mut self) -> &mut [Frame; FRAMES_IN] {
        &mut self.frames
    }

    /// [`Window::new`]'s check, in place.
    pub(crate) fn check(&self) -> Result<(), WindowError> {
        for (frame, values) in self.frames.iter().enumerate() {
            check_values(values).map_err(|(feature, value)| WindowError::at(frame, feature, value))?;
        }
        Ok(())
    }

    /// Builds a window from a flat `[frame][feature]` slice of exactly `50 × 27` values.
    ///
    /// # Errors
    /// [`WindowError::WrongLength`], or the errors of [`Window::new`].
    pub fn from_flat(values: &[f32]) -> Result<Self, WindowError> {
        if values.len() != FRAMES_IN * FEATURES {
            return Err(WindowError::WrongLength { expected: FRAMES_IN * FEATURES, found: values.len() });
        }
        let mut frames = [[0.0; FEATURES]; FRAMES_IN];
        for (frame, chunk) in frames.iter_mut().zip(values.chunks_exact(FEATURES)) {
            frame.copy_from_slice(chunk);
        }
        Self::new(frames)
    }

    /// The frames, oldest first.
    pub fn frames(&self) -> &[Frame; FRAMES_IN] {
        &self.frames
    }

    /// The newest frame (frame 49).
    pub fn last(&self) -> &Frame {
        let [.., last] = &self.frames;
        last
    }
}

/// What a command knows of the robot's end effector, in the window's frame (metres): the one
/// argument every model call takes for it ([`PredictorWeights::forward`](crate::PredictorWeights::forward),
/// [`PredictorWeights::rollout`](crate::PredictorWeights::rollout),
/// [`ClassifierWeights::classify`](crate::ClassifierWeights::classify) and the pipelines). Models
/// of [`InputFrame::EndEffector`](crate::InputFrame) and `EndEffectorBody`, and predictors of
/// `GripperPath`, need its position at the window's last frame (`last`); classifiers of
/// [`InputFrame::GripperPath`](crate::InputFrame) its path over all 50 frames (`path`, seen from
/// its own last point); models of the world and the body frame read neither.
/// The two may differ: a [`FrameStream`](crate::FrameStream) whose last frame came without one
/// has no `last`, but a path that holds the point seen before ([`FrameStream::end_effector`](crate::FrameStream::end_effector)
/// returns both).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EndEffector<'a> {
    /// At the window's last frame.
    pub last: Option<[f32; 3]>,
    /// `[50][3]`: at each of the window's 50 frames, oldest first.
    pub path: Option<&'a [[f32; 3]; FRAMES_IN]>,
}

impl<'a> EndEffector<'a> {
    /// Nothing known: enough for models of the world frame.
    pub const UNKNOWN: Self = Self { last: None, path: None };

    /// Known at the window's last frame only (`None`: not known).
    pub const fn at(last: Option<[f32; 3]>) -> Self {
        Self { last, path: None }
    }

    /// Known at every frame of the window; the last point is the position at its last frame.
    pub fn path(path: &'a [[f32; 3]; FRAMES_IN]) -> Self {
        Self { last: path.last().copied(), path: Some(path) }
    }
}

/// Returns the first non-finite or implausible `(index, value)` of `values`: a frame's 27
/// coordinates, a joint's or the end effector's 3, or an end effector path's 150.
pub(crate) fn check_values(values: &[f32]) -> Result<(), (usize, f32)> {
    match values.iter().position(|v| !v.is_finite() || v.abs() > PLAUSIBLE_LIMIT_M) {
        Some(index) => Err((index, values.get(index).copied().unwrap_or(f32::NAN))),
        None => Ok(()),
    }
}

/// What the person intends: the predictor's conditioning and the classifier's output.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Intention {
    /// Label 0: the person will hand the object over.
    Collaborative = 0,
    /// Label 1: the person will not.
    NonCollaborative = 1,
}

impl Intention {
    /// Both intentions, in label order.
    pub const ALL: [Self; 2] = [Self::Collaborative, Self::NonCollaborative];

    /// The label: 0 or 1.
    pub fn label(self) -> usize {
        self as usize
    }

    /// The intention with label `label`, if it is 0 or 1.
    pub fn from_label(label: usize) -> Option<Self> {
        Self::ALL.get(label).copied()
    }

    /// The mode of three labels (with two classes there is never a tie).
    pub fn mode_of_3(labels: [Self; 3]) -> Self {
        let non = labels.iter().filter(|&&l| l == Self::NonCollaborative).count();
        if non >= 2 { Self::NonCollaborative } else { Self::Collaborative }
    }
}
