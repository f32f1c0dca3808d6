//! A line protocol for a robot computer talking to the predictor over a UART: one JSON object
//! per line in, one JSON object per line out, parsed and written without heap (serde-json-core).
//!
//! # Messages
//!
//! | request line | meaning | reply line |
//! |---|---|---|
//! | `{"t":1234,"joints":[x0,y0,z0,…,x8,y8,z8],"valid":511}` | one tracker frame: `t` ms (u64, strictly increasing), 27 numbers in metres (`3 * joint + axis`, joints as in [`JOINT_NAMES`](crate::JOINT_NAMES)), `valid` optional bit mask of tracked joints (default 511 = all) | `{"ok":"frame","have":37,"valid":511}`: usable frames (50 = ready) and the joints accepted as observed |
//! | `{"cmd":"predict","intention":0}` | next 10 frames for intention 0 (collaborative) or 1 | `{"prediction":[[27 numbers] × 10],"intention":0}` |
//! | `{"cmd":"predict","intention":1,"frames":25}` | 25-frame rollout (`frames`: 10 or 25, default 10) | `{"prediction":[[…] × 25],"intention":1}` |
//! | `{"cmd":"predict"}` (optionally `"frames":25`) | the paper's pipeline: the classifier picks the intention (for 25 frames at each of the 3 steps; the reply gives the mode of 3) | `{"prediction":[…],"intention":1}` |
//! | `{"cmd":"classify"}` | intention of the current window | `{"intention":1,"logits":[-0.3,1.2]}` |
//! | `{"cmd":"reset"}` | forget all frames | `{"ok":"reset"}` |
//! | anything rejected | | `{"error":"out_of_order","detail":"timestamp 1200 ms is not after the last one, 1234 ms"}` |
//!
//! Reply numbers are the shortest decimal that reads back as the same `f32` bits. Field order is
//! free; unknown, duplicate or misplaced fields are errors (a misspelt `"valid"` must not silently
//! mean "all joints tracked"). Joint values must be finite `f32` numbers: a joint the tracker lost
//! is sent with its bit in `valid` cleared (its values are then ignored), or as any finite value
//! beyond ±20 m; both are bridged by the [`stream`](crate::stream) drop-out policy.
//!
//! # Errors
//!
//! Every rejected line changes nothing and gets exactly one error reply; its `error` code is
//! [`ProtocolError::code`]:
//!
//! | code | cause |
//! |---|---|
//! | `line_too_long` | more than [`LINE_CAPACITY`] bytes before the newline ([`LineBuffer`]) |
//! | `malformed` | not one JSON object of the right types: torn line, `NaN`/`Infinity` tokens, negative `t`, trailing bytes, an unknown field's value nested more than [`MAX_SKIP_DEPTH`] deep |
//! | `unknown_field`, `duplicate_field` | a key other than `t joints valid cmd intention frames`, or one given twice |
//! | `missing_field`, `unexpected_field` | a frame without `t` or `joints`; a field that does not belong to the message (`valid` in a command) |
//! | `wrong_length` | `joints` does not hold 27 numbers |
//! | `bad_number` | a joint value that is not a finite `f32`: `null`, or beyond ±3.4e38 |
//! | `bad_value` | unknown `cmd`, `intention` not 0/1, `frames` not 10/25 |
//! | `bad_mask` | `valid` ≥ 512 |
//! | `out_of_order` | `t` not after the last accepted frame |
//! | `not_ready` | a command before 50 usable frames |
//!
//! Blank lines are skipped without a reply (keep-alives).
//!
//! # Example
//! ```
//! use intentmotion_core::protocol::{REPLY_CAPACITY, Session};
//! use intentmotion_core::stream::StreamConfig;
//! use intentmotion_core::{ClassifierWeights, PredictorWeights};
//!
//! let predictor = Box::new(PredictorWeights::<f32>::zeroed(true));
//! let classifier = Box::new(ClassifierWeights::<f32>::zeroed());
//! let mut session = Box::new(Session::new(&*predictor, &*classifier, StreamConfig::DEFAULT));
//! let mut reply = [0u8; REPLY_CAPACITY];
//!
//! let line = br#"{"t":0,"joints":[0,0,1.6, 0,-0.2,1.4, 0,0.2,1.4, 0,-0.3,1.1, 0,0.3,1.1, 0.1,-0.3,0.9, 0.1,0.3,0.9, 0,-0.1,1, 0,0.1,1]}"#;
//! let n = session.handle_line(line, &mut reply)?;
//! assert_eq!(&reply[..n], b"{\"ok\":\"frame\",\"have\":1,\"valid\":511}\n");
//!
//! let n = session.handle_line(br#"{"cmd":"predict","intention":0}"#, &mut reply)?;
//! assert_eq!(&reply[..n], b"{\"error\":\"not_ready\",\"detail\":\"1 of 50 usable frames\"}\n");
//! # Ok::<(), intentmotion_core::protocol::ReplyTooLong>(())
//! ```

use core::fmt;

