//! Every error variant of the public API (`WindowError`, `StreamError`, `ConfigError`,
//! `ProtocolError`, `ReplyTooLong`; `FormatError` is covered in `format.rs`'s tests): the bad
//! input, the exact error, and that the next good input works — no state left behind.

use intentmotion_core::protocol::{
    LINE_CAPACITY, LineBuffer, ProtocolError, REPLY_CAPACITY, Request, Response, Session, write_reply,
};
use intentmotion_core::stream::{ALL_JOINTS, ConfigError, FrameStream, StreamConfig, StreamError};
use intentmotion_core::{
    ClassifierWeights, FEATURES, FRAMES_IN, Frame, Intention, PLAUSIBLE_LIMIT_M, PredictorWeights, Window, WindowError,
};
use serde_json_core::de::Error as Json;

fn frame(k: usize) -> Frame {
    core::array::from_fn(|f| 0.01 * k as f32 + 0.05 * f as f32 - 0.6)
}

fn frames() -> [Frame; FRAMES_IN] {
    core::array::from_fn(frame)
}

fn line(t: u64, values: &Frame) -> String {
    let numbers: Vec<String> = values.iter().map(|v| v.to_string()).collect();
    format!(r#"{{"t":{t},"joints":[{}]}}"#, numbers.join(","))
}

fn zeros(n: usize) -> String {
    vec!["0"; n].join(",")
}

// ------------------------------------------------------------------------------ WindowError

#[test]
fn window_non_finite_names_the_first_bad_value() {
    for (frame_index, feature, value) in [(0, 0, f32::NAN), (3, 5, f32::INFINITY), (49, 26, f32::NEG_INFINITY)] {
        let mut bad = frames();
        bad[frame_index][feature] = value;
        bad[49][26] = if frame_index == 49 { value } else { f32::NAN }; // a later bad value is not the one named
        assert_eq!(Window::new(bad), Err(WindowError::NonFinite { frame: frame_index, feature }));
        assert_eq!(Window::new(frames()).unwrap().frames(), &frames(), "the next good window");
    }
}

#[test]
fn window_implausible_values_are_named_with_their_value() {
    let limit = PLAUSIBLE_LIMIT_M;
    for (frame_index, feature, value) in [(0, 2, limit + 0.001), (17, 13, -limit * 2.0), (49, 26, 3.0e38)] {
        let mut bad = frames();
        bad[frame_index][feature] = value;
        assert_eq!(Window::new(bad), Err(WindowError::Implausible { frame: frame_index, feature, value }));
        assert!(Window::new(frames()).is_ok());
    }
    // The limit itself is plausible.
    let mut edge = frames();
    edge[4][4] = limit;
    edge[5][5] = -limit;
    assert!(Window::new(edge).is_ok());
}

#[test]
fn window_from_flat_checks_the_length_then_the_values() {
    let good: Vec<f32> = frames().as_flattened().to_vec();
    for found in [0, 1, FEATURES, FRAMES_IN * FEATURES - 1, FRAMES_IN * FEATURES + 1, 3 * FRAMES_IN * FEATURES] {
        let values: Vec<f32> = (0..found).map(|i| good[i % good.len()]).collect();
        assert_eq!(Window::from_flat(&values), Err(WindowError::WrongLength { expected: FRAMES_IN * FEATURES, found }));
        assert_eq!(Window::from_flat(&good).unwrap().frames(), &frames());
    }
    let mut bad = good.clone();
    bad[2 * FEATURES + 4] = f32::NAN;
    assert_eq!(Window::from_flat(&bad), Err(WindowError::NonFinite { frame: 2, feature: 4 }));
    bad[2 * FEATURES + 4] = 99.0;
    assert_eq!(Window::from_flat(&bad), Err(WindowError::Implausible { frame: 2, feature: 4, value: 99.0 }));
    assert!(Window::from_flat(&good).is_ok());
}

#[test]
fn window_errors_explain_themselves() {
    let texts = [
        WindowError::NonFinite { frame: 3, feature: 5 }.to_string(),
        WindowError::Implausible { frame: 7, feature: 8, value: 21.5 }.to_string(),
        WindowError::WrongLength { expected: 1350, found: 12 }.to_string(),
    ];
    assert_eq!(texts[0], "frame 3, feature 5: value is not finite");
    assert_eq!(texts[1], "frame 7, feature 8: 21.5 m is beyond the plausible ±20 m");
    assert_eq!(texts[2], "expected 1350 values (50 frames × 27), found 12");
    let _: &dyn core::error::Error = &WindowError::NonFinite { frame: 0, feature: 0 };
}

// ------------------------------------------------------------------------------ ConfigError

#[test]
fn config_errors_are_exact_and_the_limits_work() {
    assert_eq!(StreamConfig::new(0, 5), Err(ConfigError::ZeroPeriod));
    assert_eq!(StreamConfig::new(0, 99), Err(ConfigError::ZeroPeriod), "the period is checked first");
    for max_gap in [FRAMES_IN, FRAMES_IN + 1, usize::MAX] {
        assert_eq!(StreamConfig::new(33, max_gap), Err(ConfigError::GapTooLong { max_gap }));
    }
    for (period, max_gap) in [(1, 0), (u32::MAX, FRAMES_IN - 1), (33, 5)] {
        let config = StreamConfig::new(period, max_gap).unwrap();
        assert_eq!((config.period_ms(), config.max_gap()), (period, max_gap));
        let mut stream = FrameStream::new(config);
        assert_eq!(stream.push(0, &frame(0), ALL_JOINTS).unwrap().have, 1);
    }
    assert_eq!(ConfigError::ZeroPeriod.to_string(), "the frame period must be at least 1 ms");
    assert_eq!(
        ConfigError::GapTooLong { max_gap: 50 }.to_string(),
        "a bridged gap of 50 frames must be shorter than the 50-frame window"
    );
}

// ------------------------------------------------------------------------------ StreamError

#[test]
fn stream_errors_are_exact_and_change_nothing() {
    let mut stream = FrameStream::new(StreamConfig::DEFAULT);
    assert_eq!(stream.window(), Err(StreamError::NotReady { have: 0, need: FRAMES_IN }));
    for k in 0..FRAMES_IN - 1 {
        stream.push(33 * k as u64, &frame(k), ALL_JOINTS).unwrap();
        assert_eq!(stream.window(), Err(StreamError::NotReady { have: k + 1, need: FRAMES_IN }));
    }
    let last = 33 * (FRAMES_IN as u64 - 2);
    for bit in 9..16 {
        let before = stream.clone();
        let mask = ALL_JOINTS | 1 << bit;
        assert_eq!(stream.push(last + 33, &frame(49), mask), Err(StreamError::InvalidMask { mask }));
        assert_eq!(stream, before);
    }
    for got in [last, last - 1, 0] {
        let before = stream.clone();
        assert_eq!(stream.push(got, &frame(49), ALL_JOINTS), Err(StreamError::OutOfOrder { last, got }));
        assert_eq!(stream, before);
    }
    // The mask is checked before the timestamp.
    assert_eq!(stream.push(0, &frame(49), 1 << 15), Err(StreamError::InvalidMask { mask: 1 << 15 }));
    stream.push(last + 33, &frame(49), ALL_JOINTS).unwrap();
    assert_eq!(stream.window().unwrap().frames(), &frames(), "the next good frame completes the window");
}

#[test]
fn stream_errors_explain_themselves() {
    assert_eq!(StreamError::NotReady { have: 3, need: 50 }.to_string(), "3 of 50 usable frames");
    assert_eq!(
        StreamError::OutOfOrder { last: 9, got: 3 }.to_string(),
        "timestamp 3 ms is not after the last one, 9 ms"
    );
    assert_eq!(
        StreamError::InvalidMask { mask: 512 }.to_string(),
        "valid mask 512 has bits above joint 8 (at most 511)"
    );
    assert_eq!(
        StreamError::Invalid(WindowError::NonFinite { frame: 1, feature: 2 }).to_string(),
        "history is not a valid window: frame 1, feature 2: value is not finite"
    );
}

// ------------------------------------------------------------------------------ ProtocolError

struct Models {
    predictor: Box<PredictorWeights<f32>>,
    classifier: Box<ClassifierWeights<f32>>,
}

fn models() -> Models {
    Models { predictor: Box::new(PredictorWeights::zeroed(true)), classifier: Box::new(ClassifierWeights::zeroed()) }
}

/// Every rejected line: its exact error; the stream is unchanged, and the next good frame works.
#[test]
fn every_protocol_error_is_exact_and_the_next_good_line_works() {
    let m = models();
    let mut session = Box::new(Session::new(&*m.predictor, &*m.classifier, StreamConfig::DEFAULT));
    let mut t = 0u64;
    assert!(session.handle(line(t, &frame(0)).as_bytes()).is_ok());
    let n27 = zeros(27);
    let cases: Vec<(String, ProtocolError)> = vec![
        ("this is not json".into(), ProtocolError::Malformed(Json::InvalidType)),
        ("".into(), ProtocolError::Malformed(Json::EofWhileParsingValue)),
        ("{\"t\":}".into(), ProtocolError::Malformed(Json::InvalidType)),
        (r#"{"t":1,"joints":[1,2"#.into(), ProtocolError::Malformed(Json::EofWhileParsingList)),
        (r#"{"t":1,"joi"#.into(), ProtocolError::Malformed(Json::EofWhileParsingString)),
        (r#"{"t":1"#.into(), ProtocolError::Malformed(Json::EofWhileParsingObject)),
        (format!(r#"{{"t":1,"joints":[{n27}]}}{{"t":2}}"#), ProtocolError::Malformed(Json::TrailingCharacters)),
        (format!(r#"{{"t":1,"joints":[NaN,{}]}}"#, zeros(26)), ProtocolError::Malformed(Json::InvalidNumber)),
        (format!(r#"{{"t":-5,"joints":[{n27}]}}"#), ProtocolError::Malformed(Json::InvalidNumber)),
        (format!(r#"{{"t":"5","joints":[{n27}]}}"#), ProtocolError::Malformed(Json::InvalidType)),
        (format!(r#"{{"t":5,"joints":[{n27}],"valid":70000}}"#), ProtocolError::Malformed(Json::InvalidNumber)),
        ("[1,2,3]".into(), ProtocolError::Malformed(Json::InvalidType)),
        (format!(r#"{{"t":5,"joints":[{n27}],"vaild":3}}"#), ProtocolError::UnknownField),
        (format!(r#"{{"t":5,"t":6,"joints":[{n27}]}}"#), ProtocolError::DuplicateField { field: "t" }),
        (r#"{"cmd":"predict","cmd":"reset"}"#.into(), ProtocolError::DuplicateField { field: "cmd" }),
        (format!(r#"{{"joints":[{n27}]}}"#), ProtocolError::MissingField { field: "t" }),
        (r#"{"t":5}"#.into(), ProtocolError::MissingField { field: "joints" }),
        ("{}".into(), ProtocolError::MissingField { field: "t" }),
        (format!(r#"{{"t":5,"joints":[{n27}],"frames":25}}"#), ProtocolError::UnexpectedField { field: "frames" }),
        (r#"{"cmd":"predict","valid":3}"#.into(), ProtocolError::UnexpectedField { field: "valid" }),
        (r#"{"cmd":"classify","intention":1}"#.into(), ProtocolError::UnexpectedField { field: "intention" }),
        (r#"{"t":5,"joints":[]}"#.into(), ProtocolError::WrongLength { found: 0 }),
        (format!(r#"{{"t":5,"joints":[{}]}}"#, zeros(26)), ProtocolError::WrongLength { found: 26 }),
        (format!(r#"{{"t":5,"joints":[{}]}}"#, zeros(1000)), ProtocolError::WrongLength { found: 1000 }),
        (format!(r#"{{"t":5,"joints":[null,{}]}}"#, zeros(26)), ProtocolError::BadNumber { index: 0 }),
        (format!(r#"{{"t":5,"joints":[{},1e39]}}"#, zeros(26)), ProtocolError::BadNumber { index: 26 }),
        (r#"{"cmd":"dance"}"#.into(), ProtocolError::BadValue { field: "cmd", expected: "predict, classify or reset" }),
        (
            r#"{"cmd":"predict","intention":2}"#.into(),
            ProtocolError::BadValue { field: "intention", expected: "0 or 1" },
        ),
        (r#"{"cmd":"predict","frames":11}"#.into(), ProtocolError::BadValue { field: "frames", expected: "10 or 25" }),
        (
            format!(r#"{{"t":5,"joints":[{n27}],"valid":512}}"#),
            ProtocolError::Stream(StreamError::InvalidMask { mask: 512 }),
        ),
        (line(0, &frame(1)), ProtocolError::Stream(StreamError::OutOfOrder { last: 0, got: 0 })),
        (
            r#"{"cmd":"predict","intention":0}"#.into(),
            ProtocolError::Stream(StreamError::NotReady { have: 1, need: 50 }),
        ),
        (r#"{"cmd":"predict","frames":25}"#.into(), ProtocolError::Stream(StreamError::NotReady { have: 1, need: 50 })),
        (r#"{"cmd":"classify"}"#.into(), ProtocolError::Stream(StreamError::NotReady { have: 1, need: 50 })),
    ];
    for (k, (bad, error)) in cases.iter().enumerate() {
        let before = session.stream().clone();
        assert_eq!(session.handle(bad.as_bytes()).as_ref().map_err(Clone::clone).err(), Some(error.clone()), "{bad}");
        assert_eq!(session.stream(), &before, "{bad}");
        // Its reply line: the code and the detail.
        let mut reply = [0u8; REPLY_CAPACITY];
        let n = session.handle_line(bad.as_bytes(), &mut reply).unwrap();
        let expected = format!("{{\"error\":\"{}\",\"detail\":\"{}\"}}\n", error.code(), error);
        assert_eq!(std::str::from_utf8(&reply[..n]).unwrap(), expected);
        // The next good frame is accepted; undo it so that the next case sees the same stream.
        t += 33;
        let good = session.handle(line(t, &frame(k)).as_bytes());
        assert!(matches!(good, Ok(Response::Frame(p)) if p.have == 2), "after {bad}: {good:?}");
        assert_eq!(session.handle(br#"{"cmd":"reset"}"#), Ok(Response::Reset));
        t = 0;
        assert!(session.handle(line(t, &frame(0)).as_bytes()).is_ok());
    }
}

#[test]
fn an_invalid_window_has_its_own_code() {
    let error = ProtocolError::Stream(StreamError::Invalid(WindowError::NonFinite { frame: 0, feature: 1 }));
    assert_eq!(error.code(), "invalid_window");
    let mut reply = [0u8; REPLY_CAPACITY];
    let n = write_reply(&Err(error), &mut reply).unwrap();
    assert_eq!(
        std::str::from_utf8(&reply[..n]).unwrap(),
        "{\"error\":\"invalid_window\",\"detail\":\"history is not a valid window: frame 0, feature 1: value is not finite\"}\n"
    );
}

#[test]
fn an_overlong_line_is_dropped_once_and_the_next_line_works() {
    let mut lines = LineBuffer::<LINE_CAPACITY>::new();
    let long = format!("{}\n", "x".repeat(LINE_CAPACITY + 1));
    let exact = format!("{}\n", "y".repeat(LINE_CAPACITY));
    let mut out = Vec::new();
    for &b in long.as_bytes().iter().chain(exact.as_bytes()).chain(br#"{"cmd":"reset"}"#).chain(b"\n") {
        if let Some(result) = lines.push(b) {
            out.push(result.map(<[u8]>::to_vec));
        }
    }
    assert_eq!(out.len(), 3);
    assert_eq!(out[0], Err(ProtocolError::LineTooLong { limit: LINE_CAPACITY }));
    assert_eq!(out[1].as_deref(), Ok("y".repeat(LINE_CAPACITY).as_bytes()), "a line of exactly the capacity fits");
    assert_eq!(out[2].as_deref(), Ok(&br#"{"cmd":"reset"}"#[..]));
    assert_eq!(Request::parse(out[2].as_ref().unwrap()), Ok(Request::Reset));
    assert_eq!(ProtocolError::LineTooLong { limit: 1024 }.to_string(), "line longer than 1024 bytes, dropped");
}

#[test]
fn a_short_reply_buffer_is_an_error_for_every_reply() {
    let m = models();
    let mut session = Box::new(Session::new(&*m.predictor, &*m.classifier, StreamConfig::DEFAULT));
    for k in 0..FRAMES_IN {
        session.handle(line(33 * k as u64, &frame(k)).as_bytes()).unwrap();
    }
    let lines = [
        r#"{"cmd":"predict","intention":1,"frames":25}"#.to_string(),
        r#"{"cmd":"classify"}"#.to_string(),
        r#"{"cmd":"dance"}"#.to_string(),
        line(33 * 50, &frame(50)),
    ];
    for text in &lines {
        let mut reply = [0u8; REPLY_CAPACITY];
        let full = {
            let mut probe = session.clone();
            probe.handle_line(text.as_bytes(), &mut reply).unwrap()
        };
        for capacity in [0, 1, full - 1] {
            let mut probe = session.clone();
            let error = probe.handle_line(text.as_bytes(), &mut reply[..capacity]);
            assert_eq!(error, Err(intentmotion_core::protocol::ReplyTooLong { capacity }), "{text}");
        }
        assert_eq!(session.handle_line(text.as_bytes(), &mut reply[..full]), Ok(full), "{text}");
    }
    // The request is executed all the same: only its reply was lost (a caller's sizing bug,
    // impossible with `REPLY_CAPACITY` bytes).
    let mut probe = session.clone();
    let have = probe.stream().slots().count();
    let next = line(33 * 51, &frame(51));
    assert!(probe.handle_line(next.as_bytes(), &mut [0u8; 4]).is_err());
    assert_eq!(probe.stream().last_timestamp(), Some(33 * 51));
    assert_eq!(probe.stream().slots().count(), have);
    {}
    // The pipeline's prediction through `execute` is the same as through the line.
    let request = Request::parse(br#"{"cmd":"predict","intention":0}"#).unwrap();
    assert!(matches!(session.execute(request), Ok(Response::Prediction { intention: Intention::Collaborative, .. })));
}
