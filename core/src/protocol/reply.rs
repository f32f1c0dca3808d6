//! Reply lines: the outcome of a request, or its error, as one JSON object and a newline (the
//! wire format is in the [module docs](super)).

use core::fmt;

use serde::{Serialize, Serializer};

use super::ProtocolError;
use super::slice_writer::{ReplyTooLong, SliceWriter};
use crate::classifier::Classification;
use crate::dims::{FEATURES, Frame, INTENTIONS, ROLLOUT_FRAMES};
use crate::stream::{ALL_JOINTS, Pushed};
use crate::window::Intention;

/// Longest text of one finite `f32` in a reply, `-0.0000010000001` (found by formatting every
/// finite `f32`).
pub const F32_TEXT_MAX: usize = 16;

/// Longest reply line, bytes: a 25-frame prediction of the longest numbers, each followed by a
/// comma but the last, which is followed by the newline; and a [checksum](super::checksum).
pub const REPLY_CAPACITY: usize = r#"{"prediction":[],"intention":1}"#.len()
    + ROLLOUT_FRAMES * "[]".len()
    + ROLLOUT_FRAMES * FEATURES * (F32_TEXT_MAX + 1)
    + super::checksum::CHECKSUM_LEN;

/// What a prediction reply holds and how its numbers are written: the predict command's
/// `select`, `horizons` and `decimals` (see the [module docs](super)).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ReplyFormat {
    /// Every number with this many decimals (at most [`ReplyFormat::MAX_DECIMALS`]), rounded;
    /// `None`: the shortest decimal that reads back as the same `f32`. A number of magnitude
    /// [`ReplyFormat::FIXED_LIMIT`] or more is written shortest either way.
    pub decimals: Option<u8>,
    /// Numbers in millimetres (the `f32` value × 1000, with 0 decimals unless `decimals` says
    /// otherwise) instead of metres.
    pub millimetres: bool,
    /// The joints written in each frame, bit `j` = joint `j` (x, y, z each, in joint order).
    pub joints: u16,
    /// The predicted frames written, bit `n - 1` = frame `n` (in order).
    pub horizons: u32,
    /// `"encoding":"packed"`: the numbers as one base64 string of integer quanta
    /// ([`packed`](super::packed); `decimals` then sets the quantum, 1 mm by default) instead of
    /// decimal text.
    pub packed: bool,
}

impl ReplyFormat {
    /// Every number of every frame, shortest round-trip text: the reply without options.
    pub const FULL: Self =
        Self { decimals: None, millimetres: false, joints: ALL_JOINTS, horizons: Self::ALL_HORIZONS, packed: false };
    /// The most decimals a command can ask for (micrometres).
    pub const MAX_DECIMALS: u8 = 6;
    /// Bits 0..25: every predicted frame.
    pub const ALL_HORIZONS: u32 = 0x01ff_ffff;
    /// Numbers this large (in the reply's unit) are written shortest even with `decimals`, so
    /// that no number is longer than [`F32_TEXT_MAX`]: `-99999992.000000` is 16 characters.
    pub const FIXED_LIMIT: f32 = 1e8;
}

impl Default for ReplyFormat {
    fn default() -> Self {
        Self::FULL
    }
}

