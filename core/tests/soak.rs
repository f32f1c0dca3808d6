//! Soak test: a long tracker stream full of faults through the UART path the firmware runs
//! (bytes → `LineBuffer` → `Session::handle_line`), against a clean reference built in parallel.
//!
//! The faults, drawn from a seeded generator: joints dropped (mask bit cleared, garbage values),
//! implausible (> 20 m) values, `NaN`/`inf` tokens, timestamps that jump forward (whole-frame gaps
//! of 1..200 frames), jitter, timestamps that go back, invalid masks, torn lines (a line's head,
//! then the next line glued to it), garbled lines (a stray byte anywhere), over-long lines,
//! resets with the clock restarting, and periodic predict/classify commands of every kind.
//!
//! Checked after **every** line:
//! - the reply is what the reference says it must be, byte for byte: the reference is a
//!   `FrameStream` fed only the frames whose lines were intact (the same valid history) and the
//!   models called directly on its window, so predictions after every recovery are bitwise those
//!   of a clean stream;
//! - the session's stream equals the reference (`PartialEq`, every field): no state corruption;
//! - nothing in the loop touches the heap (a counting global allocator: zero allocations), the
//!   types are fixed-size, and the process's anonymous resident memory (heap and stack) does not
//!   grow by more than 256 kB.
//!
//! Debug builds stream 3,000 frames (about 15 s: the model calls are slow unoptimised); release builds 1,000,000
//! (`cargo test -p intentmotion-core --release --test soak -- --nocapture`, as `.ci/run` does).
//! `INTENTMOTION_SOAK_FRAMES` overrides the count.

use std::alloc::System;
use std::fmt::Write as _;
use std::time::{Duration, Instant};

use intentmotion_core::format::{FormatError, MAX_ROW_SHIFT, TensorVisitor};
use intentmotion_core::protocol::{
    LINE_CAPACITY, LineBuffer, ProtocolError, REPLY_CAPACITY, ReplyFormat, Response, Session, write_reply,
};
use intentmotion_core::stream::{ALL_JOINTS, FrameStream, StreamConfig};
use intentmotion_core::{
    ClassifierWeights, EndEffector, FEATURES, FRAMES_IN, FRAMES_OUT, Frame, InputFrame, Intention, JOINTS,
    PredictorWeights, ROLLOUT_FRAMES, RolloutScratch, Scratch,
};
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

/// xorshift64*.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn unit(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
    fn symmetric(&mut self, scale: f32) -> f32 {
        (self.unit() * 2.0 - 1.0) * scale
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
    /// True with probability `p`.
    fn chance(&mut self, p: f32) -> bool {
        self.unit() < p
    }
}

/// Fills every tensor with small random values (LayerNorm gains near 0.2, so 48 blocks stay tame).
struct Fill<'a>(&'a mut Rng);

impl TensorVisitor for Fill<'_> {
    type Error = FormatError;

    fn f32s(&mut self, values: &mut [f32]) -> Result<(), FormatError> {
        values.iter_mut().for_each(|v| *v = self.0.symmetric(0.2));
        Ok(())
    }
    fn i8s(&mut self, values: &mut [i8]) -> Result<(), FormatError> {
        values.iter_mut().for_each(|v| *v = self.0.next() as i8);
        Ok(())
    }
    fn row_shifts(&mut self, values: &mut [i8]) -> Result<(), FormatError> {
        values.iter_mut().for_each(|v| *v = (self.0.next() % (MAX_ROW_SHIFT as u64 + 1)) as i8);
        Ok(())
    }
    fn bf16s(&mut self, values: &mut [u16]) -> Result<(), FormatError> {
        values.iter_mut().for_each(|v| *v = 0x3C00); // 2^-7
        Ok(())
    }
}

/// A line being written, on the stack.
struct Line {
    bytes: [u8; 2 * LINE_CAPACITY],
    len: usize,
}