use serde::de::{self as serde_de, Deserialize, DeserializeSeed, Deserializer, MapAccess, SeqAccess, Visitor};
use serde::{Serialize, Serializer};

use crate::classifier::Classification;
use crate::dims::{FEATURES, FRAMES_OUT, Frame, INTENTIONS, ROLLOUT_FRAMES};
use crate::element::Element;
use crate::predictor::RolloutScratch;
use crate::stream::{ALL_JOINTS, FrameStream, Pushed, StreamConfig, StreamError};
use crate::weights::{ClassifierWeights, PredictorWeights};
use crate::window::{Intention, Window};

/// Longest request line, bytes (a frame of 27 full-precision numbers is about 700).
pub const LINE_CAPACITY: usize = 1024;

/// Longest text of one finite `f32` in a reply, `-0.0000010000001` (found by formatting every
/// finite `f32`).
pub const F32_TEXT_MAX: usize = 16;

/// Longest reply line, bytes: a 25-frame prediction of the longest numbers, each followed by a
/// comma but the last, which is followed by the newline.
pub const REPLY_CAPACITY: usize = r#"{"prediction":[],"intention":1}"#.len()
    + ROLLOUT_FRAMES * "[]".len()
    + ROLLOUT_FRAMES * FEATURES * (F32_TEXT_MAX + 1);

/// One parsed request line.
#[derive(Clone, Debug, PartialEq)]
pub enum Request {
    /// A tracker frame.
    Frame {
        /// Milliseconds.
        timestamp: u64,
        /// `[27]` metres.
        joints: Frame,
        /// Tracked joints, bit `j` = joint `j`.
        valid: u16,
    },
    /// A command that reads the current window.
    Query(Query),
    /// Forget all frames.
    Reset,
}

/// A command answered from the current window (an error while fewer than 50 frames are usable).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Query {
    /// Predict the next frames.
    Predict {
        /// The intention to condition on; `None`: let the classifier decide.
        intention: Option<Intention>,
        /// 25 frames (3 forwards) instead of 10.
        rollout: bool,
    },
    /// Classify the intention.
    Classify,
}

impl Request {
    /// Parses one line (without its newline; trailing whitespace is fine).
    ///
    /// # Errors
    /// Every [`ProtocolError`] but `LineTooLong` and `Stream`.
    pub fn parse(line: &[u8]) -> Result<Self, ProtocolError> {
        let (message, _) = serde_json_core::from_slice::<Message<'_>>(line).map_err(ProtocolError::Malformed)?;
        message.into_request()
    }
}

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

/// A [`FrameStream`] plus the models and working memory to answer requests (about 40 KB, most
/// of it a [`RolloutScratch`]: place it in a `static` on a microcontroller). Answering a 25-frame
/// pipeline command takes about 16 KB of stack on a Cortex-M4F, 5.4 KB of it the [`Window`].
#[derive(Clone, Debug)]
pub struct Session<'w, P: Element, C: Element> {
    predictor: &'w PredictorWeights<P>,
    classifier: &'w ClassifierWeights<C>,
    stream: FrameStream,
    scratch: RolloutScratch,
    /// `[25][27]`: the last prediction, borrowed by [`Response::Prediction`].
    prediction: [Frame; ROLLOUT_FRAMES],
}

impl<'w, P: Element, C: Element> Session<'w, P, C> {
    /// A session with an empty stream.
    pub const fn new(
        predictor: &'w PredictorWeights<P>,
        classifier: &'w ClassifierWeights<C>,
        config: StreamConfig,
    ) -> Self {
        Self {
            predictor,
            classifier,
            stream: FrameStream::new(config),
            scratch: RolloutScratch::new(),
            prediction: [[0.0; FEATURES]; ROLLOUT_FRAMES],
        }
    }

    /// The stream of frames received so far.
    pub fn stream(&self) -> &FrameStream {
        &self.stream
    }

