//! Request lines for the tests of the protocol's parts.

use crate::dims::Frame;

/// Frame `k` of a test stream: every value distinct and moving with `k`.
pub(super) fn frame(k: usize) -> Frame {
    core::array::from_fn(|f| 0.02 * k as f32 + 0.1 * f as f32 - 1.3)
}

/// The frame line `{"t":t,"joints":[…]}`.
pub(super) fn frame_line(t: u64, values: &Frame) -> String {
    let numbers: Vec<String> = values.iter().map(|v| v.to_string()).collect();
    format!(r#"{{"t":{t},"joints":[{}]}}"#, numbers.join(","))
}
