//! Optional line checksums, NMEA style: a line may end in `*` and 8 hex digits, the CRC-32
//! (`crc`) of the bytes before the `*`. A damaged checksummed line is refused
//! (`bad_checksum`) instead of being answered as the different, still valid line it may have
//! become (a digit changed into another digit), and the reply to a checksummed line carries a
//! checksum of its own, so the host can refuse a damaged reply too. CRC-32 detects every change
//! of up to 32 consecutive bits and every odd number of flipped bits.
//!
//! ```
//! use intentmotion_core::protocol::checksum;
//!
//! let line = br#"{"cmd":"reset"}*c6e6486e"#;
//! assert_eq!(checksum::verified(line), Ok(&br#"{"cmd":"reset"}"#[..]));
//! assert!(checksum::verified(br#"{"cmd":"rezet"}*c6e6486e"#).is_err());
//! assert_eq!(checksum::verified(br#"{"cmd":"reset"}"#), Ok(&br#"{"cmd":"reset"}"#[..])); // none: as it is
//! ```

use core::fmt::{self, Write as _};

use super::ProtocolError;
use super::slice_writer::{ReplyTooLong, SliceWriter};
use crate::crc::Crc32;

/// Bytes of a checksum: `*` and 8 hex digits.
pub const CHECKSUM_LEN: usize = 9;

/// A line's checksum as it follows the line: its `Display` is `*` and the CRC-32 in 8
/// lower-case hex digits (the one place that text is written).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Checksum(pub u32);

impl Checksum {
    /// The checksum of the line `bytes` (without its newline).
    pub fn of(bytes: &[u8]) -> Self {
        Self(crate::crc::crc32(bytes))
    }
}

impl fmt::Display for Checksum {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "*{:08x}", self.0)
    }
}

/// The checksum's 8 hex digits of `line`'s end, if it ends in `*` and 8 hex digits.
fn suffix(line: &[u8]) -> Option<(&[u8], u32)> {
    let split = line.len().checked_sub(CHECKSUM_LEN)?;
    let (body, tail) = line.split_at_checked(split)?;
    let (&star, digits) = tail.split_first()?;
    if star != b'*' || !digits.iter().all(u8::is_ascii_hexdigit) {
        return None;
    }
    let text = core::str::from_utf8(digits).ok()?;
    Some((body, u32::from_str_radix(text, 16).ok()?))
}

/// Whether `line` carries a checksum (whether or not it is right).
pub fn present(line: &[u8]) -> bool {
    suffix(line).is_some()
}

/// `line` without its checksum, which must be right; a line without one, as it is.
///
/// # Errors
/// [`ProtocolError::BadChecksum`] if the checksum is not the CRC-32 of the bytes before it.
pub fn verified(line: &[u8]) -> Result<&[u8], ProtocolError> {
    match suffix(line) {
        None => Ok(line),
        Some((body, sent)) => {
            let computed = crate::crc::crc32(body);
            if computed == sent { Ok(body) } else { Err(ProtocolError::BadChecksum { sent, computed }) }
        }
    }
}

/// Appends the checksum to the reply line `reply[..len]` (ending in `\n`): the same line with
/// `*hhhhhhhh` before its newline. Returns the new length.
///
/// # Errors
/// [`ReplyTooLong`] if `reply` has no room for the 9 bytes (or `reply[..len]` is not a line).
pub fn seal(reply: &mut [u8], len: usize) -> Result<usize, ReplyTooLong> {
    let too_long = ReplyTooLong { capacity: reply.len() };
    let body = len.checked_sub(1).ok_or(too_long)?;
    let end = len.checked_add(CHECKSUM_LEN).ok_or(too_long)?;
    if reply.get(body) != Some(&b'\n') {
        return Err(too_long);
    }
    let checksum = Checksum::of(reply.get(..body).ok_or(too_long)?);
    let mut tail = SliceWriter { buf: reply.get_mut(body..end).ok_or(too_long)?, len: 0 };
    writeln!(tail, "{checksum}").map_err(|_| too_long)?;
    Ok(end)
}

