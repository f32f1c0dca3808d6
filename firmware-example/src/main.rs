//! IntentMotion on a Cortex-M4F, run under QEMU (`mps2-an386`).
//!
//! Checks, bit for bit, that the firmware computes what the host computed in `build.rs` from the
//! same weight tables: predictor forward and rollout for both intentions, classifier logits and
//! class, and the classifier + predictor pipeline on three synthetic windows; then feeds a
//! baked-in UART stream of protocol lines to a [`Session`], checking every reply. Prints one line
//! per check, the peak stack and sizes, and `N passed, M failed`; exits through semihosting with
//! status 0 only if nothing failed. `bench_start`/`bench_stop` bracket, in this order, for
//! `count-cycles.sh` (and `count-insns.sh`): 0 one predictor forward, 1 one classifier forward,
//! 2 one 25-frame pipeline command through the [`Session`] (line in, classifier, prediction, reply
//! out), 3 one temporal layer, 4 one LayerNorm + residual add (block 0's), 5 a 25-frame command
//! with a given intention (a pipeline command whose classifier verdict is reused), 6 the pipeline
//! command of 2 with a packed reply (`"encoding":"packed"`: whole millimetres, base64 varints).
#![no_std]
#![no_main]

mod expected;
mod measure;

use core::fmt::Display;
use core::hint::black_box;
use core::mem::{MaybeUninit, size_of};

use cortex_m_rt::entry;
use cortex_m_semihosting::debug;
#[cfg(feature = "defmt")]
use defmt_semihosting as _;
use intentmotion::protocol::{LINE_CAPACITY, LineBuffer, REPLY_CAPACITY, Response, Session, write_reply};
use intentmotion::stream::StreamConfig;
use intentmotion::{
    CLASSIFIER, CLASSIFIER_SOURCE, EndEffector, FEATURES, FRAMES_IN, Frame, Intention, PREDICTOR, PREDICTOR_CRC32,
    PREDICTOR_SOURCE, RolloutScratch, Scratch, Storage, Window,
};

use expected::{Bits, CASES, Case, Expect, HOST_PREDICTOR_CRC32, STREAM, STREAM_EXPECT};

/// Prints one line: semihosting text by default, defmt with the `defmt` feature.
macro_rules! say {
    ($($arg:tt)*) => {{
        #[cfg(not(feature = "defmt"))]
        cortex_m_semihosting::hprintln!($($arg)*);
        #[cfg(feature = "defmt")]
        defmt::println!("{}", defmt::Display2Format(&format_args!($($arg)*)));
    }};
}

type FirmwareSession = Session<'static, Storage, Storage>;

#[entry]
fn main() -> ! {
    // cortex-m-rt turns these into `&'static mut` references, so they live in .bss, not on the stack.
    static mut SCRATCH: Scratch = Scratch::new();
    static mut ROLLOUT: RolloutScratch = RolloutScratch::new();
    // Uninitialised, so the 41 KB session lands in .bss, not in .data (which costs a flash image).
    static mut SESSION: MaybeUninit<FirmwareSession> = MaybeUninit::uninit();
    static mut REPLY: [u8; REPLY_CAPACITY] = [0; REPLY_CAPACITY];

    say!("IntentMotion firmware check (Cortex-M4F)");
    say!("predictor weights: {}", PREDICTOR_SOURCE);
    say!("classifier weights: {}", CLASSIFIER_SOURCE);
    let mut report = Report { passed: 0, failed: 0 };
    report.check("predictor tables come from the host's weight file", PREDICTOR_CRC32 == HOST_PREDICTOR_CRC32);
    for case in &CASES {
        model_checks(&mut report, case, SCRATCH, ROLLOUT);
    }
    instruction_checks(&mut report);
    let session = SESSION.write(Session::new(&PREDICTOR, &CLASSIFIER, StreamConfig::DEFAULT));
    stream_checks(&mut report, session, REPLY);
    measurements(SCRATCH, session, REPLY);
    // Every check prints one line; one that silently stops running shows here.
    let expected = 1 + CHECKS_PER_CASE * CASES.len() + INSTRUCTION_CHECKS + STREAM_EXPECT.len() + 1;
    let complete = report.passed + report.failed == expected;
    say!("{} passed, {} failed ({} checks expected)", report.passed, report.failed, expected);
    if !complete {
        say!("FAIL {} checks ran, {} expected", report.passed + report.failed, expected);
    }
    debug::exit(if report.failed == 0 && complete { debug::EXIT_SUCCESS } else { debug::EXIT_FAILURE });
    loop {
        cortex_m::asm::bkpt();
    }
}

/// Pass/fail counts; every check prints one line.
struct Report {
    passed: usize,
    failed: usize,
}

impl Report {
    fn check(&mut self, label: impl Display, ok: bool) -> bool {
        if ok {
            self.passed += 1;
            say!("ok   {}", label);
        } else {
            self.failed += 1;
            say!("FAIL {}", label);
        }
        ok
    }

    /// Checks `got` against `want` bit for bit; on a mismatch names the first differing value.
    fn frames(&mut self, label: impl Display, got: &[Frame], want: &[Bits]) -> bool {
        let ok = same_bits(got, want);
        if !self.check(label, ok) {
            first_difference(got, want);
        }
        ok
    }
}

