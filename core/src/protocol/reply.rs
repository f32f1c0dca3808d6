//! Reply lines: the outcome of a request, or its error, as one JSON object and a newline (the
//! wire format is in the [module docs](super)).

use core::fmt;

use serde::{Serialize, Serializer};

use super::ProtocolError;
use crate::classifier::Classification;
use crate::dims::{FEATURES, Frame, INTENTIONS, ROLLOUT_FRAMES};
use crate::stream::Pushed;
use crate::window::Intention;

/// Longest text of one finite `f32` in a reply, `-0.0000010000001` (found by formatting every
/// finite `f32`).
pub const F32_TEXT_MAX: usize = 16;

/// Longest reply line, bytes: a 25-frame prediction of the longest numbers, each followed by a
/// comma but the last, which is followed by the newline.
pub const REPLY_CAPACITY: usize = r#"{"prediction":[],"intention":1}"#.len()
    + ROLLOUT_FRAMES * "[]".len()
    + ROLLOUT_FRAMES * FEATURES * (F32_TEXT_MAX + 1);

/// The outcome of an accepted request.
#[derive(Clone, Debug, PartialEq)]
pub enum Response<'s> {
    /// The frame was accepted.
    Frame(Pushed),
    /// 10 or 25 predicted frames, and the intention they were predicted with.
    Prediction {
        /// `[10 or 25][27]` metres.
        frames: &'s [Frame],
        /// Given, or chosen by the classifier (mode of 3 for a rollout).
        intention: Intention,
    },
    /// The classifier's verdict.
    Classification(Classification),
    /// The stream was emptied.
    Reset,
}

/// Writes the reply line for `result` (with its `\n`) into `reply`; returns its length.
///
/// # Errors
/// [`ReplyTooLong`] if `reply` is shorter than needed; never with [`REPLY_CAPACITY`] bytes.
pub fn write_reply(result: &Result<Response<'_>, ProtocolError>, reply: &mut [u8]) -> Result<usize, ReplyTooLong> {
    use serde_json_core::to_slice;
    let written = match result {
        Ok(Response::Frame(pushed)) => {
            to_slice(&FrameReply { ok: "frame", have: pushed.have, valid: pushed.observed }, reply)
        }
        Ok(Response::Prediction { frames, intention }) => {
            to_slice(&PredictionReply { prediction: frames, intention: intention.label() }, reply)
        }
        Ok(Response::Classification(class)) => {
            to_slice(&ClassificationReply { intention: class.intention.label(), logits: class.logits }, reply)
        }
        Ok(Response::Reset) => to_slice(&ResetReply { ok: "reset" }, reply),
        Err(error) => to_slice(&ErrorReply { error: error.code(), detail: Detail(error) }, reply),
    };
    let too_long = ReplyTooLong { capacity: reply.len() };
    let len = written.map_err(|_| too_long)?;
    *reply.get_mut(len).ok_or(too_long)? = b'\n';
    len.checked_add(1).ok_or(too_long)
}

#[derive(Serialize)]
struct FrameReply {
    ok: &'static str,
    have: usize,
    valid: u16,
}

#[derive(Serialize)]
struct PredictionReply<'a> {
    prediction: &'a [Frame],
    intention: usize,
}

#[derive(Serialize)]
struct ClassificationReply {
    intention: usize,
    logits: [f32; INTENTIONS],
}

#[derive(Serialize)]
struct ResetReply {
    ok: &'static str,
}

#[derive(Serialize)]
struct ErrorReply<'a> {
    error: &'static str,
    detail: Detail<'a>,
}

/// An error's `Display` text as a JSON string.
struct Detail<'a>(&'a ProtocolError);

impl Serialize for Detail<'_> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self.0)
    }
}

/// The reply buffer is too short for the reply.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ReplyTooLong {
    /// The buffer's size, bytes.
    pub capacity: usize,
}

impl fmt::Display for ReplyTooLong {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "the reply does not fit in {} bytes (use {REPLY_CAPACITY})", self.capacity)
    }
}

impl core::error::Error for ReplyTooLong {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_longest_reply_fits() {
        let longest = [-1.0000001e-6f32, -1.2345679e-38, f32::MIN, -1.1754942e-38];
        let mut buf = [0u8; REPLY_CAPACITY];
        let widest = longest.iter().map(|v| serde_json_core::to_slice(v, &mut buf).unwrap()).max().unwrap();
        assert_eq!(widest, F32_TEXT_MAX);
        let worst = [[-1.0000001e-6f32; FEATURES]; ROLLOUT_FRAMES];
        let result = Ok(Response::Prediction { frames: &worst, intention: Intention::NonCollaborative });
        assert_eq!(write_reply(&result, &mut buf), Ok(REPLY_CAPACITY));
        assert_eq!(write_reply(&result, &mut buf[..100]), Err(ReplyTooLong { capacity: 100 }));
        assert!(ReplyTooLong { capacity: 5 }.to_string().contains(&REPLY_CAPACITY.to_string()));
    }
}
