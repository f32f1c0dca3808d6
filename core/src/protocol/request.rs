//! Request lines: the fields of a message, checked into a [`Request`] (the wire format is in the
//! [module docs](super)).

use core::fmt;

use serde::de::{self as serde_de, Deserialize, DeserializeSeed, Deserializer, MapAccess, SeqAccess, Visitor};

use super::{ProtocolError, ReplyFormat};
use crate::dims::{FEATURES, Frame, ROLLOUT_FRAMES};
use crate::stream::ALL_JOINTS;
use crate::window::{Intention, check_values};

/// One parsed request line.
#[derive(Clone, Debug, PartialEq)]
pub enum Request {
    /// A tracker frame.
    Frame {
        /// Milliseconds.
        timestamp: u64,
        /// `[27]` metres.
        joints: Frame,
        /// Tracked joints, bit `j` = joint `j`.
        valid: u16,
        /// The robot's end effector in this frame (metres, the joints' frame), if sent.
        end_effector: Option<[f32; 3]>,
    },
    /// A command that reads the current window.
    Query(Query),
    /// Forget all frames.
    Reset,
}

/// A command answered from the current window (an error while fewer than 50 frames are usable).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Query {
    /// Predict the next frames.
    Predict {
        /// The intention to condition on; `None`: let the classifier decide.
        intention: Option<Intention>,
        /// 25 frames (3 forwards) instead of 10.
        rollout: bool,
        /// Which of the predicted numbers the reply holds, and how they are written.
        format: ReplyFormat,
    },
    /// Classify the intention.
    Classify,
}

impl Request {
    /// Parses one line (without its newline; trailing whitespace is fine).
    ///
    /// # Errors
    /// Every [`ProtocolError`] but `LineTooLong` and `Stream`.
    pub fn parse(line: &[u8]) -> Result<Self, ProtocolError> {
        let (message, _) = serde_json_core::from_slice::<Message<'_>>(line).map_err(ProtocolError::Malformed)?;
        message.into_request()
    }
}

/// The fields of any message, as found in the line.
#[derive(Default)]
struct Message<'a> {
    t: Option<u64>,
    joints: Option<Numbers<FEATURES>>,
    valid: Option<u16>,
    ee: Option<Numbers<FEATURES>>,
    cmd: Option<&'a str>,
    intention: Option<u64>,
    frames: Option<u64>,
    decimals: Option<u64>,
    unit: Option<&'a str>,
    encoding: Option<&'a str>,
    select: Option<u64>,
    horizons: Option<Horizons>,
    unknown: bool,
    duplicate: Option<&'static str>,
}

impl Message<'_> {
    fn into_request(self) -> Result<Request, ProtocolError> {
        if self.unknown {
            return Err(ProtocolError::UnknownField);
        }
        if let Some(field) = self.duplicate {
            return Err(ProtocolError::DuplicateField { field });
        }
        let frame_fields = [
            ("t", self.t.is_some()),
            ("joints", self.joints.is_some()),
            ("valid", self.valid.is_some()),
            ("ee", self.ee.is_some()),
        ];
        let predict_fields = [
            ("intention", self.intention.is_some()),
            ("frames", self.frames.is_some()),
            ("decimals", self.decimals.is_some()),
            ("unit", self.unit.is_some()),
            ("encoding", self.encoding.is_some()),
            ("select", self.select.is_some()),
            ("horizons", self.horizons.is_some()),
        ];
        let Some(cmd) = self.cmd else {
            reject_present(&predict_fields)?;
            let timestamp = self.t.ok_or(ProtocolError::MissingField { field: "t" })?;
            let joints = self.joints.ok_or(ProtocolError::MissingField { field: "joints" })?.checked()?;
            let end_effector = self.ee.map(Numbers::point).transpose()?;
            return Ok(Request::Frame { timestamp, joints, valid: self.valid.unwrap_or(ALL_JOINTS), end_effector });
        };
        reject_present(&frame_fields)?;
        match cmd {
            "predict" => {
                let intention = self
                    .intention
                    .map(|label| {
                        usize::try_from(label)
                            .ok()
                            .and_then(Intention::from_label)
                            .ok_or(ProtocolError::BadValue { field: "intention", expected: "0 or 1" })
                    })
                    .transpose()?;
                let rollout = match self.frames {
                    None | Some(10) => false,
                    Some(25) => true,
                    Some(_) => return Err(ProtocolError::BadValue { field: "frames", expected: "10 or 25" }),
                };
                let format =
                    reply_format(self.decimals, self.unit, self.encoding, self.select, self.horizons, rollout)?;
                Ok(Request::Query(Query::Predict { intention, rollout, format }))
            }
            "classify" | "reset" => {
                reject_present(&predict_fields)?;
                Ok(if cmd == "reset" { Request::Reset } else { Request::Query(Query::Classify) })
            }
            _ => Err(ProtocolError::BadValue { field: "cmd", expected: "predict, classify or reset" }),
        }
    }
}