    /// Parses and executes one line.
    ///
    /// # Errors
    /// The line's [`ProtocolError`]; the session is then unchanged.
    pub fn handle(&mut self, line: &[u8]) -> Result<Response<'_>, ProtocolError> {
        let request = Request::parse(line)?;
        self.execute(request)
    }

    /// [`Session::handle`], then [`write_reply`]: writes the reply line (with its `\n`) into
    /// `reply` and returns its length.
    ///
    /// # Errors
    /// [`ReplyTooLong`] if `reply` is shorter than needed; never with [`REPLY_CAPACITY`] bytes.
    /// The line has been executed all the same (an accepted frame is in the stream): only its
    /// reply is lost.
    pub fn handle_line(&mut self, line: &[u8], reply: &mut [u8]) -> Result<usize, ReplyTooLong> {
        write_reply(&self.handle(line), reply)
    }

    /// Executes a parsed request.
    ///
    /// # Errors
    /// [`ProtocolError::Stream`]: the frame was rejected, or no window is ready for a command.
    pub fn execute(&mut self, request: Request) -> Result<Response<'_>, ProtocolError> {
        match request {
            Request::Frame { timestamp, joints, valid } => {
                Ok(Response::Frame(self.stream.push(timestamp, &joints, valid)?))
            }
            Request::Query(query) => {
                // Borrowed from the `Result`: moving it out would put a second 5.4 KB copy on the stack.
                let window = Window::new(*self.stream.ready_frames()?);
                let window = window.as_ref().map_err(|e| StreamError::Invalid(*e))?;
                Ok(self.answer(query, window))
            }
            Request::Reset => {
                self.stream.reset();
                Ok(Response::Reset)
            }
        }
    }

    fn answer(&mut self, query: Query, window: &Window) -> Response<'_> {
        let (predictor, classifier) = (self.predictor, self.classifier);
        let Self { scratch, prediction, .. } = self;
        let (intention, rollout) = match query {
            Query::Classify => return Response::Classification(classifier.classify(window, &mut scratch.forward)),
            Query::Predict { intention, rollout } => (intention, rollout),
        };
        let intention = match (intention, rollout) {
            (Some(intention), true) => {
                *prediction = predictor.rollout(window, intention, scratch);
                intention
            }
            (None, true) => {
                let labelled = classifier.rollout_with(predictor, window, scratch);
                *prediction = labelled.frames;
                labelled.intention
            }
            (given, false) => {
                let intention = given.unwrap_or_else(|| classifier.classify(window, &mut scratch.forward).intention);
                let next = predictor.forward(window, intention, &mut scratch.forward);
                for (dst, src) in prediction.iter_mut().zip(&next) {
                    *dst = *src;
                }
                intention
            }
        };
        let len = if rollout { ROLLOUT_FRAMES } else { FRAMES_OUT };
        Response::Prediction { frames: prediction.get(..len).unwrap_or_default(), intention }
    }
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

/// Splits received bytes into lines of at most `N` bytes (including a trailing `\r`).
#[derive(Clone, Debug, Default)]
pub struct LineBuffer<const N: usize = LINE_CAPACITY> {
    bytes: heapless::Vec<u8, N>,
    /// The current line outgrew the buffer; its bytes are dropped up to the newline.
    overflowed: bool,
    /// The buffer holds a line already handed out.
    complete: bool,
}

impl<const N: usize> LineBuffer<N> {
    /// An empty buffer.
    pub const fn new() -> Self {
        Self { bytes: heapless::Vec::new(), overflowed: false, complete: false }
    }

    /// Takes one received byte. At a `\n` returns the line before it (without `\r\n`), or
    /// [`ProtocolError::LineTooLong`] once for a line that did not fit; blank lines give `None`.
    pub fn push(&mut self, byte: u8) -> Option<Result<&[u8], ProtocolError>> {
        if core::mem::take(&mut self.complete) {
            self.bytes.clear();
        }
        if byte != b'\n' {
            if !self.overflowed && self.bytes.push(byte).is_err() {
                self.overflowed = true;
                self.bytes.clear();
            }
            return None;
        }
        if core::mem::take(&mut self.overflowed) {
            return Some(Err(ProtocolError::LineTooLong { limit: N }));
        }
        if self.bytes.last() == Some(&b'\r') {
            self.bytes.pop();
        }
        if self.bytes.is_empty() {
            return None;
        }
        self.complete = true;
        Some(Ok(&self.bytes))
    }
}

/// The fields of any message, as found in the line.
#[derive(Default)]
struct Message<'a> {
    t: Option<u64>,
    joints: Option<Joints>,
    valid: Option<u16>,
    cmd: Option<&'a str>,
    intention: Option<u64>,
    frames: Option<u64>,
    unknown: bool,
    duplicate: Option<&'static str>,
}

impl Message<'_> {
    fn into_request(self) -> Result<Request, ProtocolError> {
        if self.unknown {
            return Err(ProtocolError::UnknownField);
        }
        if let Some(field) = self.duplicate {
            return Err(ProtocolError::DuplicateField { field });
        }
        let frame_fields =
            [("t", self.t.is_some()), ("joints", self.joints.is_some()), ("valid", self.valid.is_some())];
        let predict_fields = [("intention", self.intention.is_some()), ("frames", self.frames.is_some())];
        let Some(cmd) = self.cmd else {
            reject_present(&predict_fields)?;
            let timestamp = self.t.ok_or(ProtocolError::MissingField { field: "t" })?;
            let joints = self.joints.ok_or(ProtocolError::MissingField { field: "joints" })?.checked()?;
            return Ok(Request::Frame { timestamp, joints, valid: self.valid.unwrap_or(ALL_JOINTS) });
        };
        reject_present(&frame_fields)?;
        match cmd {
            "predict" => {
                let intention = self
                    .intention
                    .map(|label| {
                        usize::try_from(label)
                            .ok()
                            .and_then(Intention::from_label)
                            .ok_or(ProtocolError::BadValue { field: "intention", expected: "0 or 1" })
                    })
                    .transpose()?;
                let rollout = match self.frames {
                    None | Some(10) => false,
                    Some(25) => true,
                    Some(_) => return Err(ProtocolError::BadValue { field: "frames", expected: "10 or 25" }),
                };
                Ok(Request::Query(Query::Predict { intention, rollout }))
            }
            "classify" | "reset" => {
                reject_present(&predict_fields)?;
                Ok(if cmd == "reset" { Request::Reset } else { Request::Query(Query::Classify) })
            }
            _ => Err(ProtocolError::BadValue { field: "cmd", expected: "predict, classify or reset" }),
        }
    }
}

