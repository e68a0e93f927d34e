//! PCD (Point Cloud Library format) point reading and writing.
//!
//! Reads `DATA ascii`, `binary` (little-endian rows) and `binary_compressed` (an LZF
//! block holding the fields column-wise) files with any FIELDS/SIZE/TYPE/COUNT layout
//! that contains single-valued `x`, `y` and `z` fields.

use std::path::Path;

use super::bytes::{Endian, Scalar, le_u32, split_line};
use super::error::{Fault, IoError, read_file, write_file};
use super::lzf;

/// How the data section of a PCD file is stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PcdEncoding {
    /// One whitespace-separated text line per point.
    Ascii,
    /// Packed little-endian rows (array of structures).
    Binary,
    /// `u32` compressed size, `u32` uncompressed size, then an LZF block holding each
    /// field's values for all points in turn (structure of arrays).
    BinaryCompressed,
}

impl PcdEncoding {
    /// The keyword used on the `DATA` line.
    fn keyword(self) -> &'static str {
        match self {
            PcdEncoding::Ascii => "ascii",
            PcdEncoding::Binary => "binary",
            PcdEncoding::BinaryCompressed => "binary_compressed",
        }
    }
}

/// One field of a PCD file, from the FIELDS, SIZE, TYPE and COUNT lines.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PcdField {
    /// Field name, e.g. `x` or `rgb`.
    pub name: String,
    /// Bytes per value: 1, 2, 4 or 8.
    pub size: usize,
    /// `'I'` (signed), `'U'` (unsigned) or `'F'` (floating point).
    pub ty: char,
    /// Values per point (e.g. 33 for an FPFH histogram).
    pub count: usize,
}

impl PcdField {
    /// Bytes the field occupies in one point.
    fn bytes(&self) -> usize {
        self.size * self.count
    }
}

/// The parsed header of a PCD file.
#[derive(Clone, Debug, PartialEq)]
pub struct PcdHeader {
    /// The VERSION value, when present.
    pub version: Option<String>,
    /// Fields in storage order.
    pub fields: Vec<PcdField>,
    /// WIDTH.
    pub width: usize,
    /// HEIGHT (1 for unorganised clouds; 1 when absent).
    pub height: usize,
    /// POINTS (WIDTH × HEIGHT when absent).
    pub points: usize,
    /// VIEWPOINT: translation `tx ty tz` then quaternion `qw qx qy qz`; points are not
    /// transformed by it.
    pub viewpoint: [f64; 7],
    /// The DATA kind.
    pub encoding: PcdEncoding,
}

/// Maps a PCD TYPE letter and SIZE to a scalar type.
fn field_scalar(ty: char, size: usize) -> Option<Scalar> {
    Some(match (ty, size) {
        ('I', 1) => Scalar::I8,
        ('I', 2) => Scalar::I16,
        ('I', 4) => Scalar::I32,
        ('I', 8) => Scalar::I64,
        ('U', 1) => Scalar::U8,
        ('U', 2) => Scalar::U16,
        ('U', 4) => Scalar::U32,
        ('U', 8) => Scalar::U64,
        ('F', 4) => Scalar::F32,
        ('F', 8) => Scalar::F64,
        _ => return None,
    })
}

/// Header lines as collected before validation.
#[derive(Default)]
struct RawHeader {
    version: Option<String>,
    names: Option<Vec<String>>,
    sizes: Option<Vec<usize>>,
    types: Option<Vec<char>>,
    counts: Option<Vec<usize>>,
    width: Option<usize>,
    height: Option<usize>,
    points: Option<usize>,
    viewpoint: Option<[f64; 7]>,
    encoding: Option<PcdEncoding>,
}

/// Parses every value of a header line, reporting the line on failure.
fn values<T: std::str::FromStr>(tokens: &[&str], line: usize, key: &str) -> Result<Vec<T>, Fault> {
    tokens.iter().map(|t| t.parse().map_err(|_| Fault::Header(format!("line {line}: bad {key} value {t:?}")))).collect()
}

