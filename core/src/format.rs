//! The weight file: one versioned, checksummed binary format, parsed only here.
//!
//! `host-trainer` writes it, the root `build.rs` turns it into `static` tables, the CLI and the
//! tests read it at run time; all of them go through this module, so they cannot disagree.
//!
//! ```text
//! offset  size  field
//!  0      4     magic "IMWF"
//!  4      2     version (4), u16 LE; files of version 3 (the same layout without the note) are still
//!               read, f32 files of versions 1 and 2 too, int8 files of those (no DC refinement, no row
//!               shifts, int8 fc_in/fc_out) are not
//!  6      1     model kind: 0 predictor with intention embedding, 1 predictor without (siMLPe), 2 classifier;
//!               6, 7 and 5 are 0, 1 and 2 reading windows relative to the end effector (the same tensors; see
//!               [`InputFrame`]), 12 is 5 reading the end effector's path too ([`InputFrame::GripperPath`]);
//!               9, 10 and 15 are 0, 1 and 2 reading windows in the person's frame ([`InputFrame::Body`]);
//!               19, 20 and 17 are 0, 1 and 2 reading them from the end effector turned to the person's
//!               heading ([`InputFrame::EndEffectorBody`]).
//!               Kinds with the same tensors differ in at least two bits, so no one-bit flip of the
//!               (unchecksummed) header turns a file into a valid one of another frame
//!  7      1     storage: 0 f32, 1 int8 with one bf16 scale per output channel
//!  8      16    dims, 8 × u16 LE: frames_in 50, frames_out 10 (25: a one-shot predictor), features 27, blocks 48
//!               (the model's depth: 1 to 48),
//!               intentions 2, head_hidden1 128, head_hidden2 64, rollout_frames 25
//! 24      4     payload length in bytes, u32 LE
//! 28      4     CRC-32 (IEEE) of the payload, u32 LE
//! 32      …     payload: the note, then the tensors below, in this order, little-endian, no padding
//! ```
//! The note (version 4) opens the payload: its length `N` (u16 LE, at most [`MAX_NOTE_LEN`]), then `N`
//! bytes of UTF-8 text saying what produced the file (the trainer writes its recipe, data and seed;
//! [`read_note`] reads it). The tables built from a file do not hold it.
//! Tensors: `fc_in` matrix, `fc_in` `bias[27]`; (predictor with intention) `embedding[2][27]`;
//! `blocks` × (temporal matrix, `alpha[27]`, `beta[27]`); `fc_out` matrix, `bias[27]`; (classifier)
//! hidden1 matrix, `bias[128]`, hidden2 matrix, `bias[64]`, logits matrix, `bias[2]`.
//! A matrix `IN → OUT` is `[IN][OUT]` elements (input-major, see [`crate::Matrix`]); fc_in and
//! fc_out are f32 in every storage. With int8 storage the other matrices' `OUT` bf16 scales
//! (u16 LE) follow their `i8` elements, and a temporal matrix is
//! followed by its 50 `i8` DC-row refinements and its 50 `i8` row shifts (see [`crate::element`]).
//! Every f32 and scale must be finite, scales non-negative, row shifts within
//! `0..=`[`MAX_ROW_SHIFT`].

use core::fmt;

pub use crate::crc::crc32;
use crate::dims::{
    BLOCKS, FEATURES, FRAMES_IN, FRAMES_OUT, HEAD_HIDDEN1, HEAD_HIDDEN2, INTENTIONS, ONE_SHOT_FRAMES, ROLLOUT_FRAMES,
};
use crate::element::Element;
pub use crate::element::{MAX_ROW_SHIFT, Storage, TensorVisitor};
use crate::linear::{Linear, Matrix};
use crate::weights::{Backbone, Block, ClassifierWeights, Head, Horizon, InputFrame, PredictorWeights};

/// The file's first four bytes.
pub const MAGIC: [u8; 4] = *b"IMWF";
/// The format version this crate reads and writes.
pub const VERSION: u16 = 4;
/// The version before the note: the same tensors, still read in either storage.
pub const VERSION_WITHOUT_NOTE: u16 = 3;
/// The earlier versions, still read for f32 files (their tensors' layout did not change).
pub const VERSIONS_F32_ONLY: [u16; 2] = [1, 2];
/// The longest note a file may carry, in bytes.
pub const MAX_NOTE_LEN: usize = 2048;
/// Bytes before the payload.
pub const HEADER_LEN: usize = 32;
/// Bytes of the note's length field, the first of the payload (version 4).
const NOTE_LEN_BYTES: usize = 2;
/// The dims every file must carry, in header order.
const DIMS: [(&str, usize); 8] = [
    ("frames_in", FRAMES_IN),
    ("frames_out", FRAMES_OUT),
    ("features", FEATURES),
    ("blocks", BLOCKS),
    ("intentions", INTENTIONS),
    ("head_hidden1", HEAD_HIDDEN1),
    ("head_hidden2", HEAD_HIDDEN2),
    ("rollout_frames", ROLLOUT_FRAMES),
];

/// What a weight file holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ModelKind {
    /// IntentMotion predictor, with the intention embedding (126,558 parameters).
    Predictor = 0,
    /// siMLPe predictor, no intention embedding (126,504 parameters).
    PredictorNoIntention = 1,
    /// Intention classifier (138,474 parameters), reading its window in the world frame.
    Classifier = 2,
    /// Intention classifier reading its window relative to the end effector (the tensors of 2).
    ClassifierEndEffector = 5,
    /// Intention classifier reading its window relative to the end effector, with the end
    /// effector's path in the left wrist's slot (the tensors of 2).
    ClassifierGripperPath = 12,
    /// IntentMotion predictor reading its window relative to the end effector (the tensors of 0).
    PredictorEndEffector = 6,
    /// siMLPe predictor reading its window relative to the end effector (the tensors of 1).
    PredictorNoIntentionEndEffector = 7,
    /// IntentMotion predictor reading its window in the person's frame (the tensors of 0).
    PredictorBody = 9,
    /// siMLPe predictor reading its window in the person's frame (the tensors of 1).
    PredictorNoIntentionBody = 10,
    /// Intention classifier reading its window in the person's frame (the tensors of 2).
    ClassifierBody = 15,
    /// IntentMotion predictor reading its window from the end effector turned to the person's
    /// heading (the tensors of 0).
    PredictorEndEffectorBody = 19,
    /// siMLPe predictor reading its window from the end effector turned to the person's heading
    /// (the tensors of 1).
    PredictorNoIntentionEndEffectorBody = 20,
    /// Intention classifier reading its window from the end effector turned to the person's
    /// heading (the tensors of 2).
    ClassifierEndEffectorBody = 17,
}

impl ModelKind {
    /// Every kind.
    pub const ALL: [Self; 13] = [
        Self::Predictor,
        Self::PredictorNoIntention,
        Self::Classifier,
        Self::ClassifierEndEffector,
        Self::ClassifierGripperPath,
        Self::PredictorEndEffector,
        Self::PredictorNoIntentionEndEffector,
        Self::PredictorBody,
        Self::PredictorNoIntentionBody,
        Self::ClassifierBody,
        Self::PredictorEndEffectorBody,
        Self::PredictorNoIntentionEndEffectorBody,
        Self::ClassifierEndEffectorBody,
    ];

