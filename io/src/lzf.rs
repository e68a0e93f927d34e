//! LZF compression, as used by PCD `DATA binary_compressed`. Written here: the `lzf` crate (1.0) is marked
//! deprecated by its author, and the format needs only a short decoder and encoder.
//!
//! An LZF stream is a sequence of chunks, each starting with a control byte `c`:
//! - `c < 32`: a literal run; the next `c + 1` bytes are copied to the output.
//! - otherwise a back-reference: `len = c >> 5` (when 7, one more byte is added),
//!   then one byte `lo`; `len + 2` bytes are copied from `((c & 31) << 8 | lo) + 1`
//!   bytes behind the current end of the output (copies may overlap their source).

/// Largest back-reference distance the format can encode.
const MAX_OFFSET: usize = 1 << 13;
/// Longest back-reference the format can encode.
const MAX_MATCH: usize = 7 + 255 + 2;
/// Longest literal run.
const MAX_LITERAL: usize = 32;
/// log2 of the compressor's hash-table size.
const HASH_BITS: u32 = 14;

/// Why an LZF stream could not be decompressed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LzfError {
    /// The stream ends in the middle of a chunk.
    #[error("LZF stream ends inside the chunk starting at byte {at}")]
    TruncatedInput {
        /// Offset of the chunk's control byte.
        at: usize,
    },
    /// A back-reference points before the start of the output.
    #[error("LZF back-reference at byte {at} reaches {distance} bytes back but only {produced} bytes were produced")]
    BadBackReference {
        /// Offset of the chunk's control byte.
        at: usize,
        /// How far back the reference points.
        distance: usize,
        /// Output length at that point.
        produced: usize,
    },
    /// The stream expands to more bytes than expected.
    #[error("LZF stream expands past the expected {expected} bytes")]
    TooLong {
        /// The expected output length.
        expected: usize,
    },
    /// The stream expands to fewer bytes than expected.
    #[error("LZF stream expands to {produced} bytes, expected {expected}")]
    TooShort {
        /// The expected output length.
        expected: usize,
        /// The actual output length.
        produced: usize,
    },
}

/// Decompresses an LZF stream that must expand to exactly `expected_len` bytes.
pub fn decompress(input: &[u8], expected_len: usize) -> Result<Vec<u8>, LzfError> {
    // One 3-byte chunk yields at most MAX_MATCH bytes, which bounds the allocation.
    let mut out = Vec::with_capacity(expected_len.min(input.len().saturating_mul(MAX_MATCH / 3 + 1)));
    let mut i = 0;
    while let Some(&ctrl) = input.get(i) {
        let at = i;
        let ctrl = usize::from(ctrl);
        i += 1;
        if ctrl < 32 {
            // Literal run.
            let run = input.get(i..i + ctrl + 1).ok_or(LzfError::TruncatedInput { at })?;
            if out.len() + run.len() > expected_len {
                return Err(LzfError::TooLong { expected: expected_len });
            }
            out.extend_from_slice(run);
            i += run.len();
        } else {
            // Back-reference, with an optional length extension byte.
            let mut len = ctrl >> 5;
            if len == 7 {
                len += usize::from(*input.get(i).ok_or(LzfError::TruncatedInput { at })?);
                i += 1;
            }
            let low = usize::from(*input.get(i).ok_or(LzfError::TruncatedInput { at })?);
            i += 1;
            let distance = ((ctrl & 0x1f) << 8) + low + 1;
            let len = len + 2;
            let produced = out.len();
            if distance > produced {
                return Err(LzfError::BadBackReference { at, distance, produced });
            }
            if produced + len > expected_len {
                return Err(LzfError::TooLong { expected: expected_len });
            }
            // Byte-wise copy so overlapping references repeat their pattern.
            let start = produced - distance;
            for k in start..start + len {
                let byte = out.get(k).copied().ok_or(LzfError::TruncatedInput { at })?;
                out.push(byte);
            }
        }
    }
    if out.len() != expected_len {
        return Err(LzfError::TooShort { expected: expected_len, produced: out.len() });
    }
    Ok(out)
}