/// Parses the single value of a header line.
fn single(tokens: &[&str], line: usize, key: &str) -> Result<usize, Fault> {
    match values(tokens, line, key)?[..] {
        [v] => Ok(v),
        _ => Err(Fault::Header(format!("line {line}: {key} needs exactly one value"))),
    }
}

/// Reads header lines up to and including DATA; returns them, the body and the line count.
fn collect_header(bytes: &[u8]) -> Result<(RawHeader, &[u8], usize), Fault> {
    if bytes.is_empty() {
        return Err(Fault::Header("file is empty".into()));
    }
    let mut raw = RawHeader::default();
    let mut rest = bytes;
    let mut line_no = 0;
    while raw.encoding.is_none() {
        // A final line without newline is accepted only as the DATA line.
        let (line, tail) = match split_line(rest) {
            Some(split) => split,
            None if rest.starts_with(b"DATA") => (rest, &rest[rest.len()..]),
            None => {
                return Err(Fault::Truncated(format!("header ends after {line_no} lines without a DATA line")));
            }
        };
        rest = tail;
        line_no += 1;
        let text = String::from_utf8_lossy(line);
        let tokens: Vec<&str> = text.split_ascii_whitespace().collect();
        let Some((&key, args)) = tokens.split_first() else {
            continue;
        };
        match key {
            _ if key.starts_with('#') => {}
            "VERSION" => raw.version = Some(args.join(" ")),
            "FIELDS" => raw.names = Some(args.iter().map(|s| s.to_string()).collect()),
            "SIZE" => raw.sizes = Some(values(args, line_no, key)?),
            "TYPE" => raw.types = Some(values(args, line_no, key)?),
            "COUNT" => raw.counts = Some(values(args, line_no, key)?),
            "WIDTH" => raw.width = Some(single(args, line_no, key)?),
            "HEIGHT" => raw.height = Some(single(args, line_no, key)?),
            "POINTS" => raw.points = Some(single(args, line_no, key)?),
            "VIEWPOINT" => {
                let v: Vec<f64> = values(args, line_no, key)?;
                let v = v.try_into().map_err(|_| Fault::Header(format!("line {line_no}: VIEWPOINT needs 7 values")))?;
                raw.viewpoint = Some(v);
            }
            "DATA" => {
                raw.encoding = Some(match args {
                    ["ascii"] => PcdEncoding::Ascii,
                    ["binary"] => PcdEncoding::Binary,
                    ["binary_compressed"] => PcdEncoding::BinaryCompressed,
                    _ => {
                        return Err(Fault::Unsupported(format!("DATA kind {:?}", args.join(" "))));
                    }
                })
            }
            other => {
                return Err(Fault::Header(format!("line {line_no}: unknown keyword {other:?}")));
            }
        }
    }
    Ok((raw, rest, line_no))
}