/// The predict command's `decimals`, `unit`, `encoding`, `select` and `horizons`, checked
/// (`horizons` against the frames asked for: 25 if `rollout`, else 10).
fn reply_format(
    decimals: Option<u64>,
    unit: Option<&str>,
    encoding: Option<&str>,
    select: Option<u64>,
    horizons: Option<Horizons>,
    rollout: bool,
) -> Result<ReplyFormat, ProtocolError> {
    let decimals = decimals
        .map(|d| {
            u8::try_from(d)
                .ok()
                .filter(|d| *d <= ReplyFormat::MAX_DECIMALS)
                .ok_or(ProtocolError::BadValue { field: "decimals", expected: "0 to 6" })
        })
        .transpose()?;
    let joints = match select {
        None => ALL_JOINTS,
        Some(mask) => u16::try_from(mask)
            .ok()
            .filter(|m| (1..=ALL_JOINTS).contains(m))
            .ok_or(ProtocolError::BadValue { field: "select", expected: "a joint mask from 1 to 511" })?,
    };
    let frames = if rollout { ROLLOUT_FRAMES } else { crate::dims::FRAMES_OUT };
    let horizons = match horizons {
        None => ReplyFormat::ALL_HORIZONS,
        Some(Horizons { mask, ordered: true }) if mask != 0 && mask.checked_shr(frames as u32) == Some(0) => mask,
        Some(_) => {
            return Err(ProtocolError::BadValue {
                field: "horizons",
                expected: "increasing frame numbers from 1 to the frames predicted",
            });
        }
    };
    let millimetres = match unit {
        None | Some("m") => false,
        Some("mm") => true,
        Some(_) => return Err(ProtocolError::BadValue { field: "unit", expected: "m or mm" }),
    };
    let packed = match encoding {
        None | Some("text") => false,
        Some("packed") => true,
        Some(_) => return Err(ProtocolError::BadValue { field: "encoding", expected: "text or packed" }),
    };
    Ok(ReplyFormat { decimals, millimetres, joints, horizons, packed })
}

/// The first present field of `fields` as [`ProtocolError::UnexpectedField`].
fn reject_present(fields: &[(&'static str, bool)]) -> Result<(), ProtocolError> {
    match fields.iter().find(|(_, present)| *present) {
        Some(&(field, _)) => Err(ProtocolError::UnexpectedField { field }),
        None => Ok(()),
    }
}

/// A numeric array (`joints`, and `ee` too: one reader for both keeps the firmware's flash
/// smaller than two would): its first `N` values, and how many there were.
struct Numbers<const N: usize> {
    values: [f32; N],
    count: usize,
}

impl Numbers<FEATURES> {
    /// The 27 joint values, all finite.
    fn checked(self) -> Result<Frame, ProtocolError> {
        if self.count != FEATURES {
            return Err(ProtocolError::WrongLength { found: self.count });
        }
        match self.values.iter().position(|v| !v.is_finite()) {
            Some(index) => Err(ProtocolError::BadNumber { index }),
            None => Ok(self.values),
        }
    }

    /// The end effector: 3 numbers within ±[`PLAUSIBLE_LIMIT_M`](crate::PLAUSIBLE_LIMIT_M) (a robot always knows where
    /// its hand is, so an implausible value is an error, not a dropped measurement).
    fn point(self) -> Result<[f32; 3], ProtocolError> {
        match self.values.first_chunk::<3>() {
            Some(&point) if self.count == 3 && check_values(&point).is_ok() => Ok(point),
            _ => Err(ProtocolError::BadValue { field: "ee", expected: "3 numbers within ±20 m" }),
        }
    }
}

impl<'de, const N: usize> Deserialize<'de> for Numbers<N> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct NumbersVisitor<const N: usize>;
        impl<'de, const N: usize> Visitor<'de> for NumbersVisitor<N> {
            type Value = Numbers<N>;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an array of numbers")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Numbers<N>, A::Error> {
                let mut numbers = Numbers { values: [0.0; N], count: 0 };
                while let Some(value) = seq.next_element::<f32>()? {
                    if let Some(slot) = numbers.values.get_mut(numbers.count) {
                        *slot = value;
                    }
                    numbers.count = numbers.count.saturating_add(1);
                }
                Ok(numbers)
            }
        }
        deserializer.deserialize_seq(NumbersVisitor::<N>)
    }
}

