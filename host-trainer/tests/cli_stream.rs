//! `intentmotion stream` against an in-process device: a TCP server answering with the host
//! `Session` on the committed weights, as the board firmware does over its USART. Checks the
//! prediction lines, the summary, the comparison with `--reference-*` (and that it fires on a
//! device whose weights differ), and a dropped link.

use std::io::{Read, Write};
use std::net::TcpListener;
use std::path::PathBuf;
use std::process::{Command, Output};

use intentmotion_core::protocol::{LINE_CAPACITY, LineBuffer, REPLY_CAPACITY, Session, write_reply};
use intentmotion_core::stream::StreamConfig;
use intentmotion_trainer::model_file::{load_classifier, load_predictor};

fn weights(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../weights").join(name)
}

/// Serves the protocol on a free local port; the first connection is closed, unanswered, at
/// its `drop_at`-th line (counting the handshake's reset). With `perturbed`, the device's
/// predictor differs from the committed one by 1 mm in one output bias: a device that computes
/// something else. Returns `tcp:127.0.0.1:PORT`.
fn device_with(drop_at: Option<usize>, perturbed: bool) -> String {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap_or_else(|e| panic!("bind: {e}"));
    let port = listener.local_addr().unwrap_or_else(|e| panic!("{e}")).port();
    let mut predictor = load_predictor(&weights("predictor.imw")).unwrap_or_else(|e| panic!("{e}"));
    if perturbed {
        predictor.backbone.fc_out.bias[0] += 1e-3;
    }
    let classifier = load_classifier(&weights("classifier.imw")).unwrap_or_else(|e| panic!("{e}"));
    std::thread::spawn(move || {
        let mut session = Box::new(Session::new(&*predictor, &*classifier, StreamConfig::DEFAULT));
        let mut reply = vec![0u8; REPLY_CAPACITY];
        let mut drop_at = drop_at;
        for connection in listener.incoming() {
            let Ok(mut stream) = connection else { return };
            let mut lines = LineBuffer::<LINE_CAPACITY>::new();
            let (mut seen, mut chunk) = (0, [0u8; 4096]);
            'connection: while let Ok(n @ 1..) = stream.read(&mut chunk) {
                for &byte in &chunk[..n] {
                    let Some(line) = lines.push(byte) else { continue };
                    seen += 1;
                    if drop_at == Some(seen) {
                        drop_at = None;
                        break 'connection;
                    }
                    let result = line.and_then(|line| session.handle(line));
                    let len = write_reply(&result, &mut reply).unwrap_or_else(|e| panic!("{e:?}"));
                    if stream.write_all(&reply[..len]).is_err() {
                        break 'connection;
                    }
                }
            }
        }
    });
    format!("tcp:127.0.0.1:{port}")
}

/// [`device_with`] the committed weights.
fn device(drop_at: Option<usize>) -> String {
    device_with(drop_at, false)
}

fn stream(port: &str, extra: &[&str]) -> Output {
    let (p, c) = (weights("predictor.imw"), weights("classifier.imw"));
    let mut args = vec!["stream", "--port", port, "--synthetic-trial", "0", "--every", "10", "--timeout-ms", "20000"];
    args.extend(["--reference-predictor", p.to_str().unwrap_or_default()]);
    args.extend(["--reference-classifier", c.to_str().unwrap_or_default()]);
    args.extend(extra);
    Command::new(env!("CARGO_BIN_EXE_intentmotion")).args(&args).output().unwrap_or_else(|e| panic!("spawn: {e}"))
}

fn stdout_lines(out: &Output) -> Vec<String> {
    String::from_utf8_lossy(&out.stdout).lines().map(str::to_owned).collect()
}

