//! `intentmotion stream`: plays a trial to a device speaking the line protocol
//! (`intentmotion_core::protocol`) over a UART link, as a robot computer would, and measures
//! what comes back.
//!
//! Each frame goes out as a frame line (`{"t":ms,"joints":[…],"ee":[x,y,z]}`, `t` = 33/34 ms
//! steps from 0, `ee` the trial's end effector in that frame, as the robot knows its own; values
//! shortest, or with `--decimals`) at `--rate` frames per second; after every
//! `--every`-th frame, once 50 frames are in, a pipeline command (`{"cmd":"predict","frames":F}`:
//! the device's classifier picks the intention; with `--decimals`, `--unit`, `--encoding`,
//! `--joints` and `--horizons` its compact reply options `decimals`, `unit`, `encoding`, `select`
//! and `horizons`). The
//! client waits for each reply before it sends the next line: a polled UART on a busy
//! microcontroller drops the bytes that arrive while it predicts. Every prediction reply
//! is written to stdout as `{"frame":k,"latency_us":µs,"reply":{…}}` (with `"match":bool` under
//! a reference), then a summary line, which ends with the wire budget: the mean bytes of each
//! kind of line and the link utilisation they make at `--rate` (30 Hz for `--rate 0`).
//!
//! A lost reply (timeout, or the link dropped) is counted and the link is reopened with backoff;
//! the device and the reference are then reset (`{"cmd":"reset"}`) and the stream starts over
//! from the next frame. The same handshake opens every connection: a firmware drops what it
//! receives before it has set up its UART. An error reply to a line the reference accepted (the
//! line was damaged on the way) counts as an error, not a mismatch, and the reference undoes the
//! line, as the device did.
//!
//! `--port` is `tcp:HOST:PORT`, or a serial device opened at `--baud` through the `serialport`
//! crate (8N1, no flow control), e.g. the pseudo-terminal of QEMU's `-serial pty`.

mod link;
mod reference;

use std::io::{self, Write as _};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use intentmotion_core::protocol::checksum;
use intentmotion_core::stream::ALL_JOINTS;
use intentmotion_core::{FRAMES_IN, Frame, RIGHT_WRIST};
use intentmotion_trainer::data::{SyntheticConfig, Trial, csv::read_trial_csv, generate};

use super::CliResult;
use super::output::join;
use super::predict::parse_frames;
use link::{Link, Port};
use reference::Reference;

/// `--joints`: `all`, `right-hand` (the right wrist, joint 6), or a joint mask 1..=511.
fn parse_joints(s: &str) -> Result<u16, String> {
    match s {
        "all" => Ok(ALL_JOINTS),
        "right-hand" => Ok(1 << RIGHT_WRIST),
        _ => s
            .parse::<u16>()
            .ok()
            .filter(|m| (1..=ALL_JOINTS).contains(m))
            .ok_or_else(|| format!("--joints {s:?}: expected all, right-hand or a joint mask from 1 to 511")),
    }
}

/// `--horizons`: predicted frame numbers, e.g. `5,10,15,20,25` (the device checks them).
#[derive(Clone, Debug)]
struct Horizons(Vec<u8>);

fn parse_horizons(s: &str) -> Result<Horizons, String> {
    s.split(',')
        .map(|n| n.trim().parse::<u8>().map_err(|e| format!("--horizons {s:?}: {n:?}: {e}")))
        .collect::<Result<_, _>>()
        .map(Horizons)
}

/// The arguments of `stream`.
#[derive(clap::Args)]
#[command(after_help = "Stdout: one JSON line per prediction reply, \
    {\"frame\":k,\"latency_us\":µs,\"match\":true,\"reply\":{…}} (k: the trial frame after which it was \
    asked; match: only with --reference-*), then the summary line \
    `N replies, M errors, K lost[, X mismatches]; …` with the bytes sent and received, the link \
    utilisation at --baud (10 bits per byte) and the wire budget: mean bytes per frame line, ack, \
    predict command and prediction reply, and the utilisation they make at --rate (30 Hz for --rate 0) \
    with a prediction every --every frames.\n\n\
    Exit status: 0 only if every line got its reply, no reply was an error \
    and (with --reference-*) every reply equals the reference's byte for byte.\n\n\
    Example, against the board firmware under QEMU:\n  \
    qemu-system-arm -machine netduinoplus2 -display none -monitor none -kernel FIRMWARE.elf \
    -serial tcp:127.0.0.1:4444,server=on,wait=off &\n  \
    intentmotion stream --port tcp:127.0.0.1:4444 --csv receiver/motion_000.csv --rate 0 \
    --reference-predictor weights/predictor.imw --reference-classifier weights/classifier.imw --int8")]
