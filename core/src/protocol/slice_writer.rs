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
