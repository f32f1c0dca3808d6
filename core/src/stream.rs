//! Frames from a skeleton tracker, one at a time, turned into model [`Window`]s.
//!
//! A [`FrameStream`] keeps the last 50 frame slots (fixed size, no heap: 6.6 KB), each with its
//! timestamp, the robot's end effector, and which joints (and whether the end effector) were
//! actually observed in it. Every push is checked before anything changes: a rejected push leaves
//! the stream exactly as it was. The slots are kept in order in one `[50][27]` array and one
//! `[50][3]` (a push shifts them by one frame, 6 KB of `memmove`), so that
//! [`FrameStream::window`] copies it only once.
//!
//! # Drop-out policy (the robustness contract)
//!
//! * **Timestamps** are `u64` milliseconds of any epoch (tracker clock, Unix time), strictly
//!   increasing. A timestamp equal to or before the last accepted one is rejected with
//!   [`StreamError::OutOfOrder`] and changes nothing.
//! * **Frame slots.** The model expects frames every `period_ms` (default 33 ms, 30 Hz). A push
//!   `dt` ms after the previous one covers `round(dt / period_ms)` slots (at least 1); all but the
//!   last are *missing frames*, inserted at their expected times with every joint missing. Jitter
//!   below half a period is absorbed (33/34 ms steps at 30 Hz insert nothing).
//! * **A joint is observed** in a frame when its bit in `valid` is set (bit `j` = joint `j` of
//!   [`JOINT_NAMES`](crate::JOINT_NAMES), [`ALL_JOINTS`] = 511) and its three coordinates are
//!   finite and within ±[`PLAUSIBLE_LIMIT_M`](crate::PLAUSIBLE_LIMIT_M). Anything else is *missing* — not an error.
//! * **Bridging.** A missing joint holds its last observed value (causal: no look-ahead, so a
//!   window is available the moment its last frame arrives). A *run* of consecutive slots in
//!   which a joint is missing is *bridged* if it is at most `max_gap` slots long (default 5,
//!   0.17 s) and the joint was observed before it since the last reset.
//! * **The end effector** sent with a frame ([`FrameStream::push_with_end_effector`]) is kept per
//!   slot too, as a tenth tracked point with the same rules: held over a bridged run, its path
//!   over the window ([`FrameStream::end_effector_path`]) available iff no slot of the last 50
//!   lies in a run that is not bridged (longer than `max_gap`, counted in full as for a joint).
//!   The joints' readiness, and a frame reply's `have`, do not depend on it.
//! * **Ready.** [`FrameStream::window`] succeeds iff the last 50 slots contain, for every joint,
//!   no slot of a run that is not bridged — a run counts with its full length, also the part
//!   that has already left the window. So after a joint is lost for more than `max_gap` slots
//!   (or before it is first seen), the stream is not ready until 50 slots with that joint
//!   observed in the first of them have arrived; a whole-frame gap of more than `max_gap` missing
//!   frames makes every joint wait so. [`StreamError::NotReady`] reports `have`: the longest
//!   suffix of slots that is clean for every joint (at most 50), and `need` = 50.
//!
//! ```text
//! slot        … 40 41 42 43 44 45 46 47 …        max_gap = 5
//! right wrist   ✓  ·  ·  ·  ·  ·  ✓  ✓   run of 5: bridged, 41..45 hold slot 40's value
//! left elbow    ✓  ·  ·  ·  ·  ·  ·  ✓   run of 6: not ready until slot 47 is the oldest of 50
//! ```
//!
//! # Example
//! ```
//! use intentmotion_core::stream::{ALL_JOINTS, FrameStream, StreamConfig, StreamError};
//! use intentmotion_core::{FEATURES, FRAMES_IN};
//!
//! let mut stream = FrameStream::new(StreamConfig::DEFAULT);
//! let frame = [0.5; FEATURES];
//! for k in 0..FRAMES_IN as u64 - 1 {
//!     stream.push(1000 + 33 * k, &frame, ALL_JOINTS)?;
//! }
//! assert_eq!(stream.window(), Err(StreamError::NotReady { have: 49, need: 50 }));
//! stream.push(1000 + 33 * 49, &frame, ALL_JOINTS & !(1 << 6))?; // right wrist lost: held
//! assert_eq!(stream.window()?.frames()[49], frame);
//! # Ok::<(), StreamError>(())
//! ```

use core::fmt;

use crate::dims::{FEATURES, FRAMES_IN, Frame, JOINTS};
use crate::error::WindowError;
use crate::window::{EndEffector, Window, check_values};