pub struct Args {
    /// The device: `tcp:HOST:PORT` (QEMU's `-serial tcp:…`, a serial-to-TCP bridge), or a serial
    /// device path (`/dev/ttyUSB0`, the pseudo-terminal of QEMU's `-serial pty`).
    #[arg(long, value_parser = Port::parse)]
    port: Port,
    /// The link's bit rate: a serial device's, and the utilisation figure of the summary.
    #[arg(long, default_value_t = 921_600)]
    baud: u32,
    /// Trial CSV, generic layout (`t`, 27 joint values, `ree_x..z`, `intention`).
    #[arg(long, required_unless_present = "synthetic_trial", conflicts_with = "synthetic_trial")]
    csv: Option<PathBuf>,
    /// Stream trial K of the built-in synthetic handovers (`train --synthetic`'s) instead of --csv.
    #[arg(long, value_name = "K")]
    synthetic_trial: Option<usize>,
    /// Frames per second (30 is the tracker's rate); 0: each line as soon as the last reply is in.
    #[arg(long, default_value_t = 30.0)]
    rate: f64,
    /// Frames per prediction: 10 or 25.
    #[arg(long, default_value_t = 25, value_parser = parse_frames)]
    frames: usize,
    /// Frame values with N fixed decimals (e.g. 3: millimetres), and the prediction reply's
    /// (`"decimals":N`); default: shortest round-trip text both ways.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u8).range(0..=6))]
    decimals: Option<u8>,
    /// The prediction reply's unit (`"unit":"mm"`: whole millimetres unless --decimals says otherwise).
    #[arg(long, default_value = "m", value_parser = ["m", "mm"])]
    unit: String,
    /// The prediction reply's encoding (`"encoding":"packed"`: the numbers as one base64 string
    /// of integer quanta, whole millimetres unless --decimals says otherwise; see
    /// `intentmotion_core::protocol::packed`).
    #[arg(long, default_value = "text", value_parser = ["text", "packed"])]
    encoding: String,
    /// The joints of the prediction reply (`"select":MASK`): all, right-hand, or a mask 1..=511.
    #[arg(long, value_name = "JOINTS", default_value = "all", value_parser = parse_joints)]
    joints: u16,
    /// The predicted frames the reply holds (`"horizons":[…]`), e.g. 5,10,15,20,25; default all.
    #[arg(long, value_name = "N,…", value_parser = parse_horizons)]
    horizons: Option<Horizons>,
    /// Send a prediction command after every K-th frame (from the 50th on).
    #[arg(long, value_name = "K", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    every: u32,
    /// End every line with its CRC-32 (`*hhhhhhhh`, the protocol's checksum) and require one on
    /// every reply: a line damaged on the way is refused (`bad_checksum`) instead of answered as
    /// the other valid line it may have become, and a damaged reply counts as an error.
    #[arg(long)]
    checksum: bool,
    /// Milliseconds to wait for a reply before it counts as lost.
    #[arg(long, default_value_t = 10_000)]
    timeout_ms: u64,
    /// Attempts to reopen a dropped link (100 ms apart, doubling to 2 s) before giving up.
    #[arg(long, default_value_t = 8)]
    retries: u32,
    /// Compare every reply with a host session on this predictor weight file (and
    /// --reference-classifier), fed the same lines.
    #[arg(long, requires = "reference_classifier")]
    reference_predictor: Option<PathBuf>,
    /// The reference session's classifier weight file.
    #[arg(long, requires = "reference_predictor")]
    reference_classifier: Option<PathBuf>,
    /// The reference uses int8 tables, as a firmware built with INTENTMOTION_WEIGHT_STORAGE=int8
    /// (f32 files quantized exactly as its build script does).
    #[arg(long, requires = "reference_predictor")]
    int8: bool,
}