impl Line {
    fn new() -> Self {
        Self { bytes: [0; 2 * LINE_CAPACITY], len: 0 }
    }
    fn as_bytes(&self) -> &[u8] {
        &self.bytes[..self.len]
    }
    fn clear(&mut self) {
        self.len = 0;
    }
}

impl std::fmt::Write for Line {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        let end = self.len + s.len();
        self.bytes.get_mut(self.len..end).ok_or(std::fmt::Error)?.copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}

/// What the reference says the reply to one line must be.
#[allow(clippy::large_enum_variant, reason = "boxing the reply would allocate inside the measured loop")]
enum Expect {
    /// Exactly these bytes.
    Reply([u8; REPLY_CAPACITY], usize),
    /// An error reply (the line was corrupted on the way).
    Error,
    /// No reply: the line has not ended (its tail was torn off; the next line ends it).
    Nothing,
}

fn expect_reply(result: &Result<Response<'_>, ProtocolError>) -> Expect {
    let mut buf = [0u8; REPLY_CAPACITY];
    let n = write_reply(result, &mut buf).expect("fits");
    Expect::Reply(buf, n)
}

/// The person: every coordinate a slow sine around a standing pose, within ±2 m.
fn pose(k: u64, phase: &[f32; FEATURES]) -> Frame {
    let t = k as f32 / 30.0;
    core::array::from_fn(|f| {
        let base = if f % 3 == 2 { 1.2 } else { 0.0 };
        base + 0.5 * (t * (0.3 + 0.05 * f as f32) + phase[f]).sin()
    })
}

#[derive(Debug, Default)]
struct Counts {
    lines: u64,
    accepted_frames: u64,
    rejected_lines: u64,
    dropped_joints: u64,
    implausible_values: u64,
    gaps: u64,
    back_jumps: u64,
    torn: u64,
    garbled: u64,
    nan_tokens: u64,
    bad_masks: u64,
    overlong: u64,
    resets: u64,
    commands: u64,
    not_ready: u64,
    predictions: u64,
    recoveries: u64,
    without_ee: u64,
    no_ee_commands: u64,
}

/// Resident anonymous memory (heap and stack; `RssAnon` in `/proc/self/status`), kB. Not the
/// whole resident set: that also counts the pages of the test binary's code as each path first
/// runs, about 1 MB for an unoptimised build, which says nothing about the state growing.
/// Panics where it cannot be read, so that the memory bound never holds for want of a figure.
fn resident_kb() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status")
        .unwrap_or_else(|e| panic!("the soak's memory bound needs /proc/self/status (Linux): {e}"));
    status
        .lines()
        .find_map(|line| line.strip_prefix("RssAnon:"))
        .and_then(|rest| rest.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        .unwrap_or_else(|| panic!("no RssAnon line in /proc/self/status"))
}

/// A plain `main` (`harness = false` in Cargo.toml): libtest's own threads allocate (e.g. its
/// "running for over 60 seconds" notice), which the global allocation count would see.
fn main() {
    a_million_faulty_frames_never_corrupt_the_state();
    println!("soak: 1 passed, 0 failed");
}

