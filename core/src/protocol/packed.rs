//! Packed prediction replies (`"encoding":"packed"`): a prediction's numbers as integers of one
//! quantum, each frame's as differences from the frame before, zigzag varints, base64 — about
//! 1.4 characters a number instead of 7–16, so a 25-frame full-body prediction on every frame of
//! a 30 Hz stream fits a third of a 921,600 Bd link. The line stays one JSON object,
//! `{"packed":"BASE64","intention":I}`, so the checksum, the line buffer and any JSON reader work
//! unchanged. Both ways are here: [`write_packed`] (the device) and [`decode`] (the robot
//! computer; `no_std` too).
//!
//! # Encoding
//! For the values of the chosen joints (x, y, z each, in joint order) of each chosen frame, in
//! reply order, `V` values a frame and `R` frames:
//! 1. **Quantum**: `q = rintf(value * scale)` in `f32` (to the nearest integer, ties to even),
//!    `scale` = 10^`decimals` in the reply's unit (`"unit":"mm"`: the value × 1000); `decimals`
//!    defaults to 3 in metres and 0 in millimetres, so the default quantum is 1 mm either way
//!    ([`quantum_scale`]), and the integers are those of the whole-millimetre text reply. A value
//!    that is not finite, or whose `|q|` is 2^30 or more, is [`NOT_FINITE`] (−2^30).
//! 2. **Differences**: the first frame's `q`, then each frame's `q` minus the same value's `q` in
//!    the frame before (`i32`, wrapping; never wraps: every `q` is within ±2^30).
//! 3. **Zigzag**: `d` → `(d << 1) ^ (d >> 31)` as `u32` (0, −1, 1, −2 … → 0, 1, 2, 3 …).
//! 4. **Varint** (unsigned LEB128): 7 bits a byte, least significant first, bit 7 set on every
//!    byte but the last; 1 byte below 128, at most 5.
//! 5. **Base64**: the standard alphabet (RFC 4648 §4) with `=` padding.
//!
//! A person moves less than 64 mm between two frames at 30 Hz (1.9 m/s), so a difference of
//! whole millimetres is one byte: 25 × 27 values are about 730 bytes, 980 characters.
//!
//! ```
//! use intentmotion_core::protocol::packed::{self, NOT_FINITE};
//!
//! // Two frames of one joint, in whole millimetres: [412, -118, 1093] and [420, -118, 1092].
//! let mut q = [0i32; 6];
//! assert_eq!(packed::decode(b"uAbrAYoREAAB", 3, &mut q), Ok(6));
//! assert_eq!(q, [412, -118, 1093, 420, -118, 1092]);
//! assert_ne!(q[0], NOT_FINITE);
//! ```
//!
//! The same in Python, for a robot computer without Rust:
//! ```python
//! import base64
//! def decode(text, values_per_frame, scale=1000.0):   # scale: quanta per metre (1 mm)
//!     data, out, n, shift = base64.b64decode(text), [], 0, 0
//!     for b in data:
//!         n |= (b & 0x7F) << shift; shift += 7
//!         if b < 0x80: out.append((n >> 1) ^ -(n & 1)); n, shift = 0, 0
//!     for i in range(values_per_frame, len(out)): out[i] += out[i - values_per_frame]
//!     return [None if q == -2**30 else q / scale for q in out]
//! ```

use core::fmt;

/// The quantum of a value that is not finite or too large for the encoding: −2^30.
pub const NOT_FINITE: i32 = -(1 << 30);

/// Quanta of the reply's unit at or beyond this magnitude are [`NOT_FINITE`]: 2^30 (exact in
/// `f32`).
const LIMIT: f32 = 1_073_741_824.0;

/// The most bytes a varint of a `u32` takes.
const VARINT_MAX: usize = 5;

/// The base64 alphabet (RFC 4648 §4).
const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/// The longest packed text of `values` numbers: 5 varint bytes each, base64 (4 characters per 3
/// bytes, padded).
#[must_use]
pub const fn max_text_len(values: usize) -> usize {
    values.saturating_mul(VARINT_MAX).div_ceil(3).saturating_mul(4)
}