/// The `horizons` array: the frame numbers given (bit `n - 1` = frame `n`), and whether they
/// were strictly increasing numbers from 1 to 25.
struct Horizons {
    mask: u32,
    ordered: bool,
}

impl<'de> Deserialize<'de> for Horizons {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct HorizonsVisitor;
        impl<'de> Visitor<'de> for HorizonsVisitor {
            type Value = Horizons;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an array of frame numbers")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Horizons, A::Error> {
                let (mut horizons, mut last) = (Horizons { mask: 0, ordered: true }, 0);
                while let Some(n) = seq.next_element::<u64>()? {
                    // 1..=25 and above the last one.
                    let bit = (n > last && n <= ROLLOUT_FRAMES as u64)
                        .then(|| u32::try_from(n).ok()?.checked_sub(1).and_then(|i| 1u32.checked_shl(i)))
                        .flatten();
                    match bit {
                        Some(bit) => {
                            horizons.mask |= bit;
                            last = n;
                        }
                        None => horizons.ordered = false,
                    }
                }
                Ok(horizons)
            }
        }
        deserializer.deserialize_seq(HorizonsVisitor)
    }
}

impl<'de> Deserialize<'de> for Message<'de> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct MessageVisitor;
        impl<'de> Visitor<'de> for MessageVisitor {
            type Value = Message<'de>;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a message object")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Message<'de>, A::Error> {
                let mut m = Message::default();
                while let Some(key) = map.next_key::<&'de str>()? {
                    match key {
                        "t" => put(&mut m.t, map.next_value()?, "t", &mut m.duplicate),
                        "joints" => put(&mut m.joints, map.next_value()?, "joints", &mut m.duplicate),
                        "valid" => put(&mut m.valid, map.next_value()?, "valid", &mut m.duplicate),
                        "ee" => put(&mut m.ee, map.next_value()?, "ee", &mut m.duplicate),
                        "cmd" => put(&mut m.cmd, map.next_value()?, "cmd", &mut m.duplicate),
                        "intention" => put(&mut m.intention, map.next_value()?, "intention", &mut m.duplicate),
                        "frames" => put(&mut m.frames, map.next_value()?, "frames", &mut m.duplicate),
                        "decimals" => put(&mut m.decimals, map.next_value()?, "decimals", &mut m.duplicate),
                        "unit" => put(&mut m.unit, map.next_value()?, "unit", &mut m.duplicate),
                        "encoding" => put(&mut m.encoding, map.next_value()?, "encoding", &mut m.duplicate),
                        "select" => put(&mut m.select, map.next_value()?, "select", &mut m.duplicate),
                        "horizons" => put(&mut m.horizons, map.next_value()?, "horizons", &mut m.duplicate),
                        _ => {
                            map.next_value_seed(Skip { depth: 0 })?;
                            m.unknown = true;
                        }
                    }
                }
                Ok(m)
            }
        }
        deserializer.deserialize_map(MessageVisitor)
    }
}