/// Checks the collected header lines for completeness and consistency.
fn validate(raw: RawHeader) -> Result<PcdHeader, Fault> {
    let missing = |key: &str| Fault::Header(format!("no {key} line"));
    let names = raw.names.ok_or_else(|| missing("FIELDS"))?;
    let sizes = raw.sizes.ok_or_else(|| missing("SIZE"))?;
    let types = raw.types.ok_or_else(|| missing("TYPE"))?;
    let counts = raw.counts.unwrap_or_else(|| vec![1; names.len()]);
    if names.is_empty() || sizes.len() != names.len() || types.len() != names.len() || counts.len() != names.len() {
        return Err(Fault::Header(format!(
            "FIELDS, SIZE, TYPE and COUNT list {}, {}, {} and {} entries",
            names.len(),
            sizes.len(),
            types.len(),
            counts.len()
        )));
    }
    let mut fields = Vec::with_capacity(names.len());
    for (((name, size), ty), count) in names.into_iter().zip(sizes).zip(types).zip(counts) {
        if field_scalar(ty, size).is_none() {
            return Err(Fault::Unsupported(format!("field '{name}' has TYPE {ty} with SIZE {size}")));
        }
        if count == 0 || count > 1 << 20 {
            return Err(Fault::Header(format!("field '{name}' has COUNT {count}")));
        }
        fields.push(PcdField { name, size, ty, count });
    }
    let width = raw.width.ok_or_else(|| missing("WIDTH"))?;
    let height = raw.height.unwrap_or(1);
    let cells =
        width.checked_mul(height).ok_or_else(|| Fault::Header(format!("WIDTH {width} × HEIGHT {height} overflows")))?;
    let points = raw.points.unwrap_or(cells);
    if points != cells {
        return Err(Fault::Header(format!("POINTS {points} differs from WIDTH {width} × HEIGHT {height}")));
    }
    Ok(PcdHeader {
        version: raw.version,
        fields,
        width,
        height,
        points,
        viewpoint: raw.viewpoint.unwrap_or([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]),
        encoding: raw.encoding.ok_or_else(|| missing("DATA"))?,
    })
}

/// Where the coordinate fields sit: field index, byte offset within a row, and type.
struct Layout {
    xyz: [(usize, usize, Scalar); 3],
    row_bytes: usize,
    /// Byte offset of each field within a row.
    offsets: Vec<usize>,
}

/// Locates `x`, `y`, `z` and computes the row layout.
fn layout(header: &PcdHeader) -> Result<Layout, Fault> {
    let mut offsets = Vec::with_capacity(header.fields.len());
    let mut row_bytes = 0usize;
    for field in &header.fields {
        offsets.push(row_bytes);
        row_bytes = row_bytes.checked_add(field.bytes()).ok_or_else(|| Fault::Header("point size overflows".into()))?;
    }
    let mut xyz = [(0, 0, Scalar::F32); 3];
    for (slot, name) in xyz.iter_mut().zip(["x", "y", "z"]) {
        let index = header
            .fields
            .iter()
            .position(|f| f.name == name)
            .ok_or_else(|| Fault::Header(format!("no '{name}' field")))?;
        let field = &header.fields[index];
        if field.count != 1 {
            return Err(Fault::Unsupported(format!("field '{name}' has COUNT {}", field.count)));
        }
        let scalar = field_scalar(field.ty, field.size).ok_or_else(|| Fault::Header(format!("bad '{name}' type")))?;
        *slot = (index, offsets[index], scalar);
    }
    Ok(Layout { xyz, row_bytes, offsets })
}

/// Reads an ascii data section: one line per point, values in field order.
fn read_ascii(header: &PcdHeader, body: &[u8], first_line: usize) -> Result<Vec<[f32; 3]>, Fault> {
    let lay = layout(header)?;
    let text = std::str::from_utf8(body).map_err(|e| Fault::Data(format!("ascii data is not text: {e}")))?;
    let mut lines =
        text.lines().enumerate().map(|(i, line)| (first_line + i, line)).filter(|(_, line)| !line.trim().is_empty());
    let mut points = Vec::with_capacity(header.points.min(text.len() / 6));
    for row in 0..header.points {
        let (line_no, line) = lines.next().ok_or_else(|| {
            Fault::Truncated(format!("header declares {} points but the file ends after {row}", header.points))
        })?;
        let mut tokens = line.split_ascii_whitespace();
        let mut values = Vec::with_capacity(header.fields.len());
        for field in &header.fields {
            // Keep the first value of each field; later COUNT values are only checked.
            for k in 0..field.count {
                let token = tokens
                    .next()
                    .ok_or_else(|| Fault::Line(line_no, format!("missing value for field '{}'", field.name)))?;
                let value: f64 = token
                    .parse()
                    .map_err(|_| Fault::Line(line_no, format!("bad number {token:?} for field '{}'", field.name)))?;
                if k == 0 {
                    values.push(value);
                }
            }
        }
        points.push(lay.xyz.map(|(index, _, _)| values[index] as f32));
    }
    Ok(points)
}

