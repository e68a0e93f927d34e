//! NumPy `.npy` arrays (format versions 1.0, 2.0 and 3.0).
//!
//! Readable dtypes: `b1`, `u1`, `i1`, `i2`, `u2`, `i4`, `u4`, `i8`, `f4`, `f8` in either
//! byte order. Narrow integer types are widened: `i1`/`i2`/`u2` to [`NpyData::I32`] and
//! `u4` to [`NpyData::I64`]. Arrays stored with `fortran_order: True` are reordered
//! into C order on reading, as `numpy.load` presents them (the CoFiNet parity archive
//! holds such arrays); the writer always produces C order.
//!
//! Not the `npyz` crate, which reads the same files: its header parser's `num-bigint` turns on num-traits'
//! `i128` feature, and that rebuilds every crate above num-traits (the whole burn stack, a second time in a
//! warm cache); the element decoding here also serves the arrays inside the reference's pickles, which come
//! without an `.npy` header.

use std::path::Path;

use super::bytes::{Endian, le_u16, le_u32};
use super::error::{Fault, IoError, read_file, write_file};
use super::pyliteral::{self, PyValue};

/// The `.npy` magic string.
const MAGIC: &[u8] = b"\x93NUMPY";

/// Element storage of an [`NpyArray`], in C (row-major) order.
#[derive(Clone, Debug, PartialEq)]
pub enum NpyData {
    /// `f4`.
    F32(Vec<f32>),
    /// `f8`.
    F64(Vec<f64>),
    /// `i4` (and widened `i1`, `i2`, `u2`).
    I32(Vec<i32>),
    /// `i8` (and widened `u4`).
    I64(Vec<i64>),
    /// `u1`.
    U8(Vec<u8>),
    /// `b1`.
    Bool(Vec<bool>),
}

/// An n-dimensional NumPy array.
#[derive(Clone, Debug, PartialEq)]
pub struct NpyArray {
    /// Axis lengths; empty for a 0-d (scalar) array.
    pub shape: Vec<usize>,
    /// The elements, `shape.iter().product()` of them.
    pub data: NpyData,
}

/// Converts every element of `data` with `$f`, whatever its variant.
macro_rules! map_all {
    ($data:expr, $f:expr) => {
        match $data {
            NpyData::F32(v) => v.iter().map(|&x| $f(f64::from(x), x as i64)).collect(),
            NpyData::F64(v) => v.iter().map(|&x| $f(x, x as i64)).collect(),
            NpyData::I32(v) => v.iter().map(|&x| $f(f64::from(x), i64::from(x))).collect(),
            NpyData::I64(v) => v.iter().map(|&x| $f(x as f64, x)).collect(),
            NpyData::U8(v) => v.iter().map(|&x| $f(f64::from(x), i64::from(x))).collect(),
            NpyData::Bool(v) => v.iter().map(|&x| $f(f64::from(u8::from(x)), i64::from(x))).collect(),
        }
    };
}

impl NpyArray {
    /// A float32 array of shape `(N, 3)` holding `points`.
    pub fn from_points(points: &[[f32; 3]]) -> Self {
        NpyArray { shape: vec![points.len(), 3], data: NpyData::F32(points.iter().flatten().copied().collect()) }
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        match &self.data {
            NpyData::F32(v) => v.len(),
            NpyData::F64(v) => v.len(),
            NpyData::I32(v) => v.len(),
            NpyData::I64(v) => v.len(),
            NpyData::U8(v) => v.len(),
            NpyData::Bool(v) => v.len(),
        }
    }