#[test]
fn stream_gets_every_reply_and_it_equals_the_reference() {
    let started = std::time::Instant::now();
    let out = stream(&device(None), &["--rate", "400", "--frames", "10"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let lines = stdout_lines(&out);
    let (summary, predictions) = lines.split_last().unwrap_or_else(|| panic!("no output"));
    assert!(!predictions.is_empty(), "{lines:?}");
    let mut frames = Vec::new();
    for line in predictions {
        let v: serde_json::Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("{line}: {e}"));
        frames.push(v["frame"].as_u64().unwrap_or_default());
        assert_eq!(v["match"], serde_json::Value::Bool(true), "{line}");
        assert!(v["latency_us"].as_u64().is_some_and(|us| us > 0), "{line}");
        assert_eq!(v["reply"]["prediction"].as_array().map(Vec::len), Some(10), "{line}");
        assert!(v["reply"]["intention"].as_u64().is_some_and(|i| i <= 1), "{line}");
    }
    // --every 10: after the 50th frame (index 49), the 60th, …
    let want: Vec<u64> = (49..).step_by(10).take(frames.len()).collect();
    assert_eq!(frames, want);
    // One reply per frame and per prediction; the trial ends fewer than 10 frames after the last one.
    let replies: u64 = summary.split(' ').next().and_then(|n| n.parse().ok()).unwrap_or_default();
    let trial_frames = replies - predictions.len() as u64;
    let last = want.last().copied().unwrap_or_default();
    assert!((last + 1..last + 11).contains(&trial_frames), "{summary}");
    let tail = format!(" replies, 0 errors, 0 lost, 0 mismatches; {} predictions, 0 reconnects;", predictions.len());
    assert!(summary.contains(&tail), "{summary}");
    assert!(summary.contains("link utilisation at 921600 Bd"), "{summary}");
    // --rate 400: the last frame went out no earlier than (frames - 1) / 400 s after the first.
    assert!(started.elapsed().as_secs_f64() >= (trial_frames - 1) as f64 / 400.0, "{summary}");
}

#[test]
fn compact_replies_equal_the_reference_and_are_small() {
    let extra = ["--rate", "0", "--decimals", "3", "--joints", "right-hand", "--horizons", "5,10,25"];
    let out = stream(&device(None), &extra);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines = stdout_lines(&out);
    let (summary, predictions) = lines.split_last().unwrap_or_else(|| panic!("no output"));
    assert!(!predictions.is_empty(), "{lines:?}");
    for line in predictions {
        let v: serde_json::Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("{line}: {e}"));
        assert_eq!(v["match"], true, "{line}");
        let rows = v["reply"]["prediction"].as_array().unwrap_or_else(|| panic!("{line}"));
        assert_eq!(rows.len(), 3, "{line}");
        for row in rows {
            assert_eq!(row.as_array().map(Vec::len), Some(3), "{line}");
        }
        // 3 decimals in the text: `[x.xxx,y.yyy,z.zzz]`.
        let text = line.split("\"prediction\":[[").nth(1).unwrap_or_default();
        let first = text.split(']').next().unwrap_or_default();
        assert!(first.split(',').all(|n| n.split('.').nth(1).map(str::len) == Some(3)), "{line}");
    }
    assert!(summary.contains(", 0 errors, 0 lost, 0 mismatches;"), "{summary}");
    let reply_bytes: f64 = summary
        .split("prediction reply ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{summary}"));
    assert!(reply_bytes < 120.0, "{summary}");
    assert!(summary.contains("at 30 Hz with a prediction every 10 frames, 921600 Bd: "), "{summary}");
}

