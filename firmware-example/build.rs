//! Host half of the firmware check. Runs the very same weight tables and forward pass as the
//! firmware (the `intentmotion` build-dependency, built for the host from the same weight files)
//! on baked-in inputs and writes inputs and expected outputs as `u32` bit patterns to
//! `$OUT_DIR/expected.rs`:
//!
//! * three synthetic 50-frame windows (standing, walking, reaching), generated deterministically,
//!   each with the robot's end effector at its last frame: predictor forward and 25-frame rollout
//!   for both intentions, classifier logits and class, classifier + predictor pipeline (per-step
//!   logits, mode of 3);
//! * a stream of newline-separated protocol lines from a walking person with malformed lines,
//!   wrong lengths, NaN-like values, out-of-order timestamps, dropped joints, a skipped frame and a
//!   frame without its end effector, with the reply each line must get; the final predictions are computed here from a window the
//!   scenario builds itself, holding each dropped value as the drop-out policy says.
//!
//! Also puts `memory.x` on the linker path and selects the linker scripts (`link.rs`, shared with
//! the board firmware in `stm32f405/`).

use std::env;
use std::error::Error;
use std::f32::consts::TAU;
use std::fmt::Write as _;
use std::fs;
use std::path::PathBuf;

use intentmotion::protocol::{LINE_CAPACITY, ProtocolError, REPLY_CAPACITY, ReplyFormat, Response, write_reply};
use intentmotion::stream::{ALL_JOINTS, StreamConfig};
use intentmotion::{
    CLASSIFIER, Classification, EndEffector, FEATURES, FRAMES_IN, Frame, Intention, JOINTS, PREDICTOR, PREDICTOR_CRC32,
    RIGHT_WRIST, RolloutScratch, Window,
};

type BuildResult<T = ()> = Result<T, Box<dyn Error>>;

include!("link.rs");

fn main() -> BuildResult {
    let out = PathBuf::from(env::var_os("OUT_DIR").ok_or("OUT_DIR not set")?);
    link_with_memory_x(include_bytes!("memory.x"))?;
    if env::var_os("CARGO_FEATURE_DEFMT").is_some() {
        println!("cargo:rustc-link-arg=-Tdefmt.x");
    }

    let mut src = String::new();
    writeln!(src, "/// CRC-32 of the predictor weight file the host used.")?;
    writeln!(src, "pub const HOST_PREDICTOR_CRC32: u32 = {PREDICTOR_CRC32:#010x};")?;
    write_cases(&mut src)?;
    write_stream(&mut src)?;
    fs::write(out.join("expected.rs"), src)?;
    Ok(())
}

// ---------------------------------------------------------------- synthetic motion

/// Rest pose, metres: x towards the robot, y to the person's left, z up.
const REST: [[f32; 3]; JOINTS] = [
    [0.0, 0.0, 1.62],    // nose
    [0.0, 0.19, 1.44],   // left shoulder
    [0.0, -0.19, 1.44],  // right shoulder
    [0.02, 0.24, 1.17],  // left elbow
    [0.02, -0.24, 1.17], // right elbow
    [0.06, 0.25, 0.92],  // left wrist
    [0.06, -0.25, 0.92], // right wrist
    [0.0, 0.11, 0.96],   // left hip
    [0.0, -0.11, 0.96],  // right hip
];

#[derive(Clone, Copy)]
enum Motion {
    /// Standing with a slow sway.
    Standing,
    /// Walking towards the robot at 1.1 m/s, arms swinging.
    Walking,
    /// Standing and reaching out with the right hand (a handover).
    Reaching,
}

/// Deterministic tracker noise (xorshift32), ±1.5 mm.
struct Noise(u32);

impl Noise {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 17;
        self.0 ^= self.0 << 5;
        (self.0 >> 8) as f32 / (1u32 << 24) as f32 * 0.003 - 0.0015
    }
}