    /// The kind whose header byte is `byte`.
    pub fn from_byte(byte: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|&kind| kind as u8 == byte)
    }

    /// Whether the file holds a classifier (of any input frame).
    pub const fn is_classifier(self) -> bool {
        matches!(
            self,
            Self::Classifier
                | Self::ClassifierEndEffector
                | Self::ClassifierGripperPath
                | Self::ClassifierBody
                | Self::ClassifierEndEffectorBody
        )
    }

    /// The frame the model reads its window in.
    pub const fn input(self) -> InputFrame {
        match self {
            Self::Predictor | Self::PredictorNoIntention | Self::Classifier => InputFrame::World,
            Self::ClassifierEndEffector | Self::PredictorEndEffector | Self::PredictorNoIntentionEndEffector => {
                InputFrame::EndEffector
            }
            Self::ClassifierGripperPath => InputFrame::GripperPath,
            Self::PredictorBody | Self::PredictorNoIntentionBody | Self::ClassifierBody => InputFrame::Body,
            Self::PredictorEndEffectorBody
            | Self::PredictorNoIntentionEndEffectorBody
            | Self::ClassifierEndEffectorBody => InputFrame::EndEffectorBody,
        }
    }

    /// Whether the file holds a predictor with the intention embedding (of either input frame).
    const fn conditioned(self) -> bool {
        matches!(
            self,
            Self::Predictor | Self::PredictorEndEffector | Self::PredictorBody | Self::PredictorEndEffectorBody
        )
    }
}

/// A parsed and checked header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Header {
    /// The format version (see [`VERSION`]).
    pub version: u16,
    /// What the file holds.
    pub kind: ModelKind,
    /// How its weights are stored.
    pub storage: Storage,
    /// The frames one forward pass predicts (`frames_out`: 10, or 25 for a one-shot predictor).
    pub horizon: Horizon,
    /// The backbone's depth (`blocks`: 1 to [`BLOCKS`]).
    pub depth: usize,
    /// Bytes of the note (0 for files older than version 4).
    pub note_len: usize,
    /// Payload bytes (the note's and the tensors').
    pub payload_len: u32,
    /// CRC-32 of the payload.
    pub checksum: u32,
}

/// Why a weight file was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum FormatError {
    /// Fewer bytes than a header.
    TooShort {
        /// Bytes given.
        len: usize,
    },
    /// The file does not start with `IMWF`.
    BadMagic,
    /// A version this build does not read.
    UnsupportedVersion {
        /// The file's version.
        found: u16,
    },
    /// An unknown model-kind byte.
    UnknownKind {
        /// The byte.
        found: u8,
    },
    /// An unknown storage byte.
    UnknownStorage {
        /// The byte.
        found: u8,
    },
    /// The file was made for other model sizes.
    DimensionMismatch {
        /// Which size.
        field: &'static str,
        /// This build's size.
        expected: u16,
        /// The file's size.
        found: u16,
    },
    /// The file's backbone is deeper than this build's [`BLOCKS`], or has no block.
    DepthOutOfRange {
        /// The file's `blocks`.
        found: u16,
    },
    /// The header's payload length is not the number of bytes that follow it.
    LengthMismatch {
        /// Length in the header.
        header: u32,
        /// Bytes after the header.
        actual: usize,
    },
    /// The payload is corrupt.
    ChecksumMismatch {
        /// CRC-32 in the header.
        expected: u32,
        /// CRC-32 of the payload.
        computed: u32,
    },
    /// The file holds another model than the caller asked for.
    WrongKind {
        /// What was asked for.
        wanted: &'static str,
        /// What the file holds.
        found: ModelKind,
    },
    /// The file's storage is not the one of the weights being filled.
    WrongStorage {
        /// The weights' storage.
        wanted: Storage,
        /// The file's storage.
        found: Storage,
    },
    /// The payload ends before the last tensor.
    Truncated,
    /// Bytes are left after the last tensor.
    TrailingBytes {
        /// How many.
        count: usize,
    },
    /// A weight is NaN or infinite, or a scale is negative.
    NonFinite {
        /// Byte offset of the value in the file.
        offset: usize,
    },
    /// A temporal layer's row shift is outside `0..=MAX_ROW_SHIFT`.
    BadRowShift {
        /// Byte offset of the shift in the file.
        offset: usize,
    },
    /// The note is longer than [`MAX_NOTE_LEN`] or than the payload, or is not UTF-8.
    BadNote {
        /// The note's length in its length field.
        len: u16,
    },
}

impl fmt::Display for FormatError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::TooShort { len } => write!(f, "weight file too short: {len} bytes, a header is {HEADER_LEN}"),
            Self::BadMagic => write!(f, "not an IntentMotion weight file (magic is not \"IMWF\")"),
            Self::UnsupportedVersion { found } => {
                write!(f, "weight file version {found}; this build reads version {VERSION}")
            }
            Self::UnknownKind { found } => write!(f, "unknown model kind {found}"),
            Self::UnknownStorage { found } => write!(f, "unknown weight storage {found}"),
            Self::DimensionMismatch { field, expected, found } => {
                write!(f, "weight file has {field} = {found}; this build is compiled for {expected}")
            }
            Self::DepthOutOfRange { found } => {
                write!(f, "weight file has blocks = {found}; a backbone holds 1 to {BLOCKS} blocks")
            }
            Self::LengthMismatch { header, actual } => {
                write!(f, "header says {header} payload bytes, the file has {actual}")
            }
            Self::ChecksumMismatch { expected, computed } => {
                write!(f, "checksum mismatch: header {expected:#010x}, payload {computed:#010x} (corrupt file)")
            }
            Self::WrongKind { wanted, found } => {
                write!(f, "expected a {wanted} weight file, found a {found:?}")
            }
            Self::WrongStorage { wanted, found } => {
                write!(f, "expected {wanted:?} weights, the file stores {found:?}")
            }
            Self::Truncated => write!(f, "payload ends before the last tensor"),
            Self::TrailingBytes { count } => write!(f, "{count} bytes left after the last tensor"),
            Self::NonFinite { offset } => write!(f, "weight at byte {offset} is not finite"),
            Self::BadRowShift { offset } => {
                write!(f, "row shift at byte {offset} is outside 0..={MAX_ROW_SHIFT}")
            }
            Self::BadNote { len } => write!(
                f,
                "the note ({len} bytes) is longer than the payload or {MAX_NOTE_LEN} bytes, or is not UTF-8 text"
            ),
        }
    }
}

impl core::error::Error for FormatError {}