/// Quanta per unit value of a reply: 10^`decimals` in the reply's unit, × 1000 in millimetres;
/// `decimals` defaults to 3 in metres and 0 in millimetres (1 mm). `decimals` is at most
/// [`ReplyFormat::MAX_DECIMALS`](super::ReplyFormat::MAX_DECIMALS) (6), so the scale is at
/// most 1e9.
#[must_use]
pub fn quantum_scale(decimals: Option<u8>, millimetres: bool) -> f32 {
    let (unit, default) = if millimetres { (1000.0, 0) } else { (1.0, 3) };
    let mut scale: f32 = unit;
    for _ in 0..decimals.unwrap_or(default) {
        scale *= 10.0;
    }
    scale
}

/// The quantum of `value` at `scale` quanta per unit value: `rintf(value * scale)` (ties to
/// even, as a `{:.0}` text of the product rounds), or [`NOT_FINITE`].
#[must_use]
pub fn quantize(value: f32, scale: f32) -> i32 {
    let q = libm::rintf(value * scale);
    // `q` is an integer strictly inside ±2^30 here (NaN fails the comparison), so the conversion
    // is exact.
    if libm::fabsf(q) < LIMIT { q as i32 } else { NOT_FINITE }
}

/// Writes the packed text of `rows` (base64, no quotes) to `w`: each row's values quantized at
/// `scale` ([`quantize`]), as differences from the row before (see the [module docs](self)).
/// Every row must yield the same number of values.
///
/// # Errors
/// [`fmt::Error`] if `w` fails.
pub fn write_packed<'v, W, I, R>(w: &mut W, rows: R, scale: f32) -> fmt::Result
where
    W: fmt::Write,
    I: Iterator<Item = &'v f32>,
    R: Iterator<Item = I>,
{
    let mut out = Base64 { w, pending: [0; 3], len: 0 };
    // The quanta of the row before, by value index (a row holds at most 27 values).
    let mut before = [0i32; crate::dims::FEATURES];
    for row in rows {
        for (value, last) in row.zip(before.iter_mut()) {
            let q = quantize(*value, scale);
            out.varint(zigzag(q.wrapping_sub(*last)))?;
            *last = q;
        }
    }
    out.finish()
}

/// `d` → 0, 1, 2, 3 … for 0, −1, 1, −2 …
fn zigzag(d: i32) -> u32 {
    (d.wrapping_shl(1) ^ (d >> 31)) as u32
}

/// The inverse of [`zigzag`].
fn unzigzag(z: u32) -> i32 {
    ((z >> 1) as i32) ^ (z & 1).wrapping_neg() as i32
}

/// Bytes → base64 characters, 3 bytes at a time, to a [`fmt::Write`].
struct Base64<'w, W> {
    w: &'w mut W,
    pending: [u8; 3],
    len: usize,
}

impl<W: fmt::Write> Base64<'_, W> {
    fn varint(&mut self, mut z: u32) -> fmt::Result {
        while z >= 0x80 {
            // The low 7 bits, with the continuation bit.
            self.byte((z as u8) | 0x80)?;
            z >>= 7;
        }
        self.byte(z as u8)
    }

    fn byte(&mut self, b: u8) -> fmt::Result {
        if let Some(slot) = self.pending.get_mut(self.len) {
            *slot = b;
        }
        self.len = self.len.saturating_add(1);
        if self.len == 3 { self.flush() } else { Ok(()) }
    }

    /// The pending 1–3 bytes as 4 characters (`=` for each byte short of 3).
    fn flush(&mut self) -> fmt::Result {
        let [a, b, c] = self.pending;
        let n = u32::from_be_bytes([0, a, b, c]);
        let mut chars = [b'='; 4];
        for (k, ch) in chars.iter_mut().enumerate().take(self.len.saturating_add(1)) {
            let shift = 18u32.saturating_sub(6u32.saturating_mul(k as u32));
            *ch = ALPHABET.get((n >> shift & 63) as usize).copied().unwrap_or(b'=');
        }
        self.pending = [0; 3];
        self.len = 0;
        // Base64 characters and `=` are ASCII.
        self.w.write_str(core::str::from_utf8(&chars).map_err(|_| fmt::Error)?)
    }

    fn finish(mut self) -> fmt::Result {
        if self.len > 0 { self.flush() } else { Ok(()) }
    }
}