    /// Whether the array holds no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The little-endian NumPy dtype string of the stored data, e.g. `"<f4"`.
    pub fn dtype(&self) -> &'static str {
        match self.data {
            NpyData::F32(_) => "<f4",
            NpyData::F64(_) => "<f8",
            NpyData::I32(_) => "<i4",
            NpyData::I64(_) => "<i8",
            NpyData::U8(_) => "|u1",
            NpyData::Bool(_) => "|b1",
        }
    }

    /// All elements converted to `f32` (booleans become 0 or 1; wide values round).
    pub fn as_f32_vec(&self) -> Vec<f32> {
        map_all!(&self.data, |f: f64, _| f as f32)
    }

    /// All elements converted to `f64` (booleans become 0 or 1).
    pub fn as_f64_vec(&self) -> Vec<f64> {
        map_all!(&self.data, |f: f64, _| f)
    }

    /// All elements converted to `i64`; floats truncate toward zero and saturate (NaN gives 0).
    pub fn as_i64_vec(&self) -> Vec<i64> {
        map_all!(&self.data, |_, i: i64| i)
    }

    /// Rows of a float32/float64 array of shape `(N, 3)` or `(N, 4)` as points (a 4th
    /// column is dropped); `None` for any other dtype or shape.
    pub fn to_points(&self) -> Option<Vec<[f32; 3]>> {
        let [_, cols @ (3 | 4)] = self.shape[..] else {
            return None;
        };
        let values = match &self.data {
            NpyData::F32(v) => v.clone(),
            NpyData::F64(v) => v.iter().map(|&x| x as f32).collect(),
            _ => return None,
        };
        Some(values.chunks_exact(cols).map(|r| [r[0], r[1], r[2]]).collect())
    }
}

/// Formats a shape as Python prints tuples: `()`, `(5,)`, `(2, 3)`.
fn shape_text(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!("({})", shape.iter().map(usize::to_string).collect::<Vec<_>>().join(", ")),
    }
}

/// Element kinds this reader accepts.
#[derive(Clone, Copy, Debug)]
enum Kind {
    Bool,
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    F32,
    F64,
}

impl Kind {
    /// Bytes per element.
    fn size(self) -> usize {
        match self {
            Kind::Bool | Kind::I8 | Kind::U8 => 1,
            Kind::I16 | Kind::U16 => 2,
            Kind::I32 | Kind::U32 | Kind::F32 => 4,
            Kind::I64 | Kind::F64 => 8,
        }
    }
}

/// Parses a dtype string such as `<f4` or `|b1`.
fn parse_descr(descr: &str) -> Result<(Kind, Endian), Fault> {
    let native = if cfg!(target_endian = "big") { Endian::Big } else { Endian::Little };
    let (endian, code) = match descr.as_bytes().first() {
        Some(b'<') => (Endian::Little, &descr[1..]),
        Some(b'>') => (Endian::Big, &descr[1..]),
        Some(b'|' | b'=') => (native, &descr[1..]),
        _ => (native, descr),
    };
    let kind = match code {
        "b1" | "?" => Kind::Bool,
        "i1" => Kind::I8,
        "u1" => Kind::U8,
        "i2" => Kind::I16,
        "u2" => Kind::U16,
        "i4" => Kind::I32,
        "u4" => Kind::U32,
        "i8" => Kind::I64,
        "f4" => Kind::F32,
        "f8" => Kind::F64,
        _ => return Err(Fault::Unsupported(format!("dtype {descr:?}"))),
    };
    Ok((kind, endian))
}

/// Decodes fixed-size elements of type `$t` from `$bytes` in order `$endian`.
macro_rules! elements {
    ($t:ty, $bytes:expr, $endian:expr) => {
        $bytes
            .chunks_exact(size_of::<$t>())
            .map(|chunk| {
                let mut raw = [0u8; size_of::<$t>()];
                raw.copy_from_slice(chunk);
                match $endian {
                    Endian::Little => <$t>::from_le_bytes(raw),
                    Endian::Big => <$t>::from_be_bytes(raw),
                }
            })
            .collect::<Vec<$t>>()
    };
}

