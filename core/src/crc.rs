//! CRC-32 (IEEE 802.3: reflected, polynomial `0xEDB8_8320`, init and final xor `0xFFFF_FFFF`),
//! the checksum of weight files ([`crate::format`]) and of protocol lines
//! ([`crate::protocol::checksum`]); one byte-wise table, in flash.

/// The running CRC of bytes fed in pieces: `Crc32::new().update(a).update(b).finish()` is
/// `crc32(a ++ b)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Crc32 {
    /// The register, before the final xor.
    state: u32,
}

impl Crc32 {
    /// The CRC of no bytes yet.
    pub const fn new() -> Self {
        Self { state: !0 }
    }

    /// Feeds `bytes`.
    #[must_use]
    pub fn update(self, bytes: &[u8]) -> Self {
        let state = bytes.iter().fold(self.state, |crc, &b| {
            let index = usize::from((crc as u8) ^ b);
            (crc >> 8) ^ CRC_TABLE.get(index).copied().unwrap_or(0)
        });
        Self { state }
    }

    /// The CRC of the bytes fed so far.
    pub const fn finish(self) -> u32 {
        !self.state
    }
}

impl Default for Crc32 {
    fn default() -> Self {
        Self::new()
    }
}

/// The CRC-32 of `bytes`.
pub fn crc32(bytes: &[u8]) -> u32 {
    Crc32::new().update(bytes).finish()
}

static CRC_TABLE: [u32; 256] = crc_table();

#[allow(
    clippy::indexing_slicing,
    clippy::arithmetic_side_effects,
    reason = "const evaluation: an out-of-bounds index or an overflow is a compile error, not a runtime panic"
)]
const fn crc_table() -> [u32; 256] {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut bit = 0;
        while bit < 8 {
            c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
            bit += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ieee_check_value_and_pieces_agree() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(Crc32::new().update(b"1234").update(b"").update(b"56789").finish(), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
    }
}