/// Arrays and objects nested deeper than this inside an unknown field's value make the line
/// `malformed`. Skipping a value recurses once per level; without a bound a 1 KB line of `[`
/// would take tens of KB of stack (x86-64 release: > 32 KB for 500 levels), beyond what a
/// microcontroller has.
pub const MAX_SKIP_DEPTH: usize = 8;

/// Skips one JSON value of an unknown field, at most [`MAX_SKIP_DEPTH`] levels deep
/// (serde's `IgnoredAny` has no bound).
#[derive(Clone, Copy)]
struct Skip {
    depth: usize,
}

impl Skip {
    fn nested<E: serde_de::Error>(self) -> Result<Self, E> {
        match self.depth.checked_add(1) {
            Some(depth) if depth <= MAX_SKIP_DEPTH => Ok(Self { depth }),
            _ => Err(E::custom("an unknown field's value nests too deep")),
        }
    }
}

impl<'de> DeserializeSeed<'de> for Skip {
    type Value = ();
    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<(), D::Error> {
        deserializer.deserialize_ignored_any(self)
    }
}

impl<'de> Visitor<'de> for Skip {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("any value")
    }
    fn visit_unit<E: serde_de::Error>(self) -> Result<(), E> {
        Ok(())
    }
    fn visit_bool<E: serde_de::Error>(self, _: bool) -> Result<(), E> {
        Ok(())
    }
    fn visit_i64<E: serde_de::Error>(self, _: i64) -> Result<(), E> {
        Ok(())
    }
    fn visit_u64<E: serde_de::Error>(self, _: u64) -> Result<(), E> {
        Ok(())
    }
    fn visit_f64<E: serde_de::Error>(self, _: f64) -> Result<(), E> {
        Ok(())
    }
    fn visit_str<E: serde_de::Error>(self, _: &str) -> Result<(), E> {
        Ok(())
    }
    fn visit_none<E: serde_de::Error>(self) -> Result<(), E> {
        Ok(())
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        let inner = self.nested()?;
        while seq.next_element_seed(inner)?.is_some() {}
        Ok(())
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
        let inner = self.nested()?;
        while map.next_key_seed(inner)?.is_some() {
            map.next_value_seed(inner)?;
        }
        Ok(())
    }
}