/// Frame `k` (30 Hz) of `motion`.
fn pose(motion: Motion, k: usize, noise: &mut Noise) -> Frame {
    let s = k as f32 / 30.0;
    let mut frame = [0.0; FEATURES];
    for (joint, (xyz, rest)) in frame.chunks_exact_mut(3).zip(REST).enumerate() {
        let mut p = rest;
        match motion {
            Motion::Standing => {
                p[0] += 0.012 * (TAU * 0.3 * s).sin();
                p[1] += 0.008 * (TAU * 0.2 * s).sin();
            }
            Motion::Walking => {
                let swing = 0.16 * (TAU * 0.9 * s).sin();
                let side = if joint % 2 == 1 { 1.0 } else { -1.0 }; // left joints are odd
                p[0] += 1.1 * s - 3.0;
                p[2] += 0.02 * (TAU * 1.8 * s).sin();
                if (3..7).contains(&joint) {
                    p[0] += side * swing * if joint >= 5 { 1.0 } else { 0.5 };
                }
            }
            Motion::Reaching => {
                let t = (s / 1.6).clamp(0.0, 1.0);
                let reach = t * t * (3.0 - 2.0 * t); // smoothstep
                match joint {
                    j if j == RIGHT_WRIST => {
                        p[0] += 0.45 * reach;
                        p[2] += 0.22 * reach;
                    }
                    4 => {
                        p[0] += 0.22 * reach;
                        p[2] += 0.08 * reach;
                    }
                    0 => p[0] += 0.05 * reach,
                    _ => {}
                }
            }
        }
        for (dst, v) in xyz.iter_mut().zip(p) {
            *dst = v + noise.next();
        }
    }
    frame
}

fn window_of(motion: Motion, seed: u32) -> Result<Window, Box<dyn Error>> {
    let mut noise = Noise(seed);
    let frames: [Frame; FRAMES_IN] = std::array::from_fn(|k| pose(motion, k, &mut noise));
    Ok(Window::new(frames)?)
}

// ---------------------------------------------------------------- Rust source output

fn bits(src: &mut String, values: &[f32]) -> BuildResult {
    src.push('[');
    for v in values {
        write!(src, "{:#010x},", v.to_bits())?;
    }
    src.push(']');
    Ok(())
}

fn frames(src: &mut String, frames: &[Frame]) -> BuildResult {
    src.push('[');
    for frame in frames {
        bits(src, frame)?;
        src.push(',');
    }
    src.push(']');
    Ok(())
}

fn write_cases(src: &mut String) -> BuildResult {
    let cases = [("standing", Motion::Standing, 1), ("walking", Motion::Walking, 2), ("reaching", Motion::Reaching, 3)];
    let mut scratch = Box::new(RolloutScratch::new());
    writeln!(src, "/// The model checks, one per synthetic window.")?;
    writeln!(src, "pub static CASES: [Case; {}] = [", cases.len())?;
    for (name, motion, seed) in cases {
        let window = window_of(motion, seed)?;
        let ee = case_end_effector(seed);
        // A gripper held still over the window: the path a classifier of the gripper's path reads.
        let path = [ee; FRAMES_IN];
        let known = EndEffector::path(&path);
        write!(src, "Case {{ name: {name:?}, window: &")?;
        frames(src, window.frames())?;
        src.push_str(", end_effector: ");
        bits(src, &ee)?;
        src.push_str(", forward: [");
        for intention in Intention::ALL {
            src.push('&');
            let mut forward = Box::new(intentmotion::Scratch::new());
            frames(src, &PREDICTOR.forward(&window, intention, known, &mut forward)?)?;
            src.push(',');
        }
        src.push_str("], rollout: [");
        for intention in Intention::ALL {
            src.push('&');
            frames(src, &PREDICTOR.rollout(&window, intention, known, &mut scratch)?)?;
            src.push(',');
        }
        let class = CLASSIFIER.classify(&window, known, &mut intentmotion::Scratch::new())?;
        src.push_str("], logits: ");
        bits(src, &class.logits)?;
        write!(src, ", class: {}, pipeline: &", class.intention.label())?;
        let labelled = CLASSIFIER.rollout_with(&PREDICTOR, &window, known, &mut scratch)?;
        frames(src, &labelled.frames)?;
        src.push_str(", pipeline_logits: [");
        for step in &labelled.steps {
            bits(src, &step.logits)?;
            src.push(',');
        }
        writeln!(src, "], pipeline_intention: {} }},", labelled.intention.label())?;
    }
    writeln!(src, "];")?;
    Ok(())
}

/// The robot's end effector at a case window's last frame: its gripper held out towards the
/// person, a little differently per case.
fn case_end_effector(seed: u32) -> [f32; 3] {
    [0.75 - 0.05 * seed as f32, -0.2, 1.05 + 0.02 * seed as f32]
}

// ---------------------------------------------------------------- the protocol stream

/// The protocol lines and the reply each must get, built together.
struct Scenario {
    /// The bytes sent, newline-separated.
    text: String,
    /// Rust source of one `(label, Expect)` per reply.
    expect: String,
    /// Replies expected.
    replies: usize,
    /// Frame slots since the last reset (including inserted missing frames).
    slots: usize,
    /// The last accepted timestamp.
    last_t: u64,
    /// The slots since the last reset as the drop-out policy must fill them (held values in).
    held: Vec<Frame>,
    /// The end effector of those slots, held likewise (good frames carry it from the first on).
    held_ee: Vec<[f32; 3]>,
    /// Whether good frames carry the robot's end effector (`"ee"`, [`stream_end_effector`]).
    with_ee: bool,
}