/// What came back over the stream.
#[derive(Default)]
struct Tally {
    replies: u64,
    errors: u64,
    lost: u64,
    predictions: u64,
    mismatches: u64,
    /// Bytes (with `\n`) of the frame lines and their replies that arrived, and their count.
    frame_bytes: Bytes,
    /// Bytes of the prediction commands and their replies that arrived, and their count.
    predict_bytes: Bytes,
}

/// The bytes of one kind of exchange, both ways.
#[derive(Default)]
struct Bytes {
    count: u64,
    sent: u64,
    received: u64,
    largest_reply: u64,
}

impl Bytes {
    fn add(&mut self, line: &[u8], reply: &[u8]) {
        self.count += 1;
        self.sent += line.len() as u64 + 1;
        self.received += reply.len() as u64 + 1;
        self.largest_reply = self.largest_reply.max(reply.len() as u64 + 1);
    }

    /// Mean bytes sent and received per exchange.
    fn means(&self) -> (f64, f64) {
        let n = self.count.max(1) as f64;
        (self.sent as f64 / n, self.received as f64 / n)
    }
}

/// One line's exchange: the reply, or none.
enum Exchange {
    /// The reply line (without `\n`), the round trip, and whether it equals the reference's
    /// (`None` without a reference).
    Reply(Vec<u8>, Duration, Option<bool>),
    /// No reply: the link was reopened and both sessions reset.
    Lost,
}

/// The link, the reference and the tallies of one run.
struct Streamer<'a> {
    args: &'a Args,
    link: Link,
    reference: Option<Reference>,
    tally: Tally,
}

/// How every error reply starts.
const ERROR: &[u8] = b"{\"error\"";
/// `{"cmd":"reset"}`: what every connection starts with.
const RESET: &[u8] = br#"{"cmd":"reset"}"#;
/// The reply to [`RESET`].
const RESET_OK: &[u8] = br#"{"ok":"reset"}"#;
/// How long the handshake waits for the reset reply before sending the reset again.
const HANDSHAKE_WAIT: Duration = Duration::from_millis(500);

impl Streamer<'_> {
    /// Sends `line`, waits for its reply and checks it against the reference.
    fn exchange(&mut self, line: &[u8]) -> io::Result<Exchange> {
        // Kept to undo the line should the device reject it (it got other bytes than were sent).
        let before = self.reference.clone();
        let expected = self.reference.as_mut().map(|r| r.reply(line));
        let start = Instant::now();
        let mut reply = Vec::new();
        let sent = self.link.send(line);
        let deadline = start + Duration::from_millis(self.args.timeout_ms);
        if sent.and_then(|()| self.link.receive(&mut reply, deadline)).is_err() {
            self.tally.lost += 1;
            self.resync()?;
            return Ok(Exchange::Lost);
        }
        let latency = start.elapsed();
        self.tally.replies += 1;
        let mut error = reply.starts_with(ERROR);
        // With --checksum a reply must carry a right checksum; only an error reply to a line whose
        // own checksum was damaged away has none.
        let damaged_reply =
            self.args.checksum && if checksum::present(&reply) { checksum::verified(&reply).is_err() } else { !error };
        if damaged_reply {
            eprintln!("damaged reply to {}: {}", String::from_utf8_lossy(line), String::from_utf8_lossy(&reply));
            error = true;
        } else if error {
            eprintln!("error reply to {}: {}", String::from_utf8_lossy(line), String::from_utf8_lossy(&reply));
        }
        if error {
            self.tally.errors += 1;
        }
        // An error where the reference accepted the line: the line was damaged on the way (a
        // corrupted byte), an error already; a rejected line changes nothing on the device, so
        // neither does it in the reference.
        let damaged = error && expected.as_ref().is_some_and(|want| !want.starts_with(ERROR));
        if damaged {
            self.reference = before;
        }
        let matched = expected.map(|want| damaged || want == reply);
        if matched == Some(false) {
            self.tally.mismatches += 1;
            eprintln!("reply to {} differs from the reference's", String::from_utf8_lossy(line));
        }
        Ok(Exchange::Reply(reply, latency, matched))
    }

    /// Reopens the link after a failure, then resets both sessions.
    fn resync(&mut self) -> io::Result<()> {
        self.link.reopen(self.args.baud)?;
        self.handshake()
    }

    /// Resets the device (and the reference): sends a newline (ending any torn line) and
    /// `{"cmd":"reset"}` until `{"ok":"reset"}` comes back, then discards what else arrives
    /// until the link has been quiet for [`HANDSHAKE_WAIT`] (replies to earlier lines, or to a
    /// reset sent twice).
    fn handshake(&mut self) -> io::Result<()> {
        if let Some(reference) = &mut self.reference {
            reference.reply(RESET);
        }
        let deadline = Instant::now() + Duration::from_millis(self.args.timeout_ms);
        let mut line = Vec::new();
        while Instant::now() < deadline {
            self.link.send(b"")?;
            self.link.send(RESET)?;
            let wait = (Instant::now() + HANDSHAKE_WAIT).min(deadline);
            while self.link.receive(&mut line, wait).is_ok() {
                if line == RESET_OK {
                    while self.link.receive(&mut line, Instant::now() + HANDSHAKE_WAIT).is_ok() {}
                    return Ok(());
                }
            }
        }
        Err(io::Error::new(io::ErrorKind::TimedOut, "the device did not answer {\"cmd\":\"reset\"}"))
    }
}