/// Why a packed text could not be decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum PackedError {
    /// Not base64 (RFC 4648 §4, padded): a character outside the alphabet, a length that is not
    /// a multiple of 4, or misplaced padding.
    NotBase64 {
        /// The offending character's index in the text.
        at: usize,
    },
    /// A varint longer than 5 bytes or beyond `u32`, or cut short by the end of the data.
    BadVarint {
        /// The index of the value it was to be.
        value: usize,
    },
    /// More values than `out` holds.
    TooManyValues {
        /// `out`'s length.
        capacity: usize,
    },
    /// A value outside ±2^30 (the encoder never writes one).
    OutOfRange {
        /// Its index.
        value: usize,
    },
    /// `values_per_frame` is 0, or the values do not fill whole frames.
    PartialFrame {
        /// Values decoded.
        values: usize,
    },
}

impl fmt::Display for PackedError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NotBase64 { at } => write!(f, "not padded base64 at character {at}"),
            Self::BadVarint { value } => write!(f, "value {value} is not a varint of at most 5 bytes"),
            Self::TooManyValues { capacity } => write!(f, "more than {capacity} values"),
            Self::OutOfRange { value } => write!(f, "value {value} is beyond ±2^30 quanta"),
            Self::PartialFrame { values } => write!(f, "{values} values do not make whole frames"),
        }
    }
}

impl core::error::Error for PackedError {}

/// Decodes a packed text (the reply's `"packed"` string) into `out`: the quanta of every value
/// in reply order ([`NOT_FINITE`] for a value that was not finite), `values_per_frame` a frame
/// (3 × the chosen joints). Returns the number of values. Divide by [`quantum_scale`] of the
/// command's options for the reply's unit.
///
/// # Errors
/// [`PackedError`]: the text is not base64, a varint is malformed, the values overflow `out`, do
/// not fill whole frames, or one is out of range.
pub fn decode(text: &[u8], values_per_frame: usize, out: &mut [i32]) -> Result<usize, PackedError> {
    if values_per_frame == 0 {
        return Err(PackedError::PartialFrame { values: 0 });
    }
    let mut values = 0usize;
    let mut varint = 0u32;
    let mut bits = 0u32;
    let mut push = |byte: u8, values: &mut usize| -> Result<(), PackedError> {
        let bad = PackedError::BadVarint { value: *values };
        let low = u32::from(byte & 0x7f);
        if bits >= 32 || (bits == 28 && low > 0x0f) {
            return Err(bad);
        }
        varint |= low << bits;
        if byte & 0x80 != 0 {
            bits = bits.saturating_add(7);
            return Ok(());
        }
        let delta = unzigzag(varint);
        let capacity = out.len();
        let before = values.checked_sub(values_per_frame).and_then(|k| out.get(k).copied()).unwrap_or(0);
        let q = before.wrapping_add(delta);
        if !(NOT_FINITE..-NOT_FINITE).contains(&q) {
            return Err(PackedError::OutOfRange { value: *values });
        }
        *out.get_mut(*values).ok_or(PackedError::TooManyValues { capacity })? = q;
        *values = values.saturating_add(1);
        varint = 0;
        bits = 0;
        Ok(())
    };
    if !text.len().is_multiple_of(4) {
        return Err(PackedError::NotBase64 { at: text.len() });
    }
    let quads = text.chunks_exact(4);
    let last = quads.len().saturating_sub(1);
    for (i, quad) in quads.enumerate() {
        let at = i.saturating_mul(4);
        let padding = quad.iter().rev().take_while(|&&c| c == b'=').count();
        if padding > 2 || (padding > 0 && i != last) {
            return Err(PackedError::NotBase64 { at: at.saturating_add(4_usize.saturating_sub(padding)) });
        }
        let mut n = 0u32;
        for (k, &c) in quad.iter().enumerate() {
            let sextet = match c {
                b'=' if k >= 4_usize.saturating_sub(padding) => 0,
                _ => sextet(c).ok_or(PackedError::NotBase64 { at: at.saturating_add(k) })?,
            };
            n = n << 6 | sextet;
        }
        let bytes = n.to_be_bytes();
        for &byte in bytes.get(1..4_usize.saturating_sub(padding)).unwrap_or(&[]) {
            push(byte, &mut values)?;
        }
    }
    if bits != 0 {
        return Err(PackedError::BadVarint { value: values });
    }
    if !values.is_multiple_of(values_per_frame) {
        return Err(PackedError::PartialFrame { values });
    }
    Ok(values)
}

