//! One small error enum per operation. Each has `Display`, `core::error::Error` and, with the
//! `defmt` feature, `defmt::Format`.

use core::fmt;

/// Why a set of frames is not a valid model input.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum WindowError {
    /// A value is NaN or infinite.
    NonFinite {
        /// Frame index, 0 = oldest.
        frame: usize,
        /// Feature index, `3 * joint + axis`.
        feature: usize,
    },
    /// A value is beyond ±[`crate::PLAUSIBLE_LIMIT_M`].
    Implausible {
        /// Frame index, 0 = oldest.
        frame: usize,
        /// Feature index, `3 * joint + axis`.
        feature: usize,
        /// The value, metres.
        value: f32,
    },
    /// The flat input does not hold 50 × 27 values.
    WrongLength {
        /// 1350.
        expected: usize,
        /// Values given.
        found: usize,
    },
}

impl WindowError {
    pub(crate) fn at(frame: usize, feature: usize, value: f32) -> Self {
        if value.is_finite() { Self::Implausible { frame, feature, value } } else { Self::NonFinite { frame, feature } }
    }
}

impl fmt::Display for WindowError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NonFinite { frame, feature } => {
                write!(f, "frame {frame}, feature {feature}: value is not finite")
            }
            Self::Implausible { frame, feature, value } => write!(
                f,
                "frame {frame}, feature {feature}: {value} m is beyond the plausible ±{} m",
                crate::PLAUSIBLE_LIMIT_M
            ),
            Self::WrongLength { expected, found } => {
                write!(f, "expected {expected} values (50 frames × 27), found {found}")
            }
        }
    }
}

impl core::error::Error for WindowError {}

/// Why a model of the end effector's frame ([`crate::InputFrame::EndEffector`]) could not run
/// on a window: the end effector it sees the window from is missing or not plausible.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum EndEffectorError {
    /// The model sees its window from the end effector, and none was given.
    NoEndEffector,
    /// The model reads the end effector's path over the window ([`crate::InputFrame::GripperPath`]),
    /// and it was not given in every frame (a gap no longer than the stream bridges is held).
    NoEndEffectorPath,
    /// The end effector given is not finite or beyond ±[`crate::PLAUSIBLE_LIMIT_M`].
    BadEndEffector {
        /// 0 = x, 1 = y, 2 = z.
        axis: usize,
        /// The value, metres.
        value: f32,
    },
}

impl fmt::Display for EndEffectorError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NoEndEffector => {
                f.write_str("the model sees its window from the end effector: give its position with the window")
            }
            Self::NoEndEffectorPath => {
                f.write_str("the model reads the end effector's path: give its position with every frame of the window")
            }
            Self::BadEndEffector { axis, value } => write!(
                f,
                "end effector axis {axis}: {value} m is not finite or beyond the plausible ±{} m",
                crate::PLAUSIBLE_LIMIT_M
            ),
        }
    }
}

impl core::error::Error for EndEffectorError {}