/// Reads and checks the header of `bytes`, and the payload's length and checksum.
///
/// # Errors
/// Any [`FormatError`] but `WrongKind`, `WrongStorage`, `Truncated`, `TrailingBytes`, `NonFinite`,
/// `BadRowShift` (`BadNote` included: the note is checked here).
pub fn read_header(bytes: &[u8]) -> Result<Header, FormatError> {
    let (head, payload) = bytes.split_at_checked(HEADER_LEN).ok_or(FormatError::TooShort { len: bytes.len() })?;
    let u16_at = |i: usize| head.get(i..).and_then(<[u8]>::first_chunk).map_or(0, |b| u16::from_le_bytes(*b));
    let u32_at = |i: usize| head.get(i..).and_then(<[u8]>::first_chunk).map_or(0, |b| u32::from_le_bytes(*b));
    if head.get(..4) != Some(&MAGIC[..]) {
        return Err(FormatError::BadMagic);
    }
    let version = u16_at(4);
    let storage_byte = head.get(7).copied().unwrap_or(u8::MAX);
    let f32_only = VERSIONS_F32_ONLY.contains(&version) && storage_byte == Storage::F32 as u8;
    if version != VERSION && version != VERSION_WITHOUT_NOTE && !f32_only {
        return Err(FormatError::UnsupportedVersion { found: version });
    }
    let kind_byte = head.get(6).copied().unwrap_or(u8::MAX);
    let Some(kind) = ModelKind::from_byte(kind_byte) else {
        return Err(FormatError::UnknownKind { found: kind_byte });
    };
    let storage = match storage_byte {
        0 => Storage::F32,
        1 => Storage::Int8,
        found => return Err(FormatError::UnknownStorage { found }),
    };
    let (dims, _) = head.get(8..24).unwrap_or_default().as_chunks::<2>();
    let mut horizon = Horizon::Rollout;
    let mut depth = BLOCKS;
    for (&(field, expected), &bytes) in DIMS.iter().zip(dims) {
        let found = u16::from_le_bytes(bytes);
        let one_shot = field == "frames_out" && !kind.is_classifier() && usize::from(found) == ONE_SHOT_FRAMES;
        if one_shot {
            horizon = Horizon::OneShot;
        } else if field == "blocks" {
            if !(1..=BLOCKS).contains(&usize::from(found)) {
                return Err(FormatError::DepthOutOfRange { found });
            }
            depth = usize::from(found);
        } else if usize::from(found) != expected {
            return Err(FormatError::DimensionMismatch { field, expected: expected as u16, found });
        }
    }
    let payload_len = u32_at(24);
    if usize::try_from(payload_len) != Ok(payload.len()) {
        return Err(FormatError::LengthMismatch { header: payload_len, actual: payload.len() });
    }
    let checksum = u32_at(28);
    let computed = crc32(payload);
    if computed != checksum {
        return Err(FormatError::ChecksumMismatch { expected: checksum, computed });
    }
    let note_len = if version == VERSION { note(payload)?.len() } else { 0 };
    Ok(Header { version, kind, storage, horizon, depth, note_len, payload_len, checksum })
}

/// The note of a version-4 payload: its length field, then that many bytes of UTF-8.
fn note(payload: &[u8]) -> Result<&str, FormatError> {
    let len = payload.first_chunk().map_or(0, |b| u16::from_le_bytes(*b));
    let text = payload.get(NOTE_LEN_BYTES..).and_then(|rest| rest.get(..usize::from(len)));
    match text.map(core::str::from_utf8) {
        Some(Ok(text)) if text.len() <= MAX_NOTE_LEN => Ok(text),
        _ => Err(FormatError::BadNote { len }),
    }
}

impl Header {
    /// The byte offset of the first tensor: after the header and, from version 4, the note.
    pub fn tensors_start(&self) -> usize {
        if self.version == VERSION {
            HEADER_LEN.saturating_add(NOTE_LEN_BYTES).saturating_add(self.note_len)
        } else {
            HEADER_LEN
        }
    }
}

/// What produced the weight file in `bytes` (its note; empty for files older than version 4).
///
/// # Errors
/// As [`read_header`].
pub fn read_note(bytes: &[u8]) -> Result<&str, FormatError> {
    let header = read_header(bytes)?;
    if header.version != VERSION {
        return Ok("");
    }
    note(bytes.get(HEADER_LEN..).unwrap_or_default())
}

/// Fills `weights` from a predictor weight file (with or without intention embedding).
///
/// # Errors
/// Header errors (see [`read_header`]), `WrongKind` for a classifier file, `WrongStorage` when
/// the file's storage is not `E`'s, payload errors.
pub fn read_predictor<E: Element>(bytes: &[u8], weights: &mut PredictorWeights<E>) -> Result<Header, FormatError> {
    let header = read_header(bytes)?;
    if header.kind.is_classifier() {
        return Err(FormatError::WrongKind { wanted: "predictor", found: header.kind });
    }
    let conditioned = header.kind.conditioned();
    check_storage::<E>(header.storage)?;
    weights.conditioned = conditioned;
    weights.backbone.input = header.kind.input();
    weights.horizon = header.horizon;
    if !conditioned {
        weights.embedding = [[0.0; FEATURES]; INTENTIONS];
    }
    weights.backbone.set_depth(header.depth);
    read_payload(bytes, &header, |reader| weights.visit(reader))?;
    Ok(header)
}

/// Fills `weights` from a classifier weight file.
///
/// # Errors
/// As [`read_predictor`], `WrongKind` for a predictor file.
pub fn read_classifier<E: Element>(bytes: &[u8], weights: &mut ClassifierWeights<E>) -> Result<Header, FormatError> {
    let header = read_header(bytes)?;
    if !header.kind.is_classifier() {
        return Err(FormatError::WrongKind { wanted: "classifier", found: header.kind });
    }
    weights.backbone.input = header.kind.input();
    check_storage::<E>(header.storage)?;
    weights.backbone.set_depth(header.depth);
    read_payload(bytes, &header, |reader| weights.visit(reader))?;
    Ok(header)
}

fn check_storage<E: Element>(found: Storage) -> Result<(), FormatError> {
    if found == E::STORAGE { Ok(()) } else { Err(FormatError::WrongStorage { wanted: E::STORAGE, found }) }
}

fn read_payload(
    bytes: &[u8],
    header: &Header,
    visit: impl FnOnce(&mut PayloadReader<'_>) -> Result<(), FormatError>,
) -> Result<(), FormatError> {
    let mut reader = PayloadReader { bytes, pos: header.tensors_start() };
    visit(&mut reader)?;
    match bytes.len().saturating_sub(reader.pos) {
        0 => Ok(()),
        count => Err(FormatError::TrailingBytes { count }),
    }
}

struct PayloadReader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl PayloadReader<'_> {
    fn take(&mut self, len: usize) -> Result<&[u8], FormatError> {
        let end = self.pos.checked_add(len).ok_or(FormatError::Truncated)?;
        let chunk = self.bytes.get(self.pos..end).ok_or(FormatError::Truncated)?;
        self.pos = end;
        Ok(chunk)
    }
}