/// Decodes the data section of `kind` elements.
fn decode_data(kind: Kind, endian: Endian, bytes: &[u8]) -> NpyData {
    match kind {
        Kind::Bool => NpyData::Bool(bytes.iter().map(|&b| b != 0).collect()),
        Kind::U8 => NpyData::U8(bytes.to_vec()),
        Kind::I8 => NpyData::I32(bytes.iter().map(|&b| i32::from(b as i8)).collect()),
        Kind::I16 => NpyData::I32(elements!(i16, bytes, endian).into_iter().map(i32::from).collect()),
        Kind::U16 => NpyData::I32(elements!(u16, bytes, endian).into_iter().map(i32::from).collect()),
        Kind::I32 => NpyData::I32(elements!(i32, bytes, endian)),
        Kind::U32 => NpyData::I64(elements!(u32, bytes, endian).into_iter().map(i64::from).collect()),
        Kind::I64 => NpyData::I64(elements!(i64, bytes, endian)),
        Kind::F32 => NpyData::F32(elements!(f32, bytes, endian)),
        Kind::F64 => NpyData::F64(elements!(f64, bytes, endian)),
    }
}

/// Reorders column-major (Fortran) elements of `shape` into row-major (C) order.
fn reorder<T: Copy>(data: &[T], shape: &[usize]) -> Vec<T> {
    // With at most one axis longer than 1 both orders coincide.
    if shape.iter().filter(|&&n| n > 1).count() <= 1 {
        return data.to_vec();
    }
    let mut strides = Vec::with_capacity(shape.len());
    let mut stride = 1;
    for &n in shape {
        strides.push(stride);
        stride *= n;
    }
    let mut out = Vec::with_capacity(data.len());
    let mut index = vec![0usize; shape.len()];
    for _ in 0..data.len() {
        let offset: usize = index.iter().zip(&strides).map(|(i, s)| i * s).sum();
        out.extend(data.get(offset).copied());
        // Advance the C-order multi-index: the last axis moves fastest.
        for (i, &n) in index.iter_mut().zip(shape).rev() {
            *i += 1;
            if *i < n {
                break;
            }
            *i = 0;
        }
    }
    out
}

/// Reorders every variant of Fortran-ordered data into C order.
fn fortran_to_c(data: NpyData, shape: &[usize]) -> NpyData {
    match data {
        NpyData::F32(v) => NpyData::F32(reorder(&v, shape)),
        NpyData::F64(v) => NpyData::F64(reorder(&v, shape)),
        NpyData::I32(v) => NpyData::I32(reorder(&v, shape)),
        NpyData::I64(v) => NpyData::I64(reorder(&v, shape)),
        NpyData::U8(v) => NpyData::U8(reorder(&v, shape)),
        NpyData::Bool(v) => NpyData::Bool(reorder(&v, shape)),
    }
}

/// Splits a file into its header dict text and the data that follows.
fn split_header(bytes: &[u8]) -> Result<(String, &[u8]), Fault> {
    if bytes.is_empty() {
        return Err(Fault::Header("file is empty".into()));
    }
    if !bytes.starts_with(MAGIC) {
        return Err(Fault::Header("missing \\x93NUMPY magic".into()));
    }
    let (Some(&major), Some(&minor)) = (bytes.get(6), bytes.get(7)) else {
        return Err(Fault::Truncated("file ends inside the version bytes".into()));
    };
    let (len, start) = match major {
        1 => (le_u16(bytes.get(8..).unwrap_or_default()).map(usize::from), 10),
        2 | 3 => (le_u32(bytes.get(8..).unwrap_or_default()).map(|n| n as usize), 12),
        _ => {
            return Err(Fault::Unsupported(format!("npy format version {major}.{minor}")));
        }
    };
    let len = len.ok_or_else(|| Fault::Truncated("file ends inside the header length".into()))?;
    let header = bytes.get(start..).and_then(|b| b.get(..len)).ok_or_else(|| {
        Fault::Truncated(format!("header declares {len} bytes but only {} follow", bytes.len().saturating_sub(start)))
    })?;
    // Versions 1 and 2 store latin-1 text, version 3 UTF-8.
    let text = if major == 3 {
        std::str::from_utf8(header).map_err(|_| Fault::Header("header is not UTF-8".into()))?.to_string()
    } else {
        header.iter().map(|&b| char::from(b)).collect()
    };
    Ok((text, &bytes[start + len..]))
}