/// The robot's end effector in stream frame `k`: its gripper moving slowly towards the person.
fn stream_end_effector(k: usize) -> [f32; 3] {
    [1.1 - 0.004 * k as f32, -0.25, 1.0 + 0.001 * k as f32]
}

/// Timestamp of frame `k` at 30 Hz (steps of 33 and 34 ms).
fn t_of(k: usize) -> u64 {
    10_000 + (k as u64 * 100).div_ceil(3)
}

fn numbers(values: &[f32]) -> String {
    values.iter().map(f32::to_string).collect::<Vec<_>>().join(",")
}

impl Scenario {
    fn line(&mut self, line: &str, label: &str, expect: &str) -> BuildResult {
        self.text.push_str(line);
        self.text.push('\n');
        writeln!(self.expect, "({label:?}, {expect}),")?;
        self.replies += 1;
        Ok(())
    }

    fn error(&mut self, line: &str, label: &str, code: &str) -> BuildResult {
        self.line(line, label, &format!("Expect::Error({code:?})"))
    }

    /// A good frame: the reply tells how many slots are usable and which joints were observed.
    /// `missing` joints are sent untracked (`valid` bit clear); `implausible` ones with a
    /// 25 m coordinate; both must be held. `skipped` frames before it never arrive.
    fn frame(&mut self, k: usize, f: Frame, missing: &[usize], implausible: &[usize], skipped: usize) -> BuildResult {
        let t = t_of(k);
        let mut sent = f;
        let mut valid = ALL_JOINTS;
        let mut observed = ALL_JOINTS;
        let mut filled = f;
        let last = self.held.last().copied();
        for &joint in missing.iter().chain(implausible) {
            observed &= !(1 << joint);
            for axis in 0..3 {
                filled[3 * joint + axis] = last.ok_or("a dropped joint needs an earlier frame")?[3 * joint + axis];
            }
        }
        for &joint in missing {
            valid &= !(1 << joint);
            sent[3 * joint] = 0.0;
        }
        for &joint in implausible {
            sent[3 * joint + 2] = 25.0;
        }
        let last_ee = self.held_ee.last().copied();
        for _ in 0..skipped {
            self.held.push(last.ok_or("a skipped frame needs an earlier frame")?);
            self.held_ee.push(last_ee.ok_or("a skipped frame needs an earlier end effector")?);
        }
        self.held.push(filled);
        let ee = if self.with_ee { Some(stream_end_effector(k)) } else { last_ee };
        self.held_ee.push(ee.ok_or("a frame without its end effector needs an earlier one")?);
        self.slots += skipped + 1;
        self.last_t = t;
        let valid_field = if valid == ALL_JOINTS { String::new() } else { format!(",\"valid\":{valid}") };
        let ee_field =
            if self.with_ee { format!(",\"ee\":[{}]", numbers(&stream_end_effector(k))) } else { String::new() };
        let line = format!("{{\"t\":{t},\"joints\":[{}]{valid_field}{ee_field}}}", numbers(&sent));
        let have = self.slots.min(FRAMES_IN);
        let reply = format!("{{\"ok\":\"frame\",\"have\":{have},\"valid\":{observed}}}\n");
        self.line(&line, &format!("frame {k}"), &format!("Expect::Reply({reply:?})"))
    }
}

/// The `Expect` source of a classification reply.
fn expect_classification(class: &Classification) -> BuildResult<String> {
    let mut want = String::from("Expect::Classification { logits: ");
    bits(&mut want, &class.logits)?;
    write!(want, ", intention: {} }}", class.intention.label())?;
    Ok(want)
}