impl TensorVisitor for PayloadReader<'_> {
    type Error = FormatError;

    fn f32s(&mut self, values: &mut [f32]) -> Result<(), FormatError> {
        let start = self.pos;
        let chunk = self.take(values.len().checked_mul(4).ok_or(FormatError::Truncated)?)?;
        let (words, _) = chunk.as_chunks::<4>();
        for (i, (value, word)) in values.iter_mut().zip(words).enumerate() {
            let v = f32::from_le_bytes(*word);
            if !v.is_finite() {
                return Err(FormatError::NonFinite { offset: start.saturating_add(i.saturating_mul(4)) });
            }
            *value = v;
        }
        Ok(())
    }

    fn i8s(&mut self, values: &mut [i8]) -> Result<(), FormatError> {
        let chunk = self.take(values.len())?;
        for (value, &byte) in values.iter_mut().zip(chunk) {
            *value = i8::from_le_bytes([byte]);
        }
        Ok(())
    }

    fn row_shifts(&mut self, values: &mut [i8]) -> Result<(), FormatError> {
        let start = self.pos;
        self.i8s(values)?;
        match values.iter().position(|s| !(0..=MAX_ROW_SHIFT).contains(s)) {
            Some(i) => Err(FormatError::BadRowShift { offset: start.saturating_add(i) }),
            None => Ok(()),
        }
    }

    fn bf16s(&mut self, values: &mut [u16]) -> Result<(), FormatError> {
        let start = self.pos;
        let chunk = self.take(values.len().checked_mul(2).ok_or(FormatError::Truncated)?)?;
        let (words, _) = chunk.as_chunks::<2>();
        for (i, (value, word)) in values.iter_mut().zip(words).enumerate() {
            let bits = u16::from_le_bytes(*word);
            let scale = crate::element::bf16_to_f32(bits);
            if !scale.is_finite() || scale < 0.0 {
                return Err(FormatError::NonFinite { offset: start.saturating_add(i.saturating_mul(2)) });
            }
            *value = bits;
        }
        Ok(())
    }
}

impl<E: Element, const IN: usize, const OUT: usize> Matrix<E, IN, OUT> {
    fn visit<V: TensorVisitor>(&mut self, v: &mut V) -> Result<(), V::Error> {
        E::visit::<V, OUT>(self.weight.as_flattened_mut(), &mut self.scales, v)
    }
}

impl<E: Element, const IN: usize, const OUT: usize> Linear<E, IN, OUT> {
    fn visit<V: TensorVisitor>(&mut self, v: &mut V) -> Result<(), V::Error> {
        self.matrix.visit(v)?;
        v.f32s(&mut self.bias)
    }
}

impl<E: Element> Backbone<E> {
    /// Uses the first `depth` blocks and zeroes the others (as [`Backbone::zeroed`] leaves them),
    /// so weights read from a shallower file compare equal however they were filled before.
    fn set_depth(&mut self, depth: usize) {
        self.depth = depth;
        for block in self.blocks.iter_mut().skip(depth) {
            *block = Block::zeroed();
        }
    }

    /// The backbone's tensors in file order (its `depth` blocks), with `between` visited right
    /// after fc_in.
    fn visit<V: TensorVisitor>(
        &mut self,
        v: &mut V,
        between: impl FnOnce(&mut V) -> Result<(), V::Error>,
    ) -> Result<(), V::Error> {
        self.fc_in.visit(v)?;
        between(v)?;
        for Block { temporal, dc_fine, row_shift, alpha, beta } in self.used_blocks_mut() {
            temporal.visit(v)?;
            E::visit_row_codes(dc_fine, row_shift, v)?;
            v.f32s(alpha)?;
            v.f32s(beta)?;
        }
        self.fc_out.visit(v)
    }
}

impl<E: Element> PredictorWeights<E> {
    /// Visits every tensor in file order.
    ///
    /// # Errors
    /// The visitor's.
    pub fn visit<V: TensorVisitor>(&mut self, v: &mut V) -> Result<(), V::Error> {
        let Self { backbone, embedding, conditioned, .. } = self;
        backbone.visit(v, |v| if *conditioned { v.f32s(embedding.as_flattened_mut()) } else { Ok(()) })
    }

    /// The model kind this predictor is written as (a predictor reads
    /// [`InputFrame::GripperPath`] as [`InputFrame::EndEffector`], and is written so).
    pub fn kind(&self) -> ModelKind {
        match (self.conditioned, self.backbone.input) {
            (true, InputFrame::World) => ModelKind::Predictor,
            (false, InputFrame::World) => ModelKind::PredictorNoIntention,
            (true, InputFrame::EndEffector | InputFrame::GripperPath) => ModelKind::PredictorEndEffector,
            (false, InputFrame::EndEffector | InputFrame::GripperPath) => ModelKind::PredictorNoIntentionEndEffector,
            (true, InputFrame::Body) => ModelKind::PredictorBody,
            (false, InputFrame::Body) => ModelKind::PredictorNoIntentionBody,
            (true, InputFrame::EndEffectorBody) => ModelKind::PredictorEndEffectorBody,
            (false, InputFrame::EndEffectorBody) => ModelKind::PredictorNoIntentionEndEffectorBody,
        }
    }
}

impl<E: Element> ClassifierWeights<E> {
    /// Visits every tensor in file order.
    ///
    /// # Errors
    /// The visitor's.
    pub fn visit<V: TensorVisitor>(&mut self, v: &mut V) -> Result<(), V::Error> {
        let Self { backbone, head: Head { hidden1, hidden2, logits }, .. } = self;
        backbone.visit(v, |_| Ok(()))?;
        hidden1.visit(v)?;
        hidden2.visit(v)?;
        logits.visit(v)
    }

    /// The model kind this classifier is written as.
    pub fn kind(&self) -> ModelKind {
        match self.backbone.input {
            InputFrame::World => ModelKind::Classifier,
            InputFrame::EndEffector => ModelKind::ClassifierEndEffector,
            InputFrame::GripperPath => ModelKind::ClassifierGripperPath,
            InputFrame::Body => ModelKind::ClassifierBody,
            InputFrame::EndEffectorBody => ModelKind::ClassifierEndEffectorBody,
        }
    }
}

/// Writing weight files (host only; the tests use it too).
#[cfg(any(feature = "std", test))]
mod write {
    use std::boxed::Box;
    use std::vec::Vec;

    use super::{
        DIMS, FormatError, HEADER_LEN, Horizon, MAGIC, MAX_NOTE_LEN, ModelKind, TensorVisitor, VERSION, crc32,
    };
    use crate::element::Element;
    use crate::weights::{ClassifierWeights, PredictorWeights};

    struct PayloadWriter(Vec<u8>);

    impl TensorVisitor for PayloadWriter {
        type Error = FormatError;

        fn f32s(&mut self, values: &mut [f32]) -> Result<(), FormatError> {
            self.0.extend(values.iter().flat_map(|v| v.to_le_bytes()));
            Ok(())
        }

        fn i8s(&mut self, values: &mut [i8]) -> Result<(), FormatError> {
            self.0.extend(values.iter().flat_map(|v| v.to_le_bytes()));
            Ok(())
        }

        fn row_shifts(&mut self, values: &mut [i8]) -> Result<(), FormatError> {
            self.i8s(values)
        }

        fn bf16s(&mut self, values: &mut [u16]) -> Result<(), FormatError> {
            self.0.extend(values.iter().flat_map(|v| v.to_le_bytes()));
            Ok(())
        }
    }