/// The trial: `--csv`, or synthetic trial `--synthetic-trial`.
fn trial(args: &Args) -> Result<Trial, Box<dyn std::error::Error>> {
    match (&args.csv, args.synthetic_trial) {
        (Some(path), _) => Ok(read_trial_csv(path, 0)?),
        (None, Some(k)) => {
            let cfg = SyntheticConfig { trials: k + 1, ..SyntheticConfig::default() };
            Ok(generate(cfg).trials.pop().ok_or("no synthetic trial")?)
        }
        (None, None) => Err("give --csv or --synthetic-trial".into()),
    }
}

/// The frame line of frame `k` with the end effector `ee`: timestamp 33/34 ms steps (30 Hz),
/// values in shortest form or with `decimals` fixed decimals.
fn frame_line(k: usize, frame: &Frame, ee: &[f32; 3], decimals: Option<u8>) -> String {
    let t = (k as u64 * 100).div_ceil(3);
    let numbers = |values: &[f32]| match decimals {
        None => join(values),
        Some(d) => values.iter().map(|v| format!("{v:.0$}", usize::from(d))).collect::<Vec<_>>().join(","),
    };
    format!("{{\"t\":{t},\"joints\":[{}],\"ee\":[{}]}}", numbers(frame), numbers(ee))
}

/// `line`, with its checksum if `--checksum`.
fn sealed(args: &Args, line: String) -> String {
    if args.checksum { format!("{line}{}", checksum::Checksum::of(line.as_bytes())) } else { line }
}

/// The pipeline command with the reply options of `args`.
fn predict_line(args: &Args) -> String {
    let mut line = format!("{{\"cmd\":\"predict\",\"frames\":{}", args.frames);
    if args.joints != ALL_JOINTS {
        line += &format!(",\"select\":{}", args.joints);
    }
    if let Some(Horizons(horizons)) = &args.horizons {
        let list: Vec<String> = horizons.iter().map(u8::to_string).collect();
        line += &format!(",\"horizons\":[{}]", list.join(","));
    }
    if let Some(d) = args.decimals {
        line += &format!(",\"decimals\":{d}");
    }
    if args.unit != "m" {
        line += &format!(",\"unit\":\"{}\"", args.unit);
    }
    if args.encoding != "text" {
        line += &format!(",\"encoding\":\"{}\"", args.encoding);
    }
    line + "}"
}