/// The `valid` mask with every joint observed: bits 0..9.
pub const ALL_JOINTS: u16 = (1 << JOINTS) - 1;

/// The bit of the end effector in a [`Slot`]'s `observed` mask (above the joints').
pub const END_EFFECTOR_BIT: u16 = 1 << JOINTS;

/// Points whose runs a stream counts: the 9 joints, then the end effector.
const TRACKED: usize = JOINTS + 1;

/// How a stream samples time and how long it bridges a missing joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct StreamConfig {
    period_ms: u32,
    max_gap: usize,
    intention_hold: u8,
}

impl StreamConfig {
    /// 30 Hz (33 ms) frames, joints bridged for up to 5 missing slots (0.17 s), every verdict
    /// of the classifier acted on as it comes (intention hold 1).
    pub const DEFAULT: Self = Self { period_ms: 33, max_gap: 5, intention_hold: 1 };

    /// A frame period of `period_ms` and bridged runs of up to `max_gap` slots.
    ///
    /// # Errors
    /// [`ConfigError::ZeroPeriod`], or [`ConfigError::GapTooLong`] if `max_gap` ≥ 50 (a window
    /// could then hold no observation of a joint at all).
    pub const fn new(period_ms: u32, max_gap: usize) -> Result<Self, ConfigError> {
        if period_ms == 0 {
            Err(ConfigError::ZeroPeriod)
        } else if max_gap >= FRAMES_IN {
            Err(ConfigError::GapTooLong { max_gap })
        } else {
            Ok(Self { period_ms, max_gap, intention_hold: 1 })
        }
    }

    /// The same configuration whose pipeline commands act on a new intention only after the
    /// classifier gave it `hold` times in a row (a [`VerdictFilter`](crate::verdict::VerdictFilter);
    /// 0 or 1: every verdict as it comes). A flicker shorter than `hold` verdicts never reaches the
    /// robot; a real change reaches it `hold − 1` verdicts late (README: measured delays and flips).
    #[must_use]
    pub const fn with_intention_hold(mut self, hold: u8) -> Self {
        self.intention_hold = if hold == 0 { 1 } else { hold };
        self
    }

    /// Consecutive verdicts a new intention needs (1: no filtering).
    pub const fn intention_hold(self) -> u8 {
        self.intention_hold
    }

    /// The frame period, milliseconds.
    pub const fn period_ms(self) -> u32 {
        self.period_ms
    }

    /// The longest bridged run of missing slots.
    pub const fn max_gap(self) -> usize {
        self.max_gap
    }

    /// Missing frames between accepted timestamps `last < next`: `round(dt / period) − 1`, ≥ 0.
    fn missing_between(self, last: u64, next: u64) -> usize {
        let period = u64::from(self.period_ms);
        let dt = next.saturating_sub(last);
        let slots = dt.saturating_add(period / 2).checked_div(period).unwrap_or(1);
        usize::try_from(slots.saturating_sub(1)).unwrap_or(usize::MAX)
    }
}

impl Default for StreamConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// One frame slot of the history.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Slot {
    /// Milliseconds; for an inserted missing frame, its expected time.
    pub timestamp: u64,
    /// Joints observed in this slot (bit `j` = joint `j`), and [`END_EFFECTOR_BIT`] if the end
    /// effector was; the others hold earlier values.
    pub observed: u16,
    /// `[3 * joint + axis]`, metres, missing joints filled with their held values.
    pub frame: Frame,
    /// The end effector, metres, held like a joint (0 before it is first seen).
    pub end_effector: [f32; 3],
}

/// What an accepted push did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Pushed {
    /// Joints observed in the pushed frame (its `valid` bits that passed the value check).
    pub observed: u16,
    /// Missing frames inserted before it because of a timestamp gap.
    pub inserted: usize,
    /// Usable slots after the push ([`FrameStream::have`]).
    pub have: usize,
}