/// Stores a field's value, remembering the first field that came twice.
fn put<T>(slot: &mut Option<T>, value: T, field: &'static str, duplicate: &mut Option<&'static str>) {
    if slot.replace(value).is_some() {
        duplicate.get_or_insert(field);
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_lines::{frame, frame_line};
    use super::*;

    fn predict(intention: Option<Intention>, rollout: bool) -> Request {
        Request::Query(Query::Predict { intention, rollout, format: ReplyFormat::FULL })
    }

    #[test]
    fn parses_every_request_kind() {
        let f = frame(3);
        assert_eq!(
            Request::parse(frame_line(7, &f).as_bytes()),
            Ok(Request::Frame { timestamp: 7, joints: f, valid: ALL_JOINTS, end_effector: None })
        );
        let with_ee = frame_line(7, &f).replace('}', r#","ee":[0.5,-1,1.25]}"#);
        assert_eq!(
            Request::parse(with_ee.as_bytes()),
            Ok(Request::Frame { timestamp: 7, joints: f, valid: ALL_JOINTS, end_effector: Some([0.5, -1.0, 1.25]) })
        );
        let spaced = format!(" {{ \"valid\" : 3 ,\"joints\":[{}], \"t\":1 }}\r\n", ["0"; 27].join(" , "));
        assert_eq!(
            Request::parse(spaced.as_bytes()),
            Ok(Request::Frame { timestamp: 1, joints: [0.0; 27], valid: 3, end_effector: None })
        );
        let cases: [(&str, Request); 6] = [
            (r#"{"cmd":"predict","intention":1}"#, predict(Some(Intention::NonCollaborative), false)),
            (r#"{"intention":0,"cmd":"predict","frames":25}"#, predict(Some(Intention::Collaborative), true)),
            (r#"{"cmd":"predict"}"#, predict(None, false)),
            (r#"{"cmd":"predict","frames":10}"#, predict(None, false)),
            (r#"{"cmd":"classify"}"#, Request::Query(Query::Classify)),
            (r#"{"cmd":"reset"}"#, Request::Reset),
        ];
        for (line, expected) in cases {
            assert_eq!(Request::parse(line.as_bytes()), Ok(expected), "{line}");
        }
    }

    #[test]
    fn parses_the_reply_options() {
        let format = |line: &str| {
            match Request::parse(line.as_bytes()) {
                Ok(Request::Query(Query::Predict { format, .. })) => Some(format),
                _ => None,
            }
            .unwrap()
        };
        let all = ReplyFormat::FULL;
        assert_eq!(format(r#"{"cmd":"predict","decimals":3}"#), ReplyFormat { decimals: Some(3), ..all });
        assert_eq!(format(r#"{"cmd":"predict","decimals":0}"#), ReplyFormat { decimals: Some(0), ..all });
        assert_eq!(format(r#"{"cmd":"predict","select":64}"#), ReplyFormat { joints: 64, ..all });
        assert_eq!(format(r#"{"cmd":"predict","select":511}"#), all);
        assert_eq!(format(r#"{"cmd":"predict","unit":"m"}"#), all);
        assert_eq!(format(r#"{"cmd":"predict","unit":"mm"}"#), ReplyFormat { millimetres: true, ..all });
        assert_eq!(format(r#"{"cmd":"predict","encoding":"text"}"#), all);
        assert_eq!(format(r#"{"cmd":"predict","encoding":"packed"}"#), ReplyFormat { packed: true, ..all });
        assert_eq!(
            format(r#"{"encoding":"packed","cmd":"predict","unit":"mm","decimals":1}"#),
            ReplyFormat { packed: true, millimetres: true, decimals: Some(1), ..all }
        );
        let every5 = (1 << 4) | (1 << 9) | (1 << 14) | (1 << 19) | (1 << 24);
        assert_eq!(
            format(r#"{"horizons":[5,10,15,20,25],"select":1,"frames":25,"cmd":"predict","decimals":6}"#),
            ReplyFormat { decimals: Some(6), joints: 1, horizons: every5, ..all }
        );
        assert_eq!(format(r#"{"cmd":"predict","horizons":[1,10]}"#), ReplyFormat { horizons: 1 | 1 << 9, ..all });
        let all25 = format(&format!(
            r#"{{"cmd":"predict","frames":25,"horizons":[{}]}}"#,
            (1..=25).map(|n| n.to_string()).collect::<Vec<_>>().join(",")
        ));
        assert_eq!(all25, all);
    }

    #[test]
    fn bad_reply_options_are_rejected() {
        let error = |s: &str| Request::parse(s.as_bytes()).unwrap_err();
        let bad = |field: &'static str, expected: &'static str| ProtocolError::BadValue { field, expected };
        let decimals = bad("decimals", "0 to 6");
        let select = bad("select", "a joint mask from 1 to 511");
        let horizons = bad("horizons", "increasing frame numbers from 1 to the frames predicted");
        let cases = [
            (r#"{"cmd":"predict","decimals":7}"#, decimals.clone()),
            (r#"{"cmd":"predict","decimals":300}"#, decimals),
            (r#"{"cmd":"predict","select":0}"#, select.clone()),
            (r#"{"cmd":"predict","select":512}"#, select.clone()),
            (r#"{"cmd":"predict","select":70000}"#, select),
            (r#"{"cmd":"predict","horizons":[]}"#, horizons.clone()),
            (r#"{"cmd":"predict","horizons":[0]}"#, horizons.clone()),
            (r#"{"cmd":"predict","horizons":[5,5]}"#, horizons.clone()),
            (r#"{"cmd":"predict","horizons":[10,5]}"#, horizons.clone()),
            (r#"{"cmd":"predict","horizons":[11]}"#, horizons.clone()),
            (r#"{"cmd":"predict","frames":25,"horizons":[26]}"#, horizons.clone()),
            (r#"{"cmd":"predict","frames":25,"horizons":[1,99999999999999]}"#, horizons),
            (r#"{"cmd":"classify","decimals":3}"#, ProtocolError::UnexpectedField { field: "decimals" }),
            (r#"{"cmd":"predict","unit":"cm"}"#, bad("unit", "m or mm")),
            (r#"{"cmd":"reset","unit":"mm"}"#, ProtocolError::UnexpectedField { field: "unit" }),
            (r#"{"cmd":"reset","select":64}"#, ProtocolError::UnexpectedField { field: "select" }),
            (r#"{"cmd":"predict","encoding":"binary"}"#, bad("encoding", "text or packed")),
            (r#"{"cmd":"classify","encoding":"packed"}"#, ProtocolError::UnexpectedField { field: "encoding" }),
            (
                r#"{"cmd":"predict","encoding":"packed","encoding":"text"}"#,
                ProtocolError::DuplicateField { field: "encoding" },
            ),
            (r#"{"cmd":"predict","select":64,"select":1}"#, ProtocolError::DuplicateField { field: "select" }),
        ];
        for (line, expected) in cases {
            assert_eq!(error(line), expected, "{line}");
        }
        let frame = frame_line(7, &frame(3)).replace('}', r#","horizons":[5]}"#);
        assert_eq!(error(&frame), ProtocolError::UnexpectedField { field: "horizons" });
        for line in [
            r#"{"cmd":"predict","decimals":-1}"#,
            r#"{"cmd":"predict","decimals":"3"}"#,
            r#"{"cmd":"predict","horizons":5}"#,
            r#"{"cmd":"predict","horizons":[1.5]}"#,
            r#"{"cmd":"predict","select":[6]}"#,
            r#"{"cmd":"predict","unit":1000}"#,
            r#"{"cmd":"predict","encoding":true}"#,
        ] {
            assert!(matches!(error(line), ProtocolError::Malformed(_)), "{line}");
        }
    }

    #[test]
    fn parse_errors_name_the_problem() {
        let line = |s: &str| Request::parse(s.as_bytes()).unwrap_err();
        assert_eq!(line(r#"{"t":1,"joints":[1,2]}"#), ProtocolError::WrongLength { found: 2 });
        assert_eq!(
            line(&format!(r#"{{"t":1,"joints":[{}1e39]}}"#, "0,".repeat(26))),
            ProtocolError::BadNumber { index: 26 }
        );
        assert_eq!(
            line(r#"{"t":1,"joints":[1,2"#),
            ProtocolError::Malformed(serde_json_core::de::Error::EofWhileParsingList)
        );
        assert_eq!(line(r#"{"cmd":"predict","cmd":"reset"}"#), ProtocolError::DuplicateField { field: "cmd" });
    }

    #[test]
    fn unknown_fields_are_skipped_with_bounded_nesting() {
        let nested = |depth: usize| format!("{{\"x\":{}{}}}", "[".repeat(depth), "]".repeat(depth));
        assert_eq!(Request::parse(br#"{"x":1}"#), Err(ProtocolError::UnknownField));
        for depth in 1..=MAX_SKIP_DEPTH {
            assert_eq!(Request::parse(nested(depth).as_bytes()), Err(ProtocolError::UnknownField), "{depth}");
        }
        let too_deep = ProtocolError::Malformed(serde_json_core::de::Error::CustomError);
        // 509 levels fit in one 1024-byte line: they must not recurse 509 times.
        for depth in [MAX_SKIP_DEPTH + 1, 509, 100_000] {
            assert_eq!(Request::parse(nested(depth).as_bytes()), Err(too_deep.clone()), "{depth}");
        }
        let objects = format!("{{\"x\":{}1{}}}", "{\"a\":".repeat(MAX_SKIP_DEPTH + 1), "}".repeat(MAX_SKIP_DEPTH + 1));
        assert_eq!(Request::parse(objects.as_bytes()), Err(too_deep));
        let mixed = r#"{"cmd":"reset","x":{"a":[1,-2.5e3,"s",true,null,{"b":[]}]}}"#;
        assert_eq!(Request::parse(mixed.as_bytes()), Err(ProtocolError::UnknownField));
        // A skipped value must still be well-formed JSON.
        assert!(matches!(Request::parse(br#"{"x":[1,}"#), Err(ProtocolError::Malformed(_))));
        assert_eq!(Request::parse(br#"{"cmd":"reset"}"#), Ok(Request::Reset));
    }
}
