//! A fault-injecting TCP proxy for the line protocol's end-to-end test
//! (`firmware-example/stm32f405/e2e.sh`): it sits between `intentmotion stream` and the device's
//! TCP serial port, corrupts or drops bytes of the client's lines at seeded positions, and checks
//! that the device answered exactly what it received.
//!
//! Client → device: the proxy forwards each line the client sends; every `--corrupt-every`-th
//! line has one byte (not its newline) replaced by a seeded other byte (never a newline), every
//! `--drop-every`-th line loses one seeded byte (its newline too, which joins it with the next
//! line). Each fault is printed to stderr. Device → client: forwarded untouched.
//!
//! The judge: the proxy runs a host `Session` with the device's weight files and storage on the
//! bytes it forwarded (split into lines as the firmware's `LineBuffer` does) and requires the
//! device's output to equal that session's byte for byte: each reply, to a corrupted line in
//! particular, is an error reply or the right answer to the bytes the device got, never anything
//! else; a missing reply is a difference too. The device connection is opened once and kept over
//! the client's reconnections, so that no reply goes unseen; the proxy resets the device first.
//!
//! The proxy ends when the client has been disconnected for `--linger-ms` and the device has
//! answered every line (or 10 s more have passed); it prints its verdict on stdout and exits
//! with 0 only if the outputs are equal and at least one fault was injected.
//!
//! ```sh
//! cargo run --release -p intentmotion-trainer --example fault_proxy -- --listen 127.0.0.1:4445 \
//!   --device 127.0.0.1:4444 --predictor weights/predictor.imw --classifier weights/classifier.imw \
//!   --int8 --seed 14 --corrupt-every 17 --drop-every 29
//! ```

use std::io::{self, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::PathBuf;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use clap::Parser;
use intentmotion_core::Element;
use intentmotion_core::protocol::{LINE_CAPACITY, LineBuffer, REPLY_CAPACITY, Session, checksum, write_reply};
use intentmotion_core::stream::StreamConfig;
use intentmotion_trainer::model_file::{load_classifier, load_classifier_int8, load_predictor, load_predictor_int8};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The proxy's arguments.
#[derive(Parser)]
struct Args {
    /// Where the client connects, `HOST:PORT`.
    #[arg(long)]
    listen: String,
    /// The device's TCP serial port, `HOST:PORT` (QEMU's `-serial tcp:…,server=on`).
    #[arg(long)]
    device: String,
    /// The device's predictor weight file.
    #[arg(long)]
    predictor: PathBuf,
    /// The device's classifier weight file.
    #[arg(long)]
    classifier: PathBuf,
    /// The device has int8 tables (quantized from the files as its build script does).
    #[arg(long)]
    int8: bool,
    /// Seed of the fault positions and bytes.
    #[arg(long, default_value_t = 14)]
    seed: u64,
    /// Replace one byte of every N-th client line (0: never).
    #[arg(long, value_name = "N", default_value_t = 17)]
    corrupt_every: u64,
    /// Drop one byte of every N-th client line (0: never).
    #[arg(long, value_name = "N", default_value_t = 29)]
    drop_every: u64,
    /// How long the client may stay disconnected before the proxy ends, ms.
    #[arg(long, default_value_t = 5_000)]
    linger_ms: u64,
}

/// The faults injected so far.
#[derive(Default)]
struct Faults {
    lines: u64,
    corrupted: u64,
    dropped: u64,
}

/// The host session on the forwarded bytes, and what it answered.
struct Judge<'w, P: Element, C: Element> {
    session: Box<Session<'w, P, C>>,
    lines: LineBuffer<LINE_CAPACITY>,
    reply: Vec<u8>,
    expected: Vec<u8>,
    replies: u64,
    errors: u64,
}

impl<P: Element, C: Element> Judge<'_, P, C> {
    /// Takes the bytes the device receives, appending the session's replies to `expected`.
    fn receive(&mut self, bytes: &[u8]) {
        for &byte in bytes {
            let Some(line) = self.lines.push(byte) else { continue };
            let sealed = line.as_ref().is_ok_and(|line| checksum::present(line));
            let result = line.and_then(|line| self.session.handle(line));
            // REPLY_CAPACITY always suffices; were it short, the firmware sends no reply either.
            let Ok(n) = write_reply(&result, &mut self.reply) else { continue };
            let Ok(n) = (if sealed { checksum::seal(&mut self.reply, n) } else { Ok(n) }) else { continue };
            self.replies += 1;
            self.errors += u64::from(result.is_err());
            self.expected.extend_from_slice(&self.reply[..n]);
        }
    }
}

/// Applies the faults of the next line to `line` (with its `\n`).
fn inject(line: &mut Vec<u8>, args: &Args, rng: &mut ChaCha8Rng, faults: &mut Faults) {
    faults.lines += 1;
    let k = faults.lines;
    let body = line.len().saturating_sub(1);
    if args.corrupt_every > 0 && k.is_multiple_of(args.corrupt_every) && body > 0 {
        let at = rng.random_range(0..body);
        let was = line[at];
        let mut by = was;
        while by == was || by == b'\n' {
            by = rng.random();
        }
        line[at] = by;
        faults.corrupted += 1;
        eprintln!("fault proxy: line {k}: byte {at} {:?} → {:?}", char::from(was), char::from(by));
    }
    if args.drop_every > 0 && k.is_multiple_of(args.drop_every) && !line.is_empty() {
        let at = rng.random_range(0..line.len());
        let was = line.remove(at);
        faults.dropped += 1;
        eprintln!("fault proxy: line {k}: byte {at} {:?} dropped", char::from(was));
    }
}