    fn file<E: Element>(kind: ModelKind, horizon: Horizon, depth: usize, payload: &[u8]) -> Vec<u8> {
        let mut out = Vec::with_capacity(HEADER_LEN.saturating_add(payload.len()));
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&VERSION.to_le_bytes());
        out.push(kind as u8);
        out.push(E::STORAGE as u8);
        for (field, dim) in DIMS {
            let dim = match field {
                "frames_out" => horizon.frames(),
                "blocks" => depth,
                _ => dim,
            };
            out.extend_from_slice(&(dim as u16).to_le_bytes());
        }
        out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
        out.extend_from_slice(&crc32(payload).to_le_bytes());
        out.extend_from_slice(payload);
        out
    }

    /// The payload: `note` (cut at a character boundary to [`MAX_NOTE_LEN`] bytes), then the
    /// tensors `visit` writes.
    fn payload(note: &str, visit: impl FnOnce(&mut PayloadWriter) -> Result<(), FormatError>) -> Vec<u8> {
        let end = (0..=note.len().min(MAX_NOTE_LEN)).rev().find(|&i| note.is_char_boundary(i)).unwrap_or(0);
        let note = note.as_bytes().get(..end).unwrap_or_default();
        let mut writer = PayloadWriter((note.len() as u16).to_le_bytes().to_vec());
        writer.0.extend_from_slice(note);
        // PayloadWriter never fails.
        let _ = visit(&mut writer);
        writer.0
    }

    impl<E: Element> PredictorWeights<E> {
        /// The weight file of this predictor, without a note.
        pub fn to_weight_file(&self) -> Vec<u8> {
            self.to_weight_file_with_note("")
        }

        /// The weight file of this predictor, with `note` saying what produced it (at most
        /// [`MAX_NOTE_LEN`] bytes are kept).
        pub fn to_weight_file_with_note(&self, note: &str) -> Vec<u8> {
            // The visitor walk takes `&mut`; the writer only reads, so it walks a copy.
            let mut copy = Box::new(self.clone());
            file::<E>(self.kind(), self.horizon, self.backbone.depth, &payload(note, |w| copy.visit(w)))
        }
    }

    impl<E: Element> ClassifierWeights<E> {
        /// The weight file of this classifier, without a note.
        pub fn to_weight_file(&self) -> Vec<u8> {
            self.to_weight_file_with_note("")
        }

        /// The weight file of this classifier, with `note` saying what produced it (at most
        /// [`MAX_NOTE_LEN`] bytes are kept).
        pub fn to_weight_file_with_note(&self, note: &str) -> Vec<u8> {
            let mut copy = Box::new(self.clone());
            let payload = payload(note, |w| copy.visit(w));
            file::<E>(self.kind(), Horizon::Rollout, self.backbone.depth, &payload)
        }
    }
}

#[cfg(test)]
mod tests {
    //! Every [`FormatError`]: the bad file, the exact error, and that a good file read into the
    //! same weights afterwards still works (and leaves no trace of the bad one).

    use super::*;

    /// Fills tensors with distinct small values (f32), a ramp (i8) and positive scales.
    struct Fill(u32);

    impl TensorVisitor for Fill {
        type Error = FormatError;

        fn f32s(&mut self, values: &mut [f32]) -> Result<(), FormatError> {
            for v in values {
                self.0 = self.0.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                *v = (self.0 >> 8) as f32 / (1 << 24) as f32 - 0.5;
            }
            Ok(())
        }
        fn i8s(&mut self, values: &mut [i8]) -> Result<(), FormatError> {
            values.iter_mut().enumerate().for_each(|(i, v)| *v = (i % 255) as i8);
            Ok(())
        }
        fn row_shifts(&mut self, values: &mut [i8]) -> Result<(), FormatError> {
            values.iter_mut().enumerate().for_each(|(i, v)| *v = (i % (MAX_ROW_SHIFT as usize + 1)) as i8);
            Ok(())
        }
        fn bf16s(&mut self, values: &mut [u16]) -> Result<(), FormatError> {
            values.iter_mut().enumerate().for_each(|(i, v)| *v = 0x3C00 + (i % 64) as u16);
            Ok(())
        }
    }

    fn predictor<E: Element>(weights: &mut PredictorWeights<E>) -> Vec<u8> {
        weights.visit(&mut Fill(7)).unwrap();
        weights.to_weight_file()
    }

    fn classifier<E: Element>(weights: &mut ClassifierWeights<E>) -> Vec<u8> {
        weights.visit(&mut Fill(9)).unwrap();
        weights.to_weight_file()
    }

    /// Where the tensors of a file without a note start: after the note's length field.
    const TENSORS: usize = HEADER_LEN + 2;

    /// `file` (version 4, no note) as a file of the older `version`: no note length field.
    fn without_note(file: &[u8], version: u16) -> Vec<u8> {
        assert_eq!(&file[HEADER_LEN..TENSORS], &[0, 0]);
        let mut old = [&file[..HEADER_LEN], &file[TENSORS..]].concat();
        old[4..6].copy_from_slice(&version.to_le_bytes());
        refresh(&mut old);
        old
    }

    /// Rewrites the header's payload length and CRC to match what follows it.
    fn refresh(file: &mut [u8]) {
        let len = (file.len() - HEADER_LEN) as u32;
        let crc = crc32(&file[HEADER_LEN..]);
        file[24..28].copy_from_slice(&len.to_le_bytes());
        file[28..32].copy_from_slice(&crc.to_le_bytes());
    }

    struct Fixture {
        file: Vec<u8>,
        expected: Box<PredictorWeights<f32>>,
        weights: Box<PredictorWeights<f32>>,
    }

    impl Fixture {
        fn new() -> Self {
            let mut expected = Box::new(PredictorWeights::<f32>::zeroed(true));
            let file = predictor(&mut *expected);
            Self { file, expected, weights: Box::new(PredictorWeights::zeroed(true)) }
        }

        /// `bad` gives `error`; the good file read next into the same weights gives them exactly.
        fn rejects(&mut self, bad: &[u8], error: FormatError) {
            assert_eq!(read_predictor(bad, &mut *self.weights), Err(error));
            let header = read_predictor(&self.file, &mut *self.weights).unwrap();
            assert_eq!((header.kind, header.storage), (ModelKind::Predictor, Storage::F32));
            assert!(*self.weights == *self.expected, "a good read after {error:?} left other weights");
        }
    }