/// Decodes the coordinates of point `i` given a function mapping (field, point) to a byte offset.
fn point_at(data: &[u8], lay: &Layout, offset: impl Fn(usize, usize) -> usize, i: usize) -> Result<[f32; 3], Fault> {
    let mut p = [0f32; 3];
    for (v, &(index, _, scalar)) in p.iter_mut().zip(&lay.xyz) {
        let bytes = data.get(offset(index, i)..).unwrap_or_default();
        let value = scalar
            .decode(bytes, Endian::Little)
            .ok_or_else(|| Fault::Truncated(format!("point {i} lies past the end of the data")))?;
        *v = value as f32;
    }
    Ok(p)
}

/// Bytes needed by `points` rows of `row_bytes` each.
fn data_bytes(header: &PcdHeader, lay: &Layout) -> Result<usize, Fault> {
    header
        .points
        .checked_mul(lay.row_bytes)
        .ok_or_else(|| Fault::Header(format!("{} points of {} bytes overflow", header.points, lay.row_bytes)))
}

/// Reads a binary data section of packed rows.
fn read_binary(header: &PcdHeader, body: &[u8]) -> Result<Vec<[f32; 3]>, Fault> {
    let lay = layout(header)?;
    let needed = data_bytes(header, &lay)?;
    if body.len() < needed {
        return Err(Fault::Truncated(format!(
            "header declares {} points of {} bytes ({needed} bytes) but the file ends after {} points ({} bytes)",
            header.points,
            lay.row_bytes,
            body.len() / lay.row_bytes.max(1),
            body.len()
        )));
    }
    let offset = |field: usize, i: usize| i * lay.row_bytes + lay.offsets[field];
    (0..header.points).map(|i| point_at(body, &lay, offset, i)).collect()
}

/// Reads a binary_compressed data section: sizes, then an LZF block of columns.
fn read_compressed(header: &PcdHeader, body: &[u8]) -> Result<Vec<[f32; 3]>, Fault> {
    let lay = layout(header)?;
    let needed = data_bytes(header, &lay)?;
    let (Some(packed_len), Some(unpacked_len)) = (le_u32(body), body.get(4..).and_then(le_u32)) else {
        return Err(Fault::Truncated("binary_compressed data ends before its two size words".into()));
    };
    let (packed_len, unpacked_len) = (packed_len as usize, unpacked_len as usize);
    let packed = body.get(8..).and_then(|b| b.get(..packed_len)).ok_or_else(|| {
        Fault::Truncated(format!(
            "compressed block declares {packed_len} bytes but only {} follow the size words",
            body.len() - 8
        ))
    })?;
    if unpacked_len != needed {
        return Err(Fault::Data(format!(
            "compressed block declares {unpacked_len} uncompressed bytes but {} points of {} bytes need {needed}",
            header.points, lay.row_bytes
        )));
    }
    let data = lzf::decompress(packed, unpacked_len).map_err(|e| Fault::Data(e.to_string()))?;
    // Column `field` starts after all points' values of the earlier fields.
    let offset = |field: usize, i: usize| header.points * lay.offsets[field] + i * header.fields[field].bytes();
    (0..header.points).map(|i| point_at(&data, &lay, offset, i)).collect()
}

/// Decodes the header and point coordinates of an in-memory PCD file; `source` names it in errors.
pub fn decode_pcd(bytes: &[u8], source: &Path) -> Result<(PcdHeader, Vec<[f32; 3]>), IoError> {
    let decode = || {
        let (raw, body, header_lines) = collect_header(bytes)?;
        let header = validate(raw)?;
        let points = match header.encoding {
            PcdEncoding::Ascii => read_ascii(&header, body, header_lines + 1)?,
            PcdEncoding::Binary => read_binary(&header, body)?,
            PcdEncoding::BinaryCompressed => read_compressed(&header, body)?,
        };
        Ok((header, points))
    };
    decode().map_err(|fault: Fault| fault.at(source))
}

