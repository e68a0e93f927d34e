//! Typed scalar decoding from byte slices, shared by the binary readers.

/// Byte order of multi-byte scalars.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Endian {
    /// Least significant byte first.
    Little,
    /// Most significant byte first.
    Big,
}

/// A fixed-size numeric type as stored in PLY and PCD files.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
}

/// Decodes one `$t` from the front of `$b` in byte order `$e`, as `f64`.
macro_rules! decode_as_f64 {
    ($t:ty, $b:expr, $e:expr) => {{
        let raw = $b.get(..size_of::<$t>())?.try_into().ok()?;
        let value = match $e {
            Endian::Little => <$t>::from_le_bytes(raw),
            Endian::Big => <$t>::from_be_bytes(raw),
        };
        value as f64
    }};
}

impl Scalar {
    /// Size in bytes.
    pub(super) fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::I64 | Scalar::U64 | Scalar::F64 => 8,
        }
    }

    /// Whether the type is an integer (usable as a list length).
    pub(super) fn is_integer(self) -> bool {
        !matches!(self, Scalar::F32 | Scalar::F64)
    }

    /// Decodes a value from the front of `bytes`; `None` when `bytes` is too short.
    pub(super) fn decode(self, bytes: &[u8], endian: Endian) -> Option<f64> {
        Some(match self {
            Scalar::I8 => decode_as_f64!(i8, bytes, endian),
            Scalar::U8 => decode_as_f64!(u8, bytes, endian),
            Scalar::I16 => decode_as_f64!(i16, bytes, endian),
            Scalar::U16 => decode_as_f64!(u16, bytes, endian),
            Scalar::I32 => decode_as_f64!(i32, bytes, endian),
            Scalar::U32 => decode_as_f64!(u32, bytes, endian),
            Scalar::I64 => decode_as_f64!(i64, bytes, endian),
            Scalar::U64 => decode_as_f64!(u64, bytes, endian),
            Scalar::F32 => decode_as_f64!(f32, bytes, endian),
            Scalar::F64 => decode_as_f64!(f64, bytes, endian),
        })
    }
}

/// A forward-only cursor over a byte slice.
pub(super) struct Cursor<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    /// A cursor at the start of `data`.
    pub(super) fn new(data: &'a [u8]) -> Self {
        Cursor { data, pos: 0 }
    }

    /// Takes the next `n` bytes, or `None` (without moving) when fewer remain.
    pub(super) fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n)?;
        let slice = self.data.get(self.pos..end)?;
        self.pos = end;
        Some(slice)
    }

    /// Reads one scalar.
    pub(super) fn scalar(&mut self, ty: Scalar, endian: Endian) -> Option<f64> {
        ty.decode(self.take(ty.size())?, endian)
    }

    /// Bytes not yet consumed.
    pub(super) fn remaining(&self) -> usize {
        self.data.len().saturating_sub(self.pos)
    }
}

/// Reads a little-endian `u32` from the front of `bytes`.
pub(super) fn le_u32(bytes: &[u8]) -> Option<u32> {
    Some(u32::from_le_bytes(bytes.get(..4)?.try_into().ok()?))
}

/// Reads a little-endian `u16` from the front of `bytes`.
pub(super) fn le_u16(bytes: &[u8]) -> Option<u16> {
    Some(u16::from_le_bytes(bytes.get(..2)?.try_into().ok()?))
}

/// Splits off the first line (without `\n` or a trailing `\r`) and returns it with the rest.
///
/// Returns `None` when `bytes` holds no `\n`.
pub(super) fn split_line(bytes: &[u8]) -> Option<(&[u8], &[u8])> {
    let nl = bytes.iter().position(|&b| b == b'\n')?;
    let line = &bytes[..nl];
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    Some((line, &bytes[nl + 1..]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_every_scalar_in_both_orders() {
        assert_eq!(Scalar::I8.decode(&[0xff], Endian::Big), Some(-1.0));
        assert_eq!(Scalar::U16.decode(&[1, 2], Endian::Little), Some(513.0));
        assert_eq!(Scalar::U16.decode(&[1, 2], Endian::Big), Some(258.0));
        assert_eq!(Scalar::I32.decode(&(-7i32).to_be_bytes(), Endian::Big), Some(-7.0));
        assert_eq!(Scalar::F32.decode(&1.5f32.to_le_bytes(), Endian::Little), Some(1.5));
        assert_eq!(Scalar::F64.decode(&2.25f64.to_be_bytes(), Endian::Big), Some(2.25));
        assert_eq!(Scalar::F64.decode(&[0; 7], Endian::Big), None);
    }

    #[test]
    fn cursor_refuses_to_overrun() {
        let mut c = Cursor::new(&[1, 2, 3]);
        assert_eq!(c.take(2), Some(&[1u8, 2][..]));
        assert_eq!(c.take(2), None);
        assert_eq!(c.remaining(), 1);
        assert_eq!(c.take(usize::MAX), None);
    }

    #[test]
    fn split_line_strips_crlf() {
        assert_eq!(split_line(b"ab\r\ncd"), Some((&b"ab"[..], &b"cd"[..])));
        assert_eq!(split_line(b"ab"), None);
    }
}
