//! The UART protocol as the firmware runs it: received bytes → `LineBuffer` → `Session::handle_line`.
//!
//! Input: byte 0 picks the setup (bit 0: start with 50 valid frames, so commands reach the
//! models; bit 1: a non-default `StreamConfig` from bits 2..8), byte 1 the models' input frames
//! (bit 0: the predictor sees its window from the end effector; bits 1–2: the classifier's
//! world, end-effector or gripper-path frame; bit 3: the 50 starting frames carry an end
//! effector), the rest is the received byte stream. Checked for every line, against an
//! independent `FrameStream` fed the same requests:
//! - the reply fits `REPLY_CAPACITY`, is one line of valid JSON;
//! - an error reply leaves the session's stream exactly as it was (bitwise `PartialEq`), and
//!   its code is the one the request's own error has;
//! - an accepted frame does to the session what it does to the independent stream;
//! - predictions and classifications are the (known) outputs of the test models: the zero
//!   predictor repeats the window's last frame, the classifier's logits are its bias [0, 1],
//!   whatever frame they see the window in; a model of the end effector's frame answers
//!   `no_end_effector` when the last frame carried none, one of the gripper's path
//!   `no_end_effector_path` when a frame of the window carried none;
//! - a frame line that `serde_json` reads as `{"t", "joints", "valid"?, "ee"?}` with plausible
//!   values is the request `Request::parse` makes of it (an independent reading of the line);
//! - a prediction with reply options (`select`, `horizons`, `decimals`, `unit`) has one row per
//!   chosen horizon, x y z per chosen joint, each number the value (× 1000 in millimetres) to
//!   within half its last decimal; a packed one (`"encoding":"packed"`), read by this file's own
//!   base64 and varint decoder, holds the value's quanta in the first row and zero differences
//!   after it (the zero predictor repeats the last frame).
//!
//! At most [`MAX_MODEL_CALLS`] commands per input reach the models (the rest is dropped).

#![no_main]

use std::sync::OnceLock;

use intentmotion_core::protocol::{
    LINE_CAPACITY, LineBuffer, ProtocolError, Query, REPLY_CAPACITY, ReplyFormat, Request, Response, Session,
    write_reply,
};
use intentmotion_core::stream::{ALL_JOINTS, FrameStream, StreamConfig};
use intentmotion_core::{
    ClassifierWeights, EndEffectorError, FRAMES_IN, FRAMES_OUT, InputFrame, Intention, PLAUSIBLE_LIMIT_M,
    PredictorWeights, ROLLOUT_FRAMES,
};
use intentmotion_fuzz::{Seeds, frame_line, install_seeds, skeleton};
use libfuzzer_sys::fuzz_target;

/// Commands answered by the models per input: a 25-frame pipeline costs 6 forward passes
/// (milliseconds), the parser and the stream microseconds; past this the rest of the input is
/// dropped, so the fuzzer spends its time on lines, not on matrix products.
const MAX_MODEL_CALLS: usize = 3;

struct Models {
    predictor: Box<PredictorWeights<f32>>,
    classifier: Box<ClassifierWeights<f32>>,
}

/// The predictor's input frames, then the classifier's.
const PREDICTOR_FRAMES: [InputFrame; 2] = [InputFrame::World, InputFrame::EndEffector];
/// (A zero predictor turned to the person's heading can answer a `-0.0` joint with `-0.0`, not the
/// `0.0` of the world frame's `+0.0`: only the classifiers turn.)
const CLASSIFIER_FRAMES: [InputFrame; 6] = [
    InputFrame::World,
    InputFrame::EndEffector,
    InputFrame::GripperPath,
    InputFrame::World,
    InputFrame::Body,
    InputFrame::EndEffectorBody,
];