/// The first present field of `fields` as [`ProtocolError::UnexpectedField`].
fn reject_present(fields: &[(&'static str, bool)]) -> Result<(), ProtocolError> {
    match fields.iter().find(|(_, present)| *present) {
        Some(&(field, _)) => Err(ProtocolError::UnexpectedField { field }),
        None => Ok(()),
    }
}

/// The `joints` array: the first 27 values, and how many there were.
struct Joints {
    values: Frame,
    count: usize,
}

impl Joints {
    fn checked(self) -> Result<Frame, ProtocolError> {
        if self.count != FEATURES {
            return Err(ProtocolError::WrongLength { found: self.count });
        }
        match self.values.iter().position(|v| !v.is_finite()) {
            Some(index) => Err(ProtocolError::BadNumber { index }),
            None => Ok(self.values),
        }
    }
}

impl<'de> Deserialize<'de> for Joints {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct JointsVisitor;
        impl<'de> Visitor<'de> for JointsVisitor {
            type Value = Joints;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an array of numbers")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Joints, A::Error> {
                let mut joints = Joints { values: [0.0; FEATURES], count: 0 };
                while let Some(value) = seq.next_element::<f32>()? {
                    if let Some(slot) = joints.values.get_mut(joints.count) {
                        *slot = value;
                    }
                    joints.count = joints.count.saturating_add(1);
                }
                Ok(joints)
            }
        }
        deserializer.deserialize_seq(JointsVisitor)
    }
}

impl<'de> Deserialize<'de> for Message<'de> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct MessageVisitor;
        impl<'de> Visitor<'de> for MessageVisitor {
            type Value = Message<'de>;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a message object")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Message<'de>, A::Error> {
                let mut m = Message::default();
                while let Some(key) = map.next_key::<&'de str>()? {
                    match key {
                        "t" => put(&mut m.t, map.next_value()?, "t", &mut m.duplicate),
                        "joints" => put(&mut m.joints, map.next_value()?, "joints", &mut m.duplicate),
                        "valid" => put(&mut m.valid, map.next_value()?, "valid", &mut m.duplicate),
                        "cmd" => put(&mut m.cmd, map.next_value()?, "cmd", &mut m.duplicate),
                        "intention" => put(&mut m.intention, map.next_value()?, "intention", &mut m.duplicate),
                        "frames" => put(&mut m.frames, map.next_value()?, "frames", &mut m.duplicate),
                        _ => {
                            map.next_value_seed(Skip { depth: 0 })?;
                            m.unknown = true;
                        }
                    }
                }
                Ok(m)
            }
        }
        deserializer.deserialize_map(MessageVisitor)
    }
}

/// Arrays and objects nested deeper than this inside an unknown field's value make the line
/// `malformed`. Skipping a value recurses once per level; without a bound a 1 KB line of `[`
/// would take tens of KB of stack (x86-64 release: > 32 KB for 500 levels), beyond what a
/// microcontroller has.
pub const MAX_SKIP_DEPTH: usize = 8;

/// Skips one JSON value of an unknown field, at most [`MAX_SKIP_DEPTH`] levels deep
/// (serde's `IgnoredAny` has no bound).
#[derive(Clone, Copy)]
struct Skip {
    depth: usize,
}

impl Skip {
    fn nested<E: serde_de::Error>(self) -> Result<Self, E> {
        match self.depth.checked_add(1) {
            Some(depth) if depth <= MAX_SKIP_DEPTH => Ok(Self { depth }),
            _ => Err(E::custom("an unknown field's value nests too deep")),
        }
    }
}

impl<'de> DeserializeSeed<'de> for Skip {
    type Value = ();
    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<(), D::Error> {
        deserializer.deserialize_ignored_any(self)
    }
}

impl<'de> Visitor<'de> for Skip {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("any value")
    }
    fn visit_unit<E: serde_de::Error>(self) -> Result<(), E> {
        Ok(())
    }
    fn visit_bool<E: serde_de::Error>(self, _: bool) -> Result<(), E> {
        Ok(())
    }
    fn visit_i64<E: serde_de::Error>(self, _: i64) -> Result<(), E> {
        Ok(())
    }
    fn visit_u64<E: serde_de::Error>(self, _: u64) -> Result<(), E> {
        Ok(())
    }
    fn visit_f64<E: serde_de::Error>(self, _: f64) -> Result<(), E> {
        Ok(())
    }
    fn visit_str<E: serde_de::Error>(self, _: &str) -> Result<(), E> {
        Ok(())
    }
    fn visit_none<E: serde_de::Error>(self) -> Result<(), E> {
        Ok(())
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        let inner = self.nested()?;
        while seq.next_element_seed(inner)?.is_some() {}
        Ok(())
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
        let inner = self.nested()?;
        while map.next_key_seed(inner)?.is_some() {
            map.next_value_seed(inner)?;
        }
        Ok(())
    }
}