/// Extracts dtype, order and shape from the header dict.
fn parse_dict(text: &str) -> Result<(String, bool, Vec<usize>), Fault> {
    let value = pyliteral::parse(text).map_err(|e| Fault::Header(format!("header is not a Python literal: {e}")))?;
    if !matches!(value, PyValue::Dict(_)) {
        return Err(Fault::Header(format!("header is not a dict: {:?}", text.trim())));
    }
    let descr = match value.get("descr") {
        Some(PyValue::Str(s)) => s.clone(),
        Some(PyValue::List(_)) => return Err(Fault::Unsupported("structured dtype".into())),
        _ => return Err(Fault::Header("'descr' is missing or not a string".into())),
    };
    let Some(&PyValue::Bool(fortran)) = value.get("fortran_order") else {
        return Err(Fault::Header("'fortran_order' is missing or not a bool".into()));
    };
    let Some(PyValue::Tuple(dims)) = value.get("shape") else {
        return Err(Fault::Header("'shape' is missing or not a tuple".into()));
    };
    let shape = dims
        .iter()
        .map(|d| match d {
            PyValue::Int(n) => usize::try_from(*n).ok(),
            _ => None,
        })
        .collect::<Option<Vec<usize>>>()
        .ok_or_else(|| Fault::Header(format!("bad shape {dims:?}")))?;
    Ok((descr, fortran, shape))
}

/// Decodes an in-memory `.npy` file; `source` names it in errors.
pub fn decode_npy(bytes: &[u8], source: &Path) -> Result<NpyArray, IoError> {
    let decode = || {
        let (text, data) = split_header(bytes)?;
        let (descr, fortran, shape) = parse_dict(&text)?;
        decode_raw(&descr, &shape, fortran, data)
    };
    decode().map_err(|fault: Fault| fault.at(source))
}

/// The array of `shape` whose elements of type `descr` (e.g. `<f8`) are the start of `data` (extra bytes
/// are ignored), in Fortran order when `fortran`; shared by `.npy` files and pickled arrays.
pub(super) fn decode_raw(descr: &str, shape: &[usize], fortran: bool, data: &[u8]) -> Result<NpyArray, Fault> {
    let (kind, endian) = parse_descr(descr)?;
    let needed = shape
        .iter()
        .try_fold(kind.size(), |acc, &n| acc.checked_mul(n))
        .ok_or_else(|| Fault::Header(format!("shape {} overflows", shape_text(shape))))?;
    let data = data.get(..needed).ok_or_else(|| {
        Fault::Truncated(format!(
            "shape {} of {descr} needs {needed} bytes of data but only {} follow",
            shape_text(shape),
            data.len()
        ))
    })?;
    let mut elements = decode_data(kind, endian, data);
    if fortran {
        elements = fortran_to_c(elements, shape);
    }
    Ok(NpyArray { shape: shape.to_vec(), data: elements })
}

/// Reads a `.npy` file.
pub fn read_npy(path: impl AsRef<Path>) -> Result<NpyArray, IoError> {
    let path = path.as_ref();
    decode_npy(&read_file(path)?, path)
}

/// Reads a float32/float64 `.npy` array of shape `(N, 3)` or `(N, 4)` as points.
pub fn read_npy_points(path: impl AsRef<Path>) -> Result<Vec<[f32; 3]>, IoError> {
    let path = path.as_ref();
    let array = read_npy(path)?;
    array.to_points().ok_or_else(|| IoError::Data {
        path: path.to_path_buf(),
        reason: format!(
            "expected a float32 or float64 array of shape (N, 3) or (N, 4), found {} of shape {}",
            array.dtype(),
            shape_text(&array.shape)
        ),
    })
}