/// Reads the header and point coordinates of a PCD file.
pub fn read_pcd_with_header(path: impl AsRef<Path>) -> Result<(PcdHeader, Vec<[f32; 3]>), IoError> {
    let path = path.as_ref();
    decode_pcd(&read_file(path)?, path)
}

/// Reads the point coordinates of a PCD file.
pub fn read_pcd(path: impl AsRef<Path>) -> Result<Vec<[f32; 3]>, IoError> {
    read_pcd_with_header(path).map(|(_, points)| points)
}

/// Encodes points as a PCD v0.7 file with fields `x y z` (F 4) in the given encoding.
pub fn encode_pcd(points: &[[f32; 3]], encoding: PcdEncoding) -> Vec<u8> {
    let n = points.len();
    let mut out = format!(
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\n\
         TYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {}\n",
        encoding.keyword()
    )
    .into_bytes();
    match encoding {
        // Display prints the shortest text that parses back to the same f32.
        PcdEncoding::Ascii => {
            points.iter().for_each(|p| out.extend_from_slice(format!("{} {} {}\n", p[0], p[1], p[2]).as_bytes()))
        }
        PcdEncoding::Binary => points.iter().flatten().for_each(|v| out.extend_from_slice(&v.to_le_bytes())),
        PcdEncoding::BinaryCompressed => {
            let columns: Vec<u8> =
                (0..3).flat_map(|axis| points.iter().flat_map(move |p| p[axis].to_le_bytes())).collect();
            let packed = lzf::compress(&columns);
            out.extend_from_slice(&(packed.len() as u32).to_le_bytes());
            out.extend_from_slice(&(columns.len() as u32).to_le_bytes());
            out.extend_from_slice(&packed);
        }
    }
    out
}