/// A base64 character's 6 bits.
fn sextet(c: u8) -> Option<u32> {
    let v = match c {
        b'A'..=b'Z' => c.wrapping_sub(b'A'),
        b'a'..=b'z' => c.wrapping_sub(b'a').wrapping_add(26),
        b'0'..=b'9' => c.wrapping_sub(b'0').wrapping_add(52),
        b'+' => 62,
        b'/' => 63,
        _ => return None,
    };
    Some(u32::from(v))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn packed(rows: &[&[f32]], scale: f32) -> String {
        let mut s = String::new();
        write_packed(&mut s, rows.iter().map(|r| r.iter()), scale).unwrap();
        s
    }

    #[test]
    fn the_documented_example_is_what_the_encoder_writes() {
        let rows: [&[f32]; 2] = [&[0.412, -0.118, 1.093], &[0.420, -0.118, 1.092]];
        assert_eq!(packed(&rows, 1000.0), "uAbrAYoREAAB");
        // 412 → zigzag 824 → 0xb8 0x06; −118 → 235 → 0xeb 0x01; 1093 → 2186 → 0x8a 0x11;
        // then the differences 8, 0, −1 → 16, 0, 1.
        let bytes = [0xb8u8, 0x06, 0xeb, 0x01, 0x8a, 0x11, 0x10, 0x00, 0x01];
        let mut q = [0; 6];
        assert_eq!(decode(b"uAbrAYoREAAB", 3, &mut q), Ok(6));
        assert_eq!(q, [412, -118, 1093, 420, -118, 1092]);
        assert_eq!(bytes.len(), 9, "9 bytes are 12 characters without padding");
    }

    #[test]
    fn zigzag_round_trips_at_the_edges() {
        for d in [0, -1, 1, -2, 63, -64, 64, i32::MAX, i32::MIN, NOT_FINITE, -NOT_FINITE - 1] {
            assert_eq!(unzigzag(zigzag(d)), d);
        }
        assert_eq!([0, -1, 1, -2].map(zigzag), [0, 1, 2, 3]);
    }

    #[test]
    fn quanta_default_to_millimetres_and_mark_what_is_not_finite() {
        assert_eq!(quantum_scale(None, false), 1000.0);
        assert_eq!(quantum_scale(None, true), 1000.0);
        assert_eq!(quantum_scale(Some(0), false), 1.0);
        assert_eq!(quantum_scale(Some(1), true), 10_000.0);
        assert_eq!(quantum_scale(Some(6), true), 1e9);
        // Ties to even, as `{:.0}` writes them.
        for v in [2.5f32, 3.5, -2.5, -0.5, 0.49999997, 1e7 + 1.0] {
            assert_eq!(quantize(v, 1.0).to_string(), format!("{v:.0}").replace("-0", "0"), "{v}");
        }
        assert_eq!([2.5f32, 3.5, -2.5].map(|v| quantize(v, 1.0)), [2, 4, -2]);
        assert_eq!(quantize(-0.0004, 1000.0), 0);
        for v in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 1.1e6, -1.1e6] {
            assert_eq!(quantize(v, 1000.0), NOT_FINITE, "{v}");
        }
        // The f32 just below 2^30 (2^30 − 64) is kept, 2^30 is not.
        assert_eq!(quantize(1_073_741_760.0, 1.0), 1_073_741_760);
        assert_eq!(quantize(-1_073_741_760.0, 1.0), -1_073_741_760);
        assert_eq!(quantize(1_073_741_824.0, 1.0), NOT_FINITE);
    }

    /// Every pattern of extremes (both sentinels, the largest quanta, tiny steps) round-trips,
    /// for every padding length, and the text is never longer than [`max_text_len`].
    #[test]
    fn extremes_round_trip_through_the_text() {
        let specials = [0.0, -0.0, 1.0, -1.0, 1.07e6, -1.07e6, f32::NAN, 2e6, 0.0004, -20.0, 20.0, 0.0632];
        for values in 1..=9 {
            for frames in 1..=4usize {
                let rows: Vec<Vec<f32>> = (0..frames)
                    .map(|r| (0..values).map(|v| specials[(r * 7 + v * 5) % specials.len()]).collect())
                    .collect();
                let refs: Vec<&[f32]> = rows.iter().map(Vec::as_slice).collect();
                let text = packed(&refs, 1000.0);
                assert!(text.len() <= max_text_len(values * frames), "{text}");
                let mut q = vec![0; values * frames];
                assert_eq!(decode(text.as_bytes(), values, &mut q), Ok(values * frames), "{text}");
                let want: Vec<i32> = rows.iter().flatten().map(|&v| quantize(v, 1000.0)).collect();
                assert_eq!(q, want);
            }
        }
        let worst: Vec<f32> = (0..27 * 25).map(|k| if k % 2 == 0 { 1.07e6 } else { -1.07e6 }).collect();
        let rows: Vec<&[f32]> = worst.chunks(27).collect();
        assert!(packed(&rows, 1000.0).len() <= max_text_len(27 * 25));
    }

    #[test]
    fn malformed_texts_are_refused() {
        let mut q = [0; 6];
        assert_eq!(decode(b"uAbrAYoREC", 3, &mut q), Err(PackedError::NotBase64 { at: 10 }));
        assert_eq!(decode(b"uAbrAYoREA!B", 3, &mut q), Err(PackedError::NotBase64 { at: 10 }));
        assert_eq!(decode(b"uA==AYoRECAB", 3, &mut q), Err(PackedError::NotBase64 { at: 2 }));
        assert_eq!(decode(b"u=AA", 1, &mut q), Err(PackedError::NotBase64 { at: 1 }), "padding only at the end");
        assert_eq!(decode(b"uAbrAYoREAAB", 3, &mut q[..5]), Err(PackedError::TooManyValues { capacity: 5 }));
        assert_eq!(decode(b"uAbrAYoREAAB", 4, &mut q), Err(PackedError::PartialFrame { values: 6 }));
        assert_eq!(decode(b"uAbrAYoREAAB", 0, &mut q), Err(PackedError::PartialFrame { values: 0 }));
        // A varint cut short: 0xb8 alone ("uA==").
        assert_eq!(decode(b"uA==", 1, &mut q), Err(PackedError::BadVarint { value: 0 }));
        // Six continuation bytes, and a fifth byte beyond u32.
        let mut long = String::new();
        let mut b64 = Base64 { w: &mut long, pending: [0; 3], len: 0 };
        for b in [0xff, 0xff, 0xff, 0xff, 0x7f, 0x00] {
            b64.byte(b).unwrap();
        }
        b64.finish().unwrap();
        assert_eq!(decode(long.as_bytes(), 1, &mut q), Err(PackedError::BadVarint { value: 0 }));
        // 2^30 itself (zigzag 2^31) is beyond the range.
        let mut over = String::new();
        let mut b64 = Base64 { w: &mut over, pending: [0; 3], len: 0 };
        b64.varint(1 << 31).unwrap();
        b64.finish().unwrap();
        assert_eq!(decode(over.as_bytes(), 1, &mut q), Err(PackedError::OutOfRange { value: 0 }));
        // u32::MAX is a varint (its fifth byte 0x0f is the largest allowed), beyond the range.
        let mut widest = String::new();
        let mut b64 = Base64 { w: &mut widest, pending: [0; 3], len: 0 };
        b64.varint(u32::MAX).unwrap();
        b64.finish().unwrap();
        assert_eq!(decode(widest.as_bytes(), 1, &mut q), Err(PackedError::OutOfRange { value: 0 }));
        assert_eq!(decode(b"", 3, &mut q), Ok(0), "no frames");
        for e in [PackedError::NotBase64 { at: 1 }, PackedError::OutOfRange { value: 2 }] {
            assert!(!e.to_string().is_empty());
        }
    }
}