    #[test]
    fn a_written_file_reads_back_for_every_kind_and_storage() {
        let mut f = Fixture::new();
        assert!(read_predictor(&f.file.clone(), &mut *f.weights).is_ok());
        assert!(*f.weights == *f.expected);

        let mut simlpe = Box::new(PredictorWeights::<i8>::zeroed(false));
        let bytes = predictor(&mut *simlpe);
        // Read over a conditioned model, a file without embedding leaves none behind.
        let mut back = Box::new(PredictorWeights::<i8>::zeroed(true));
        read_predictor(&predictor(&mut *Box::new(PredictorWeights::<i8>::zeroed(true))), &mut *back).unwrap();
        assert!(back.embedding != simlpe.embedding);
        let header = read_predictor(&bytes, &mut *back).unwrap();
        assert_eq!((header.kind, header.storage), (ModelKind::PredictorNoIntention, Storage::Int8));
        assert!(*back == *simlpe);

        let mut c = Box::new(ClassifierWeights::<i8>::zeroed());
        let bytes = classifier(&mut *c);
        let mut back = Box::new(ClassifierWeights::<i8>::zeroed());
        assert_eq!(read_classifier(&bytes, &mut *back).unwrap().payload_len as usize, bytes.len() - HEADER_LEN);
        assert!(*back == *c);

        // A classifier of the end effector's frame: kind 5, the same tensors.
        c.backbone.input = InputFrame::EndEffector;
        let relative = c.to_weight_file();
        assert_eq!((relative[6], relative.len()), (ModelKind::ClassifierEndEffector as u8, bytes.len()));
        let header = read_classifier(&relative, &mut *back).unwrap();
        assert_eq!((header.kind, back.backbone.input), (ModelKind::ClassifierEndEffector, InputFrame::EndEffector));
        assert!(*back == *c);
        // And one reading the gripper's path too: kind 12.
        c.backbone.input = InputFrame::GripperPath;
        let path = c.to_weight_file();
        assert_eq!((path[6], path.len()), (ModelKind::ClassifierGripperPath as u8, bytes.len()));
        read_classifier(&path, &mut *back).unwrap();
        assert_eq!(back.backbone.input, InputFrame::GripperPath);
        read_classifier(&bytes, &mut *back).unwrap();
        assert_eq!(back.backbone.input, InputFrame::World, "the kind sets the input frame");

        // Predictors of the end effector's frame: kinds 6 and 7, the tensors of 0 and 1.
        for conditioned in [true, false] {
            let mut p = Box::new(PredictorWeights::<f32>::zeroed(conditioned));
            let world = p.to_weight_file();
            p.backbone.input = InputFrame::EndEffector;
            let relative = p.to_weight_file();
            assert_eq!(relative.len(), world.len());
            let mut back = Box::new(PredictorWeights::<f32>::zeroed(!conditioned));
            let header = read_predictor(&relative, &mut *back).unwrap();
            assert_eq!(header.kind.input(), InputFrame::EndEffector);
            assert!(*back == *p);
            read_predictor(&world, &mut *back).unwrap();
            assert_eq!(back.backbone.input, InputFrame::World);
            // A predictor does not read the gripper's path: it is written as one of the end effector's frame.
            p.backbone.input = InputFrame::GripperPath;
            assert_eq!(p.to_weight_file(), relative);
        }
    }

    /// The header is not checksummed: two kinds with the same tensors differ in at least two
    /// bits, so one flipped bit never reads as a valid model of the other frame.
    #[test]
    fn kinds_of_the_same_tensors_are_two_bits_apart() {
        let tensors = |k: ModelKind| (k.is_classifier(), k.conditioned());
        for a in ModelKind::ALL {
            assert_eq!(ModelKind::from_byte(a as u8), Some(a));
            for b in ModelKind::ALL.into_iter().filter(|&b| b != a && tensors(b) == tensors(a)) {
                assert!((a as u8 ^ b as u8).count_ones() >= 2, "{a:?} and {b:?}");
            }
        }
    }

    #[test]
    fn every_truncation_is_too_short_a_length_mismatch_a_bad_note_or_truncated() {
        let mut f = Fixture::new();
        let full = f.file.clone();
        for len in 0..HEADER_LEN {
            f.rejects(&full[..len], FormatError::TooShort { len });
        }
        let payload = full.len() - HEADER_LEN;
        let cuts = (0..64).chain((64..payload).step_by(4_099)).chain(payload - 64..payload);
        for cut in cuts {
            let header_says = payload as u32;
            f.rejects(&full[..HEADER_LEN + cut], FormatError::LengthMismatch { header: header_says, actual: cut });
            let mut fixed = full[..HEADER_LEN + cut].to_vec();
            refresh(&mut fixed);
            // a payload of 0 or 1 bytes has no room for the note's length field
            let error =
                if cut < TENSORS - HEADER_LEN { FormatError::BadNote { len: 0 } } else { FormatError::Truncated };
            f.rejects(&fixed, error);
        }
    }

    /// Bytes of one block in an f32 file: the temporal matrix, alpha and beta.
    const F32_BLOCK_BYTES: usize = (FRAMES_IN * FRAMES_IN + 2 * FEATURES) * 4;

    #[test]
    fn every_bit_flip_in_the_header_is_its_exact_error() {
        let mut f = Fixture::new();
        let good = f.file.clone();
        let payload = (good.len() - HEADER_LEN) as u32;
        let computed = crc32(&good[HEADER_LEN..]);
        for byte in 0..HEADER_LEN {
            for bit in 0..8 {
                let mut bad = good.clone();
                bad[byte] ^= 1 << bit;
                let flipped = bad[byte];
                let u16_at = |i: usize| u16::from_le_bytes([bad[i], bad[i + 1]]);
                let u32_at = |i: usize| u32::from_le_bytes([bad[i], bad[i + 1], bad[i + 2], bad[i + 3]]);
                let error = match byte {
                    0..4 => FormatError::BadMagic,
                    4..6 => FormatError::UnsupportedVersion { found: u16_at(4) },
                    // Kind 1 (no intention embedding) is valid: its payload is 54 floats shorter.
                    6 if flipped == 1 => FormatError::TrailingBytes { count: INTENTIONS * FEATURES * 4 },
                    6 if flipped == 2 => FormatError::WrongKind { wanted: "predictor", found: ModelKind::Classifier },
                    6 => FormatError::UnknownKind { found: flipped },
                    7 if flipped == 1 => FormatError::WrongStorage { wanted: Storage::F32, found: Storage::Int8 },
                    7 => FormatError::UnknownStorage { found: flipped },
                    // A shallower depth is valid: the blocks it leaves out are trailing bytes.
                    14..16 => match usize::from(u16_at(14)) {
                        found @ 1..=BLOCKS => FormatError::TrailingBytes { count: (BLOCKS - found) * F32_BLOCK_BYTES },
                        _ => FormatError::DepthOutOfRange { found: u16_at(14) },
                    },
                    8..24 => {
                        let (field, expected) = DIMS[(byte - 8) / 2];
                        let found = u16_at(8 + (byte - 8) / 2 * 2);
                        FormatError::DimensionMismatch { field, expected: expected as u16, found }
                    }
                    24..28 => FormatError::LengthMismatch { header: u32_at(24), actual: payload as usize },
                    _ => FormatError::ChecksumMismatch { expected: u32_at(28), computed },
                };
                f.rejects(&bad, error);
            }
        }
    }

    #[test]
    fn a_corrupt_payload_is_a_checksum_mismatch() {
        let mut f = Fixture::new();
        let expected = u32::from_le_bytes(f.file[28..32].try_into().unwrap());
        for offset in [HEADER_LEN, HEADER_LEN + 1_000, f.file.len() - 1] {
            let mut bad = f.file.clone();
            bad[offset] ^= 0x10;
            let computed = crc32(&bad[HEADER_LEN..]);
            assert_ne!(computed, expected);
            f.rejects(&bad, FormatError::ChecksumMismatch { expected, computed });
        }
    }

