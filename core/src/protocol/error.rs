//! [`ProtocolError`]: why a line was rejected, and its reply code.

use core::fmt;

use crate::dims::FEATURES;
use crate::error::EndEffectorError;
use crate::stream::StreamError;

/// Why a line was rejected. See the [protocol module docs](super) for the codes.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ProtocolError {
    /// The line outgrew the line buffer.
    LineTooLong {
        /// The buffer's size, bytes.
        limit: usize,
    },
    /// Not a JSON object of the expected shape and types.
    Malformed(serde_json_core::de::Error),
    /// A key that no message has.
    UnknownField,
    /// A key given twice.
    DuplicateField {
        /// The key.
        field: &'static str,
    },
    /// A frame without a required key.
    MissingField {
        /// The key.
        field: &'static str,
    },
    /// A key that does not belong to this kind of message.
    UnexpectedField {
        /// The key.
        field: &'static str,
    },
    /// `joints` does not hold 27 numbers.
    WrongLength {
        /// Numbers found.
        found: usize,
    },
    /// A joint value is not a finite `f32`.
    BadNumber {
        /// Its index in `joints`.
        index: usize,
    },
    /// A field has a value outside its range.
    BadValue {
        /// The key.
        field: &'static str,
        /// The values allowed.
        expected: &'static str,
    },
    /// The line's checksum is not the CRC-32 of the bytes before it (see [`super::checksum`]).
    BadChecksum {
        /// The checksum the line carries.
        sent: u32,
        /// The CRC-32 of the line.
        computed: u32,
    },
    /// The stream rejected the frame, or has no window yet.
    Stream(StreamError),
    /// A model that sees its window from the end effector could not run: the last frame carried
    /// no `"ee"`, or a bad one; or a classifier of the gripper's path had no `"ee"` for a frame of
    /// its window (beyond what the stream bridges).
    EndEffector(EndEffectorError),
}

impl ProtocolError {
    /// The reply's `error` code.
    pub fn code(&self) -> &'static str {
        match self {
            Self::LineTooLong { .. } => "line_too_long",
            Self::Malformed(_) => "malformed",
            Self::UnknownField => "unknown_field",
            Self::DuplicateField { .. } => "duplicate_field",
            Self::MissingField { .. } => "missing_field",
            Self::UnexpectedField { .. } => "unexpected_field",
            Self::WrongLength { .. } => "wrong_length",
            Self::BadNumber { .. } => "bad_number",
            Self::BadValue { .. } => "bad_value",
            Self::BadChecksum { .. } => "bad_checksum",
            Self::Stream(StreamError::NotReady { .. }) => "not_ready",
            Self::Stream(StreamError::OutOfOrder { .. }) => "out_of_order",
            Self::Stream(StreamError::InvalidMask { .. }) => "bad_mask",
            Self::Stream(StreamError::Invalid(_)) => "invalid_window",
            Self::EndEffector(EndEffectorError::NoEndEffector) => "no_end_effector",
            Self::EndEffector(EndEffectorError::NoEndEffectorPath) => "no_end_effector_path",
            Self::EndEffector(EndEffectorError::BadEndEffector { .. }) => "bad_end_effector",
        }
    }
}

impl From<StreamError> for ProtocolError {
    fn from(error: StreamError) -> Self {
        Self::Stream(error)
    }
}

impl From<EndEffectorError> for ProtocolError {
    fn from(error: EndEffectorError) -> Self {
        Self::EndEffector(error)
    }
}

impl fmt::Display for ProtocolError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::LineTooLong { limit } => write!(f, "line longer than {limit} bytes, dropped"),
            Self::Malformed(error) => write!(f, "not a message: {error}"),
            Self::UnknownField => f.write_str(
                "unknown field; the fields are t, joints, valid, ee, cmd, intention, frames, select, horizons, decimals, unit",
            ),
            Self::DuplicateField { field } => write!(f, "field {field} given twice"),
            Self::MissingField { field } => write!(f, "a frame needs field {field}"),
            Self::UnexpectedField { field } => write!(f, "field {field} does not belong in this message"),
            Self::WrongLength { found } => {
                write!(f, "joints holds {found} numbers, expected {FEATURES} (9 joints, xyz)")
            }
            Self::BadNumber { index } => write!(f, "joints[{index}] is not a finite f32"),
            Self::BadValue { field, expected } => write!(f, "{field} must be {expected}"),
            Self::BadChecksum { sent, computed } => {
                write!(f, "checksum {sent:08x} is not the line's CRC-32, {computed:08x}")
            }
            Self::Stream(error) => fmt::Display::fmt(error, f),
            Self::EndEffector(EndEffectorError::NoEndEffector) => {
                f.write_str("the model sees the window from the end effector: send \"ee\":[x,y,z] with each frame")
            }
            Self::EndEffector(EndEffectorError::NoEndEffectorPath) => f.write_str(
                "the model reads the end effector's path: send \"ee\":[x,y,z] with every frame of the window",
            ),
            Self::EndEffector(error) => fmt::Display::fmt(error, f),
        }
    }
}

impl core::error::Error for ProtocolError {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_texts_name_the_problem() {
        let texts = [
            ProtocolError::WrongLength { found: 2 }.to_string(),
            ProtocolError::LineTooLong { limit: 1024 }.to_string(),
            ProtocolError::BadValue { field: "frames", expected: "10 or 25" }.to_string(),
            ProtocolError::Stream(StreamError::OutOfOrder { last: 9, got: 3 }).to_string(),
        ];
        assert_eq!(texts[0], "joints holds 2 numbers, expected 27 (9 joints, xyz)");
        assert_eq!(texts[1], "line longer than 1024 bytes, dropped");
        assert_eq!(texts[2], "frames must be 10 or 25");
        assert_eq!(texts[3], "timestamp 3 ms is not after the last one, 9 ms");
    }
}