/// Stores a field's value, remembering the first field that came twice.
fn put<T>(slot: &mut Option<T>, value: T, field: &'static str, duplicate: &mut Option<&'static str>) {
    if slot.replace(value).is_some() {
        duplicate.get_or_insert(field);
    }
}

/// Why a line was rejected. See the module docs for the codes.
#[derive(Clone, Debug, PartialEq)]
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
    /// The stream rejected the frame, or has no window yet.
    Stream(StreamError),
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
            Self::Stream(StreamError::NotReady { .. }) => "not_ready",
            Self::Stream(StreamError::OutOfOrder { .. }) => "out_of_order",
            Self::Stream(StreamError::InvalidMask { .. }) => "bad_mask",
            Self::Stream(StreamError::Invalid(_)) => "invalid_window",
        }
    }
}

impl From<StreamError> for ProtocolError {
    fn from(error: StreamError) -> Self {
        Self::Stream(error)
    }
}

impl fmt::Display for ProtocolError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::LineTooLong { limit } => write!(f, "line longer than {limit} bytes, dropped"),
            Self::Malformed(error) => write!(f, "not a message: {error}"),
            Self::UnknownField => f.write_str("unknown field; the fields are t, joints, valid, cmd, intention, frames"),
            Self::DuplicateField { field } => write!(f, "field {field} given twice"),
            Self::MissingField { field } => write!(f, "a frame needs field {field}"),
            Self::UnexpectedField { field } => write!(f, "field {field} does not belong in this message"),
            Self::WrongLength { found } => {
                write!(f, "joints holds {found} numbers, expected {FEATURES} (9 joints, xyz)")
            }
            Self::BadNumber { index } => write!(f, "joints[{index}] is not a finite f32"),
            Self::BadValue { field, expected } => write!(f, "{field} must be {expected}"),
            Self::Stream(error) => fmt::Display::fmt(error, f),
        }
    }
}

impl core::error::Error for ProtocolError {}