/// The wire budget: bytes per line of each kind, and the utilisation of a `--baud` link at
/// `--rate` (30 Hz for `--rate 0`) with a prediction every `--every` frames (8N1: 10 bits a byte).
fn budget(args: &Args, t: &Tally) -> String {
    let rate = if args.rate > 0.0 { args.rate } else { 30.0 };
    let ((frame_out, ack), (predict_out, reply)) = (t.frame_bytes.means(), t.predict_bytes.means());
    let per_second = |frame: f64, predict: f64| rate * frame + rate / f64::from(args.every) * predict;
    let percent = |bytes_per_s: f64| 100.0 * bytes_per_s * 10.0 / f64::from(args.baud);
    format!(
        "wire budget: frame line {frame_out:.1} B, ack {ack:.1} B, predict command {predict_out:.1} B, \
         prediction reply {reply:.1} B (largest {} B); at {rate} Hz with a prediction every {} frames, \
         {} Bd: {:.1} % device to host, {:.1} % host to device",
        t.predict_bytes.largest_reply,
        args.every,
        args.baud,
        percent(per_second(ack, reply)),
        percent(per_second(frame_out, predict_out)),
    )
}

/// Streams the trial; prints the prediction replies and the summary.
pub fn run(args: &Args) -> CliResult {
    let trial = trial(args)?;
    let reference = match (&args.reference_predictor, &args.reference_classifier) {
        (Some(p), Some(c)) => Some(Reference::load(p, c, args.int8)?),
        _ => None,
    };
    let link = Link::open(&args.port, args.baud, args.retries)?;
    let mut s = Streamer { args, link, reference, tally: Tally::default() };
    s.handshake()?;
    let predict = sealed(args, predict_line(args));
    let period = (args.rate > 0.0).then(|| Duration::from_secs_f64(1.0 / args.rate));
    let mut out = io::stdout().lock();
    let start = Instant::now();
    let mut since_reset = 0usize;
    for (k, (frame, ee)) in trial.frames.iter().zip(&trial.end_effector).enumerate() {
        if let Some(period) = period {
            std::thread::sleep((start + period * k as u32).saturating_duration_since(Instant::now()));
        }
        let line = sealed(args, frame_line(k, frame, ee, args.decimals));
        match s.exchange(line.as_bytes())? {
            Exchange::Lost => {
                since_reset = 0;
                continue;
            }
            Exchange::Reply(reply, ..) => s.tally.frame_bytes.add(line.as_bytes(), &reply),
        }
        since_reset += 1;
        if since_reset < FRAMES_IN || !(since_reset - FRAMES_IN).is_multiple_of(args.every as usize) {
            continue;
        }
        match s.exchange(predict.as_bytes())? {
            Exchange::Lost => since_reset = 0,
            Exchange::Reply(reply, latency, matched) => {
                s.tally.predictions += 1;
                s.tally.predict_bytes.add(predict.as_bytes(), &reply);
                let matched = matched.map_or_else(String::new, |m| format!(",\"match\":{m}"));
                // the JSON of the reply, without its checksum
                let reply = String::from_utf8_lossy(checksum::verified(&reply).unwrap_or(&reply));
                writeln!(out, "{{\"frame\":{k},\"latency_us\":{}{matched},\"reply\":{reply}}}", latency.as_micros())?;
            }
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    let t = &s.tally;
    let utilisation = |bytes: u64| 100.0 * bytes as f64 * 10.0 / f64::from(args.baud) / elapsed.max(1e-9);
    let compared = if s.reference.is_some() { format!(", {} mismatches", t.mismatches) } else { String::new() };
    writeln!(
        out,
        "{} replies, {} errors, {} lost{compared}; {} predictions, {} reconnects; sent {} B, received {} B in {elapsed:.3} s; \
         link utilisation at {} Bd: {:.1} % out, {:.1} % in; {}",
        t.replies,
        t.errors,
        t.lost,
        t.predictions,
        s.link.reconnects,
        s.link.sent,
        s.link.received,
        args.baud,
        utilisation(s.link.sent),
        utilisation(s.link.received),
        budget(args, t)
    )?;
    if t.errors + t.lost + t.mismatches > 0 {
        return Err(format!("{} errors, {} lost, {} mismatches", t.errors, t.lost, t.mismatches).into());
    }
    Ok(())
}