fn write_stream(src: &mut String) -> BuildResult {
    let max_gap = StreamConfig::DEFAULT.max_gap();
    let mut s = Scenario {
        text: String::new(),
        expect: String::new(),
        replies: 0,
        slots: 0,
        last_t: 0,
        held: Vec::new(),
        held_ee: Vec::new(),
        with_ee: true,
    };
    let mut noise = Noise(7);
    let walk = |k: usize, noise: &mut Noise| pose(Motion::Walking, k + 40, noise);

    // Warm-up, then a right wrist lost for longer than max_gap: the window must empty.
    for k in 0..8 {
        s.frame(k, walk(k, &mut noise), &[], &[], 0)?;
    }
    for k in 8..8 + max_gap + 2 {
        let f = walk(k, &mut noise);
        let have = if k - 8 < max_gap { k + 1 } else { 0 };
        let valid = ALL_JOINTS & !(1 << RIGHT_WRIST);
        let reply = format!("{{\"ok\":\"frame\",\"have\":{have},\"valid\":{valid}}}\n");
        let line = format!("{{\"t\":{},\"joints\":[{}],\"valid\":{valid}}}", t_of(k), numbers(&f));
        s.line(&line, &format!("frame {k}, right wrist lost"), &format!("Expect::Reply({reply:?})"))?;
    }
    s.line("{\"cmd\":\"reset\"}", "reset", "Expect::Reply(\"{\\\"ok\\\":\\\"reset\\\"}\\n\")")?;
    (s.slots, s.held, s.held_ee) = (0, Vec::new(), Vec::new());

    // The walk the predictions are checked on, with every kind of bad line in between.
    let good = |k: usize, s: &mut Scenario, noise: &mut Noise| s.frame(k, walk(k, noise), &[], &[], 0);
    for k in 0..10 {
        good(k, &mut s, &mut noise)?;
    }
    let f = numbers(&walk(99, &mut Noise(1)));
    let t = t_of(10);
    let full = format!("{{\"t\":{t},\"joints\":[{f}]}}");
    s.error("{\"cmd\":\"predict\",\"intention\":0}", "predict before 50 frames", "not_ready")?;
    s.error(&full[..full.len() / 2], "torn line", "malformed")?;
    s.error("robot says hello", "not JSON", "malformed")?;
    s.error(&format!("{full}{full}"), "two frames run together", "malformed")?;
    let with_first = |v: &str| format!("{{\"t\":{t},\"joints\":[{v},{}]}}", numbers(&walk(99, &mut Noise(1))[1..]));
    s.error(&with_first("NaN"), "NaN token", "malformed")?;
    s.error(&with_first("Infinity"), "Infinity token", "malformed")?;
    s.error(&with_first("null"), "null value", "bad_number")?;
    s.error(&with_first("3e39"), "number beyond f32", "bad_number")?;
    let short = numbers(&walk(99, &mut Noise(1))[..26]);
    s.error(&format!("{{\"t\":{t},\"joints\":[{short}]}}"), "26 values", "wrong_length")?;
    s.error(&format!("{{\"t\":{t},\"joints\":[{f},0.5]}}"), "28 values", "wrong_length")?;
    s.error(&format!("{{\"joints\":[{f}]}}"), "frame without t", "missing_field")?;
    s.error(&format!("{{\"t\":{t},\"joints\":[{f}],\"vaild\":3}}"), "misspelt field", "unknown_field")?;
    s.error(&format!("{{\"t\":{t},\"joints\":[{f}],\"valid\":4095}}"), "mask beyond 9 joints", "bad_mask")?;
    s.error(&format!("{{\"t\":{},\"joints\":[{f}]}}", s.last_t), "repeated timestamp", "out_of_order")?;
    s.error(&format!("{{\"t\":{},\"joints\":[{f}]}}", t_of(3)), "timestamp from the past", "out_of_order")?;
    s.error("{\"cmd\":\"dance\"}", "unknown command", "bad_value")?;
    s.error("{\"cmd\":\"predict\",\"intention\":2}", "intention 2", "bad_value")?;
    s.error(&format!("{{\"t\":{t},\"joints\":[{f}],\"ee\":[0.5,1]}}"), "end effector of 2 values", "bad_value")?;
    s.error(&format!("{{\"t\":{t},\"joints\":[{f}],\"ee\":[0.5,1,40]}}"), "end effector at 40 m", "bad_value")?;
    s.error("{\"cmd\":\"classify\",\"ee\":[0,0,1]}", "end effector in a command", "unexpected_field")?;
    let overlong = format!("{{\"t\":{t},\"joints\":[{}]}}", vec![format!("{:.48}", 0.5f64); FEATURES].join(","));
    if overlong.len() <= LINE_CAPACITY {
        return Err("the overlong line fits the line buffer".into());
    }
    s.error(&overlong, "line of 1.4 kB", "line_too_long")?;
    s.text.push_str("\r\n"); // a blank keep-alive line: no reply

    for k in 10..20 {
        good(k, &mut s, &mut noise)?;
    }
    for k in 20..24 {
        s.frame(k, walk(k, &mut noise), &[RIGHT_WRIST], &[], 0)?; // bridged: 4 ≤ max_gap
    }
    for k in 24..30 {
        good(k, &mut s, &mut noise)?;
    }
    for k in 30..32 {
        s.frame(k, walk(k, &mut noise), &[], &[3], 0)?; // left elbow at 25 m: bridged
    }
    for k in 32..40 {
        good(k, &mut s, &mut noise)?;
    }
    let _lost = walk(40, &mut noise); // frame 40 never arrives
    s.frame(41, walk(41, &mut noise), &[], &[], 1)?;
    for k in 42..70 {
        good(k, &mut s, &mut noise)?;
    }
    if s.slots < FRAMES_IN + 20 {
        return Err("the final window must hold the bridged gaps and follow their hold sources".into());
    }

    // The final window, as the policy must fill it, and the host's predictions on it.
    let last: [Frame; FRAMES_IN] = s.held[s.held.len() - FRAMES_IN..].try_into()?;
    let window = Window::new(last)?;
    let mut scratch = Box::new(RolloutScratch::new());
    let expect = |s: &mut Scenario, line: &str, label: &str, got: &[Frame], intention: Intention| -> BuildResult {
        let mut want = String::from("Expect::Prediction { frames: &");
        frames(&mut want, got)?;
        write!(want, ", intention: {} }}", intention.label())?;
        s.line(line, label, &want)
    };
    // The robot's end effector, sent with every frame: the last frame's, and its path.
    let ee = Some(stream_end_effector(69));
    let path: [[f32; 3]; FRAMES_IN] = s.held_ee[s.held_ee.len() - FRAMES_IN..].try_into()?;
    let known = EndEffector { last: ee, path: Some(&path) };
    let next = PREDICTOR.forward(&window, Intention::Collaborative, known, &mut intentmotion::Scratch::new())?;
    expect(&mut s, "{\"cmd\":\"predict\",\"intention\":0}", "predict, intention 0", &next, Intention::Collaborative)?;
    let rollout = PREDICTOR.rollout(&window, Intention::NonCollaborative, known, &mut scratch)?;
    let line = "{\"frames\":25,\"cmd\":\"predict\",\"intention\":1}";
    expect(&mut s, line, "predict 25 frames, intention 1", &rollout, Intention::NonCollaborative)?;
    let class = CLASSIFIER.classify(&window, known, &mut intentmotion::Scratch::new())?;
    let pipeline = PREDICTOR.rollout(&window, class.intention, known, &mut scratch)?;
    let line = "{\"cmd\":\"predict\",\"frames\":25}";
    expect(&mut s, line, "pipeline: classifier picks the intention", &pipeline, class.intention)?;
    // The same, packed (whole millimetres as base64 varints): the reply text, as the host writes it.
    let format = ReplyFormat { packed: true, ..ReplyFormat::FULL };
    let mut reply = vec![0u8; REPLY_CAPACITY];
    let n =
        write_reply(&Ok(Response::Prediction { frames: &pipeline, intention: class.intention, format }), &mut reply)?;
    let reply = std::str::from_utf8(&reply[..n])?;
    let line = "{\"cmd\":\"predict\",\"frames\":25,\"encoding\":\"packed\"}";
    s.line(line, "pipeline, packed reply", &format!("Expect::Reply({reply:?})"))?;
    s.line("{\"cmd\":\"classify\"}", "classify", &expect_classification(&class)?)?;

    // A frame without its end effector: a classifier that sees the window from it cannot
    // classify until a frame brings one again; one of the gripper's path reads the held path;
    // one of the world frame does not need it.
    s.with_ee = false;
    good(70, &mut s, &mut noise)?;
    let window = Window::new(s.held[s.held.len() - FRAMES_IN..].try_into()?)?;
    let path: [[f32; 3]; FRAMES_IN] = s.held_ee[s.held_ee.len() - FRAMES_IN..].try_into()?;
    let held = EndEffector { last: None, path: Some(&path) };
    let want = match CLASSIFIER.classify(&window, held, &mut intentmotion::Scratch::new()) {
        Ok(class) => expect_classification(&class)?,
        Err(error) => format!("Expect::Error({:?})", ProtocolError::EndEffector(error).code()),
    };
    s.line("{\"cmd\":\"classify\"}", "classify after a frame without its end effector", &want)?;
    s.with_ee = true;
    good(71, &mut s, &mut noise)?;

    writeln!(src, "/// Newline-separated protocol lines, as a robot computer would send them.")?;
    writeln!(src, "pub const STREAM: &str = {:?};", s.text)?;
    writeln!(src, "/// The reply each line of [`STREAM`] must get, in order.")?;
    writeln!(src, "pub static STREAM_EXPECT: [(&str, Expect); {}] = [\n{}];", s.replies, s.expect)?;
    Ok(())
}