/// Writes points as a PCD v0.7 file with fields `x y z` (F 4) in the given encoding.
pub fn write_pcd(path: impl AsRef<Path>, points: &[[f32; 3]], encoding: PcdEncoding) -> Result<(), IoError> {
    let path = path.as_ref();
    if encoding == PcdEncoding::BinaryCompressed && points.len() > (u32::MAX / 12) as usize {
        return Err(IoError::InvalidInput {
            path: path.to_path_buf(),
            reason: format!("{} points exceed binary_compressed's 4 GiB limit", points.len()),
        });
    }
    write_file(path, &encode_pcd(points, encoding))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::TempFile;
    use proptest::prelude::*;

    /// Decodes bytes under a fixed fake name.
    fn decode(bytes: &[u8]) -> Result<Vec<[f32; 3]>, IoError> {
        decode_pcd(bytes, Path::new("test.pcd")).map(|(_, p)| p)
    }

    /// Asserts decoding fails and the message contains `needle`.
    fn fails_with(bytes: &[u8], needle: &str) {
        let msg = decode(bytes).expect_err("must fail").to_string();
        assert!(msg.starts_with("test.pcd: ") && msg.contains(needle), "{msg}");
    }

    /// Sample points covering signs, fractions and magnitudes.
    fn sample() -> Vec<[f32; 3]> {
        vec![[0.0, -0.0, 1.0], [1.5e-7, -2.25, 3.0e6], [-1.0 / 3.0, 7.125, f32::MIN_POSITIVE], [0.1, 0.2, 0.3]]
    }

    const ALL: [PcdEncoding; 3] = [PcdEncoding::Ascii, PcdEncoding::Binary, PcdEncoding::BinaryCompressed];

    #[test]
    fn round_trips_every_encoding_through_a_file() {
        for encoding in ALL {
            let file = TempFile::new("pcd-rt", "pcd");
            write_pcd(file.path(), &sample(), encoding).expect("write");
            let (header, points) = read_pcd_with_header(file.path()).expect("read");
            assert_eq!(points, sample(), "{encoding:?}");
            assert_eq!((header.width, header.height, header.points, header.encoding), (4, 1, 4, encoding));
            assert!(decode(&encode_pcd(&[], encoding)).expect("empty").is_empty());
        }
    }

    /// Fields of the rich test layout: (name, TYPE, SIZE, COUNT).
    const RICH: [(&str, char, usize, usize); 5] =
        [("rgb", 'U', 4, 1), ("x", 'F', 4, 1), ("hist", 'F', 4, 3), ("y", 'F', 8, 1), ("z", 'I', 2, 1)];

    /// Encodes one value with the given PCD type and size.
    fn encode_value(ty: char, size: usize, v: f64) -> Vec<u8> {
        match (ty, size) {
            ('U', 4) => (v as u32).to_le_bytes().to_vec(),
            ('F', 4) => (v as f32).to_le_bytes().to_vec(),
            ('F', 8) => v.to_le_bytes().to_vec(),
            ('I', 2) => (v as i16).to_le_bytes().to_vec(),
            _ => unreachable!("test layout only"),
        }
    }

    /// A file with an rgb field before x, a COUNT 3 field, a double y and a short z.
    fn rich_file(encoding: PcdEncoding) -> Vec<u8> {
        let rows: [[f64; 7]; 2] =
            [[16_711_680.0, 1.5, 0.1, 0.2, 0.3, -2.75, 7.0], [255.0, -3.0, 1.0, 2.0, 3.0, 0.5, -9.0]];
        let mut out = b"# .PCD v0.7\nVERSION 0.7\nFIELDS rgb x hist y z\nSIZE 4 4 4 8 2\nTYPE U F F F I\n\
                        COUNT 1 1 3 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 1 2 3 1 0 0 0\nPOINTS 2\n"
            .to_vec();
        out.extend_from_slice(format!("DATA {}\n", encoding.keyword()).as_bytes());
        // Split each row into per-field value groups.
        let fields = |row: &[f64; 7]| -> Vec<Vec<u8>> {
            let mut k = 0;
            RICH.iter()
                .map(|&(_, ty, size, count)| {
                    let bytes = (0..count).flat_map(|j| encode_value(ty, size, row[k + j])).collect();
                    k += count;
                    bytes
                })
                .collect()
        };
        match encoding {
            PcdEncoding::Ascii => rows.iter().for_each(|r| {
                let text: Vec<String> = r.iter().map(|v| v.to_string()).collect();
                out.extend_from_slice(format!("{}\n", text.join(" ")).as_bytes());
            }),
            PcdEncoding::Binary => rows.iter().for_each(|r| out.extend(fields(r).concat())),
            PcdEncoding::BinaryCompressed => {
                let per_row: Vec<Vec<Vec<u8>>> = rows.iter().map(fields).collect();
                let columns: Vec<u8> =
                    (0..RICH.len()).flat_map(|f| per_row.iter().flat_map(move |r| r[f].clone())).collect();
                let packed = lzf::compress(&columns);
                out.extend_from_slice(&(packed.len() as u32).to_le_bytes());
                out.extend_from_slice(&(columns.len() as u32).to_le_bytes());
                out.extend(packed);
            }
        }
        out
    }

    #[test]
    fn reads_rgb_count3_double_and_short_fields_in_every_encoding() {
        for encoding in ALL {
            let file = TempFile::with_bytes("pcd-rich", "pcd", &rich_file(encoding));
            let (header, points) = read_pcd_with_header(file.path()).expect("read");
            assert_eq!(points, vec![[1.5, -2.75, 7.0], [-3.0, 0.5, -9.0]], "{encoding:?}");
            assert_eq!(header.viewpoint, [1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0]);
            assert_eq!(header.fields[2], PcdField { name: "hist".into(), size: 4, ty: 'F', count: 3 });
        }
    }

    /// A minimal header with `extra` lines before DATA and the given DATA line.
    fn header(extra: &str, data: &str) -> String {
        format!("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\n{extra}DATA {data}\n")
    }

    #[test]
    fn rejects_malformed_headers() {
        fails_with(b"", "file is empty");
        fails_with(b"# .PCD v0.7\nFIELDS x y z\nSIZE 4 4 4\n", "without a DATA line");
        fails_with(header("", "binary_zstd").as_bytes(), "DATA kind \"binary_zstd\"");
        fails_with(b"FIELDS x y z\nSIZE 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n", "entries");
        fails_with(b"FIELDS x y w\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n", "no 'z' field");
        fails_with(b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 2 1 1\nWIDTH 1\nDATA ascii\n1 2 3 4\n", "COUNT 2");
        fails_with(b"FIELDS x y z\nSIZE 4 3 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n", "SIZE 3");
        fails_with(b"FIELDS x y z\nSIZE 4 4 4\nTYPE F Q F\nWIDTH 1\nDATA ascii\n", "TYPE Q");
        fails_with(header("POINTS 3\n", "ascii").as_bytes(), "POINTS 3 differs");
        fails_with(header("VIEWPOINT 0 0 0 1 0 0\n", "ascii").as_bytes(), "VIEWPOINT needs 7");
        fails_with(header("WIDTH lots\n", "ascii").as_bytes(), "bad WIDTH value");
        fails_with(header("COLOUR red\n", "ascii").as_bytes(), "unknown keyword");
        fails_with(b"SIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n", "no FIELDS line");
        fails_with(b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nDATA ascii\n", "no WIDTH line");
    }

    #[test]
    fn rejects_bad_or_short_data() {
        fails_with(
            format!("{}1 2 3\n4 x 6\n", header("", "ascii")).as_bytes(),
            "line 8: bad number \"x\" for field 'y'",
        );
        fails_with(format!("{}1 2 3\n4 5\n", header("", "ascii")).as_bytes(), "missing value for field 'z'");
        fails_with(
            format!("{}1 2 3\n", header("", "ascii")).as_bytes(),
            "header declares 2 points but the file ends after 1",
        );
        let mut short = header("", "binary").into_bytes();
        short.extend([0u8; 20]);
        fails_with(&short, "ends after 1 points (20 bytes)");
    }

    #[test]
    fn rejects_inconsistent_or_corrupt_compressed_blocks() {
        let with_block = |packed: u32, unpacked: u32, block: &[u8]| {
            let mut bytes = header("", "binary_compressed").into_bytes();
            bytes.extend(packed.to_le_bytes());
            bytes.extend(unpacked.to_le_bytes());
            bytes.extend_from_slice(block);
            bytes
        };
        let good = lzf::compress(&[0u8; 24]);
        fails_with(
            &with_block(good.len() as u32, 20, &good),
            "declares 20 uncompressed bytes but 2 points of 12 bytes need 24",
        );
        fails_with(&with_block(good.len() as u32 + 10, 24, &good), "only");
        fails_with(&with_block(2, 24, &[1 << 5, 0]), "back-reference");
        fails_with(&with_block(1, 24, &[0]), "LZF");
        let mut tiny = header("", "binary_compressed").into_bytes();
        tiny.extend([1, 0, 0]);
        fails_with(&tiny, "size words");
    }

    proptest! {
        #[test]
        fn arbitrary_bodies_never_panic(body in proptest::collection::vec(any::<u8>(), 0..300), kind in 0usize..3) {
            let mut bytes = header("", ["ascii", "binary", "binary_compressed"][kind]).into_bytes();
            bytes.extend(body);
            let _ = decode(&bytes);
        }

        #[test]
        fn arbitrary_files_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
            let _ = decode(&bytes);
        }
    }
}