    #[test]
    fn wrong_version_kind_and_storage_are_named() {
        let mut f = Fixture::new();
        let mut v5 = f.file.clone();
        v5[4..6].copy_from_slice(&5u16.to_le_bytes());
        f.rejects(&v5, FormatError::UnsupportedVersion { found: 5 });
        // Version 3 (no note) is still read in either storage; versions 1 and 2 for f32 files (the
        // same tensors), never for int8 ones (no DC refinement, no row shifts).
        let mut int8 = Box::new(PredictorWeights::<i8>::zeroed(true));
        let int8_file = predictor(&mut *int8);
        for old in VERSIONS_F32_ONLY.into_iter().chain([VERSION_WITHOUT_NOTE]) {
            let f32_file = without_note(&f.file, old);
            assert_eq!(read_predictor(&f32_file, &mut *f.weights).map(|h| h.tensors_start()), Ok(HEADER_LEN));
            assert!(*f.weights == *f.expected);
            assert_eq!(read_note(&f32_file), Ok(""));
            let old_int8 = without_note(&int8_file, old);
            let mut q = Box::new(PredictorWeights::<i8>::zeroed(true));
            if old == VERSION_WITHOUT_NOTE {
                assert!(read_predictor(&old_int8, &mut *q).is_ok());
                assert!(*q == *int8);
            } else {
                assert_eq!(read_predictor(&old_int8, &mut *q), Err(FormatError::UnsupportedVersion { found: old }));
            }
        }

        let classifier_file = classifier(&mut *Box::new(ClassifierWeights::<f32>::zeroed()));
        f.rejects(&classifier_file, FormatError::WrongKind { wanted: "predictor", found: ModelKind::Classifier });
        let mut c = Box::new(ClassifierWeights::<f32>::zeroed());
        assert_eq!(
            read_classifier(&f.file, &mut *c),
            Err(FormatError::WrongKind { wanted: "classifier", found: ModelKind::Predictor })
        );
        assert!(read_classifier(&classifier_file, &mut *c).is_ok());

        let int8 = predictor(&mut *Box::new(PredictorWeights::<i8>::zeroed(true)));
        f.rejects(&int8, FormatError::WrongStorage { wanted: Storage::F32, found: Storage::Int8 });
        let mut q = Box::new(PredictorWeights::<i8>::zeroed(true));
        assert_eq!(
            read_predictor(&f.file, &mut *q),
            Err(FormatError::WrongStorage { wanted: Storage::Int8, found: Storage::F32 })
        );
        assert!(read_predictor(&int8, &mut *q).is_ok());

        let mut wrong_dims = f.file.clone();
        wrong_dims[10..12].copy_from_slice(&60u16.to_le_bytes()); // frames_out
        f.rejects(&wrong_dims, FormatError::DimensionMismatch { field: "frames_out", expected: 10, found: 60 });
        for depth in [0u16, 49] {
            let mut wrong_depth = f.file.clone();
            wrong_depth[14..16].copy_from_slice(&depth.to_le_bytes()); // blocks
            f.rejects(&wrong_depth, FormatError::DepthOutOfRange { found: depth });
        }
    }

    #[test]
    fn non_finite_weights_are_named_by_offset() {
        let mut f = Fixture::new();
        // The first f32, one in the middle, the last one.
        let last = f.file.len() - 4;
        for (offset, value) in [(TENSORS, f32::NAN), (TENSORS + 4 * 20_001, f32::INFINITY), (last, -f32::INFINITY)] {
            let mut bad = f.file.clone();
            bad[offset..offset + 4].copy_from_slice(&value.to_le_bytes());
            refresh(&mut bad);
            f.rejects(&bad, FormatError::NonFinite { offset });
        }
    }

    #[test]
    fn negative_or_non_finite_bf16_scales_are_rejected() {
        let mut weights = Box::new(PredictorWeights::<i8>::zeroed(true));
        let good = predictor(&mut *weights);
        let expected = weights.clone();
        // Block 0's temporal scales follow fc_in (f32 elements and bias), the embedding and the
        // temporal layer's 50 × 50 i8 elements.
        let fc_in = (FEATURES * FEATURES + FEATURES) * 4;
        let offset = TENSORS + fc_in + 4 * INTENTIONS * FEATURES + FRAMES_IN * FRAMES_IN + 2 * 5;
        assert_eq!(u16::from_le_bytes([good[offset], good[offset + 1]]), 0x3C05);
        for bits in [0xBF80u16, 0x8001, 0x7F80, 0xFF80, 0x7FC0] {
            let mut bad = good.clone();
            bad[offset..offset + 2].copy_from_slice(&bits.to_le_bytes());
            refresh(&mut bad);
            assert_eq!(read_predictor(&bad, &mut *weights), Err(FormatError::NonFinite { offset }), "{bits:#06x}");
            assert!(read_predictor(&good, &mut *weights).is_ok());
            assert!(*weights == *expected);
        }
        // Zero and negative zero are allowed scales (an all-zero output channel).
        for bits in [0x0000u16, 0x8000] {
            let mut zero = good.clone();
            zero[offset..offset + 2].copy_from_slice(&bits.to_le_bytes());
            refresh(&mut zero);
            assert!(read_predictor(&zero, &mut *weights).is_ok(), "{bits:#06x}");
        }
    }

    #[test]
    fn row_shifts_outside_their_range_are_rejected() {
        let mut weights = Box::new(PredictorWeights::<i8>::zeroed(true));
        let good = predictor(&mut *weights);
        let expected = weights.clone();
        // Block 0's row shifts follow fc_in (f32 elements and bias), the embedding, block 0's
        // temporal matrix (elements, scales) and its DC refinement.
        let fc_in = (FEATURES * FEATURES + FEATURES) * 4;
        let temporal = FRAMES_IN * FRAMES_IN + 2 * FRAMES_IN;
        let start = TENSORS + fc_in + 4 * INTENTIONS * FEATURES + temporal + FRAMES_IN;
        let shifts: Vec<i8> = good[start..start + FRAMES_IN].iter().map(|&b| b as i8).collect();
        assert_eq!(shifts, (0..FRAMES_IN).map(|i| (i % (MAX_ROW_SHIFT as usize + 1)) as i8).collect::<Vec<_>>());
        for (i, value) in [(0usize, -1i8), (7, MAX_ROW_SHIFT + 1), (49, i8::MAX), (12, i8::MIN)] {
            let mut bad = good.clone();
            bad[start + i] = value as u8;
            refresh(&mut bad);
            assert_eq!(read_predictor(&bad, &mut *weights), Err(FormatError::BadRowShift { offset: start + i }));
            assert!(read_predictor(&good, &mut *weights).is_ok());
            assert!(*weights == *expected);
        }
        assert!(FormatError::BadRowShift { offset: 9 }.to_string().contains("byte 9"));
    }