/// The last 50 frame slots of a tracker stream, with the drop-out policy of the module docs.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameStream {
    config: StreamConfig,
    /// `[50][27]`: the slots' frames, oldest first, in the last `len` rows. The last row holds
    /// each joint's last observed coordinates (0 for joints never seen): the values to hold. A
    /// [`Window`] (checked again by [`FrameStream::ready_window`]), so that a command borrows it.
    frames: Window,
    /// `[50][3]`: the slots' end effector, aligned with `frames`, held like a joint.
    end_effectors: [[f32; 3]; FRAMES_IN],
    /// `[50]`: the slots' timestamps, aligned with `frames`.
    timestamps: [u64; FRAMES_IN],
    /// `[50]`: the slots' observed joints and end effector, aligned with `frames`.
    observed: [u16; FRAMES_IN],
    /// Slots stored, ≤ 50.
    len: usize,
    /// The last accepted timestamp.
    last_timestamp: Option<u64>,
    /// Joints (and the end effector) observed at least once since the last reset.
    seen: u16,
    /// `[10]`: each joint's (then the end effector's) current run of missing slots (0 when last
    /// observed).
    run: [usize; TRACKED],
    /// `[10]`: how many of the most recent slots (≤ 50) belong to no unbridged run of the point.
    clean: [usize; TRACKED],
}

impl FrameStream {
    /// An empty stream.
    pub const fn new(config: StreamConfig) -> Self {
        Self {
            config,
            frames: Window::ZEROS,
            end_effectors: [[0.0; 3]; FRAMES_IN],
            timestamps: [0; FRAMES_IN],
            observed: [0; FRAMES_IN],
            len: 0,
            last_timestamp: None,
            seen: 0,
            run: [0; TRACKED],
            clean: [0; TRACKED],
        }
    }

    /// Appends the frame seen at `timestamp` (ms), with the joints in `valid` reported tracked,
    /// and no end effector.
    ///
    /// # Errors
    /// [`StreamError::OutOfOrder`] if `timestamp` is not after the last accepted one,
    /// [`StreamError::InvalidMask`] if `valid` has bits above joint 8. Either way nothing changes.
    pub fn push(&mut self, timestamp: u64, frame: &Frame, valid: u16) -> Result<Pushed, StreamError> {
        self.push_with_end_effector(timestamp, frame, valid, None)
    }

    /// [`FrameStream::push`], with the robot's end effector in that frame if it is known (a point
    /// that is not finite or beyond ±[`PLAUSIBLE_LIMIT_M`](crate::PLAUSIBLE_LIMIT_M) counts as missing).
    ///
    /// # Errors
    /// As [`FrameStream::push`].
    pub fn push_with_end_effector(
        &mut self,
        timestamp: u64,
        frame: &Frame,
        valid: u16,
        end_effector: Option<[f32; 3]>,
    ) -> Result<Pushed, StreamError> {
        if valid & !ALL_JOINTS != 0 {
            return Err(StreamError::InvalidMask { mask: valid });
        }
        let missing = match self.last_timestamp {
            Some(last) if timestamp <= last => return Err(StreamError::OutOfOrder { last, got: timestamp }),
            Some(last) => self.config.missing_between(last, timestamp),
            None => 0,
        };
        if missing > 0 {
            self.insert_missing(timestamp, missing);
        }
        let observed = observed_joints(frame, valid);
        let end_effector = end_effector.filter(|point| check_values(point).is_ok());
        let tracked = if end_effector.is_some() { observed | END_EFFECTOR_BIT } else { observed };
        self.shift(timestamp, tracked);
        let row = self.frames.frames_mut().last_mut().map(|row| row.chunks_exact_mut(3)).into_iter().flatten();
        for (joint, (held, new)) in row.zip(frame.chunks_exact(3)).enumerate() {
            if observed & joint_bit(joint) != 0 {
                held.copy_from_slice(new);
            }
        }
        if let (Some(point), Some(held)) = (end_effector, self.end_effectors.last_mut()) {
            *held = point;
        }
        self.account(tracked, 1);
        self.last_timestamp = Some(timestamp);
        Ok(Pushed { observed, inserted: missing, have: self.have() })
    }

    /// The last 50 slots as a model input.
    ///
    /// # Errors
    /// [`StreamError::NotReady`] until 50 usable slots are there (see the module docs).
    pub fn window(&self) -> Result<Window, StreamError> {
        self.ready_window().cloned()
    }

    /// [`FrameStream::window`] borrowed: the stream's own window, checked in place (every slot
    /// holds checked observations only, so the check never fails), without a 5.4 KB copy.
    pub(crate) fn ready_window(&self) -> Result<&Window, StreamError> {
        let have = self.have();
        if have < FRAMES_IN {
            return Err(StreamError::NotReady { have, need: FRAMES_IN });
        }
        self.frames.check().map_err(StreamError::Invalid)?;
        Ok(&self.frames)
    }

    /// Usable slots: the most recent slots clean for every joint, at most 50.
    pub fn have(&self) -> usize {
        self.clean.iter().take(JOINTS).copied().min().unwrap_or(0)
    }

