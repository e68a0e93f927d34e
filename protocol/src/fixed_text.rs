//! A short UTF-8 text in a fixed-size, zero-copy-safe buffer.

use iceoryx2::prelude::ZeroCopySend;

/// Up to `N - 1` bytes of UTF-8 text, NUL padded. Longer text is cut at a character boundary.
///
/// ```
/// use cofinet_protocol::FixedText;
/// let t = FixedText::<8>::new("héllo, world");
/// assert_eq!(t.as_str(), "héllo,");
/// ```
#[derive(Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct FixedText<const N: usize> {
    bytes: [u8; N],
}

impl<const N: usize> FixedText<N> {
    /// Copies `text`, cut to fit.
    pub fn new(text: &str) -> Self {
        let mut bytes = [0u8; N];
        let mut len = text.len().min(N.saturating_sub(1));
        while !text.is_char_boundary(len) {
            len -= 1;
        }
        bytes[..len].copy_from_slice(&text.as_bytes()[..len]);
        Self { bytes }
    }

    /// The text; empty if the bytes are not valid UTF-8 (a hostile peer).
    pub fn as_str(&self) -> &str {
        let end = self.bytes.iter().position(|&b| b == 0).unwrap_or(N);
        std::str::from_utf8(&self.bytes[..end]).unwrap_or("")
    }
}

impl<const N: usize> Default for FixedText<N> {
    fn default() -> Self {
        Self { bytes: [0; N] }
    }
}

impl<const N: usize> std::fmt::Debug for FixedText<N> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_short_text() {
        assert_eq!(FixedText::<16>::new("abc").as_str(), "abc");
        assert_eq!(FixedText::<4>::new("abcdef").as_str(), "abc");
        assert_eq!(FixedText::<1>::new("abc").as_str(), "");
    }

    #[test]
    fn invalid_utf8_reads_as_empty() {
        let t = FixedText::<4> { bytes: [0xff, 0xfe, 0, 0] };
        assert_eq!(t.as_str(), "");
    }
}
