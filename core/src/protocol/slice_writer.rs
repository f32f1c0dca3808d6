//! [`SliceWriter`]: `fmt::Write` into a fixed byte slice, for the reply lines and their checksums, and
//! [`ReplyTooLong`], its error. Imports run one way: `reply` and `checksum` use this file, `reply`
//! uses `checksum`, and this file uses neither.

use core::fmt;

/// A [`fmt::Write`] into a byte slice; fails when the slice is full.
pub(super) struct SliceWriter<'b> {
    /// Where the bytes go.
    pub(super) buf: &'b mut [u8],
    /// Bytes written.
    pub(super) len: usize,
}

impl fmt::Write for SliceWriter<'_> {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let end = self.len.checked_add(s.len()).ok_or(fmt::Error)?;
        self.buf.get_mut(self.len..end).ok_or(fmt::Error)?.copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }

    /// One byte for an ASCII character (the reply's separators): no UTF-8 encoding and no
    /// `memcpy` call per comma.
    fn write_char(&mut self, c: char) -> fmt::Result {
        if !c.is_ascii() {
            return self.write_str(c.encode_utf8(&mut [0; 4]));
        }
        let end = self.len.checked_add(1).ok_or(fmt::Error)?;
        *self.buf.get_mut(self.len).ok_or(fmt::Error)? = c as u8;
        self.len = end;
        Ok(())
    }
}

/// The reply buffer is too short for the reply.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ReplyTooLong {
    /// The buffer's size, bytes.
    pub capacity: usize,
}

impl fmt::Display for ReplyTooLong {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "the reply does not fit in {} bytes (a buffer of `REPLY_CAPACITY` bytes holds every reply)",
            self.capacity
        )
    }
}

impl core::error::Error for ReplyTooLong {}

#[cfg(test)]
mod tests {
    use core::fmt::Write;

    use super::*;

    /// An ASCII character is one byte; any other is its UTF-8 bytes, as `write_str` writes them.
    #[test]
    fn a_char_is_written_as_utf8() {
        let mut buf = [0u8; 8];
        let mut w = SliceWriter { buf: &mut buf, len: 0 };
        for c in [',', '±', 'é'] {
            w.write_char(c).unwrap();
        }
        let len = w.len;
        assert_eq!(&buf[..len], ",±é".as_bytes());
        let mut one = [0u8; 1];
        let mut w = SliceWriter { buf: &mut one, len: 0 };
        assert_eq!(
            (w.write_char('±'), w.write_char('a'), w.write_char('b')),
            (Err(fmt::Error), Ok(()), Err(fmt::Error))
        );
    }
}