    /// The end effector over the last 50 slots, oldest first, bridged runs holding its last
    /// value; `None` unless all 50 are clean for it (see the module docs). Aligned with
    /// [`FrameStream::window`]'s frames.
    pub fn end_effector_path(&self) -> Option<&[[f32; 3]; FRAMES_IN]> {
        let have = self.clean.get(JOINTS).copied().unwrap_or(0);
        (have >= FRAMES_IN).then_some(&self.end_effectors)
    }

    /// The end effector sent with the last accepted frame, if one was.
    pub fn last_end_effector(&self) -> Option<[f32; 3]> {
        let observed = self.observed.last().copied().unwrap_or(0) & END_EFFECTOR_BIT != 0;
        if observed && self.len > 0 { self.end_effectors.last().copied() } else { None }
    }

    /// What the stream knows of the robot's end effector, as [`ClassifierWeights::classify`] and
    /// [`PredictorWeights::rollout`] take it: [`FrameStream::last_end_effector`] and
    /// [`FrameStream::end_effector_path`].
    ///
    /// [`ClassifierWeights::classify`]: crate::ClassifierWeights::classify
    /// [`PredictorWeights::rollout`]: crate::PredictorWeights::rollout
    pub fn end_effector(&self) -> EndEffector<'_> {
        EndEffector { last: self.last_end_effector(), path: self.end_effector_path() }
    }

    /// The stored slots (up to 50), oldest first.
    pub fn slots(&self) -> impl Iterator<Item = Slot> + '_ {
        let stored = FRAMES_IN.saturating_sub(self.len);
        let rows = self.frames.frames().iter().zip(&self.end_effectors).zip(&self.timestamps).zip(&self.observed);
        rows.skip(stored).map(|(((&frame, &end_effector), &timestamp), &observed)| Slot {
            timestamp,
            observed,
            frame,
            end_effector,
        })
    }

    /// The last accepted timestamp, if any.
    pub fn last_timestamp(&self) -> Option<u64> {
        self.last_timestamp
    }

    /// The configuration.
    pub fn config(&self) -> StreamConfig {
        self.config
    }

    /// Forgets every frame (a new person, or a restarted tracker whose clock went back).
    pub fn reset(&mut self) {
        // Field by field: `*self = Self::new(..)` would build a 6.6 KB temporary on the stack.
        self.frames.frames_mut().fill([0.0; FEATURES]);
        self.end_effectors = [[0.0; 3]; FRAMES_IN];
        self.timestamps = [0; FRAMES_IN];
        self.observed = [0; FRAMES_IN];
        self.len = 0;
        self.last_timestamp = None;
        self.seen = 0;
        self.run = [0; TRACKED];
        self.clean = [0; TRACKED];
    }

    /// Writes the `missing` slots before a frame at `next` (only the last 50 can stay in the
    /// history, so only those are written; the run counters see all of them).
    fn insert_missing(&mut self, next: u64, missing: usize) {
        let period = u64::from(self.config.period_ms);
        for back in (1..=missing.min(FRAMES_IN)).rev() {
            let back = u64::try_from(back).unwrap_or(u64::MAX);
            self.shift(next.saturating_sub(period.saturating_mul(back)), 0);
        }
        self.account(0, missing);
    }

    /// Appends a slot that holds the last slot's values.
    fn shift(&mut self, timestamp: u64, observed: u16) {
        self.frames.frames_mut().copy_within(1.., 0); // the last row stays: the held values
        self.end_effectors.copy_within(1.., 0);
        self.timestamps.copy_within(1.., 0);
        self.observed.copy_within(1.., 0);
        if let Some(last) = self.timestamps.last_mut() {
            *last = timestamp;
        }
        if let Some(last) = self.observed.last_mut() {
            *last = observed;
        }
        self.len = self.len.saturating_add(1).min(FRAMES_IN);
    }

    /// Updates the run counters for `slots` new slots in which the joints (and end effector) of
    /// `observed` were observed (only possible for one slot) and every other one was missing.
    fn account(&mut self, observed: u16, slots: usize) {
        let max_gap = self.config.max_gap;
        for (joint, (run, clean)) in self.run.iter_mut().zip(self.clean.iter_mut()).enumerate() {
            let bit = joint_bit(joint);
            if observed & bit != 0 {
                self.seen |= bit;
                *run = 0;
                *clean = clean.saturating_add(slots).min(FRAMES_IN);
            } else {
                *run = run.saturating_add(slots);
                let bridged = self.seen & bit != 0 && *run <= max_gap;
                *clean = if bridged { clean.saturating_add(slots).min(FRAMES_IN) } else { 0 };
            }
        }
    }
}

