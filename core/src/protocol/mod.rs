//! A line protocol for a robot computer talking to the predictor over a UART: one JSON object
//! per line in, one JSON object per line out, parsed and written without heap (serde-json-core).
//!
//! This page is the reference of the wire format; the code is one file per part: `request` (a
//! line → [`Request`]), `session` ([`Session`] executes it), `reply` ([`Response`] → reply line,
//! [`write_reply`]), [`packed`] (the packed numbers of a prediction reply, both ways), `error` ([`ProtocolError`] and its codes) and `line_buffer` ([`LineBuffer`]:
//! received bytes → lines).
//!
//! # Messages
//!
//! | request line | meaning | reply line |
//! |---|---|---|
//! | `{"t":1234,"joints":[x0,y0,z0,…,x8,y8,z8],"valid":511,"ee":[x,y,z]}` | one tracker frame: `t` ms (u64, strictly increasing), 27 numbers in metres (`3 * joint + axis`, joints as in [`JOINT_NAMES`](crate::JOINT_NAMES)), `valid` optional bit mask of tracked joints (default 511 = all), `ee` optional: the robot's end effector in this frame (metres, the joints' frame, within ±20 m), which a model of [`InputFrame::EndEffector`](crate::InputFrame) sees the window from (only the last frame's counts: a frame without it forgets it); a classifier of [`InputFrame::GripperPath`](crate::InputFrame) reads it in every frame of the window (held over up to `max_gap` frames without it, default 5, like a joint; the reply's `have` counts the joints only) | `{"ok":"frame","have":37,"valid":511}`: usable frames (50 = ready) and the joints accepted as observed |
//! | `{"cmd":"predict","intention":0}` | next 10 frames for intention 0 (collaborative) or 1 | `{"prediction":[[27 numbers] × 10],"intention":0}` |
//! | `{"cmd":"predict","intention":1,"frames":25}` | 25 frames (`frames`: 10 or 25, default 10): one forward of a one-shot predictor, a 3-step rollout of a 10-frame one | `{"prediction":[[…] × 25],"intention":1}` |
//! | `{"cmd":"predict","frames":25,"select":64,"horizons":[5,10,15,20,25],"decimals":3}` | compact reply options of any predict command, each optional: `select` a joint mask (1..=511, default 511) of the joints written, `horizons` the predicted frame numbers written (strictly increasing, 1..=`frames`; default all), `decimals` fixed decimals 0..=6 for every number (default: shortest round trip), `unit` `"m"` (default) or `"mm"` (millimetres: the value × 1000, with 0 decimals unless `decimals` is given) | `{"prediction":[[0.412,-0.118,1.093],…],"intention":1}`: per frame (the 5th, 10th, …) x, y, z of each selected joint in joint order (here the right wrist), 3 decimals; with `"unit":"mm"` and no `decimals`: `[[412,-118,1093],…]` |
//! | `{"cmd":"predict","frames":25,"encoding":"packed"}` | any predict command, its numbers packed ([`packed`]): integer quanta (1 mm unless `decimals` says otherwise: 10^`decimals` per unit), each frame's as differences from the frame before, zigzag varints, base64; with `select` and `horizons` as in text (`encoding` `"text"` is the default) | `{"packed":"6AewCfgK…","intention":1}`: a 25-frame full-body prediction in about 960 bytes instead of 3,400 (whole millimetres) or 7,400 (shortest text) |
//! | `{"cmd":"predict"}` (optionally `"frames":25`) | the pipeline: the classifier labels the observed window, the predictor predicts with that label (each model runs once; with [`Session::with_classifier_every`] the verdict is reused for up to k frames) | `{"prediction":[…],"intention":1}` |
//! | `{"cmd":"classify"}` | intention of the current window | `{"intention":1,"logits":[-0.3,1.2]}` |
//! | `{"cmd":"reset"}` | forget all frames | `{"ok":"reset"}` |
//! | anything rejected | | `{"error":"out_of_order","detail":"timestamp 1200 ms is not after the last one, 1234 ms"}` |
//! | any line followed by `*` and 8 hex digits, e.g. `{"cmd":"reset"}*c6e6486e` | the same line, with its CRC-32 checked ([`checksum`]): a damaged line is refused instead of answered | the reply, followed by its own checksum: `{"ok":"reset"}*8ea358b6` |
//!
//! Reply numbers are the shortest decimal that reads back as the same `f32` bits, or with
//! `decimals` (or `"unit":"mm"`, whose `f32` product `value * 1000.0` is written) the value
//! rounded to that many decimals (`{:.3}`: `-0.000` for -0.0004; a number of
//! magnitude 1e8 or more stays shortest, so none is longer than [`F32_TEXT_MAX`]). The joint mask
//! is `select`, not `joints`: serde-json-core cannot read a field that is an array in a frame and
//! a number in a command. Field order is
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
//! | `malformed` | not one JSON object of the right types: torn line, `NaN`/`Infinity` tokens, negative `t` or `decimals`, a `unit` that is not a string, `horizons` not an array of integers, trailing bytes, an unknown field's value nested more than [`MAX_SKIP_DEPTH`] deep |
//! | `unknown_field`, `duplicate_field` | a key other than `t joints valid ee cmd intention frames select horizons decimals unit encoding`, or one given twice |
//! | `missing_field`, `unexpected_field` | a frame without `t` or `joints`; a field that does not belong to the message (`valid` or `ee` in a command, `decimals` in a frame or `classify`) |
//! | `wrong_length` | `joints` does not hold 27 numbers |
//! | `bad_number` | a joint value that is not a finite `f32`: `null`, or beyond ±3.4e38 |
//! | `bad_value` | `ee` not 3 numbers within ±20 m, unknown `cmd`, `intention` not 0/1, `frames` not 10/25, `decimals` above 6, `unit` not `"m"`/`"mm"`, `select` 0 or above 511, `horizons` empty, not increasing, 0, or beyond `frames`, `encoding` not `"text"`/`"packed"` |
//! | `bad_mask` | `valid` ≥ 512 |
//! | `out_of_order` | `t` not after the last accepted frame |
//! | `not_ready` | a command before 50 usable frames |
//! | `no_end_effector` | a command that runs a classifier of the end effector's frame (`classify`, a `predict` without `intention`) when the last frame carried no `ee` |
//! | `no_end_effector_path` | a command that runs a classifier of the gripper's path when a frame of the window carried no `ee` and was not bridged: a run of more than `max_gap` frames without it (default 5) ended fewer than 50 frames ago, or fewer than 50 frames have brought one since the last reset |
//! | `bad_checksum` | a line's `*hhhhhhhh` is not the CRC-32 of the bytes before it |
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

pub mod checksum;
mod error;
mod line_buffer;
pub mod packed;
mod reply;
mod request;
mod session;
mod slice_writer;
#[cfg(test)]
mod test_lines;

pub use error::ProtocolError;
pub use line_buffer::{LINE_CAPACITY, LineBuffer};
pub use reply::{
    F32_TEXT_MAX, REPLY_CAPACITY, ReplyFormat, Response, SHORT_REPLY_CAPACITY, write_reply, write_reply_to,
};
pub use request::{MAX_SKIP_DEPTH, Query, Request};
pub use session::Session;
pub use slice_writer::ReplyTooLong;