/// The device's output so far, and the client it goes to.
#[derive(Default)]
struct Output {
    bytes: Vec<u8>,
    client: Option<TcpStream>,
}

fn lock(output: &Mutex<Output>) -> std::sync::MutexGuard<'_, Output> {
    output.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Copies the device's bytes into `output` and on to its client, until the device closes.
fn pump_device(mut device: TcpStream, output: &Mutex<Output>) {
    let mut chunk = [0u8; 4096];
    while let Ok(n @ 1..) = device.read(&mut chunk) {
        let mut out = lock(output);
        out.bytes.extend_from_slice(&chunk[..n]);
        if let Some(client) = &mut out.client
            && client.write_all(&chunk[..n]).is_err()
        {
            out.client = None;
        }
    }
}

/// Waits up to `wait` for a client.
fn accept(listener: &TcpListener, wait: Duration) -> io::Result<Option<TcpStream>> {
    let deadline = Instant::now() + wait;
    loop {
        match listener.accept() {
            Ok((stream, _)) => {
                stream.set_nonblocking(false)?;
                stream.set_nodelay(true)?;
                return Ok(Some(stream));
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock && Instant::now() < deadline => {
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
            Err(e) => return Err(e),
        }
    }
}

fn run<P: Element, C: Element>(
    args: &Args,
    session: Box<Session<'_, P, C>>,
) -> Result<bool, Box<dyn std::error::Error>> {
    let mut judge = Judge {
        session,
        lines: LineBuffer::new(),
        reply: vec![0; REPLY_CAPACITY],
        expected: Vec::new(),
        replies: 0,
        errors: 0,
    };
    let listener = TcpListener::bind(&args.listen)?;
    listener.set_nonblocking(true)?;
    let mut device = TcpStream::connect(&args.device)?;
    device.set_nodelay(true)?;
    let output = Arc::new(Mutex::new(Output::default()));
    let pump = {
        let (device, output) = (device.try_clone()?, Arc::clone(&output));
        std::thread::spawn(move || pump_device(device, &output))
    };
    // A newline ends whatever the device holds of an earlier line; then both sessions start empty.
    let reset = b"\n{\"cmd\":\"reset\"}\n";
    device.write_all(reset)?;
    judge.receive(reset);

    let (mut rng, mut faults) = (ChaCha8Rng::seed_from_u64(args.seed), Faults::default());
    let mut wait = Duration::from_secs(60);
    while let Some(mut client) = accept(&listener, wait)? {
        lock(&output).client = Some(client.try_clone()?);
        let (mut line, mut chunk) = (Vec::new(), [0u8; 4096]);
        while let Ok(n @ 1..) = client.read(&mut chunk) {
            for &byte in &chunk[..n] {
                line.push(byte);
                if byte == b'\n' {
                    inject(&mut line, args, &mut rng, &mut faults);
                    device.write_all(&line)?;
                    judge.receive(&line);
                    line.clear();
                }
            }
        }
        lock(&output).client = None;
        wait = Duration::from_millis(args.linger_ms);
    }
    // Every line has been forwarded: wait for the device's last replies.
    let deadline = Instant::now() + Duration::from_secs(10);
    while lock(&output).bytes.len() < judge.expected.len() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(200)); // anything extra would arrive now
    device.shutdown(std::net::Shutdown::Both)?;
    pump.join().map_err(|_| "the device thread panicked")?;
    let got = std::mem::take(&mut lock(&output).bytes);
    let faulted = format!(
        "{} client lines, {} corrupted, {} with a byte dropped; the host's {} replies to the bytes the device got ({} errors)",
        faults.lines, faults.corrupted, faults.dropped, judge.replies, judge.errors
    );
    if got == judge.expected {
        println!("fault proxy: {faulted} equal the device's, byte for byte");
        return Ok(faults.corrupted + faults.dropped > 0);
    }
    let at = got.iter().zip(&judge.expected).position(|(a, b)| a != b).unwrap_or(got.len().min(judge.expected.len()));
    let line_of = |bytes: &[u8]| {
        let start = bytes[..at.min(bytes.len())].iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        let end = bytes[start..].iter().position(|&b| b == b'\n').map_or(bytes.len(), |i| start + i);
        String::from_utf8_lossy(&bytes[start..end]).into_owned()
    };
    println!(
        "fault proxy: {faulted} DIFFER from the device's ({} B vs {} B) at byte {at}:\n  device: {}\n  host:   {}",
        got.len(),
        judge.expected.len(),
        line_of(&got),
        line_of(&judge.expected)
    );
    Ok(false)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let passed = if args.int8 {
        let (p, c) = (load_predictor_int8(&args.predictor)?, load_classifier_int8(&args.classifier)?);
        run(&args, Box::new(Session::new(&*p, &*c, StreamConfig::DEFAULT)))?
    } else {
        let (p, c) = (load_predictor(&args.predictor)?, load_classifier(&args.classifier)?);
        run(&args, Box::new(Session::new(&*p, &*c, StreamConfig::DEFAULT)))?
    };
    if !passed {
        std::process::exit(1);
    }
    Ok(())
}