/// The test models for byte 1 of the input: zero weights seeing their windows in the frames it
/// picks (the classifier's logits are its bias).
fn models(select: u8) -> &'static Models {
    static MODELS: OnceLock<Vec<Models>> = OnceLock::new();
    let all = MODELS.get_or_init(|| {
        let mut all = Vec::new();
        for classifier_frame in CLASSIFIER_FRAMES {
            for predictor_frame in PREDICTOR_FRAMES {
                let mut classifier = Box::new(ClassifierWeights::zeroed());
                classifier.head.logits.bias = [0.0, 1.0];
                classifier.backbone.input = classifier_frame;
                let mut predictor = Box::new(PredictorWeights::zeroed(true));
                predictor.backbone.input = predictor_frame;
                all.push(Models { predictor, classifier });
            }
        }
        all
    });
    &all[usize::from(select) % all.len()]
}

fn seeds() -> Seeds {
    let mut seeds = Seeds::new();
    let mut stream = String::new();
    for k in 0..FRAMES_IN + 3 {
        stream.push_str(&frame_line(33 * k as u64, &skeleton(k), None));
        stream.push('\n');
    }
    let commands = [
        r#"{"cmd":"predict","intention":0}"#,
        r#"{"cmd":"predict","intention":1,"frames":25}"#,
        r#"{"cmd":"predict"}"#,
        r#"{"cmd":"predict","frames":25}"#,
        r#"{"cmd":"classify"}"#,
        r#"{"cmd":"reset"}"#,
        r#"{"cmd":"predict","frames":25,"select":64,"horizons":[5,10,15,20,25],"decimals":3}"#,
        r#"{"decimals":0,"cmd":"predict","intention":1,"select":511}"#,
        r#"{"cmd":"predict","horizons":[1,2,10],"decimals":6}"#,
        r#"{"cmd":"predict","frames":25,"unit":"mm","select":448}"#,
        r#"{"cmd":"predict","unit":"mm","decimals":2,"horizons":[10]}"#,
        r#"{"cmd":"predict","frames":25,"encoding":"packed"}"#,
        r#"{"encoding":"packed","cmd":"predict","unit":"mm","decimals":1,"select":64,"horizons":[3,9]}"#,
    ];
    let all = commands.join("\n");
    seeds.push(("cold-stream".into(), [b"\x00\x00".as_slice(), stream.as_bytes(), all.as_bytes()].concat()));
    for (i, cmd) in commands.iter().enumerate() {
        let next = frame_line(33 * 50, &skeleton(50), Some(ALL_JOINTS & !(1 << 6)));
        seeds.push((format!("warm-{i}"), format!("\x01\x00{next}\n{cmd}\n").into_bytes()));
    }
    // Every input frame of both models, with and without end effectors in the frames.
    let with_ee = |k: usize| {
        let line = frame_line(33 * k as u64, &skeleton(k), None);
        format!("{},\"ee\":[0.5,-0.3,1.2]}}", line.trim_end_matches('}'))
    };
    for select in 0u8..16 {
        let next = if select & 8 != 0 { with_ee(50) } else { frame_line(33 * 50, &skeleton(50), None) };
        let cmds = [r#"{"cmd":"predict","frames":25}"#, r#"{"cmd":"classify"}"#, r#"{"cmd":"predict","intention":0}"#];
        seeds.push((
            format!("frames-{select}"),
            [&[1, select][..], format!("{next}\n{}\n", cmds.join("\n")).as_bytes()].concat(),
        ));
    }
    let bad = [
        "{\"t\":1700,\"joints\":[NaN,1,2]}",
        "{\"t\":-5,\"joints\":[]}",
        "{\"t\":1700,\"t\":1800}",
        "{\"cmd\":\"predict\",\"valid\":3}",
        "{\"t\":1650,\"joints\":[0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,1e39]}",
        "{\"t\":1,\"joints\":[0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0],\"valid\":512}",
        "{\"t\":1,\"joints\":[0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0],\"vaild\":5}",
        "{\"cmd\":\"predict\",\"intention\":0",
        "{\"cmd\":\"reset\",\"x\":[[[[[[[[[[{\"a\":1}]]]]]]]]]]}",
        "{\"cmd\":\"predict\",\"decimals\":7}",
        "{\"cmd\":\"predict\",\"select\":0,\"horizons\":[3,2]}",
        "{\"cmd\":\"predict\",\"horizons\":[11],\"frames\":10}",
        "{\"cmd\":\"classify\",\"decimals\":2}",
        "{\"cmd\":\"predict\",\"unit\":\"km\"}",
        "{\"t\":1700,\"joints\":[0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0],\"ee\":[0.5,-1,1.2]}",
        "{\"t\":1701,\"joints\":[0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0],\"ee\":[0.5,30]}",
        "{\"cmd\":\"classify\",\"ee\":[0,0,1]}",
    ];
    seeds.push(("bad-lines".into(), format!("\x01\x00{}\n", bad.join("\r\n")).into_bytes()));
    // Checksummed lines (`*hhhhhhhh`): right, wrong, upper-case, and a checksum on a bad line.
    let sealed = |line: &str| format!("{line}*{:08x}", crc32_bitwise(line.as_bytes()));
    let next = frame_line(33 * 50, &skeleton(50), None);
    let checked = [
        sealed(&next),
        sealed(r#"{"cmd":"predict","frames":25,"unit":"mm"}"#),
        format!("{}*00000000", r#"{"cmd":"classify"}"#),
        sealed(r#"{"cmd":"reset"}"#).to_uppercase(),
        sealed(r#"{"cmd":"predict","decimals":9}"#),
        r#"{"cmd":"reset"}*c6e6486"#.to_string(),
    ];
    seeds.push(("checksummed".into(), format!("\x01\x00{}\n", checked.join("\n")).into_bytes()));
    seeds.push(("gap-and-long-line".into(), {
        let mut s = format!("\x05\x00{}\n", frame_line(10_000, &skeleton(60), Some(3)));
        s.push_str(&"7".repeat(LINE_CAPACITY + 10));
        s.push_str("\n{\"cmd\":\"classify\"}\n");
        s.into_bytes()
    }));
    seeds
}

fn config(mode: u8) -> StreamConfig {
    if mode & 2 == 0 {
        return StreamConfig::DEFAULT;
    }
    // period 0..=15 ms (0 is rejected: then the default), gap 0..=3 × 16 slots (48 is the largest valid).
    let period = u32::from(mode >> 4);
    let max_gap = usize::from((mode >> 2) & 3) * 16;
    StreamConfig::new(period, max_gap).unwrap_or(StreamConfig::DEFAULT)
}

fn reply_of(result: &Result<Response<'_>, ProtocolError>) -> Vec<u8> {
    let mut buf = [0u8; REPLY_CAPACITY];
    let n = write_reply(result, &mut buf).expect("every reply fits REPLY_CAPACITY");
    buf[..n].to_vec()
}

/// CRC-32 (IEEE, reflected), bit by bit: the protocol's checksum written again.
fn crc32_bitwise(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 == 1 { (crc >> 1) ^ 0xEDB8_8320 } else { crc >> 1 };
        }
    }
    !crc
}

/// `line` split at a trailing `*` + 8 hex digits: the bytes before it and the checksum.
fn split_checksum(line: &[u8]) -> (&[u8], Option<u32>) {
    if line.len() >= 9 {
        let (body, tail) = line.split_at(line.len() - 9);
        if tail[0] == b'*' && tail[1..].iter().all(u8::is_ascii_hexdigit) {
            let hex = std::str::from_utf8(&tail[1..]).expect("hex digits");
            return (body, Some(u32::from_str_radix(hex, 16).expect("8 hex digits")));
        }
    }
    (line, None)
}

/// What the session must answer, computed from `shadow` (the independent stream) alone;
/// updates `shadow` as the session must have updated its stream. A checksummed line's reply
/// carries the CRC-32 of its text.
fn expected_reply(line: &[u8], shadow: &mut FrameStream, models: &Models) -> Vec<u8> {
    let (body, sent) = split_checksum(line);
    let mut reply = match sent {
        Some(sent) if sent != crc32_bitwise(body) => {
            reply_of(&Err(ProtocolError::BadChecksum { sent, computed: crc32_bitwise(body) }))
        }
        _ => expected_plain_reply(body, shadow, models),
    };
    if sent.is_some() {
        let text = reply.len() - 1;
        let suffix = format!("*{:08x}", crc32_bitwise(&reply[..text]));
        reply.splice(text..text, suffix.bytes());
    }
    reply
}

/// [`expected_reply`] of a line without checksum.
fn expected_plain_reply(line: &[u8], shadow: &mut FrameStream, models: &Models) -> Vec<u8> {
    let classifier_logits = models.classifier.head.logits.bias;
    let parsed = Request::parse(line);
    if let Some(frame) = independent_frame(line) {
        assert_eq!(parsed, Ok(frame), "serde_json and Request::parse read the frame line differently");
    }
    let request = match parsed {
        Ok(request) => request,
        Err(error) => return reply_of(&Err(error)),
    };
    match request {
        Request::Frame { timestamp, joints, valid, end_effector } => {
            let pushed = shadow.push_with_end_effector(timestamp, &joints, valid, end_effector);
            reply_of(&pushed.map(Response::Frame).map_err(ProtocolError::Stream))
        }
        Request::Reset => {
            shadow.reset();
            reply_of(&Ok(Response::Reset))
        }
        Request::Query(query) => {
            let window = match shadow.window() {
                Ok(window) => window,
                Err(error) => return reply_of(&Err(ProtocolError::Stream(error))),
            };
            // The zero predictor adds +0.0 to the last frame (so a -0.0 joint comes back as 0.0).
            let last = window.frames()[FRAMES_IN - 1].map(|v| v + 0.0);
            // The classifier's logits are its bias: always intention 1.
            let chosen = Intention::NonCollaborative;
            // What each model needs of the end effector, from the stream alone.
            let has_last = shadow.last_end_effector().is_some();
            let has_path = shadow.end_effector_path().is_some();
            let classifier_error = match models.classifier.backbone.input {
                InputFrame::World | InputFrame::Body => None,
                InputFrame::EndEffector | InputFrame::EndEffectorBody => {
                    (!has_last).then_some(EndEffectorError::NoEndEffector)
                }
                InputFrame::GripperPath => (!has_path).then_some(EndEffectorError::NoEndEffectorPath),
            };
            let predictor_error = (models.predictor.backbone.input.needs_end_effector() && !has_last)
                .then_some(EndEffectorError::NoEndEffector);
            let needs = match query {
                Query::Classify => classifier_error,
                Query::Predict { intention: None, .. } => classifier_error.or(predictor_error),
                Query::Predict { intention: Some(_), .. } => predictor_error,
            };
            if let Some(error) = needs {
                return reply_of(&Err(ProtocolError::EndEffector(error)));
            }
            match query {
                Query::Classify => reply_of(&Ok(Response::Classification(intentmotion_core::Classification {
                    intention: chosen,
                    logits: classifier_logits,
                }))),
                Query::Predict { intention, rollout, format } => {
                    let frames = [last; ROLLOUT_FRAMES];
                    let len = if rollout { ROLLOUT_FRAMES } else { FRAMES_OUT };
                    let intention = intention.unwrap_or(chosen);
                    let reply = reply_of(&Ok(Response::Prediction { frames: &frames[..len], intention, format }));
                    check_compact(&reply, &last, len, format);
                    reply
                }
            }
        }
    }
}

/// The request a frame line is, read with `serde_json` instead of `Request::parse`: only for a
/// line that is exactly one object of `t` (an integer), `joints` (27 numbers), optional `valid`
/// (a 9-bit mask) and optional `ee` (3 numbers), every number finite, within
/// ±`PLAUSIBLE_LIMIT_M` and an exact f32; `None` for anything else (left to the other checks).
fn independent_frame(line: &[u8]) -> Option<Request> {
    let value: serde_json::Value = serde_json::from_slice(line).ok()?;
    let object = value.as_object()?;
    if object.keys().any(|k| !["t", "joints", "valid", "ee"].contains(&k.as_str())) {
        return None;
    }
    // A key given twice: serde_json keeps the last, `Request::parse` refuses the line
    // (`DuplicateField`). Every value here is a number or an array of numbers, so each `"` of
    // the line belongs to a key: more than two per distinct key means a repeated one.
    if line.iter().filter(|&&b| b == b'"').count() != 2 * object.len() {
        return None;
    }
    let numbers = |v: &serde_json::Value, n: usize| -> Option<Vec<f32>> {
        let items = v.as_array()?;
        let values: Vec<f32> = items
            .iter()
            .map(|x| x.as_f64().filter(|x| x.abs() <= f64::from(PLAUSIBLE_LIMIT_M)).map(|x| x as f32))
            .collect::<Option<_>>()?;
        // only numbers whose text is an f32 exactly (no rounding question between the readers)
        let exact = items.iter().zip(&values).all(|(x, &v)| x.as_f64() == Some(f64::from(v)));
        (values.len() == n && exact).then_some(values)
    };
    let timestamp = object.get("t")?.as_u64()?;
    let joints: [f32; 27] = numbers(object.get("joints")?, 27)?.try_into().ok()?;
    let valid = match object.get("valid") {
        None => ALL_JOINTS,
        Some(v) => u16::try_from(v.as_u64()?).ok().filter(|&m| m <= ALL_JOINTS)?,
    };
    let end_effector = match object.get("ee") {
        None => None,
        Some(v) => Some(<[f32; 3]>::try_from(numbers(v, 3)?).ok()?),
    };
    Some(Request::Frame { timestamp, joints, valid, end_effector })
}

/// Checks a prediction reply against its options on their own terms: one row per chosen
/// horizon, x y z per chosen joint, each number the predicted value (here `last`'s) to within
/// half a unit of its last decimal; packed, the exact quanta.
fn check_compact(reply: &[u8], last: &intentmotion_core::Frame, len: usize, format: ReplyFormat) {
    let json: serde_json::Value = serde_json::from_slice(reply).expect("a prediction reply is JSON");
    let horizons = (0..len).filter(|n| format.horizons >> n & 1 == 1).count();
    let chosen: Vec<f32> = (0..27).filter(|f| format.joints >> (f / 3) & 1 == 1).map(|f| last[f]).collect();
    if format.packed {
        return check_packed(json["packed"].as_str().expect("a packed string"), &chosen, horizons, format);
    }
    let rows = json["prediction"].as_array().expect("rows");
    assert_eq!(rows.len(), horizons, "one row per horizon");
    let scale = if format.millimetres { 1000.0 } else { 1.0 };
    let wanted: Vec<f32> = chosen.iter().map(|v| v * scale).collect();
    let decimals = if format.millimetres { format.decimals.or(Some(0)) } else { format.decimals };
    let tolerance = decimals.map_or(0.0, |d| 0.5 * 10f64.powi(-i32::from(d)));
    for row in rows {
        let row = row.as_array().expect("a row");
        assert_eq!(row.len(), wanted.len(), "x, y, z per chosen joint");
        for (got, want) in row.iter().zip(&wanted) {
            let got = got.as_f64().expect("a number");
            let want = f64::from(*want);
            assert!((got - want).abs() <= tolerance + want.abs() * 1e-7, "{got} for {want}");
        }
    }
}

/// A packed prediction of `rows` frames that all repeat `values`: base64 → bytes → zigzag
/// varints (decoded here, not by `packed::decode`), the first row the quanta of `values`, every
/// later one zero differences.
fn check_packed(text: &str, values: &[f32], rows: usize, format: ReplyFormat) {
    const ALPHABET: &str = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    assert_eq!(text.len() % 4, 0, "padded base64");
    let mut bits: Vec<u8> = Vec::new();
    for quad in text.as_bytes().chunks(4) {
        let padding = quad.iter().filter(|&&c| c == b'=').count();
        let n = quad.iter().fold(0u32, |n, &c| n << 6 | ALPHABET.find(c as char).unwrap_or(0) as u32);
        bits.extend(&n.to_be_bytes()[1..4 - padding]);
    }
    let mut numbers = Vec::new();
    let (mut n, mut shift) = (0u64, 0);
    for b in bits {
        n |= u64::from(b & 0x7f) << shift;
        shift += 7;
        if b < 0x80 {
            numbers.push((n >> 1) as i64 ^ -((n & 1) as i64));
            (n, shift) = (0, 0);
        }
    }
    assert_eq!(shift, 0, "no varint cut short");
    assert_eq!(numbers.len(), rows * values.len(), "x, y, z per chosen joint of each chosen frame");
    let default = if format.millimetres { 0 } else { 3 };
    let unit = if format.millimetres { 1000.0f32 } else { 1.0 };
    let scale = unit * 10f32.powi(i32::from(format.decimals.unwrap_or(default)));
    let quantum = |v: f32| {
        let q = (v * scale).round_ties_even();
        if q.abs() < 1_073_741_824.0 { q as i64 } else { -(1 << 30) }
    };
    for (k, got) in numbers.iter().enumerate() {
        let want = if k < values.len() { quantum(values[k]) } else { 0 };
        assert_eq!(*got, want, "packed value {k} of {}", values.len());
    }
}

fuzz_target!(init: install_seeds(seeds), |data: &[u8]| {
    let [mode, select, bytes @ ..] = data else {
        return;
    };
    let (mode, select) = (*mode, *select);
    let m = models(select);
    let config = config(mode);
    let mut session = Box::new(Session::new(&*m.predictor, &*m.classifier, config));
    let mut shadow = FrameStream::new(config);
    if mode & 1 != 0 {
        for k in 0..FRAMES_IN {
            let t = 33 * k as u64;
            let ee = (select & 8 != 0).then_some([0.5, -0.3, 1.2]);
            let request = Request::Frame { timestamp: t, joints: skeleton(k), valid: ALL_JOINTS, end_effector: ee };
            session.execute(request).expect("a valid frame is accepted");
            shadow.push_with_end_effector(t, &skeleton(k), ALL_JOINTS, ee).expect("a valid frame is accepted");
        }
    }
    let mut lines = LineBuffer::<LINE_CAPACITY>::new();
    let mut buf = [0u8; REPLY_CAPACITY];
    let mut model_calls = 0;
    for &byte in bytes {
        if model_calls >= MAX_MODEL_CALLS {
            break;
        }
        let Some(line) = lines.push(byte) else {
            continue;
        };
        let before = session.stream().clone();
        let (got, expected) = match line {
            Err(error) => {
                assert_eq!(error, ProtocolError::LineTooLong { limit: LINE_CAPACITY });
                let reply = reply_of(&Err(error));
                (reply.clone(), reply)
            }
            Ok(line) => {
                assert!(line.len() <= LINE_CAPACITY && !line.is_empty() && !line.contains(&b'\n'));
                let expected = expected_reply(line, &mut shadow, m);
                let n = session.handle_line(line, &mut buf).expect("every reply fits REPLY_CAPACITY");
                (buf[..n].to_vec(), expected)
            }
        };
        assert_eq!(
            String::from_utf8_lossy(&got),
            String::from_utf8_lossy(&expected),
            "the session's reply differs from the independent model's"
        );
        let (body, newline) = got.split_at(got.len() - 1);
        assert!(newline == b"\n" && !body.contains(&b'\n'), "one reply line");
        let (body, _) = split_checksum(body);
        let json: serde_json::Value = serde_json::from_slice(body).expect("the reply is valid JSON");
        if json.get("error").is_some() {
            assert_eq!(session.stream(), &before, "a rejected line changed the stream");
        }
        assert_eq!(session.stream(), &shadow, "the session's stream differs from the independent one");
        if json.get("prediction").is_some() || json.get("logits").is_some() {
            model_calls += 1;
        }
    }
});