/// Encodes an array as a little-endian, C-ordered `.npy` file (version 1.0, or 2.0 for
/// very long headers). Fails when the shape does not match the element count.
pub fn encode_npy(array: &NpyArray) -> Result<Vec<u8>, String> {
    let count = array.shape.iter().try_fold(1usize, |acc, &n| acc.checked_mul(n));
    if count != Some(array.len()) {
        return Err(format!("shape {} does not hold {} elements", shape_text(&array.shape), array.len()));
    }
    let dict =
        format!("{{'descr': '{}', 'fortran_order': False, 'shape': {}, }}", array.dtype(), shape_text(&array.shape));
    // Pad with spaces so the data starts on a 64-byte boundary; the header ends in '\n'.
    let prefix = if dict.len() + 11 > usize::from(u16::MAX) { 12 } else { 10 };
    let padded = (prefix + dict.len() + 1).div_ceil(64) * 64 - prefix;
    let mut out = MAGIC.to_vec();
    if prefix == 10 {
        out.extend([1, 0]);
        out.extend((padded as u16).to_le_bytes());
    } else {
        out.extend([2, 0]);
        out.extend((padded as u32).to_le_bytes());
    }
    out.extend(dict.as_bytes());
    out.resize(prefix + padded - 1, b' ');
    out.push(b'\n');
    match &array.data {
        NpyData::F32(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
        NpyData::F64(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
        NpyData::I32(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
        NpyData::I64(v) => v.iter().for_each(|x| out.extend(x.to_le_bytes())),
        NpyData::U8(v) => out.extend(v),
        NpyData::Bool(v) => out.extend(v.iter().map(|&b| u8::from(b))),
    }
    Ok(out)
}

/// Writes an array as a `.npy` file (any [`NpyData`] variant; little-endian, C order).
pub fn write_npy(path: impl AsRef<Path>, array: &NpyArray) -> Result<(), IoError> {
    let path = path.as_ref();
    let bytes = encode_npy(array).map_err(|reason| IoError::InvalidInput { path: path.to_path_buf(), reason })?;
    write_file(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::TempFile;
    use proptest::prelude::*;

    /// Decodes bytes under a fixed fake name.
    fn decode(bytes: &[u8]) -> Result<NpyArray, IoError> {
        decode_npy(bytes, Path::new("test.npy"))
    }

    /// Builds a file of the given version from a header dict and raw data.
    fn raw_npy(major: u8, dict: &str, data: &[u8]) -> Vec<u8> {
        let mut out = MAGIC.to_vec();
        out.extend([major, 0]);
        let header = format!("{dict}\n");
        if major == 1 {
            out.extend((header.len() as u16).to_le_bytes());
        } else {
            out.extend((header.len() as u32).to_le_bytes());
        }
        out.extend(header.as_bytes());
        out.extend(data);
        out
    }

    /// Asserts decoding fails and the message contains `needle`.
    fn fails_with(bytes: &[u8], needle: &str) {
        let msg = decode(bytes).expect_err("must fail").to_string();
        assert!(msg.starts_with("test.npy: ") && msg.contains(needle), "{msg}");
    }

    #[test]
    fn round_trips_every_variant_through_a_file() {
        let arrays = [
            NpyArray { shape: vec![2, 3], data: NpyData::F32(vec![1.0, -2.5, 3.25, 0.0, 1e-30, f32::MAX]) },
            NpyArray { shape: vec![3], data: NpyData::F64(vec![0.1, -0.2, 1e300]) },
            NpyArray { shape: vec![2, 1, 2], data: NpyData::I32(vec![i32::MIN, -1, 0, i32::MAX]) },
            NpyArray { shape: vec![], data: NpyData::I64(vec![-7]) },
            NpyArray { shape: vec![0, 4], data: NpyData::U8(vec![]) },
            NpyArray { shape: vec![2], data: NpyData::Bool(vec![true, false]) },
        ];
        for array in arrays {
            let file = TempFile::new("npy-rt", "npy");
            write_npy(file.path(), &array).expect("write");
            let bytes = std::fs::read(file.path()).expect("raw");
            let header_len = usize::from(u16::from_le_bytes([bytes[8], bytes[9]]));
            assert_eq!((10 + header_len) % 64, 0);
            assert_eq!(read_npy(file.path()).expect("read"), array);
        }
    }

    #[test]
    fn reads_versions_2_and_3_and_big_endian() {
        let be: Vec<u8> = [1.5f64, -2.0].iter().flat_map(|v| v.to_be_bytes()).collect();
        let a = decode(&raw_npy(2, "{'descr': '>f8', 'fortran_order': False, 'shape': (2,)}", &be)).expect("v2");
        assert_eq!(a.data, NpyData::F64(vec![1.5, -2.0]));
        let be: Vec<u8> = [7i32, -8].iter().flat_map(|v| v.to_be_bytes()).collect();
        let a = decode(&raw_npy(3, "{'shape': (1, 2), 'fortran_order': False, 'descr': '>i4'}", &be)).expect("v3");
        assert_eq!((a.shape, a.data), (vec![1, 2], NpyData::I32(vec![7, -8])));
        let le: Vec<u8> = [3i64, -4].iter().flat_map(|v| v.to_le_bytes()).collect();
        assert_eq!(
            decode(&raw_npy(1, "{'descr': '<i8', 'fortran_order': False, 'shape': (2L,)}", &le)).expect("i8").data,
            NpyData::I64(vec![3, -4])
        );
        let a = decode(&raw_npy(1, "{'descr': '|b1', 'fortran_order': True, 'shape': (3,)}", &[1, 0, 2])).expect("b1");
        assert_eq!(a.data, NpyData::Bool(vec![true, false, true]));
        let a = decode(&raw_npy(1, "{'descr': '>u2', 'fortran_order': False, 'shape': (1,)}", &[1, 2])).expect("u2");
        assert_eq!(a.data, NpyData::I32(vec![258]));
    }

    #[test]
    fn reorders_fortran_arrays_into_c_order() {
        // Column-major storage of [[0, 1, 2], [3, 4, 5]].
        let data: Vec<u8> = [0i32, 3, 1, 4, 2, 5].iter().flat_map(|v| v.to_le_bytes()).collect();
        let a = decode(&raw_npy(1, "{'descr': '<i4', 'fortran_order': True, 'shape': (2, 3)}", &data)).expect("2-d");
        assert_eq!(a.data, NpyData::I32(vec![0, 1, 2, 3, 4, 5]));
        // A (2, 2, 2) array: C element (i, j, k) holds 100i + 10j + k.
        let c: Vec<f64> = (0..8).map(|n| f64::from(100 * (n / 4) + 10 * (n / 2 % 2) + n % 2)).collect();
        let f: Vec<u8> = (0..8)
            .flat_map(|n| {
                let (i, j, k) = (n % 2, n / 2 % 2, n / 4);
                c[i * 4 + j * 2 + k].to_be_bytes()
            })
            .collect();
        let a = decode(&raw_npy(1, "{'descr': '>f8', 'fortran_order': True, 'shape': (2, 2, 2)}", &f)).expect("3-d");
        assert_eq!(a.data, NpyData::F64(c));
    }

    #[test]
    fn converts_between_element_types() {
        let a = NpyArray { shape: vec![3], data: NpyData::F64(vec![1.9, -2.9, f64::NAN]) };
        assert_eq!(a.as_i64_vec(), vec![1, -2, 0]);
        let b = NpyArray { shape: vec![2], data: NpyData::Bool(vec![true, false]) };
        assert_eq!((b.as_f32_vec(), b.as_i64_vec()), (vec![1.0, 0.0], vec![1, 0]));
        let c = NpyArray { shape: vec![2], data: NpyData::I32(vec![-3, 4]) };
        assert_eq!((c.as_f32_vec(), c.as_f64_vec(), c.len(), c.dtype()), (vec![-3.0, 4.0], vec![-3.0, 4.0], 2, "<i4"));
    }

    #[test]
    fn reads_points_from_n3_and_n4_float_arrays() {
        let file = TempFile::new("npy-points", "npy");
        let n4 = NpyArray { shape: vec![2, 4], data: NpyData::F64(vec![1.0, 2.0, 3.0, 9.0, 4.0, 5.0, 6.0, 9.0]) };
        write_npy(file.path(), &n4).expect("write");
        assert_eq!(read_npy_points(file.path()).expect("read"), vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
        let ints = NpyArray { shape: vec![1, 3], data: NpyData::I32(vec![1, 2, 3]) };
        write_npy(file.path(), &ints).expect("write");
        let msg = read_npy_points(file.path()).expect_err("ints").to_string();
        assert!(msg.contains("found <i4 of shape (1, 3)"), "{msg}");
        let flat = NpyArray { shape: vec![3], data: NpyData::F32(vec![1.0, 2.0, 3.0]) };
        assert_eq!(flat.to_points(), None);
    }

    #[test]
    fn rejects_malformed_files() {
        let dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 2)}";
        fails_with(b"", "file is empty");
        fails_with(b"\x93NUMPX\x01\x00", "magic");
        fails_with(b"\x93NUMPY\x01", "version bytes");
        fails_with(b"\x93NUMPY\x04\x00\x10\x00", "version 4.0");
        fails_with(b"\x93NUMPY\x01\x00\xff\x00{'descr'", "header declares 255 bytes");
        fails_with(&raw_npy(1, "[1, 2]", &[]), "header is not a dict");
        fails_with(&raw_npy(1, "{'descr': '<f4', 'fortran", &[]), "not a Python literal");
        fails_with(&raw_npy(1, "{'descr': '<c16', 'fortran_order': False, 'shape': (1,)}", &[0; 16]), "dtype \"<c16\"");
        fails_with(&raw_npy(1, "{'descr': '<U8', 'fortran_order': False, 'shape': (1,)}", &[0; 32]), "unsupported");
        fails_with(
            &raw_npy(1, "{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (1,)}", &[0; 4]),
            "structured",
        );
        fails_with(&raw_npy(1, dict, &[0; 12]), "shape (2, 2) of <f4 needs 16 bytes of data but only 12 follow");
        fails_with(&raw_npy(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (-1,)}", &[]), "bad shape");
        fails_with(&raw_npy(1, "{'descr': '<f4', 'fortran_order': False}", &[]), "'shape' is missing");
        fails_with(&raw_npy(1, "{'descr': '<f4', 'fortran_order': 0, 'shape': ()}", &[]), "'fortran_order'");
        fails_with(
            &raw_npy(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (9223372036854775807, 4)}", &[]),
            "overflows",
        );
    }

    #[test]
    fn refuses_to_write_a_shape_that_does_not_match_the_data() {
        let bad = NpyArray { shape: vec![2, 2], data: NpyData::F32(vec![1.0]) };
        assert!(matches!(
            write_npy(std::env::temp_dir().join("never-written.npy"), &bad),
            Err(IoError::InvalidInput { .. })
        ));
    }

    proptest! {
        #[test]
        fn arbitrary_bytes_never_panic(tail in proptest::collection::vec(any::<u8>(), 0..200), prefix in 0usize..3) {
            let mut bytes = [&b""[..], MAGIC, b"\x93NUMPY\x01\x00\x40\x00{'descr': '<f8', 'shape': ("][prefix].to_vec();
            bytes.extend(tail);
            let _ = decode(&bytes);
        }

        #[test]
        fn f32_arrays_round_trip(values in proptest::collection::vec(-1e6f32..1e6, 0..60)) {
            let array = NpyArray { shape: vec![values.len()], data: NpyData::F32(values) };
            prop_assert_eq!(decode(&encode_npy(&array).expect("encode")).expect("decode"), array);
        }
    }
}