#[cfg(feature = "defmt")]
impl defmt::Format for ProtocolError {
    fn format(&self, f: defmt::Formatter<'_>) {
        defmt::write!(f, "{}: {}", self.code(), defmt::Display2Format(self));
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
    use crate::{FRAMES_IN, stream::Slot};

    type TestSession<'w> = Session<'w, f32, f32>;

    struct Models {
        predictor: Box<PredictorWeights<f32>>,
        classifier: Box<ClassifierWeights<f32>>,
    }

    /// Small non-trivial models: the output depends on every input, the classifier says 1.
    fn models() -> Models {
        let mut predictor = Box::new(PredictorWeights::<f32>::zeroed(true));
        for (i, row) in predictor.backbone.fc_in.matrix.weight.iter_mut().enumerate() {
            for (o, w) in row.iter_mut().enumerate() {
                *w = ((i * 5 + o * 3) % 7) as f32 * 0.01 - 0.03;
            }
        }
        predictor.backbone.fc_out.matrix.weight = predictor.backbone.fc_in.matrix.weight;
        predictor.embedding[1] = [0.05; FEATURES];
        let mut classifier = Box::new(ClassifierWeights::<f32>::zeroed());
        classifier.backbone = predictor.backbone.clone();
        classifier.head.logits.bias = [0.25, 0.5];
        Models { predictor, classifier }
    }

    fn frame(k: usize) -> Frame {
        core::array::from_fn(|f| 0.02 * k as f32 + 0.1 * f as f32 - 1.3)
    }

    fn frame_line(t: u64, values: &Frame) -> String {
        let numbers: Vec<String> = values.iter().map(|v| v.to_string()).collect();
        format!(r#"{{"t":{t},"joints":[{}]}}"#, numbers.join(","))
    }

    fn reply(session: &mut TestSession<'_>, line: &str) -> String {
        let mut buf = [0u8; REPLY_CAPACITY];
        let n = session.handle_line(line.as_bytes(), &mut buf).unwrap();
        String::from_utf8(buf[..n].to_vec()).unwrap()
    }

    fn ready(models: &Models) -> Box<TestSession<'_>> {
        let mut session = Box::new(Session::new(&*models.predictor, &*models.classifier, StreamConfig::DEFAULT));
        for k in 0..FRAMES_IN {
            let line = frame_line(33 * k as u64, &frame(k));
            assert_eq!(reply(&mut session, &line), format!("{{\"ok\":\"frame\",\"have\":{},\"valid\":511}}\n", k + 1));
        }
        session
    }

    /// Parses a prediction reply back into frames.
    fn prediction_of(text: &str) -> (Vec<Frame>, usize) {
        #[derive(serde::Deserialize)]
        struct Back {
            prediction: heapless::Vec<Frame, ROLLOUT_FRAMES>,
            intention: usize,
        }
        let (back, _) = serde_json_core::from_str::<Back>(text.trim_end()).unwrap();
        (back.prediction.to_vec(), back.intention)
    }

    fn bits(frames: &[Frame]) -> Vec<u32> {
        frames.iter().flatten().map(|v| v.to_bits()).collect()
    }

    #[test]
    fn parses_every_request_kind() {
        let f = frame(3);
        assert_eq!(
            Request::parse(frame_line(7, &f).as_bytes()),
            Ok(Request::Frame { timestamp: 7, joints: f, valid: ALL_JOINTS })
        );
        let spaced = format!(" {{ \"valid\" : 3 ,\"joints\":[{}], \"t\":1 }}\r\n", ["0"; 27].join(" , "));
        assert_eq!(Request::parse(spaced.as_bytes()), Ok(Request::Frame { timestamp: 1, joints: [0.0; 27], valid: 3 }));
        let cases: [(&str, Request); 6] = [
            (
                r#"{"cmd":"predict","intention":1}"#,
                Request::Query(Query::Predict { intention: Some(Intention::NonCollaborative), rollout: false }),
            ),
            (
                r#"{"intention":0,"cmd":"predict","frames":25}"#,
                Request::Query(Query::Predict { intention: Some(Intention::Collaborative), rollout: true }),
            ),
            (r#"{"cmd":"predict"}"#, Request::Query(Query::Predict { intention: None, rollout: false })),
            (r#"{"cmd":"predict","frames":10}"#, Request::Query(Query::Predict { intention: None, rollout: false })),
            (r#"{"cmd":"classify"}"#, Request::Query(Query::Classify)),
            (r#"{"cmd":"reset"}"#, Request::Reset),
        ];
        for (line, expected) in cases {
            assert_eq!(Request::parse(line.as_bytes()), Ok(expected), "{line}");
        }
    }

    #[test]
    fn every_bad_line_gets_its_error_and_changes_nothing() {
        let models = models();
        let mut session = ready(&models);
        let good = frame_line(33 * 50, &frame(50));
        let numbers = |n: usize| vec!["0.5"; n].join(",");
        let cases: Vec<(String, &str)> = vec![
            ("this is not json".into(), "malformed"),
            (good[..good.len() / 2].into(), "malformed"), // torn line
            (format!("{good}{good}"), "malformed"),       // two messages run together
            (format!(r#"{{"t":1700,"joints":[NaN,{}]}}"#, numbers(26)), "malformed"),
            (format!(r#"{{"t":1700,"joints":[Infinity,{}]}}"#, numbers(26)), "malformed"),
            (format!(r#"{{"t":-5,"joints":[{}]}}"#, numbers(27)), "malformed"),
            (format!(r#"{{"t":"1700","joints":[{}]}}"#, numbers(27)), "malformed"),
            (r#"{"t":1700,"joints":"many"}"#.into(), "malformed"),
            ("[1,2,3]".into(), "malformed"),
            (format!(r#"{{"t":1700,"joints":[{}],"valid":70000}}"#, numbers(27)), "malformed"),
            (format!(r#"{{"t":1700,"joints":[null,{}]}}"#, numbers(26)), "bad_number"),
            (format!(r#"{{"t":1700,"joints":[{},1e39]}}"#, numbers(26)), "bad_number"),
            (format!(r#"{{"t":1700,"joints":[{},-1e400]}}"#, numbers(26)), "bad_number"),
            (format!(r#"{{"t":1700,"joints":[{}]}}"#, numbers(26)), "wrong_length"),
            (format!(r#"{{"t":1700,"joints":[{}]}}"#, numbers(28)), "wrong_length"),
            (r#"{"t":1700,"joints":[]}"#.into(), "wrong_length"),
            (format!(r#"{{"joints":[{}]}}"#, numbers(27)), "missing_field"),
            (r#"{"t":1700}"#.into(), "missing_field"),
            ("{}".into(), "missing_field"),
            (format!(r#"{{"t":1700,"joints":[{}],"vaild":1}}"#, numbers(27)), "unknown_field"),
            (format!(r#"{{"t":1700,"t":1800,"joints":[{}]}}"#, numbers(27)), "duplicate_field"),
            (format!(r#"{{"t":1700,"joints":[{}],"intention":0}}"#, numbers(27)), "unexpected_field"),
            (r#"{"cmd":"predict","valid":3}"#.into(), "unexpected_field"),
            (r#"{"cmd":"reset","frames":25}"#.into(), "unexpected_field"),
            (format!(r#"{{"t":1700,"joints":[{}],"valid":512}}"#, numbers(27)), "bad_mask"),
            (frame_line(33 * 49, &frame(50)), "out_of_order"),
            (frame_line(0, &frame(50)), "out_of_order"),
            (r#"{"cmd":"dance"}"#.into(), "bad_value"),
            (r#"{"cmd":"predict","intention":2}"#.into(), "bad_value"),
            (r#"{"cmd":"predict","frames":30}"#.into(), "bad_value"),
        ];
        let before = session.stream().clone();
        for (line, code) in &cases {
            let text = reply(&mut session, line);
            assert!(text.starts_with(&format!("{{\"error\":\"{code}\",\"detail\":\"")), "{line} → {text}");
            assert!(text.ends_with("\"}\n"), "{text}");
            assert_eq!(session.stream(), &before, "{line}");
        }
        assert!(reply(&mut session, &good).starts_with("{\"ok\":\"frame\",\"have\":50"));
    }

    #[test]
    fn error_details_name_the_problem() {
        let line = |s: &str| Request::parse(s.as_bytes()).unwrap_err();
        assert_eq!(line(r#"{"t":1,"joints":[1,2]}"#), ProtocolError::WrongLength { found: 2 });
        assert_eq!(
            line(&format!(r#"{{"t":1,"joints":[{}1e39]}}"#, "0,".repeat(26))),
            ProtocolError::BadNumber { index: 26 }
        );
        assert_eq!(
            line(r#"{"t":1,"joints":[1,2"#),
            ProtocolError::Malformed(serde_json_core::de::Error::EofWhileParsingList)
        );
        assert_eq!(line(r#"{"cmd":"predict","cmd":"reset"}"#), ProtocolError::DuplicateField { field: "cmd" });
        let texts = [
            ProtocolError::WrongLength { found: 2 }.to_string(),
            ProtocolError::LineTooLong { limit: 1024 }.to_string(),
            ProtocolError::BadValue { field: "frames", expected: "10 or 25" }.to_string(),
            ProtocolError::Stream(StreamError::OutOfOrder { last: 9, got: 3 }).to_string(),
            ReplyTooLong { capacity: 5 }.to_string(),
        ];
        assert_eq!(texts[0], "joints holds 2 numbers, expected 27 (9 joints, xyz)");
        assert_eq!(texts[1], "line longer than 1024 bytes, dropped");
        assert_eq!(texts[2], "frames must be 10 or 25");
        assert_eq!(texts[3], "timestamp 3 ms is not after the last one, 9 ms");
        assert!(texts[4].contains(&REPLY_CAPACITY.to_string()));
    }

    #[test]
    fn commands_before_fifty_frames_are_not_ready() {
        let models = models();
        let mut session = Session::new(&*models.predictor, &*models.classifier, StreamConfig::DEFAULT);
        reply(&mut session, &frame_line(0, &frame(0)));
        for cmd in [r#"{"cmd":"predict","intention":0}"#, r#"{"cmd":"predict","frames":25}"#, r#"{"cmd":"classify"}"#] {
            assert_eq!(reply(&mut session, cmd), "{\"error\":\"not_ready\",\"detail\":\"1 of 50 usable frames\"}\n");
        }
    }

    #[test]
    fn predictions_are_the_models_outputs_to_the_bit() {
        let models = models();
        let mut session = ready(&models);
        let window = session.stream().window().unwrap();
        let mut scratch = RolloutScratch::new();
        let (p, c) = (&models.predictor, &models.classifier);

        let next = p.forward(&window, Intention::NonCollaborative, &mut scratch.forward);
        let (got, label) = prediction_of(&reply(&mut session, r#"{"cmd":"predict","intention":1}"#));
        assert_eq!((bits(&got), label), (bits(&next), 1));
        assert_ne!(next[0], frame(49), "the test predictor must not be trivial");

        let rollout = p.rollout(&window, Intention::Collaborative, &mut scratch);
        let (got, label) = prediction_of(&reply(&mut session, r#"{"cmd":"predict","intention":0,"frames":25}"#));
        assert_eq!((bits(&got), label), (bits(&rollout), 0));

        let class = c.classify(&window, &mut scratch.forward);
        assert_eq!(class.intention, Intention::NonCollaborative);
        let next = p.forward(&window, class.intention, &mut scratch.forward);
        let (got, label) = prediction_of(&reply(&mut session, r#"{"cmd":"predict"}"#));
        assert_eq!((bits(&got), label), (bits(&next), 1));

        let labelled = c.rollout_with(&**p, &window, &mut scratch);
        let (got, label) = prediction_of(&reply(&mut session, r#"{"cmd":"predict","frames":25}"#));
        assert_eq!((bits(&got), label), (bits(&labelled.frames), labelled.intention.label()));

        let text = reply(&mut session, r#"{"cmd":"classify"}"#);
        let expected = format!("{{\"intention\":1,\"logits\":[{:?},{:?}]}}\n", class.logits[0], class.logits[1]);
        assert_eq!(text, expected);
    }

    #[test]
    fn execute_returns_the_prediction_itself() {
        let models = models();
        let mut session = ready(&models);
        let window = session.stream().window().unwrap();
        let expected = models.predictor.rollout(&window, Intention::Collaborative, &mut RolloutScratch::new());
        let request = Request::Query(Query::Predict { intention: Some(Intention::Collaborative), rollout: true });
        assert_eq!(
            session.execute(request),
            Ok(Response::Prediction { frames: &expected[..], intention: Intention::Collaborative })
        );
    }

    #[test]
    fn reset_empties_the_stream() {
        let models = models();
        let mut session = ready(&models);
        assert_eq!(reply(&mut session, r#"{"cmd":"reset"}"#), "{\"ok\":\"reset\"}\n");
        assert_eq!(session.stream().have(), 0);
        assert_eq!(session.stream().slots().next(), None::<Slot>);
        assert!(reply(&mut session, &frame_line(0, &frame(0))).contains("\"have\":1"));
    }

    #[test]
    fn invalid_joints_are_reported_and_bridged() {
        let models = models();
        let mut session = ready(&models);
        let mut f = frame(50);
        f[3 * crate::RIGHT_WRIST] = 25.0;
        let line = frame_line(33 * 50, &f).replace('}', r#","valid":510}"#); // nose untracked too
        assert_eq!(reply(&mut session, &line), "{\"ok\":\"frame\",\"have\":50,\"valid\":446}\n");
    }

    #[test]
    fn a_corrupt_history_is_an_invalid_window_error_and_changes_nothing() {
        let models = models();
        let mut session = ready(&models);
        session.stream.corrupt_slot(3, 8, f32::INFINITY);
        let before = session.stream.clone();
        let invalid =
            ProtocolError::Stream(StreamError::Invalid(crate::WindowError::NonFinite { frame: 3, feature: 8 }));
        for cmd in [r#"{"cmd":"predict","intention":0}"#, r#"{"cmd":"predict","frames":25}"#, r#"{"cmd":"classify"}"#] {
            assert_eq!(session.handle(cmd.as_bytes()), Err(invalid.clone()), "{cmd}");
            assert_eq!(session.stream, before);
            assert!(reply(&mut session, cmd).starts_with("{\"error\":\"invalid_window\",\"detail\":\"history is not"));
        }
        assert_eq!(reply(&mut session, r#"{"cmd":"reset"}"#), "{\"ok\":\"reset\"}\n");
        let mut session = ready(&models);
        assert!(reply(&mut session, r#"{"cmd":"classify"}"#).starts_with("{\"intention\":1"));
    }

    #[test]
    fn unknown_fields_are_skipped_with_bounded_nesting() {
        let nested = |depth: usize| format!("{{\"x\":{}{}}}", "[".repeat(depth), "]".repeat(depth));
        assert_eq!(Request::parse(br#"{"x":1}"#), Err(ProtocolError::UnknownField));
        for depth in 1..=MAX_SKIP_DEPTH {
            assert_eq!(Request::parse(nested(depth).as_bytes()), Err(ProtocolError::UnknownField), "{depth}");
        }
        let too_deep = ProtocolError::Malformed(serde_json_core::de::Error::CustomError);
        // 509 levels fit in one 1024-byte line: they must not recurse 509 times.
        for depth in [MAX_SKIP_DEPTH + 1, 509, 100_000] {
            assert_eq!(Request::parse(nested(depth).as_bytes()), Err(too_deep.clone()), "{depth}");
        }
        let objects = format!("{{\"x\":{}1{}}}", "{\"a\":".repeat(MAX_SKIP_DEPTH + 1), "}".repeat(MAX_SKIP_DEPTH + 1));
        assert_eq!(Request::parse(objects.as_bytes()), Err(too_deep));
        let mixed = r#"{"cmd":"reset","x":{"a":[1,-2.5e3,"s",true,null,{"b":[]}]}}"#;
        assert_eq!(Request::parse(mixed.as_bytes()), Err(ProtocolError::UnknownField));
        // A skipped value must still be well-formed JSON.
        assert!(matches!(Request::parse(br#"{"x":[1,}"#), Err(ProtocolError::Malformed(_))));
        assert_eq!(Request::parse(br#"{"cmd":"reset"}"#), Ok(Request::Reset));
    }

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
    }

    #[test]
    fn the_line_buffer_splits_lines_and_drops_overlong_ones() {
        let mut lines = LineBuffer::<16>::new();
        let mut out: Vec<Result<Vec<u8>, ProtocolError>> = Vec::new();
        for &b in b"{\"cmd\":\"reset\"}\r\n\n\r\n0123456789abcdefXYZ\n{\"t\":1}\n" {
            if let Some(line) = lines.push(b) {
                out.push(line.map(<[u8]>::to_vec));
            }
        }
        assert_eq!(
            out,
            vec![
                Ok(b"{\"cmd\":\"reset\"}".to_vec()),
                Err(ProtocolError::LineTooLong { limit: 16 }),
                Ok(b"{\"t\":1}".to_vec()),
            ]
        );
        let mut buf = [0u8; REPLY_CAPACITY];
        let n = write_reply(&Err(ProtocolError::LineTooLong { limit: 16 }), &mut buf).unwrap();
        assert_eq!(&buf[..n], b"{\"error\":\"line_too_long\",\"detail\":\"line longer than 16 bytes, dropped\"}\n");
    }
}