#[cfg(test)]
impl FrameStream {
    /// Breaks the invariant that every slot holds checked values (for the tests of
    /// [`StreamError::Invalid`], which the policy otherwise makes impossible).
    pub(crate) fn corrupt_slot(&mut self, slot: usize, feature: usize, value: f32) {
        self.frames.frames_mut()[slot][feature] = value;
    }
}

/// The bit of `joint` in a `valid`/`observed` mask.
fn joint_bit(joint: usize) -> u16 {
    u32::try_from(joint).ok().and_then(|j| 1u16.checked_shl(j)).unwrap_or(0)
}

/// The joints of `valid` whose coordinates in `frame` pass [`Window`]'s check.
fn observed_joints(frame: &Frame, valid: u16) -> u16 {
    frame
        .chunks_exact(3)
        .enumerate()
        .filter(|(_, xyz)| check_values(xyz).is_ok())
        .fold(0, |mask, (joint, _)| mask | joint_bit(joint))
        & valid
}

/// Why a [`StreamConfig`] cannot be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ConfigError {
    /// The frame period is 0 ms.
    ZeroPeriod,
    /// `max_gap` is 50 or more.
    GapTooLong {
        /// The requested gap, slots.
        max_gap: usize,
    },
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::ZeroPeriod => f.write_str("the frame period must be at least 1 ms"),
            Self::GapTooLong { max_gap } => {
                write!(f, "a bridged gap of {max_gap} frames must be shorter than the {FRAMES_IN}-frame window")
            }
        }
    }
}

impl core::error::Error for ConfigError {}

/// Why a push was rejected or no window is available.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum StreamError {
    /// Fewer than 50 usable slots (see the module docs).
    NotReady {
        /// Usable slots now.
        have: usize,
        /// 50.
        need: usize,
    },
    /// The timestamp is not after the last accepted one.
    OutOfOrder {
        /// The last accepted timestamp, ms.
        last: u64,
        /// The rejected timestamp, ms.
        got: u64,
    },
    /// The `valid` mask has bits above joint 8.
    InvalidMask {
        /// The rejected mask.
        mask: u16,
    },
    /// The history failed [`Window`]'s check. The policy makes this impossible; it is reported
    /// rather than trusted.
    Invalid(WindowError),
}

impl fmt::Display for StreamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NotReady { have, need } => write!(f, "{have} of {need} usable frames"),
            Self::OutOfOrder { last, got } => write!(f, "timestamp {got} ms is not after the last one, {last} ms"),
            Self::InvalidMask { mask } => {
                write!(f, "valid mask {mask} has bits above joint {} (at most {ALL_JOINTS})", JOINTS - 1)
            }
            Self::Invalid(error) => write!(f, "history is not a valid window: {error}"),
        }
    }
}