    #[test]
    fn a_one_shot_predictor_round_trips_and_a_one_shot_classifier_is_rejected() {
        let mut p = Box::new(PredictorWeights::<f32>::zeroed(true));
        p.horizon = Horizon::OneShot;
        let bytes = predictor(&mut *p);
        assert_eq!(u16::from_le_bytes([bytes[10], bytes[11]]), 25);
        let mut back = Box::new(PredictorWeights::<f32>::zeroed(true));
        assert_eq!(read_predictor(&bytes, &mut *back).unwrap().horizon, Horizon::OneShot);
        assert!(*back == *p);
        // the next 10-frame file sets the horizon back
        let ten = predictor(&mut *Box::new(PredictorWeights::<f32>::zeroed(true)));
        assert_eq!(read_predictor(&ten, &mut *back).unwrap().horizon, Horizon::Rollout);
        assert_eq!(back.horizon, Horizon::Rollout);
        let mut c = classifier(&mut *Box::new(ClassifierWeights::<f32>::zeroed()));
        c[10..12].copy_from_slice(&25u16.to_le_bytes());
        assert_eq!(
            read_classifier(&c, &mut *Box::new(ClassifierWeights::<f32>::zeroed())),
            Err(FormatError::DimensionMismatch { field: "frames_out", expected: 10, found: 25 })
        );
    }

    #[test]
    fn a_shallow_backbone_round_trips_with_only_its_blocks_in_the_file() {
        let deep = classifier(&mut *Box::new(ClassifierWeights::<f32>::zeroed()));
        let mut shallow = Box::new(ClassifierWeights::<f32>::zeroed());
        shallow.backbone.depth = 12;
        let bytes = classifier(&mut *shallow);
        assert_eq!(u16::from_le_bytes([bytes[14], bytes[15]]), 12);
        assert_eq!(deep.len() - bytes.len(), 36 * F32_BLOCK_BYTES);
        // read into weights that held a deeper model: the left-out blocks are zeroed again
        let mut back = Box::new(ClassifierWeights::<f32>::zeroed());
        back.visit(&mut Fill(3)).unwrap();
        assert_eq!(read_classifier(&bytes, &mut *back).unwrap().depth, 12);
        assert!(*back == *shallow);
        assert_eq!(back.parameters(), ClassifierWeights::<f32>::PARAMETERS - 36 * (FRAMES_IN * FRAMES_IN + 104));
        // and int8, through quantization
        let q = shallow.quantize();
        let mut q_back = Box::new(ClassifierWeights::<i8>::zeroed());
        assert_eq!(read_classifier(&q.to_weight_file(), &mut *q_back).unwrap().depth, 12);
        assert!(*q_back == q);
    }

    #[test]
    fn a_note_round_trips_and_a_bad_one_is_named() {
        let mut weights = Box::new(PredictorWeights::<f32>::zeroed(true));
        weights.visit(&mut Fill(7)).unwrap();
        let note = "recipe intentmotion; seed 888; données ✓";
        let file = weights.to_weight_file_with_note(note);
        assert_eq!(read_note(&file), Ok(note));
        let header = read_header(&file).unwrap();
        assert_eq!((header.note_len, header.tensors_start()), (note.len(), TENSORS + note.len()));
        let mut back = Box::new(PredictorWeights::<f32>::zeroed(true));
        read_predictor(&file, &mut *back).unwrap();
        assert!(*back == *weights);
        // The tensors are the same bytes as without a note.
        assert_eq!(file[TENSORS + note.len()..], weights.to_weight_file()[TENSORS..]);
        // A note too long is cut at a character boundary to MAX_NOTE_LEN bytes.
        let long = "é".repeat(MAX_NOTE_LEN);
        let cut = weights.to_weight_file_with_note(&long);
        assert_eq!(read_note(&cut), Ok(&long[..MAX_NOTE_LEN]));
        let odd = format!("x{long}");
        assert_eq!(read_note(&weights.to_weight_file_with_note(&odd)).map(str::len), Ok(MAX_NOTE_LEN - 1));
        // Not UTF-8, longer than the payload, longer than MAX_NOTE_LEN.
        let mut bad = file.clone();
        bad[TENSORS] = 0xFF;
        refresh(&mut bad);
        assert_eq!(read_note(&bad), Err(FormatError::BadNote { len: note.len() as u16 }));
        assert_eq!(read_predictor(&bad, &mut *back), Err(FormatError::BadNote { len: note.len() as u16 }));
        for len in [u16::MAX, MAX_NOTE_LEN as u16 + 1] {
            let mut bad = weights.to_weight_file_with_note(&"a".repeat(MAX_NOTE_LEN));
            bad[HEADER_LEN..TENSORS].copy_from_slice(&len.to_le_bytes());
            // The byte after the note is text too: MAX_NOTE_LEN + 1 bytes of UTF-8, too long only.
            bad[TENSORS + MAX_NOTE_LEN] = b'a';
            refresh(&mut bad);
            assert_eq!(read_header(&bad), Err(FormatError::BadNote { len }));
        }
        let mut empty = file[..HEADER_LEN + 1].to_vec();
        refresh(&mut empty);
        assert_eq!(read_header(&empty), Err(FormatError::BadNote { len: 0 }));
    }

    #[test]
    fn trailing_bytes_are_counted() {
        let mut f = Fixture::new();
        for count in [1, 3, 4, 1_000] {
            let mut bad = f.file.clone();
            bad.extend(core::iter::repeat_n(0u8, count));
            refresh(&mut bad);
            f.rejects(&bad, FormatError::TrailingBytes { count });
        }
    }

    #[test]
    fn header_errors_come_from_read_header_alone() {
        let f = Fixture::new();
        let header = read_header(&f.file).unwrap();
        assert_eq!(header.payload_len as usize, f.file.len() - HEADER_LEN);
        assert_eq!(header.checksum, crc32(&f.file[HEADER_LEN..]));
        assert_eq!(read_header(b"IMWF"), Err(FormatError::TooShort { len: 4 }));
        assert_eq!(read_header(&[0; HEADER_LEN]), Err(FormatError::BadMagic));
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926); // the IEEE check value
    }

    #[test]
    fn every_error_explains_itself() {
        let errors = [
            (FormatError::TooShort { len: 5 }, "5 bytes"),
            (FormatError::BadMagic, "IMWF"),
            (FormatError::UnsupportedVersion { found: 9 }, "version 9"),
            (FormatError::UnknownKind { found: 7 }, "kind 7"),
            (FormatError::UnknownStorage { found: 8 }, "storage 8"),
            (FormatError::DimensionMismatch { field: "features", expected: 27, found: 12 }, "features = 12"),
            (FormatError::DepthOutOfRange { found: 60 }, "blocks = 60; a backbone holds 1 to 48"),
            (FormatError::LengthMismatch { header: 10, actual: 11 }, "10 payload bytes, the file has 11"),
            (FormatError::ChecksumMismatch { expected: 1, computed: 2 }, "0x00000001"),
            (FormatError::WrongKind { wanted: "classifier", found: ModelKind::Predictor }, "classifier"),
            (FormatError::WrongStorage { wanted: Storage::Int8, found: Storage::F32 }, "Int8"),
            (FormatError::Truncated, "ends before"),
            (FormatError::BadNote { len: 3000 }, "note (3000 bytes)"),
            (FormatError::TrailingBytes { count: 3 }, "3 bytes left"),
            (FormatError::NonFinite { offset: 40 }, "byte 40"),
        ];
        for (error, text) in errors {
            assert!(error.to_string().contains(text), "{error:?}: {error}");
            let _: &dyn core::error::Error = &error;
        }
    }
}