/// Longest reply line other than a prediction, bytes: the buffer [`write_reply_to`] needs. The
/// longest is an `invalid_window` error naming an implausible `f32::MAX` (about 200 bytes with
/// 64-bit indices).
pub const SHORT_REPLY_CAPACITY: usize = 256;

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
        /// The part of `frames` the reply holds, and its number format.
        format: ReplyFormat,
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
        Ok(Response::Prediction { frames, intention, format }) => {
            let mut writer = SliceWriter { buf: &mut *reply, len: 0 };
            write_prediction(&mut writer, frames, *intention, *format)
                .map(|()| writer.len)
                .map_err(|_| serde_json_core::ser::Error::BufferFull)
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

/// [`write_reply`] to `out` (a UART), the same bytes: a prediction goes out number by number as
/// it is formatted, so only the other replies need a buffer, `scratch` of
/// [`SHORT_REPLY_CAPACITY`] bytes instead of [`REPLY_CAPACITY`].
///
/// # Errors
/// [`fmt::Error`] if `out` fails (the line is then cut short), or if `scratch` is shorter than a
/// reply that is not a prediction (never with [`SHORT_REPLY_CAPACITY`] bytes; nothing is then
/// written).
pub fn write_reply_to<W: fmt::Write>(
    result: &Result<Response<'_>, ProtocolError>,
    scratch: &mut [u8],
    out: &mut W,
) -> fmt::Result {
    if let Ok(Response::Prediction { frames, intention, format }) = result {
        write_prediction(out, frames, *intention, *format)?;
        return out.write_char('\n');
    }
    let len = write_reply(result, scratch).map_err(|_| fmt::Error)?;
    // serde-json-core writes UTF-8 (the detail texts are `str`s).
    out.write_str(scratch.get(..len).and_then(|line| core::str::from_utf8(line).ok()).ok_or(fmt::Error)?)
}

#[derive(Serialize)]
struct FrameReply {
    ok: &'static str,
    have: usize,
    valid: u16,
}

/// Writes `{"prediction":[[…],…],"intention":I}`: the frames and joints of `format`, each
/// number as `format` says (in millimetres: the `f32` product `value × 1000`). Without options
/// the same text as serde-json-core writes for `{prediction: frames, intention}`. Packed:
/// `{"packed":"…","intention":I}` ([`packed`](super::packed)).
fn write_prediction<W: fmt::Write>(
    w: &mut W,
    frames: &[Frame],
    intention: Intention,
    format: ReplyFormat,
) -> fmt::Result {
    if format.packed {
        w.write_str("{\"packed\":\"")?;
        let scale = super::packed::quantum_scale(format.decimals, format.millimetres);
        super::packed::write_packed(w, selected(frames, format), scale)?;
        return write!(w, "\",\"intention\":{}}}", intention.label());
    }
    let (scale, decimals) =
        if format.millimetres { (1000.0, format.decimals.or(Some(0))) } else { (1.0, format.decimals) };
    w.write_str("{\"prediction\":[")?;
    for (row, values) in selected(frames, format).enumerate() {
        w.write_str(if row == 0 { "[" } else { ",[" })?;
        for (i, value) in values.enumerate() {
            if i > 0 {
                w.write_char(',')?;
            }
            write_number(w, value * scale, decimals)?;
        }
        w.write_char(']')?;
    }
    write!(w, "],\"intention\":{}}}", intention.label())
}

/// The values a reply holds: for each frame of `format.horizons`, x, y, z of each joint of
/// `format.joints`, in order.
fn selected(frames: &[Frame], format: ReplyFormat) -> impl Iterator<Item = impl Iterator<Item = &f32>> {
    let chosen = |mask: u32, index: usize| {
        u32::try_from(index).ok().and_then(|i| mask.checked_shr(i)).is_some_and(|m| m & 1 == 1)
    };
    frames.iter().enumerate().filter(move |&(n, _)| chosen(format.horizons, n)).map(move |(_, frame)| {
        frame
            .chunks_exact(3)
            .enumerate()
            .filter(move |&(j, _)| chosen(format.joints.into(), j))
            .flat_map(|(_, xyz)| xyz)
    })
}

/// One reply number: `decimals` fixed decimals, else (or when it is [`ReplyFormat::FIXED_LIMIT`]
/// or more) the shortest round-trip text (ryu's, as serde-json-core's); `null` if not finite.
fn write_number<W: fmt::Write>(w: &mut W, value: f32, decimals: Option<u8>) -> fmt::Result {
    match decimals {
        _ if !value.is_finite() => w.write_str("null"),
        Some(decimals) if libm::fabsf(value) < ReplyFormat::FIXED_LIMIT => {
            write!(w, "{value:.decimals$}", decimals = usize::from(decimals))
        }
        _ => w.write_str(ryu::Buffer::new().format_finite(value)),
    }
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
        let result = Ok(Response::Prediction {
            frames: &worst,
            intention: Intention::NonCollaborative,
            format: ReplyFormat::FULL,
        });
        let len = write_reply(&result, &mut buf).unwrap();
        assert_eq!(len, REPLY_CAPACITY - super::super::checksum::CHECKSUM_LEN);
        assert_eq!(super::super::checksum::seal(&mut buf, len), Ok(REPLY_CAPACITY), "sealed, it fills the buffer");
        assert_eq!(write_reply(&result, &mut buf[..100]), Err(ReplyTooLong { capacity: 100 }));
        assert!(ReplyTooLong { capacity: 5 }.to_string().contains("REPLY_CAPACITY"));
        // Packed, the largest quanta of every sign.
        let packed = ReplyFormat { packed: true, decimals: Some(ReplyFormat::MAX_DECIMALS), ..ReplyFormat::FULL };
        let alternating: [Frame; ROLLOUT_FRAMES] =
            core::array::from_fn(|k| core::array::from_fn(|f| if (k + f) % 2 == 0 { 1e3 } else { -1e3 }));
        let result =
            Ok(Response::Prediction { frames: &alternating, intention: Intention::NonCollaborative, format: packed });
        let len = write_reply(&result, &mut buf).unwrap();
        assert!(len < REPLY_CAPACITY / 2, "{len}");
        // With decimals, no number is longer either.
        for decimals in 0..=ReplyFormat::MAX_DECIMALS {
            let format = ReplyFormat { decimals: Some(decimals), ..ReplyFormat::FULL };
            for value in [-99_999_992.0f32, -1e8, f32::MIN, -1.0000001e-6, f32::MIN_POSITIVE] {
                let frames = [[value; FEATURES]; ROLLOUT_FRAMES];
                let result =
                    Ok(Response::Prediction { frames: &frames, intention: Intention::NonCollaborative, format });
                assert!(write_reply(&result, &mut buf).is_ok_and(|n| n <= REPLY_CAPACITY), "{value} {decimals}");
            }
        }
    }

    /// What serde-json-core wrote for a prediction before the options: the default must stay it.
    #[derive(Serialize)]
    struct PredictionReply<'a> {
        prediction: &'a [Frame],
        intention: usize,
    }

    fn text(result: &Result<Response<'_>, ProtocolError>) -> String {
        let mut buf = [0u8; REPLY_CAPACITY];
        let n = write_reply(result, &mut buf).unwrap();
        String::from_utf8(buf[..n].to_vec()).unwrap()
    }

    #[test]
    fn a_prediction_without_options_is_serde_json_cores_text() {
        let specials = [0.0, -0.0, 1.0, -1.5, 1e-7, 3.4e38, -1.1754942e-38, 123456.79, 0.1, 1e8, f32::NAN];
        let frames: [Frame; ROLLOUT_FRAMES] = core::array::from_fn(|k| {
            core::array::from_fn(|f| match specials.get((k * FEATURES + f) % 37) {
                Some(v) => *v,
                None => (k as f32 - 12.3) * 0.173 + f as f32 * 1.0e-3,
            })
        });
        for len in [10, ROLLOUT_FRAMES] {
            let mut serde = [0u8; REPLY_CAPACITY];
            let n =
                serde_json_core::to_slice(&PredictionReply { prediction: &frames[..len], intention: 1 }, &mut serde)
                    .unwrap();
            let serde = format!("{}\n", core::str::from_utf8(&serde[..n]).unwrap());
            let result = Ok(Response::Prediction {
                frames: &frames[..len],
                intention: Intention::NonCollaborative,
                format: ReplyFormat::FULL,
            });
            assert_eq!(text(&result), serde);
        }
    }

    /// `write_reply_to` writes what `write_reply` does, and the longest replies that are not
    /// predictions fit [`SHORT_REPLY_CAPACITY`].
    #[test]
    fn a_reply_written_to_a_sink_is_the_buffered_one() {
        use crate::error::WindowError;
        use crate::stream::StreamError;
        let frames = [[-1.0000001e-6f32; FEATURES]; ROLLOUT_FRAMES];
        let compact =
            ReplyFormat { decimals: Some(3), joints: 64, horizons: 0b1_0001, millimetres: true, packed: false };
        let implausible = WindowError::Implausible { frame: usize::MAX, feature: usize::MAX, value: f32::MAX };
        let packed = ReplyFormat { packed: true, ..ReplyFormat::FULL };
        let results: [Result<Response<'_>, ProtocolError>; 10] = [
            Ok(Response::Prediction {
                frames: &frames,
                intention: Intention::Collaborative,
                format: ReplyFormat::FULL,
            }),
            Ok(Response::Prediction { frames: &frames[..10], intention: Intention::Collaborative, format: compact }),
            Ok(Response::Prediction { frames: &frames, intention: Intention::Collaborative, format: packed }),
            Ok(Response::Frame(Pushed { have: usize::MAX, observed: 511, inserted: 0 })),
            Ok(Response::Classification(Classification {
                intention: Intention::NonCollaborative,
                logits: [-1.0000001e-6, f32::MIN],
            })),
            Ok(Response::Reset),
            Err(ProtocolError::Stream(StreamError::Invalid(implausible))),
            Err(ProtocolError::Stream(StreamError::OutOfOrder { last: u64::MAX, got: u64::MAX })),
            Err(ProtocolError::Malformed(serde_json_core::de::Error::TrailingComma)),
            Err(ProtocolError::UnknownField),
        ];
        for result in &results {
            let mut streamed = String::new();
            let mut scratch = [0u8; SHORT_REPLY_CAPACITY];
            write_reply_to(result, &mut scratch, &mut streamed).unwrap();
            assert_eq!(streamed, text(result));
            if !matches!(result, Ok(Response::Prediction { .. })) {
                assert!(streamed.len() <= SHORT_REPLY_CAPACITY, "{streamed}");
            }
        }
        let mut out = String::new();
        assert_eq!(write_reply_to(&results[6], &mut [0u8; 50], &mut out), Err(fmt::Error));
        assert_eq!(out, "", "a reply that does not fit its buffer is not written at all");
    }

    fn mm_full() -> ReplyFormat {
        ReplyFormat { millimetres: true, ..ReplyFormat::FULL }
    }

    #[test]
    fn compact_predictions_have_the_exact_text() {
        let frames: [Frame; 3] = [
            core::array::from_fn(|f| f as f32 * 0.1 - 1.3),
            core::array::from_fn(|f| -(f as f32) * 0.00045),
            core::array::from_fn(|f| {
                if f == 0 {
                    2.0e8
                } else if f == 1 {
                    f32::INFINITY
                } else {
                    0.5
                }
            }),
        ];
        let prediction =
            |format| text(&Ok(Response::Prediction { frames: &frames, intention: Intention::Collaborative, format }));
        let full = ReplyFormat::FULL;
        // Right wrist (joint 6: features 18..21) of frames 1 and 3.
        assert_eq!(
            prediction(ReplyFormat { joints: 1 << 6, horizons: 0b101, ..full }),
            "{\"prediction\":[[0.5000001,0.6,0.70000005],[0.5,0.5,0.5]],\"intention\":0}\n"
        );
        // Nose of frame 2 at 3 decimals: -0.0 and -0.00045 are -0.000, -0.0009 is -0.001.
        assert_eq!(
            prediction(ReplyFormat { decimals: Some(3), joints: 1, horizons: 0b10, ..full }),
            "{\"prediction\":[[-0.000,-0.000,-0.001]],\"intention\":0}\n"
        );
        // 0 decimals; 2e8 is beyond the fixed range (shortest), infinity is null.
        assert_eq!(
            prediction(ReplyFormat { decimals: Some(0), joints: 1, horizons: 0b101, ..full }),
            "{\"prediction\":[[-1,-1,-1],[200000000.0,null,0]],\"intention\":0}\n"
        );
        assert_eq!(
            prediction(ReplyFormat { decimals: Some(2), joints: 2, horizons: 1, ..full }),
            "{\"prediction\":[[-1.00,-0.90,-0.80]],\"intention\":0}\n"
        );
        // Millimetres: whole ones by default, 1e5 m is 1e8 mm (beyond the fixed range), -0.0 mm is -0;
        // the f32 products round as they are (-0.45 mm is -0.44999998: -0.4).
        let mm = ReplyFormat { millimetres: true, joints: 3, horizons: 0b11, ..full };
        assert_eq!(
            prediction(mm),
            "{\"prediction\":[[-1300,-1200,-1100,-1000,-900,-800],[-0,-0,-1,-1,-2,-2]],\"intention\":0}\n"
        );
        assert_eq!(
            prediction(ReplyFormat { decimals: Some(1), horizons: 0b10, ..mm }),
            "{\"prediction\":[[-0.0,-0.4,-0.9,-1.4,-1.8,-2.2]],\"intention\":0}\n"
        );
        // Packed: whole millimetres by default, the differences from the frame before (the
        // right wrist: 500, 600, 700 mm, then 500, 500, 500: 0, -100, -200); 2e8 m and infinity
        // are beyond the encoding's range, -1.3 m with 1 decimal in mm is -13000.
        let packed = ReplyFormat { packed: true, joints: 1 << 6, horizons: 0b101, ..full };
        let reply = prediction(packed);
        assert_eq!(reply, "{\"packed\":\"6AewCfgKAMcBjwM=\",\"intention\":0}\n");
        let body = reply.split('"').nth(3).unwrap();
        let mut q = [0; 6];
        assert_eq!(super::super::packed::decode(body.as_bytes(), 3, &mut q), Ok(6));
        assert_eq!(q, [500, 600, 700, 500, 500, 500]);
        let nose = prediction(ReplyFormat { packed: true, joints: 1, horizons: 0b101, decimals: Some(1), ..mm_full() });
        let mut q = [0; 6];
        let body = nose.split('"').nth(3).unwrap();
        assert_eq!(super::super::packed::decode(body.as_bytes(), 3, &mut q), Ok(6));
        use super::super::packed::NOT_FINITE;
        assert_eq!(q, [-13000, -12000, -11000, NOT_FINITE, NOT_FINITE, 5000]);
        let far = [[1e5f32; FEATURES]];
        let far = text(&Ok(Response::Prediction {
            frames: &far,
            intention: Intention::Collaborative,
            format: ReplyFormat { joints: 1, ..mm },
        }));
        assert_eq!(far, "{\"prediction\":[[100000000.0,100000000.0,100000000.0]],\"intention\":0}\n");
    }
}