fn a_million_faulty_frames_never_corrupt_the_state() {
    let frames: u64 = std::env::var("INTENTMOTION_SOAK_FRAMES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(if cfg!(debug_assertions) { 3_000 } else { 1_000_000 });

    let mut rng = Rng(0x5EED_50AC);
    let mut predictor = Box::new(PredictorWeights::<f32>::zeroed(true));
    predictor.visit(&mut Fill(&mut rng)).unwrap();
    let mut classifier = Box::new(ClassifierWeights::<f32>::zeroed());
    classifier.visit(&mut Fill(&mut rng)).unwrap();
    // Both see each window from the robot's end effector, which most frames carry.
    classifier.backbone.input = InputFrame::EndEffector;
    predictor.backbone.input = InputFrame::EndEffector;
    let config = StreamConfig::DEFAULT;
    let mut session = Box::new(Session::new(&*predictor, &*classifier, config));
    let mut reference = Box::new(FrameStream::new(config));
    let mut scratch = Box::new(RolloutScratch::new());
    let mut forward = Box::new(Scratch::new());
    let mut lines = Box::new(LineBuffer::<LINE_CAPACITY>::new());
    let phase: [f32; FEATURES] = core::array::from_fn(|_| rng.symmetric(3.0));

    // Fixed-size state: the whole session and stream live in these boxes, allocated once.
    assert!(size_of::<FrameStream>() <= 7 * 1024, "FrameStream is {} B", size_of::<FrameStream>());
    assert!(size_of::<Session<'_, f32, f32>>() <= 48 * 1024, "Session is {} B", size_of::<Session<'_, f32, f32>>());

    let mut counts = Counts::default();
    let mut line = Line::new();
    let mut reply = [0u8; REPLY_CAPACITY];
    let mut clock: u64 = 1_000; // the tracker's last timestamp sent, ms
    let mut k: u64 = 0; // the person's clock, in frames
    let mut torn_pending = false;
    let mut was_ready = false;
    let mut reference_ee: Option<[f32; 3]> = None; // the last accepted frame's end effector
    let rss_before = resident_kb();
    let started = Instant::now();
    let mut command_time = Duration::ZERO;
    let region = Region::new(GLOBAL);

    for n in 0..frames {
        // ---- one tracker frame, possibly faulty
        line.clear();
        k += 1;
        let mut step = 33;
        if rng.chance(0.002) {
            let missing = 1 + rng.below(200);
            step += 33 * missing;
            k += missing;
            counts.gaps += 1;
        } else if rng.chance(0.1) {
            step = 33 + rng.below(21) - 10; // jitter ±10 ms, below half a period
        }
        let mut timestamp = clock + step;
        let mut joints = pose(k, &phase);
        let mut valid = ALL_JOINTS;
        let mut corrupted = torn_pending; // glued to a torn head: the whole line is lost
        torn_pending = false;
        if rng.chance(0.05) {
            // 1..3 joints lost: bit cleared, the tracker sends garbage for them
            for _ in 0..1 + rng.below(3) {
                let j = rng.below(JOINTS as u64) as usize;
                valid &= !(1 << j);
                joints[3 * j] = rng.symmetric(1e6);
                counts.dropped_joints += 1;
            }
        }
        if rng.chance(0.01) {
            joints[rng.below(FEATURES as u64) as usize] = 25.0 + rng.unit() * 1e30;
            counts.implausible_values += 1;
        }
        let back = clock > 5_000 && rng.chance(0.005);
        if back {
            timestamp = clock - rng.below(5_000); // a glitch: the clock itself goes on
            counts.back_jumps += 1;
        } else {
            clock = timestamp;
        }
        let bad_mask = rng.chance(0.001);
        if bad_mask {
            valid |= 1 << (9 + rng.below(7));
            counts.bad_masks += 1;
        }
        let nan = rng.chance(0.002);
        write!(line, r#"{{"t":{timestamp},"joints":["#).unwrap();
        for (i, v) in joints.iter().enumerate() {
            let sep = if i == 0 { "" } else { "," };
            if nan && i == 13 {
                write!(line, "{sep}{}", if rng.chance(0.5) { "NaN" } else { "inf" }).unwrap();
            } else {
                write!(line, "{sep}{v}").unwrap();
            }
        }
        if valid == ALL_JOINTS && rng.chance(0.5) {
            write!(line, "]").unwrap();
        } else {
            write!(line, r#"],"valid":{valid}"#).unwrap();
        }
        let ee = rng.chance(0.98).then(|| [rng.symmetric(2.0), rng.symmetric(2.0), 1.0 + rng.unit()]);
        match ee {
            Some([x, y, z]) => write!(line, r#","ee":[{x},{y},{z}]}}"#).unwrap(),
            None => {
                write!(line, "}}").unwrap();
                counts.without_ee += 1;
            }
        }
        if nan {
            counts.nan_tokens += 1;
            corrupted = true;
        }
        let overlong = rng.chance(0.0005);
        if overlong {
            while line.len <= LINE_CAPACITY {
                write!(line, " ").unwrap(); // trailing blanks would be fine, but not past the buffer
            }
            counts.overlong += 1;
            corrupted = true;
        }
        if !corrupted && rng.chance(0.002) {
            let at = 1 + rng.below(line.len as u64 - 1) as usize;
            line.bytes.copy_within(at..line.len, at + 1);
            line.bytes[at] = b'#';
            line.len += 1;
            counts.garbled += 1;
            corrupted = true;
        }
        let torn = !corrupted && rng.chance(0.003);
        if torn {
            // The tail is lost; the next line is glued onto the head.
            line.len = 1 + rng.below(line.len as u64 - 2) as usize;
            counts.torn += 1;
            torn_pending = true;
        }

        // ---- what the reference expects, and its update
        let expect = if corrupted {
            Expect::Error
        } else if torn {
            Expect::Nothing
        } else {
            let pushed = reference.push_with_end_effector(timestamp, &joints, valid, ee);
            if pushed.is_ok() {
                counts.accepted_frames += 1;
                reference_ee = ee;
            } else {
                assert!(back || bad_mask, "frame {n}: the reference rejected a good frame: {pushed:?}");
            }
            expect_reply(&pushed.map(Response::Frame).map_err(ProtocolError::Stream))
        };
        if !torn {
            line.bytes[line.len] = b'\n';
            line.len += 1;
        }
        feed(&mut session, &mut lines, line.as_bytes(), &mut reply, &expect, &mut counts, n);
        assert!(session.stream() == &*reference, "frame {n}: the session's stream differs from the reference");

        // ---- commands: periodically, and right after every recovery
        let ready = reference.have() == FRAMES_IN;
        let recovered = ready && !was_ready;
        was_ready = ready;
        if recovered {
            counts.recoveries += 1;
        }
        if !torn_pending && (recovered || rng.chance(1.0 / 200.0)) {
            let command_started = Instant::now();
            line.clear();
            let kind = rng.below(5);
            let (text, intention, rollout): (&str, Option<Intention>, bool) = match kind {
                0 => (r#"{"cmd":"predict","intention":0}"#, Some(Intention::Collaborative), false),
                1 => (r#"{"cmd":"predict","intention":1,"frames":25}"#, Some(Intention::NonCollaborative), true),
                2 => (r#"{"cmd":"predict"}"#, None, false),
                3 => (r#"{"frames":25,"cmd":"predict"}"#, None, true),
                _ => (r#"{"cmd":"classify"}"#, None, false),
            };
            writeln!(line, "{text}").unwrap();
            counts.commands += 1;
            let expect = match reference.window() {
                Err(error) => {
                    counts.not_ready += 1;
                    expect_reply(&Err(ProtocolError::Stream(error)))
                }
                Ok(window) => {
                    counts.predictions += 1;
                    let s = &mut *scratch;
                    let classified = classifier.classify(&window, EndEffector::at(reference_ee), &mut forward);
                    if kind == 4 {
                        expect_reply(&classified.map(Response::Classification).map_err(ProtocolError::EndEffector))
                    } else {
                        let chosen = match (intention, classified) {
                            (Some(i), _) => Ok(i),
                            (None, classified) => classified.map(|c| c.intention),
                        };
                        let mut frames = [[0.0; FEATURES]; ROLLOUT_FRAMES];
                        let predicted = chosen.and_then(|i| {
                            if rollout {
                                frames = predictor.rollout(&window, i, EndEffector::at(reference_ee), s)?;
                            } else {
                                let next =
                                    predictor.forward(&window, i, EndEffector::at(reference_ee), &mut forward)?;
                                frames[..FRAMES_OUT].copy_from_slice(&next);
                            }
                            Ok(i)
                        });
                        match predicted {
                            Ok(chosen) => {
                                let len = if rollout { ROLLOUT_FRAMES } else { FRAMES_OUT };
                                expect_reply(&Ok(Response::Prediction {
                                    frames: &frames[..len],
                                    intention: chosen,
                                    format: ReplyFormat::FULL,
                                }))
                            }
                            Err(error) => {
                                counts.no_ee_commands += 1;
                                expect_reply(&Err(ProtocolError::EndEffector(error)))
                            }
                        }
                    }
                }
            };
            feed(&mut session, &mut lines, line.as_bytes(), &mut reply, &expect, &mut counts, n);
            command_time += command_started.elapsed();
        }

        // ---- rarely, a new person: reset, and the tracker's clock restarts
        if !torn_pending && rng.chance(0.0002) {
            line.clear();
            writeln!(line, "{{\"cmd\":\"reset\"}}").unwrap();
            reference.reset();
            reference_ee = None;
            feed(
                &mut session,
                &mut lines,
                line.as_bytes(),
                &mut reply,
                &expect_reply(&Ok(Response::Reset)),
                &mut counts,
                n,
            );
            clock = rng.below(1_000);
            counts.resets += 1;
            was_ready = false;
        }
    }

    let stats = region.change();
    let elapsed = started.elapsed();
    let rss_after = resident_kb();
    assert_eq!(
        (stats.allocations, stats.reallocations, stats.bytes_allocated),
        (0, 0, 0),
        "the streaming loop used the heap: {stats:?}"
    );
    assert!(session.stream() == &*reference);
    assert!(counts.recoveries > 0 && counts.predictions > 0 && counts.rejected_lines > 0, "{counts:?}");
    assert!(rss_after <= rss_before + 256, "anonymous resident memory grew from {rss_before} kB to {rss_after} kB");
    let frame_time = elapsed.saturating_sub(command_time).as_secs_f64();
    println!(
        "soak: {frames} frames in {:.2} s = {:.0} frames/s overall; {:.2} s of it for {} commands answered by the \
         models (×2: session and reference); the frame path alone {:.0} frames/s (line building, line buffer, \
         parse, push, reference push, state comparison); heap allocations in the loop: {}; \
         resident {rss_before} → {rss_after} kB; FrameStream {} B, Session {} B\n{counts:#?}",
        elapsed.as_secs_f64(),
        frames as f64 / elapsed.as_secs_f64(),
        command_time.as_secs_f64(),
        counts.predictions,
        frames as f64 / frame_time,
        stats.allocations,
        size_of::<FrameStream>(),
        size_of::<Session<'_, f32, f32>>(),
    );
}

/// Feeds `bytes` through the line buffer into the session and checks the reply against `expect`.
fn feed(
    session: &mut Session<'_, f32, f32>,
    lines: &mut LineBuffer<LINE_CAPACITY>,
    bytes: &[u8],
    reply: &mut [u8; REPLY_CAPACITY],
    expect: &Expect,
    counts: &mut Counts,
    n: u64,
) {
    let mut replies = 0;
    for &byte in bytes {
        let Some(line) = lines.push(byte) else {
            continue;
        };
        counts.lines += 1;
        replies += 1;
        let len = match line {
            Ok(line) => session.handle_line(line, reply).expect("fits"),
            Err(error) => write_reply(&Err(error), reply).expect("fits"),
        };
        let got = &reply[..len];
        if got.starts_with(b"{\"error\"") {
            counts.rejected_lines += 1;
        }
        match expect {
            Expect::Reply(want, want_len) => {
                assert!(
                    got == &want[..*want_len],
                    "frame {n}: reply {:?}, expected {:?}",
                    as_text(got),
                    as_text(&want[..*want_len])
                )
            }
            Expect::Error => {
                assert!(got.starts_with(b"{\"error\""), "frame {n}: a corrupted line was accepted: {:?}", as_text(got))
            }
            Expect::Nothing => unreachable!("frame {n}: a reply to a line without its end"),
        }
    }
    let want_replies = usize::from(!matches!(expect, Expect::Nothing));
    assert_eq!(replies, want_replies, "frame {n}: replies to one line");
}

fn as_text(bytes: &[u8]) -> &str {
    std::str::from_utf8(bytes).unwrap_or("<not UTF-8>")
}