impl core::error::Error for StreamError {}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Intention, PredictorWeights, Scratch};

    const RIGHT_WRIST: usize = crate::RIGHT_WRIST;

    /// A moving skeleton: every coordinate different, changing with `k`.
    fn frame(k: usize) -> Frame {
        core::array::from_fn(|f| 0.01 * k as f32 + 0.1 * f as f32 - 1.0)
    }

    fn ts(k: usize) -> u64 {
        1_000 + 33 * k as u64
    }

    fn stream_of(frames: usize) -> FrameStream {
        let mut stream = FrameStream::new(StreamConfig::DEFAULT);
        for k in 0..frames {
            stream.push(ts(k), &frame(k), ALL_JOINTS).unwrap();
        }
        stream
    }

    fn without(joint: usize) -> u16 {
        ALL_JOINTS & !joint_bit(joint)
    }

    /// A predictor whose output depends on every input value.
    fn predictor() -> Box<PredictorWeights<f32>> {
        let mut weights = Box::new(PredictorWeights::<f32>::zeroed(true));
        for (i, row) in weights.backbone.fc_in.matrix.weight.iter_mut().enumerate() {
            for (o, w) in row.iter_mut().enumerate() {
                *w = ((i * 7 + o * 3) % 11) as f32 * 0.01 - 0.05;
            }
        }
        weights.backbone.fc_out.matrix.weight = weights.backbone.fc_in.matrix.weight;
        weights
    }

    #[test]
    fn is_not_ready_until_fifty_frames() {
        let mut stream = stream_of(49);
        assert_eq!(stream.window(), Err(StreamError::NotReady { have: 49, need: 50 }));
        stream.push(ts(49), &frame(49), ALL_JOINTS).unwrap();
        let window = stream.window().unwrap();
        assert_eq!(window.frames()[0], frame(0));
        assert_eq!(window.frames()[49], frame(49));
        stream.push(ts(50), &frame(50), ALL_JOINTS).unwrap();
        assert_eq!(stream.window().unwrap().frames()[0], frame(1));
        assert_eq!(stream.slots().count(), 50);
    }

    #[test]
    fn out_of_order_and_duplicate_timestamps_change_nothing() {
        let mut stream = stream_of(10);
        let before = stream.clone();
        for got in [ts(9), ts(3), 0] {
            assert_eq!(stream.push(got, &frame(99), ALL_JOINTS), Err(StreamError::OutOfOrder { last: ts(9), got }));
            assert_eq!(stream, before);
        }
        assert_eq!(stream.push(ts(10), &frame(10), ALL_JOINTS).unwrap().have, 11);
    }

    #[test]
    fn an_invalid_mask_changes_nothing() {
        let mut stream = stream_of(10);
        let before = stream.clone();
        assert_eq!(stream.push(ts(10), &frame(10), 512), Err(StreamError::InvalidMask { mask: 512 }));
        assert_eq!(stream, before);
        assert!(stream.push(ts(10), &frame(10), ALL_JOINTS).is_ok());
    }

    #[test]
    fn a_bridged_gap_predicts_as_if_the_held_values_were_tracked() {
        let mut stream = FrameStream::new(StreamConfig::DEFAULT);
        let mut filled = [[0.0; FEATURES]; FRAMES_IN];
        let wrist = 3 * RIGHT_WRIST..3 * RIGHT_WRIST + 3;
        for k in 0..FRAMES_IN {
            let mut f = frame(k);
            let lost = (20..25).contains(&k); // 5 frames = max_gap
            if lost {
                f[wrist.clone()].copy_from_slice(&[f32::NAN, 99.0, 0.0]); // garbage, ignored
            }
            let pushed = stream.push(ts(k), &f, if lost { without(RIGHT_WRIST) } else { ALL_JOINTS }).unwrap();
            assert_eq!(pushed.observed, if lost { without(RIGHT_WRIST) } else { ALL_JOINTS });
            filled[k] = frame(k);
            if lost {
                filled[k][wrist.clone()].copy_from_slice(&frame(19)[wrist.clone()]);
            }
        }
        let window = stream.window().unwrap();
        let expected = Window::new(filled).unwrap();
        assert_eq!(window, expected);
        let weights = predictor();
        let mut scratch = Scratch::new();
        let got = weights.forward(&window, Intention::NonCollaborative, EndEffector::UNKNOWN, &mut scratch).unwrap();
        assert_eq!(
            got,
            weights.forward(&expected, Intention::NonCollaborative, EndEffector::UNKNOWN, &mut scratch).unwrap()
        );
        assert_ne!(got[0], frame(49), "the test predictor must not be trivial");
    }

    #[test]
    fn non_finite_and_implausible_values_are_missing_joints() {
        let mut stream = stream_of(49);
        let mut f = frame(49);
        f[0] = f32::INFINITY; // nose
        f[3 * RIGHT_WRIST + 2] = -(crate::PLAUSIBLE_LIMIT_M + 0.5);
        let pushed = stream.push(ts(49), &f, ALL_JOINTS).unwrap();
        assert_eq!(pushed.observed, ALL_JOINTS & !joint_bit(0) & !joint_bit(RIGHT_WRIST));
        let last = stream.window().unwrap().frames()[49];
        assert_eq!(last[0..3], frame(48)[0..3]);
        assert_eq!(last[3..6], frame(49)[3..6]);
        assert_eq!(last[3 * RIGHT_WRIST..3 * RIGHT_WRIST + 3], frame(48)[3 * RIGHT_WRIST..3 * RIGHT_WRIST + 3]);
    }

    #[test]
    fn a_long_gap_waits_for_a_full_window_after_recovery() {
        let mut stream = stream_of(60);
        let gap = StreamConfig::DEFAULT.max_gap() + 1;
        for k in 60..60 + gap - 1 {
            stream.push(ts(k), &frame(k), without(RIGHT_WRIST)).unwrap();
            assert!(stream.window().is_ok(), "still bridged at frame {k}");
        }
        let k = 60 + gap - 1;
        stream.push(ts(k), &frame(k), without(RIGHT_WRIST)).unwrap();
        assert_eq!(stream.window(), Err(StreamError::NotReady { have: 0, need: 50 }));
        let recovered = k + 1;
        for k in recovered..recovered + 49 {
            assert_eq!(stream.push(ts(k), &frame(k), ALL_JOINTS).unwrap().have, k + 1 - recovered);
            assert!(stream.window().is_err());
        }
        stream.push(ts(recovered + 49), &frame(recovered + 49), ALL_JOINTS).unwrap();
        let window = stream.window().unwrap();
        assert_eq!(window.frames()[0], frame(recovered));
    }

    #[test]
    fn a_joint_never_seen_cannot_be_held() {
        let mut stream = FrameStream::new(StreamConfig::DEFAULT);
        stream.push(ts(0), &frame(0), without(RIGHT_WRIST)).unwrap();
        for k in 1..FRAMES_IN {
            stream.push(ts(k), &frame(k), ALL_JOINTS).unwrap();
        }
        assert_eq!(stream.window(), Err(StreamError::NotReady { have: 49, need: 50 }));
        stream.push(ts(50), &frame(50), ALL_JOINTS).unwrap();
        assert_eq!(stream.window().unwrap().frames()[0], frame(1));
    }

    /// The end effector is kept per slot with the joints' rules; the joints' readiness ignores it.
    #[test]
    fn the_end_effector_path_is_held_and_bridged_like_a_joint() {
        let ee = |k: usize| [0.01 * k as f32, -0.5, 1.0];
        let mut stream = FrameStream::new(StreamConfig::DEFAULT);
        for k in 0..50 {
            stream.push_with_end_effector(ts(k), &frame(k), ALL_JOINTS, Some(ee(k))).unwrap();
        }
        let want: [[f32; 3]; FRAMES_IN] = core::array::from_fn(ee);
        assert_eq!(stream.end_effector_path(), Some(&want));
        assert_eq!(stream.last_end_effector(), Some(ee(49)));
        assert_eq!(stream.slots().last().map(|s| s.observed), Some(ALL_JOINTS | END_EFFECTOR_BIT));
        // 5 frames without it (one NaN): held, bridged; the last frame's is gone.
        for k in 50..55 {
            let point = if k == 52 { Some([f32::NAN, 0.0, 0.0]) } else { None };
            stream.push_with_end_effector(ts(k), &frame(k), ALL_JOINTS, point).unwrap();
        }
        assert_eq!(stream.last_end_effector(), None);
        let path = *stream.end_effector_path().unwrap();
        assert_eq!(&path[..45], &want[5..]);
        assert!(path[45..].iter().all(|&p| p == ee(49)), "held");
        // A sixth: not bridged, and the path waits for 50 clean slots; the joints do not.
        stream.push(ts(55), &frame(55), ALL_JOINTS).unwrap();
        assert_eq!(stream.end_effector_path(), None);
        assert!(stream.window().is_ok());
        for k in 56..106 {
            stream.push_with_end_effector(ts(k), &frame(k), ALL_JOINTS, Some(ee(k))).unwrap();
            assert_eq!(stream.end_effector_path().is_some(), k == 105, "{k}");
        }
        // Never given: no path, a ready window.
        let plain = stream_of(50);
        assert_eq!((plain.end_effector_path(), plain.last_end_effector()), (None, None));
        assert!(plain.window().is_ok());
        stream.reset();
        assert_eq!((stream.end_effector_path(), stream.last_end_effector()), (None, None));
    }

    #[test]
    fn a_skipped_frame_is_inserted_and_held() {
        let mut stream = stream_of(49);
        // ts(49) never arrives; ts(50) is 66 ms after ts(48).
        let pushed = stream.push(ts(50), &frame(50), ALL_JOINTS).unwrap();
        assert_eq!(pushed, Pushed { observed: ALL_JOINTS, inserted: 1, have: 50 });
        let slots: Vec<_> = stream.slots().collect();
        assert_eq!(slots[48], Slot { timestamp: ts(49), observed: 0, frame: frame(48), end_effector: [0.0; 3] });
        assert_eq!(slots[49].frame, frame(50));
        assert_eq!(stream.window().unwrap().frames()[48], frame(48));
    }

    #[test]
    fn jitter_below_half_a_period_inserts_nothing() {
        let mut stream = FrameStream::new(StreamConfig::DEFAULT);
        let mut t = 0;
        for (k, dt) in [0, 33, 34, 33, 49, 17, 1].into_iter().enumerate() {
            t += dt;
            assert_eq!(stream.push(t, &frame(k), ALL_JOINTS).unwrap().inserted, 0, "dt {dt}");
        }
        assert_eq!(stream.push(t + 50, &frame(9), ALL_JOINTS).unwrap().inserted, 1);
    }

    #[test]
    fn a_long_pause_empties_the_window() {
        let mut stream = stream_of(60);
        let pushed = stream.push(ts(59) + 10_000_000, &frame(0), ALL_JOINTS).unwrap();
        assert_eq!(pushed.have, 1);
        assert_eq!(pushed.inserted, 10_000_000 / 33 - 1);
        let slots: Vec<_> = stream.slots().collect();
        assert_eq!(slots.len(), 50);
        assert_eq!(slots[48].timestamp, ts(59) + 10_000_000 - 33);
        assert!(slots[..49].iter().all(|s| s.observed == 0));
        assert_eq!(stream.window(), Err(StreamError::NotReady { have: 1, need: 50 }));
    }

    #[test]
    fn a_short_whole_frame_gap_is_bridged_for_every_joint() {
        let mut stream = stream_of(55);
        let max_gap = StreamConfig::DEFAULT.max_gap();
        stream.push(ts(55 + max_gap), &frame(60), ALL_JOINTS).unwrap();
        assert!(stream.window().is_ok());
        stream.push(ts(55 + 2 * max_gap + 2), &frame(61), ALL_JOINTS).unwrap();
        assert_eq!(stream.have(), 1);
    }

    #[test]
    fn reset_forgets_everything_but_the_config() {
        let config = StreamConfig::new(20, 2).unwrap();
        let mut stream = FrameStream::new(config);
        stream.push(5, &frame(0), ALL_JOINTS).unwrap();
        assert_eq!(stream.last_timestamp(), Some(5));
        stream.reset();
        assert_eq!(stream, FrameStream::new(config));
        assert_eq!((stream.config(), stream.last_timestamp()), (config, None));
        assert!(stream.push(1, &frame(0), ALL_JOINTS).is_ok());
    }

    #[test]
    fn config_is_checked() {
        assert_eq!(StreamConfig::new(0, 5), Err(ConfigError::ZeroPeriod));
        assert_eq!(StreamConfig::new(33, 50), Err(ConfigError::GapTooLong { max_gap: 50 }));
        assert_eq!(StreamConfig::new(33, 5), Ok(StreamConfig::DEFAULT));
        assert_eq!(StreamConfig::default().period_ms(), 33);
    }

    #[test]
    fn a_corrupt_history_is_reported_not_trusted() {
        let mut stream = stream_of(50);
        let good = stream.window().unwrap();
        stream.corrupt_slot(7, 4, f32::NAN);
        assert_eq!(stream.window(), Err(StreamError::Invalid(WindowError::NonFinite { frame: 7, feature: 4 })));
        stream.corrupt_slot(7, 4, -30.0);
        let implausible = WindowError::Implausible { frame: 7, feature: 4, value: -30.0 };
        assert_eq!(stream.window(), Err(StreamError::Invalid(implausible)));
        stream.corrupt_slot(7, 4, frame(7)[4]);
        assert_eq!(stream.window(), Ok(good));
        stream.push(ts(50), &frame(50), ALL_JOINTS).unwrap();
        assert_eq!(stream.window().unwrap().frames()[49], frame(50));
    }

    #[test]
    fn errors_explain_themselves() {
        let texts = [
            StreamError::NotReady { have: 3, need: 50 }.to_string(),
            StreamError::OutOfOrder { last: 10, got: 7 }.to_string(),
            StreamError::InvalidMask { mask: 1024 }.to_string(),
            StreamError::Invalid(WindowError::NonFinite { frame: 1, feature: 2 }).to_string(),
            ConfigError::ZeroPeriod.to_string(),
            ConfigError::GapTooLong { max_gap: 60 }.to_string(),
        ];
        assert_eq!(texts[0], "3 of 50 usable frames");
        assert_eq!(texts[1], "timestamp 7 ms is not after the last one, 10 ms");
        assert!(texts[2].contains("1024") && texts[2].contains("511"));
        assert!(texts[3].contains("frame 1, feature 2"));
        assert!(texts[5].contains("60"));
        let _: &dyn core::error::Error = &StreamError::NotReady { have: 0, need: 50 };
    }
}