/// Appends `bytes` as literal runs of at most 32 bytes.
fn push_literals(out: &mut Vec<u8>, bytes: &[u8]) {
    for run in bytes.chunks(MAX_LITERAL) {
        out.push((run.len() - 1) as u8);
        out.extend_from_slice(run);
    }
}

/// Hash of the three bytes starting at `at` (caller guarantees they exist).
fn hash3(input: &[u8], at: usize) -> usize {
    let v = u32::from(input[at]) << 16 | u32::from(input[at + 1]) << 8 | u32::from(input[at + 2]);
    (v.wrapping_mul(2_654_435_761) >> (32 - HASH_BITS)) as usize
}

/// Compresses `input` into a valid LZF stream (greedy matching through a hash table).
pub fn compress(input: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(input.len() + input.len() / MAX_LITERAL + 1);
    let mut table = vec![usize::MAX; 1 << HASH_BITS];
    let mut literal_start = 0;
    let mut i = 0;
    while i + 3 <= input.len() {
        let slot = hash3(input, i);
        let candidate = table[slot];
        table[slot] = i;
        let usable = candidate != usize::MAX
            && i - candidate <= MAX_OFFSET
            && input[candidate..candidate + 3] == input[i..i + 3];
        if !usable {
            i += 1;
            continue;
        }
        // Extend the match as far as the format and the input allow.
        let limit = MAX_MATCH.min(input.len() - i);
        let mut len = 3;
        while len < limit && input[candidate + len] == input[i + len] {
            len += 1;
        }
        push_literals(&mut out, &input[literal_start..i]);
        let distance = i - candidate - 1;
        let code = len - 2;
        let high = (distance >> 8) as u8;
        if code < 7 {
            out.push(((code as u8) << 5) | high);
        } else {
            out.push((7 << 5) | high);
            out.push((code - 7) as u8);
        }
        out.push((distance & 0xff) as u8);
        i += len;
        literal_start = i;
    }
    push_literals(&mut out, &input[literal_start..]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn decodes_a_hand_made_stream() {
        // Literal "abc", then a 6-byte overlapping reference 3 bytes back, then literal "!".
        let stream = [2, b'a', b'b', b'c', 4 << 5, 2, 0, b'!'];
        assert_eq!(decompress(&stream, 10).expect("valid"), b"abcabcabc!");
    }

    #[test]
    fn compresses_repetitive_data_and_round_trips() {
        let data: Vec<u8> = (0..10_000u32).map(|i| (i % 7) as u8).collect();
        let packed = compress(&data);
        assert!(packed.len() < data.len() / 10, "{}", packed.len());
        assert_eq!(decompress(&packed, data.len()).expect("valid"), data);
        assert_eq!(decompress(&compress(&[]), 0).expect("empty"), Vec::<u8>::new());
    }

    #[test]
    fn rejects_corrupt_streams() {
        // Back-reference before the start of the output.
        assert!(matches!(decompress(&[1 << 5, 0], 3), Err(LzfError::BadBackReference { .. })));
        assert!(matches!(decompress(&[5, 1, 2], 6), Err(LzfError::TruncatedInput { at: 0 })));
        assert!(matches!(decompress(&[0, 1, 7 << 5], 100), Err(LzfError::TruncatedInput { at: 2 })));
        assert!(matches!(decompress(&[1, 1, 2], 1), Err(LzfError::TooLong { expected: 1 })));
        assert!(matches!(decompress(&[1, 1, 2], 3), Err(LzfError::TooShort { produced: 2, .. })));
        assert!(matches!(decompress(&[0, 1, 1 << 5, 0], 2), Err(LzfError::TooLong { .. })));
    }

    proptest! {
        #[test]
        fn round_trips_arbitrary_bytes(data in proptest::collection::vec(0u8..4, 0..3000)) {
            prop_assert_eq!(decompress(&compress(&data), data.len()).expect("valid"), data);
        }

        #[test]
        fn random_streams_never_panic(stream in proptest::collection::vec(any::<u8>(), 0..300), len in 0usize..5000) {
            let _ = decompress(&stream, len);
        }
    }
}
