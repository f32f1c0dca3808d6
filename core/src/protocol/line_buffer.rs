//! [`LineBuffer`]: received bytes split into request lines of bounded length.

use super::ProtocolError;

/// Longest request line, bytes (a frame of 27 full-precision numbers is about 700).
pub const LINE_CAPACITY: usize = 1024;

/// Splits received bytes into lines of at most `N` bytes (including a trailing `\r`).
#[derive(Clone, Debug, Default)]
pub struct LineBuffer<const N: usize = LINE_CAPACITY> {
    bytes: heapless::Vec<u8, N>,
    /// The current line outgrew the buffer; its bytes are dropped up to the newline.
    overflowed: bool,
    /// The buffer holds a line already handed out.
    complete: bool,
}

impl<const N: usize> LineBuffer<N> {
    /// An empty buffer.
    pub const fn new() -> Self {
        Self { bytes: heapless::Vec::new(), overflowed: false, complete: false }
    }

    /// Takes one received byte. At a `\n` returns the line before it (without `\r\n`), or
    /// [`ProtocolError::LineTooLong`] once for a line that did not fit; blank lines give `None`.
    pub fn push(&mut self, byte: u8) -> Option<Result<&[u8], ProtocolError>> {
        if core::mem::take(&mut self.complete) {
            self.bytes.clear();
        }
        if byte != b'\n' {
            if !self.overflowed && self.bytes.push(byte).is_err() {
                self.overflowed = true;
                self.bytes.clear();
            }
            return None;
        }
        if core::mem::take(&mut self.overflowed) {
            return Some(Err(ProtocolError::LineTooLong { limit: N }));
        }
        if self.bytes.last() == Some(&b'\r') {
            self.bytes.pop();
        }
        if self.bytes.is_empty() {
            return None;
        }
        self.complete = true;
        Some(Ok(&self.bytes))
    }
}

#[cfg(test)]
mod tests {
    use super::super::{REPLY_CAPACITY, write_reply};
    use super::*;

    #[test]
    fn the_line_buffer_splits_lines_and_drops_overlong_ones() {
        let mut lines = LineBuffer::<16>::new();
        let mut out: Vec<Result<Vec<u8>, ProtocolError>> = Vec::new();
        for &b in b"{\"cmd\":\"reset\"}\r\n\n\r\n0123456789abcdefXYZ\n{\"t\":1}\n" {
            if let Some(line) = lines.push(b) {
                out.push(line.map(<[u8]>::to_vec));
            }
        }
        assert_eq!(
            out,
            vec![
                Ok(b"{\"cmd\":\"reset\"}".to_vec()),
                Err(ProtocolError::LineTooLong { limit: 16 }),
                Ok(b"{\"t\":1}".to_vec()),
            ]
        );
        let mut buf = [0u8; REPLY_CAPACITY];
        let n = write_reply(&Err(ProtocolError::LineTooLong { limit: 16 }), &mut buf).unwrap();
        assert_eq!(&buf[..n], b"{\"error\":\"line_too_long\",\"detail\":\"line longer than 16 bytes, dropped\"}\n");
    }
}