fn same_bits(got: &[Frame], want: &[Bits]) -> bool {
    got.len() == want.len() && got.iter().flatten().zip(want.iter().flatten()).all(|(g, w)| g.to_bits() == *w)
}

fn first_difference(got: &[Frame], want: &[Bits]) {
    if got.len() != want.len() {
        say!("     {} frames, expected {}", got.len(), want.len());
    }
    let mut pairs = got.iter().flatten().zip(want.iter().flatten()).enumerate();
    if let Some((i, (g, w))) = pairs.find(|(_, (g, w))| g.to_bits() != **w) {
        say!(
            "     first difference: frame {} feature {}: got {} ({:#010x}), expected {} ({:#010x})",
            i / FEATURES,
            i % FEATURES,
            g,
            g.to_bits(),
            f32::from_bits(*w),
            w
        );
    }
}

fn window_of(bits: &[Bits; FRAMES_IN]) -> Option<Window> {
    let frames: [Frame; FRAMES_IN] = core::array::from_fn(|k| bits[k].map(f32::from_bits));
    Window::new(frames).ok()
}

/// Checks [`model_checks`] makes per case: forward and rollout for both intentions, classifier,
/// pipeline frames, pipeline steps.
const CHECKS_PER_CASE: usize = 7;

/// Checks [`instruction_checks`] makes.
const INSTRUCTION_CHECKS: usize = 2;

/// The DSP and FPU instructions of `intentmotion-dsp` against their portable twins, on every
/// corner input the crate lists: what lets the host compute the firmware's bits.
fn instruction_checks(report: &mut Report) {
    use intentmotion_dsp::{corners, portable};
    let smlad = corners::SMLAD.iter().all(|&(x, y, acc)| {
        black_box(intentmotion_dsp::smlad(black_box(x), black_box(y), black_box(acc))) == portable::smlad(x, y, acc)
    });
    report.check(format_args!("smlad equals its portable twin on {} inputs", corners::SMLAD.len()), smlad);
    let vsqrt = corners::VSQRT.iter().all(|&x| {
        let (got, want) = (black_box(intentmotion_dsp::vsqrt(black_box(x))), portable::vsqrt(x));
        got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan())
    });
    report.check(format_args!("vsqrt equals its portable twin on {} inputs", corners::VSQRT.len()), vsqrt);
}

fn model_checks(report: &mut Report, case: &Case, scratch: &mut Scratch, rollout: &mut RolloutScratch) {
    let name = case.name;
    let Some(window) = window_of(case.window) else {
        report.check(format_args!("{name}: the input is a valid window"), false);
        return;
    };
    // `[50][3]`: a gripper held still over the window, as `build.rs` classified the case.
    let path = [case.end_effector.map(f32::from_bits); FRAMES_IN];
    let known = EndEffector::path(&path);
    for intention in Intention::ALL {
        let i = intention.label();
        match PREDICTOR.forward(&window, intention, known, scratch) {
            Ok(got) => report.frames(format_args!("{name}: forward, intention {i}"), &got, case.forward[i]),
            Err(_) => report.check(format_args!("{name}: forward, intention {i}: the predictor runs"), false),
        };
    }
    for intention in Intention::ALL {
        let i = intention.label();
        match PREDICTOR.rollout(&window, intention, known, rollout) {
            Ok(got) => report.frames(format_args!("{name}: rollout, intention {i}"), &got, case.rollout[i]),
            Err(_) => report.check(format_args!("{name}: rollout, intention {i}: the predictor runs"), false),
        };
    }
    let (Ok(class), Ok(labelled)) =
        (CLASSIFIER.classify(&window, known, scratch), CLASSIFIER.rollout_with(&PREDICTOR, &window, known, rollout))
    else {
        report.check(format_args!("{name}: the classifier classifies the window"), false);
        return;
    };
    let ok = class.logits.map(f32::to_bits) == case.logits && class.intention.label() == case.class;
    report.check(format_args!("{name}: classifier logits and class"), ok);
    report.frames(format_args!("{name}: pipeline frames"), &labelled.frames, case.pipeline);
    let steps_ok = labelled.steps.iter().zip(&case.pipeline_logits).all(|(s, w)| s.logits.map(f32::to_bits) == *w);
    let ok = steps_ok && labelled.intention.label() == case.pipeline_intention;
    report.check(format_args!("{name}: pipeline step logits and mode of 3"), ok);
}