#[test]
fn millimetre_replies_equal_the_reference() {
    let out = stream(&device(None), &["--rate", "0", "--unit", "mm", "--frames", "10"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines = stdout_lines(&out);
    let (_, predictions) = lines.split_last().unwrap_or_else(|| panic!("no output"));
    assert!(!predictions.is_empty(), "{lines:?}");
    for line in predictions {
        let v: serde_json::Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("{line}: {e}"));
        assert_eq!(v["match"], true, "{line}");
        let rows = v["reply"]["prediction"].as_array().unwrap_or_else(|| panic!("{line}"));
        assert_eq!(rows.len(), 10, "{line}");
        // Whole millimetres: integers of a human's size (`-0` for a value just below zero, which JSON
        // readers take as the float -0.0).
        for n in rows.iter().flat_map(|row| row.as_array().cloned().unwrap_or_default()) {
            let whole = n.as_i64().or_else(|| n.as_f64().filter(|v| *v == 0.0).map(|_| 0));
            assert!(whole.is_some_and(|mm| mm.abs() < 5_000), "{line}");
        }
    }
}

/// Packed replies (`--encoding packed`) equal the reference's, decode to the whole millimetres
/// of the text replies to the same lines, and are about a fifth of their size.
#[test]
fn packed_replies_decode_to_the_millimetre_text() {
    let run = |extra: &[&str]| {
        let out = stream(&device(None), &[&["--rate", "0", "--unit", "mm"], extra].concat());
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        stdout_lines(&out)
    };
    let (text, packed) = (run(&[]), run(&["--encoding", "packed"]));
    let ((text_summary, text), (packed_summary, packed)) = (
        text.split_last().unwrap_or_else(|| panic!("no output")),
        packed.split_last().unwrap_or_else(|| panic!("no output")),
    );
    assert!(!packed.is_empty() && packed.len() == text.len(), "{packed:?}");
    for (t, p) in text.iter().zip(packed) {
        let t: serde_json::Value = serde_json::from_str(t).unwrap_or_else(|e| panic!("{t}: {e}"));
        let p: serde_json::Value = serde_json::from_str(p).unwrap_or_else(|e| panic!("{p}: {e}"));
        assert_eq!(p["match"], true, "{p}");
        assert_eq!(p["reply"]["intention"], t["reply"]["intention"]);
        let want: Vec<i32> = t["reply"]["prediction"]
            .as_array()
            .into_iter()
            .flatten()
            .flat_map(|row| row.as_array().cloned().unwrap_or_default())
            .map(|n| n.as_f64().map_or(i32::MIN, |mm| mm as i32))
            .collect();
        assert_eq!(want.len(), 25 * 27, "{t}");
        let body = p["reply"]["packed"].as_str().unwrap_or_else(|| panic!("{p}"));
        let mut got = vec![0; 25 * 27];
        assert_eq!(intentmotion_core::protocol::packed::decode(body.as_bytes(), 27, &mut got), Ok(25 * 27), "{p}");
        assert_eq!(got, want, "{p}");
    }
    let reply_bytes = |summary: &str| -> f64 {
        let n = summary.split("prediction reply ").nth(1).and_then(|s| s.split(' ').next());
        n.and_then(|n| n.parse().ok()).unwrap_or_else(|| panic!("{summary}"))
    };
    let (text_bytes, packed_bytes) = (reply_bytes(text_summary), reply_bytes(packed_summary));
    assert!(packed_bytes < 0.5 * text_bytes, "{packed_summary} against {text_summary}");
}

/// The negative control of the comparison: a device whose predictor differs from the reference
/// must fail the run, every prediction line saying `"match":false`.
#[test]
fn a_device_that_computes_something_else_fails_the_run() {
    let out = stream(&device_with(None, true), &["--rate", "0", "--frames", "10"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "mismatching replies must fail the run: {stderr}");
    let lines = stdout_lines(&out);
    let (summary, predictions) = lines.split_last().unwrap_or_else(|| panic!("no output"));
    assert!(!predictions.is_empty(), "{lines:?}");
    for line in predictions {
        let v: serde_json::Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("{line}: {e}"));
        assert_eq!(v["match"], false, "{line}");
    }
    let mismatches = format!(", 0 errors, 0 lost, {} mismatches;", predictions.len());
    assert!(summary.contains(&mismatches), "{summary}");
}

#[test]
fn stream_rejects_bad_reply_options() {
    for (flag, value) in [
        ("--joints", "left-foot"),
        ("--joints", "512"),
        ("--decimals", "7"),
        ("--horizons", "5,x"),
        ("--unit", "cm"),
        ("--encoding", "binary"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_intentmotion"))
            .args(["stream", "--port", "tcp:127.0.0.1:1", "--synthetic-trial", "0", flag, value])
            .output()
            .unwrap_or_else(|e| panic!("spawn: {e}"));
        assert!(!out.status.success(), "{flag} {value}");
        assert!(String::from_utf8_lossy(&out.stderr).contains(flag), "{flag} {value}");
    }
}

#[test]
fn stream_reopens_a_dropped_link_and_counts_the_lost_reply() {
    // Line 1 is the handshake's reset, so line 21 is frame 19: its reply is lost.
    let out = stream(&device(Some(21)), &["--rate", "0"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "a lost reply must fail the run");
    assert!(stderr.contains("0 errors, 1 lost, 0 mismatches"), "{stderr}");
    let lines = stdout_lines(&out);
    let summary = lines.last().map_or("", String::as_str);
    assert!(summary.contains(", 0 errors, 1 lost, 0 mismatches;") && summary.contains(", 1 reconnects;"), "{summary}");
    // The stream restarts after the reset: the first prediction needs 50 frames after frame 19.
    let first: serde_json::Value = serde_json::from_str(&lines[0]).unwrap_or_else(|e| panic!("{}: {e}", lines[0]));
    assert_eq!(first["frame"], 69, "{}", lines[0]);
    assert_eq!(first["match"], true, "{}", lines[0]);
    assert_eq!(first["reply"]["prediction"].as_array().map(Vec::len), Some(25));
}

#[test]
fn stream_rejects_a_bad_port() {
    let out = Command::new(env!("CARGO_BIN_EXE_intentmotion"))
        .args(["stream", "--port", "tcp:nowhere", "--synthetic-trial", "0"])
        .output()
        .unwrap_or_else(|e| panic!("spawn: {e}"));
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("expected tcp:HOST:PORT"));
}