/// A [`fmt::Write`] that seals every line written through it: it passes the bytes on and writes
/// `*hhhhhhhh` (the CRC-32 of the line) before each `\n`. Replies hold no other newline, so
/// `write_reply_to(result, scratch, &mut Sealed::new(uart))` sends what [`seal`] makes of
/// `write_reply`'s line.
#[derive(Debug)]
pub struct Sealed<W> {
    out: W,
    crc: Crc32,
}

impl<W: fmt::Write> Sealed<W> {
    /// Seals the lines written to `out`.
    pub const fn new(out: W) -> Self {
        Self { out, crc: Crc32::new() }
    }

    /// Writes `*hhhhhhhh\n` for a line whose CRC is `crc`, and starts the next line.
    fn close(&mut self, crc: u32) -> fmt::Result {
        self.crc = Crc32::new();
        writeln!(self.out, "{}", Checksum(crc))
    }
}

impl<W: fmt::Write> fmt::Write for Sealed<W> {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let mut rest = s;
        while let Some((line, after)) = rest.split_once('\n') {
            self.out.write_str(line)?;
            let crc = self.crc.update(line.as_bytes()).finish();
            self.close(crc)?;
            rest = after;
        }
        self.crc = self.crc.update(rest.as_bytes());
        self.out.write_str(rest)
    }
}

#[cfg(test)]
mod tests {
    use super::super::{REPLY_CAPACITY, SHORT_REPLY_CAPACITY, write_reply, write_reply_to};
    use super::*;
    use crate::protocol::Response;

    fn sealed_line(body: &[u8]) -> Vec<u8> {
        let mut line = body.to_vec();
        line.extend(Checksum::of(body).to_string().bytes());
        line
    }

    #[test]
    fn a_right_checksum_is_stripped_and_every_single_byte_change_refused() {
        let body = br#"{"t":1234,"joints":[0.5,-0.25,1.5],"valid":511}"#;
        let line = sealed_line(body);
        assert!(present(&line));
        assert_eq!(verified(&line), Ok(&body[..]));
        for at in 0..line.len() {
            for by in [b'0', b'7', b'*', b'a', b'}', b' '] {
                let mut bad = line.clone();
                if bad[at] == by {
                    continue;
                }
                bad[at] = by;
                // refused, or no longer a checksummed line (then JSON with a tail: malformed)
                assert!(verified(&bad).is_err() || !present(&bad), "{} accepted", String::from_utf8_lossy(&bad));
            }
            let mut dropped = line.clone();
            dropped.remove(at);
            assert!(verified(&dropped).is_err() || !present(&dropped));
        }
    }

    #[test]
    fn the_error_names_both_checksums() {
        let err = verified(br#"{"cmd":"reset"}*00000000"#).unwrap_err();
        assert_eq!(err, ProtocolError::BadChecksum { sent: 0, computed: 0xc6e6_486e });
        assert_eq!(err.code(), "bad_checksum");
        assert_eq!(err.to_string(), "checksum 00000000 is not the line's CRC-32, c6e6486e");
        // upper-case digits are read too
        assert!(verified(br#"{"cmd":"reset"}*C6E6486E"#).is_ok());
    }

    #[test]
    fn seal_and_sealed_write_the_same_bytes() {
        let result: Result<Response<'_>, ProtocolError> = Ok(Response::Reset);
        let mut reply = [0u8; REPLY_CAPACITY];
        let n = write_reply(&result, &mut reply).unwrap();
        let n = seal(&mut reply, n).unwrap();
        assert_eq!(&reply[..n], b"{\"ok\":\"reset\"}*8ea358b6\n".as_slice());
        assert_eq!(verified(&reply[..n - 1]), Ok(&b"{\"ok\":\"reset\"}"[..]));
        let mut streamed = String::new();
        write_reply_to(&result, &mut [0u8; SHORT_REPLY_CAPACITY], &mut Sealed::new(&mut streamed)).unwrap();
        assert_eq!(streamed.as_bytes(), &reply[..n]);
        // no room: refused, nothing claimed
        let mut short = *b"{}\n";
        assert_eq!(seal(&mut short, 3), Err(ReplyTooLong { capacity: 3 }));
    }
}