fn stream_checks(report: &mut Report, session: &mut FirmwareSession, reply: &mut [u8; REPLY_CAPACITY]) {
    let mut lines = LineBuffer::<LINE_CAPACITY>::new();
    let mut expects = STREAM_EXPECT.iter();
    for &byte in STREAM.as_bytes() {
        let Some(line) = lines.push(byte) else { continue };
        let Some((label, expect)) = expects.next() else {
            report.check("stream: no more replies than expected", false);
            return;
        };
        let result = line.and_then(|line| session.handle(line));
        let model_ok = match (&result, expect) {
            (
                Ok(Response::Prediction { frames, intention, .. }),
                Expect::Prediction { frames: want, intention: label },
            ) => {
                let ok = same_bits(frames, want) && intention.label() == *label;
                if !ok {
                    first_difference(frames, want);
                }
                ok
            }
            (Ok(Response::Classification(class)), Expect::Classification { logits, intention }) => {
                class.logits.map(f32::to_bits) == *logits && class.intention.label() == *intention
            }
            (_, Expect::Prediction { .. } | Expect::Classification { .. }) => false,
            _ => true,
        };
        let text = write_reply(&result, reply).ok().and_then(|n| reply.get(..n)).unwrap_or_default();
        let reply_ok = match expect {
            Expect::Reply(want) => text == want.as_bytes(),
            Expect::Error(code) => is_error(text, code),
            Expect::Prediction { .. } => text.starts_with(b"{\"prediction\":[["),
            Expect::Classification { .. } => text.starts_with(b"{\"intention\":"),
        };
        if !report.check(format_args!("stream: {label}"), model_ok && reply_ok) {
            say!("     reply: {}", core::str::from_utf8(text).unwrap_or("(not UTF-8)").trim_end());
        }
    }
    report.check("stream: every expected reply came", expects.next().is_none());
}

/// Whether `text` is `{"error":"<code>",…`.
fn is_error(text: &[u8], code: &str) -> bool {
    let prefix = b"{\"error\":\"";
    text.strip_prefix(prefix)
        .and_then(|rest| rest.strip_prefix(code.as_bytes()))
        .is_some_and(|rest| rest.starts_with(b"\","))
}

/// Peak stack, sizes and the instruction-count markers (walking window).
fn measurements(scratch: &mut Scratch, session: &mut FirmwareSession, reply: &mut [u8; REPLY_CAPACITY]) {
    let Some(window) = window_of(CASES[1].window) else { return };
    let path = [CASES[1].end_effector.map(f32::from_bits); FRAMES_IN]; // `[50][3]`, as in the model checks
    let known = EndEffector::path(&path);
    let (_, forward) = measure::peak_stack(|| PREDICTOR.forward(&window, Intention::Collaborative, known, scratch));
    let (_, classify) = measure::peak_stack(|| CLASSIFIER.classify(&window, known, scratch));
    let pipeline = br#"{"cmd":"predict","frames":25}"#;
    let (_, line) = measure::peak_stack(|| session.handle_line(pipeline, reply));
    say!(
        "stack: predictor forward {} B, classifier forward {} B, session line {{\"cmd\":\"predict\",\"frames\":25}} {} B",
        Bytes(forward),
        Bytes(classify),
        Bytes(line)
    );
    say!(
        "ram: Session {} B (stream {} B, scratch {} B), Scratch {} B, reply buffer {} B",
        size_of::<FirmwareSession>(),
        size_of::<intentmotion::FrameStream>(),
        size_of::<RolloutScratch>(),
        size_of::<Scratch>(),
        REPLY_CAPACITY
    );
    if measure::counted(|| PREDICTOR.forward(black_box(&window), Intention::Collaborative, black_box(known), scratch))
        .is_err()
    {
        say!("FAIL the measured predictor needs an end effector it was not given");
    }
    if measure::counted(|| CLASSIFIER.classify(black_box(&window), black_box(known), scratch)).is_err() {
        say!("FAIL the measured classifier needs an end effector it was not given");
    }
    if measure::counted(|| session.handle_line(black_box(pipeline), reply)).is_err() {
        say!("FAIL the measured pipeline reply did not fit its buffer");
    }
    // The parts of one block, on the window's values laid out as `[27][50]`.
    let z: [[f32; FRAMES_IN]; FEATURES] = core::array::from_fn(|f| core::array::from_fn(|k| window.frames()[k][f]));
    let block = &PREDICTOR.backbone.blocks[0];
    let mut u = [[0.0f32; FRAMES_IN]; FEATURES];
    let mut packed = intentmotion::qmatmul::TemporalScratch::new();
    measure::counted(|| block.apply_temporal(black_box(&z), &mut u, &mut packed));
    let mut z = z;
    measure::counted(|| intentmotion::norm::add_layer_norm(black_box(&mut z), &u, &block.alpha, &block.beta));
    // What a pipeline command costs when the classifier's verdict is reused (`with_classifier_every`).
    let given = br#"{"cmd":"predict","frames":25,"intention":1}"#;
    if measure::counted(|| session.handle_line(black_box(given), reply)).is_err() {
        say!("FAIL the measured prediction reply did not fit its buffer");
    }
    let packed = br#"{"cmd":"predict","frames":25,"encoding":"packed"}"#;
    if measure::counted(|| session.handle_line(black_box(packed), reply)).is_err() {
        say!("FAIL the measured packed reply did not fit its buffer");
    }
}

/// A peak-stack figure, or a note that it filled the painted region.
struct Bytes(Option<usize>);

impl core::fmt::Display for Bytes {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.0 {
            Some(bytes) => write!(f, "{bytes}"),
            None => f.write_str("(more than painted)"),
        }
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    say!("panic: {}", info);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::bkpt();
    }
}
