//! PLY (Stanford polygon format) point reading and writing.
//!
//! Reads `ascii`, `binary_little_endian` and `binary_big_endian` files whose `vertex`
//! element has scalar `x`, `y` and `z` properties of any PLY type; other properties and
//! other elements (including list properties such as face indices) are skipped.

use std::path::Path;

use super::bytes::{Cursor, Endian, Scalar, split_line};
use super::error::{Fault, IoError, read_file, write_file};

/// Body encoding of a PLY file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlyFormat {
    /// Whitespace-separated text, one element row per line.
    Ascii,
    /// Packed binary, least significant byte first.
    BinaryLittleEndian,
    /// Packed binary, most significant byte first.
    BinaryBigEndian,
}

impl PlyFormat {
    /// The keyword used on the header's `format` line.
    fn keyword(self) -> &'static str {
        match self {
            PlyFormat::Ascii => "ascii",
            PlyFormat::BinaryLittleEndian => "binary_little_endian",
            PlyFormat::BinaryBigEndian => "binary_big_endian",
        }
    }
}

/// The type of one property.
#[derive(Clone, Copy, Debug)]
enum PropKind {
    /// A single value.
    Scalar(Scalar),
    /// A length (of type `count`) followed by that many `item` values.
    List { count: Scalar, item: Scalar },
}

/// One `property` line.
#[derive(Debug)]
struct Property {
    name: String,
    kind: PropKind,
}

/// One `element` line with its properties.
#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

/// The parsed header.
#[derive(Debug)]
struct Header {
    format: PlyFormat,
    elements: Vec<Element>,
    /// Number of header lines, `end_header` included.
    lines: usize,
}

/// Maps a PLY type name (both the classic and the sized spelling) to a scalar type.
fn scalar_type(name: &str) -> Option<Scalar> {
    Some(match name {
        "char" | "int8" => Scalar::I8,
        "uchar" | "uint8" => Scalar::U8,
        "short" | "int16" => Scalar::I16,
        "ushort" | "uint16" => Scalar::U16,
        "int" | "int32" => Scalar::I32,
        "uint" | "uint32" => Scalar::U32,
        "int64" => Scalar::I64,
        "uint64" => Scalar::U64,
        "float" | "float32" => Scalar::F32,
        "double" | "float64" => Scalar::F64,
        _ => return None,
    })
}

/// Parses a type name or reports it with its header line number.
fn parse_type(name: &str, line: usize) -> Result<Scalar, Fault> {
    scalar_type(name).ok_or_else(|| Fault::Header(format!("line {line}: unknown property type {name:?}")))
}

/// Parses the header and returns it with the body bytes that follow `end_header`.
fn parse_header(bytes: &[u8]) -> Result<(Header, &[u8]), Fault> {
    if bytes.is_empty() {
        return Err(Fault::Header("file is empty".into()));
    }
    let first = split_line(bytes).map_or(bytes, |(line, _)| line);
    if first.trim_ascii() != b"ply" {
        return Err(Fault::Header("missing 'ply' magic on the first line".into()));
    }
    let mut rest = bytes;
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut line_no = 0;
    loop {
        // Take the next line; a last line without newline may only be `end_header`.
        let (line, tail) = match split_line(rest) {
            Some(split) => split,
            None if rest.trim_ascii() == b"end_header" => (rest, &rest[rest.len()..]),
            None => {
                return Err(Fault::Truncated(format!("header ends after {line_no} lines without 'end_header'")));
            }
        };
        rest = tail;
        line_no += 1;
        if line_no == 1 {
            continue;
        }
        let text = String::from_utf8_lossy(line);
        let tokens: Vec<&str> = text.split_ascii_whitespace().collect();
        let bad = |what: &str| Fault::Header(format!("line {line_no}: {what}: {:?}", text.trim()));
        match tokens.first().copied() {
            None | Some("comment") | Some("obj_info") => {}
            Some("format") => {
                let [_, kind, _version] = tokens[..] else {
                    return Err(bad("expected 'format <kind> <version>'"));
                };
                format = Some(match kind {
                    "ascii" => PlyFormat::Ascii,
                    "binary_little_endian" => PlyFormat::BinaryLittleEndian,
                    "binary_big_endian" => PlyFormat::BinaryBigEndian,
                    other => return Err(Fault::Unsupported(format!("PLY format {other:?}"))),
                });
            }
            Some("element") => {
                let [_, name, count] = tokens[..] else {
                    return Err(bad("expected 'element <name> <count>'"));
                };
                let count = count.parse().map_err(|_| bad("bad element count"))?;
                elements.push(Element { name: name.to_string(), count, props: Vec::new() });
            }
            Some("property") => {
                let element = elements.last_mut().ok_or_else(|| bad("property before any element"))?;
                let (name, kind) = match tokens[..] {
                    [_, "list", count, item, name] => {
                        let count = parse_type(count, line_no)?;
                        if !count.is_integer() {
                            return Err(bad("list length type must be an integer"));
                        }
                        (name, PropKind::List { count, item: parse_type(item, line_no)? })
                    }
                    [_, ty, name] if ty != "list" => (name, PropKind::Scalar(parse_type(ty, line_no)?)),
                    _ => {
                        return Err(bad("expected 'property <type> <name>' or 'property list <type> <type> <name>'"));
                    }
                };
                element.props.push(Property { name: name.to_string(), kind });
            }
            Some("end_header") => break,
            Some(other) => return Err(bad(&format!("unknown keyword {other:?}"))),
        }
    }
    let format = format.ok_or_else(|| Fault::Header("no 'format' line".into()))?;
    Ok((Header { format, elements, lines: line_no }, rest))
}

/// Indices of the `x`, `y`, `z` properties of the vertex element (an index per slot).
fn xyz_slots(vertex: &Element) -> Result<Vec<Option<usize>>, Fault> {
    let mut slots = vec![None; vertex.props.len()];
    for (axis, name) in ["x", "y", "z"].iter().enumerate() {
        let index = vertex
            .props
            .iter()
            .position(|p| p.name == *name)
            .ok_or_else(|| Fault::Header(format!("vertex element has no '{name}' property")))?;
        if matches!(vertex.props[index].kind, PropKind::List { .. }) {
            return Err(Fault::Header(format!("vertex property '{name}' is a list")));
        }
        slots[index] = Some(axis);
    }
    Ok(slots)
}

/// The error for an element whose rows run out after `row` of them.
fn ran_out(element: &Element, row: usize) -> Fault {
    let what = if element.name == "vertex" { "vertices".to_string() } else { format!("'{}' elements", element.name) };
    Fault::Truncated(format!("header declares {} {what} but the file ends after {row}", element.count))
}

/// Converts a decoded list length to `usize`, rejecting negative or fractional values.
fn list_len(value: f64) -> Result<usize, Fault> {
    if value >= 0.0 && value.fract() == 0.0 && value <= u32::MAX as f64 {
        Ok(value as usize)
    } else {
        Err(Fault::Data(format!("invalid list length {value}")))
    }
}

/// Reads (or, for non-vertex elements, skips) the rows of a binary body.
fn read_binary(header: &Header, body: &[u8], endian: Endian) -> Result<Vec<[f32; 3]>, Fault> {
    let mut cursor = Cursor::new(body);
    for element in &header.elements {
        let is_vertex = element.name == "vertex";
        // Rows without properties occupy no data, however many the header declares.
        if element.props.is_empty() {
            continue;
        }
        let slots = if is_vertex { xyz_slots(element)? } else { vec![None; element.props.len()] };
        let mut points = Vec::with_capacity(if is_vertex { element.count.min(cursor.remaining() / 3) } else { 0 });
        for row in 0..element.count {
            let mut xyz = [0f32; 3];
            for (prop, slot) in element.props.iter().zip(&slots) {
                match prop.kind {
                    PropKind::Scalar(ty) => {
                        let value = cursor.scalar(ty, endian).ok_or_else(|| ran_out(element, row))?;
                        if let Some(axis) = slot {
                            xyz[*axis] = value as f32;
                        }
                    }
                    PropKind::List { count, item } => {
                        let len = list_len(cursor.scalar(count, endian).ok_or_else(|| ran_out(element, row))?)?;
                        let size = len.checked_mul(item.size()).ok_or_else(|| ran_out(element, row))?;
                        cursor.take(size).ok_or_else(|| ran_out(element, row))?;
                    }
                }
            }
            if is_vertex {
                points.push(xyz);
            }
        }
        // Elements after the vertex element are never needed.
        if is_vertex {
            return Ok(points);
        }
    }
    Err(Fault::Header("no 'vertex' element".into()))
}

/// Parses one ascii token as a number.
fn ascii_number(token: Option<&str>, line: usize, prop: &str) -> Result<f64, Fault> {
    let token = token.ok_or_else(|| Fault::Line(line, format!("missing value for property '{prop}'")))?;
    token.parse().map_err(|_| Fault::Line(line, format!("bad number {token:?} for property '{prop}'")))
}

/// Reads (or, for non-vertex elements, skips) the rows of an ascii body, one row per line.
fn read_ascii(header: &Header, body: &[u8]) -> Result<Vec<[f32; 3]>, Fault> {
    let text = std::str::from_utf8(body).map_err(|e| Fault::Data(format!("ascii body is not text: {e}")))?;
    let mut rows = text
        .lines()
        .enumerate()
        .map(|(i, line)| (header.lines + i + 1, line))
        .filter(|(_, line)| !line.trim().is_empty());
    for element in &header.elements {
        let is_vertex = element.name == "vertex";
        // Rows without properties occupy no data, however many the header declares.
        if element.props.is_empty() {
            continue;
        }
        let slots = if is_vertex { xyz_slots(element)? } else { vec![None; element.props.len()] };
        let mut points = Vec::with_capacity(if is_vertex { element.count.min(text.len() / 6) } else { 0 });
        for row in 0..element.count {
            let (line_no, line) = rows.next().ok_or_else(|| ran_out(element, row))?;
            let mut tokens = line.split_ascii_whitespace();
            let mut xyz = [0f32; 3];
            for (prop, slot) in element.props.iter().zip(&slots) {
                match prop.kind {
                    PropKind::Scalar(_) => {
                        let value = ascii_number(tokens.next(), line_no, &prop.name)?;
                        if let Some(axis) = slot {
                            xyz[*axis] = value as f32;
                        }
                    }
                    PropKind::List { .. } => {
                        let len = list_len(ascii_number(tokens.next(), line_no, &prop.name)?)?;
                        for _ in 0..len {
                            ascii_number(tokens.next(), line_no, &prop.name)?;
                        }
                    }
                }
            }
            if is_vertex {
                points.push(xyz);
            }
        }
        if is_vertex {
            return Ok(points);
        }
    }
    Err(Fault::Header("no 'vertex' element".into()))
}

/// Decodes the vertex positions of an in-memory PLY file; `source` only names it in errors.
pub fn decode_ply(bytes: &[u8], source: &Path) -> Result<Vec<[f32; 3]>, IoError> {
    let decode = || {
        let (header, body) = parse_header(bytes)?;
        // Validate x/y/z even when an earlier element would fail first.
        let vertex = header.elements.iter().find(|e| e.name == "vertex");
        xyz_slots(vertex.ok_or_else(|| Fault::Header("no 'vertex' element".into()))?)?;
        match header.format {
            PlyFormat::Ascii => read_ascii(&header, body),
            PlyFormat::BinaryLittleEndian => read_binary(&header, body, Endian::Little),
            PlyFormat::BinaryBigEndian => read_binary(&header, body, Endian::Big),
        }
    };
    decode().map_err(|fault| fault.at(source))
}

/// Reads the vertex positions of a PLY file.
pub fn read_ply(path: impl AsRef<Path>) -> Result<Vec<[f32; 3]>, IoError> {
    let path = path.as_ref();
    decode_ply(&read_file(path)?, path)
}

/// Encodes points as a PLY file with a single `vertex` element of `float x y z`.
pub fn encode_ply(points: &[[f32; 3]], format: PlyFormat) -> Vec<u8> {
    encode_vertices(points, None, format)
}

/// Encodes points with one colour each (`float x y z`, `uchar red green blue`): what viewers such as
/// MeshLab, CloudCompare and Open3D show in colour. `colours` must be as long as `points`.
pub fn encode_coloured_ply(points: &[[f32; 3]], colours: &[[u8; 3]], format: PlyFormat) -> Vec<u8> {
    assert_eq!(points.len(), colours.len(), "one colour per point");
    encode_vertices(points, Some(colours), format)
}

fn encode_vertices(points: &[[f32; 3]], colours: Option<&[[u8; 3]]>, format: PlyFormat) -> Vec<u8> {
    let colour_properties = match colours {
        Some(_) => "property uchar red\nproperty uchar green\nproperty uchar blue\n",
        None => "",
    };
    let mut out = format!(
        "ply\nformat {} 1.0\ncomment written by cofinet\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\n{colour_properties}end_header\n",
        format.keyword(),
        points.len()
    )
    .into_bytes();
    for (i, p) in points.iter().enumerate() {
        let colour = colours.map(|c| c[i]);
        match format {
            // Display prints the shortest text that parses back to the same f32.
            PlyFormat::Ascii => {
                out.extend_from_slice(format!("{} {} {}", p[0], p[1], p[2]).as_bytes());
                if let Some([r, g, b]) = colour {
                    out.extend_from_slice(format!(" {r} {g} {b}").as_bytes());
                }
                out.push(b'\n');
            }
            PlyFormat::BinaryLittleEndian => p.iter().for_each(|v| out.extend_from_slice(&v.to_le_bytes())),
            PlyFormat::BinaryBigEndian => p.iter().for_each(|v| out.extend_from_slice(&v.to_be_bytes())),
        }
        if let (Some(c), PlyFormat::BinaryLittleEndian | PlyFormat::BinaryBigEndian) = (colour, format) {
            out.extend_from_slice(&c);
        }
    }
    out
}

/// Writes points as a PLY file (`float x y z`) in the given format.
pub fn write_ply(path: impl AsRef<Path>, points: &[[f32; 3]], format: PlyFormat) -> Result<(), IoError> {
    write_file(path.as_ref(), &encode_ply(points, format))
}

/// Writes coloured points as a PLY file (see [`encode_coloured_ply`]).
pub fn write_coloured_ply(
    path: impl AsRef<Path>,
    points: &[[f32; 3]],
    colours: &[[u8; 3]],
    format: PlyFormat,
) -> Result<(), IoError> {
    write_file(path.as_ref(), &encode_coloured_ply(points, colours, format))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::TempFile;
    use proptest::prelude::*;

    /// Sample points covering signs, fractions and magnitudes.
    fn sample() -> Vec<[f32; 3]> {
        vec![[0.0, -0.0, 1.0], [1.5e-7, -2.25, 3.0e6], [-1.0 / 3.0, 7.125, f32::MAX], [0.1, 0.2, 0.3]]
    }

    /// Decodes bytes under a fixed fake name.
    fn decode(bytes: &[u8]) -> Result<Vec<[f32; 3]>, IoError> {
        decode_ply(bytes, Path::new("test.ply"))
    }

    #[test]
    fn round_trips_every_format_through_a_file() {
        for format in [PlyFormat::Ascii, PlyFormat::BinaryLittleEndian, PlyFormat::BinaryBigEndian] {
            let file = TempFile::new("ply-rt", "ply");
            write_ply(file.path(), &sample(), format).expect("write");
            assert_eq!(read_ply(file.path()).expect("read"), sample(), "{format:?}");
        }
    }

    #[test]
    fn coloured_points_read_back_and_keep_their_colours() {
        let colours: Vec<[u8; 3]> = (0..sample().len() as u8).map(|i| [i, 100 + i, 255 - i]).collect();
        for format in [PlyFormat::Ascii, PlyFormat::BinaryLittleEndian, PlyFormat::BinaryBigEndian] {
            let bytes = encode_coloured_ply(&sample(), &colours, format);
            assert_eq!(decode(&bytes).expect("read"), sample(), "{format:?}");
            let body = &bytes[bytes.windows(11).position(|w| w == b"end_header\n").expect("header") + 11..];
            match format {
                PlyFormat::Ascii => {
                    let last = std::str::from_utf8(body).expect("text").lines().nth(3).expect("4 rows");
                    assert!(last.ends_with(" 3 103 252"), "{last}");
                }
                // Rows of 3 floats and 3 bytes.
                _ => {
                    assert_eq!(body.len(), sample().len() * 15);
                    assert_eq!(&body[3 * 15 + 12..], &[3, 103, 252]);
                }
            }
        }
    }

    #[test]
    fn round_trips_an_empty_cloud() {
        assert!(decode(&encode_ply(&[], PlyFormat::BinaryLittleEndian)).expect("read").is_empty());
    }

    /// A binary file with a face element before the vertex element, normals, colours
    /// and double coordinates in a shuffled order, then a trailing face element.
    fn rich_binary(endian: Endian) -> Vec<u8> {
        let tag = if endian == Endian::Little { "binary_little_endian" } else { "binary_big_endian" };
        let mut out = format!(
            "ply\nformat {tag} 1.0\ncomment made by hand\nobj_info synthetic\n\
             element camera 1\nproperty list uchar int ids\nproperty float64 focal\n\
             element vertex 2\nproperty float nx\nproperty double z\nproperty uint8 red\n\
             property double x\nproperty uchar green\nproperty double y\nproperty uchar blue\n\
             property float ny\nproperty float nz\n\
             element face 1\nproperty list uchar int vertex_indices\nend_header\n"
        )
        .into_bytes();
        let put = |out: &mut Vec<u8>, le: &[u8], be: &[u8]| {
            out.extend_from_slice(if endian == Endian::Little { le } else { be })
        };
        // camera: 3 ids and a focal length.
        out.push(3);
        for id in [7i32, 8, 9] {
            put(&mut out, &id.to_le_bytes(), &id.to_be_bytes());
        }
        put(&mut out, &500.0f64.to_le_bytes(), &500.0f64.to_be_bytes());
        for (x, y, z) in [(1.25f64, -2.5f64, 3.75f64), (-0.5, 0.125, 1e3)] {
            put(&mut out, &0.5f32.to_le_bytes(), &0.5f32.to_be_bytes());
            put(&mut out, &z.to_le_bytes(), &z.to_be_bytes());
            out.push(255);
            put(&mut out, &x.to_le_bytes(), &x.to_be_bytes());
            out.push(128);
            put(&mut out, &y.to_le_bytes(), &y.to_be_bytes());
            out.push(0);
            for n in [0.25f32, 0.75] {
                put(&mut out, &n.to_le_bytes(), &n.to_be_bytes());
            }
        }
        // face: a triangle.
        out.push(3);
        for id in [0i32, 1, 0] {
            put(&mut out, &id.to_le_bytes(), &id.to_be_bytes());
        }
        out
    }

    #[test]
    fn reads_extra_properties_lists_and_doubles_in_both_byte_orders() {
        let expected = vec![[1.25, -2.5, 3.75], [-0.5, 0.125, 1000.0]];
        for endian in [Endian::Little, Endian::Big] {
            let file = TempFile::with_bytes("ply-rich", "ply", &rich_binary(endian));
            assert_eq!(read_ply(file.path()).expect("read"), expected, "{endian:?}");
        }
    }

    #[test]
    fn reads_ascii_with_extra_properties_and_faces() {
        let text = "ply\r\nformat ascii 1.0\r\ncomment c\r\nelement vertex 2\r\nproperty float x\r\n\
                    property short y\r\nproperty uchar red\r\nproperty float32 z\r\n\
                    element face 1\r\nproperty list uint8 int32 vertex_indices\r\nend_header\r\n\
                    1.5 -2 255 3e-2\r\n\r\n-4 5 0 6.5\r\n3 0 1 1\r\n";
        assert_eq!(decode(text.as_bytes()).expect("read"), vec![[1.5, -2.0, 0.03], [-4.0, 5.0, 6.5]]);
    }

    #[test]
    fn reads_every_integer_type_as_coordinates() {
        for (ty, bytes, value) in [
            ("char", vec![0xfeu8], -2.0),
            ("int8", vec![0xfe], -2.0),
            ("uchar", vec![0x02], 2.0),
            ("short", (-2i16).to_le_bytes().to_vec(), -2.0),
            ("uint16", 2u16.to_le_bytes().to_vec(), 2.0),
            ("int", (-2i32).to_le_bytes().to_vec(), -2.0),
            ("uint32", 2u32.to_le_bytes().to_vec(), 2.0),
            ("float64", (-2.0f64).to_le_bytes().to_vec(), -2.0),
        ] {
            let mut file = format!(
                "ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty {ty} x\nproperty {ty} y\nproperty {ty} z\nend_header\n"
            )
            .into_bytes();
            (0..3).for_each(|_| file.extend_from_slice(&bytes));
            assert_eq!(decode(&file).expect(ty), vec![[value; 3]], "{ty}");
        }
    }

    #[test]
    #[cfg_attr(not(shared_data), ignore = "needs the reference data in ../shared")]
    fn reads_a_real_3dmatch_fragment() {
        let path = Path::new(env!("COFINET_SHARED_DIR")).join("data/clouds/3dmatch_hotel3_cloud_bin_15.ply");
        let path = path.as_path();
        let points = read_ply(path).expect("read real file");
        assert_eq!(points.len(), 20237);
        assert!(points.iter().flatten().all(|v| v.is_finite() && v.abs() < 100.0));
    }

    /// Asserts decoding fails and the message contains `needle`.
    fn fails_with(bytes: &[u8], needle: &str) {
        let err = decode(bytes).expect_err("must fail");
        let msg = err.to_string();
        assert!(msg.starts_with("test.ply: ") && msg.contains(needle), "{msg}");
    }

    const XYZ: &str = "property float x\nproperty float y\nproperty float z\nend_header\n";

    #[test]
    fn rejects_malformed_headers() {
        fails_with(b"", "file is empty");
        fails_with(b"plx\nformat ascii 1.0\n", "magic");
        fails_with(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n", "without 'end_header'");
        fails_with(b"ply", "without 'end_header'");
        fails_with(
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n0 0\n",
            "no 'z' property",
        );
        fails_with(
            format!("ply\nformat binary_middle_endian 1.0\nelement vertex 0\n{XYZ}").as_bytes(),
            "binary_middle_endian",
        );
        fails_with(format!("ply\nelement vertex 0\n{XYZ}").as_bytes(), "no 'format' line");
        fails_with(format!("ply\nformat ascii 1.0\nelement vertex many\n{XYZ}").as_bytes(), "bad element count");
        fails_with(
            format!("ply\nformat ascii 1.0\nelement vertex 99999999999999999999999\n{XYZ}").as_bytes(),
            "bad element count",
        );
        fails_with(b"ply\nformat ascii 1.0\nproperty float x\nend_header\n", "property before any element");
        fails_with(b"ply\nformat ascii 1.0\nelement vertex 0\nproperty quad x\nend_header\n", "unknown property type");
        fails_with(b"ply\nformat ascii 1.0\nelement vertex 0\nproperty list float int x\nend_header\n", "integer");
        fails_with(b"ply\nformat ascii 1.0\nbogus line\nend_header\n", "unknown keyword");
        fails_with(b"ply\nformat ascii 1.0\nelement face 0\nend_header\n", "no 'vertex' element");
    }

    #[test]
    fn rejects_short_bodies_with_counts_in_the_message() {
        let mut bin = format!("ply\nformat binary_little_endian 1.0\nelement vertex 1000\n{XYZ}").into_bytes();
        bin.extend(std::iter::repeat_n(0u8, 512 * 12 + 5));
        fails_with(&bin, "header declares 1000 vertices but the file ends after 512");
        let ascii = format!("ply\nformat ascii 1.0\nelement vertex 3\n{XYZ}1 2 3\n4 5 6\n");
        fails_with(ascii.as_bytes(), "header declares 3 vertices but the file ends after 2");
        let faces = format!(
            "ply\nformat binary_big_endian 1.0\nelement face 2\nproperty list uchar int i\nelement vertex 0\n{XYZ}\x01"
        );
        fails_with(faces.as_bytes(), "header declares 2 'face' elements but the file ends after 0");
    }

    #[test]
    fn skips_huge_elements_without_properties_instantly() {
        for format in ["ascii", "binary_little_endian"] {
            let mut file = format!("ply\nformat {format} 1.0\nelement junk 1000000000000000\nelement vertex 1\n{XYZ}")
                .into_bytes();
            file.extend(if format == "ascii" {
                b"1 2 3\n".to_vec()
            } else {
                [1f32, 2.0, 3.0].iter().flat_map(|v| v.to_le_bytes()).collect()
            });
            assert_eq!(decode(&file).expect(format), vec![[1.0, 2.0, 3.0]]);
        }
    }

    #[test]
    fn rejects_bad_ascii_values() {
        fails_with(
            format!("ply\nformat ascii 1.0\nelement vertex 1\n{XYZ}1 abc 3\n").as_bytes(),
            "line 8: bad number \"abc\" for property 'y'",
        );
        fails_with(
            format!("ply\nformat ascii 1.0\nelement vertex 1\n{XYZ}1 2\n").as_bytes(),
            "missing value for property 'z'",
        );
        let list =
            format!("ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int i\nelement vertex 0\n{XYZ}-1\n");
        fails_with(list.as_bytes(), "invalid list length");
        fails_with(format!("ply\nformat ascii 1.0\nelement vertex 1\n{XYZ}\u{0}\u{ff}").as_bytes(), "");
    }

    proptest! {
        #[test]
        fn binary_round_trip_preserves_bits(points in proptest::collection::vec(proptest::array::uniform3(any::<f32>()), 0..50)) {
            for format in [PlyFormat::BinaryLittleEndian, PlyFormat::BinaryBigEndian, PlyFormat::Ascii] {
                let back = decode(&encode_ply(&points, format)).expect("decode");
                let bits = |p: &[[f32; 3]]| p.iter().flatten().map(|v| if v.is_nan() { u32::MAX } else { v.to_bits() }).collect::<Vec<_>>();
                prop_assert_eq!(bits(&back), bits(&points));
            }
        }

        #[test]
        fn arbitrary_bytes_never_panic(body in proptest::collection::vec(any::<u8>(), 0..200), head in 0usize..4) {
            let headers = [
                "",
                "ply\nformat ascii 1.0\nelement vertex 3\nproperty list uchar float x\nproperty float y\nproperty float z\nend_header\n",
                "ply\nformat binary_little_endian 1.0\nelement face 2\nproperty list int uchar f\nelement vertex 4\nproperty double x\nproperty float y\nproperty char z\nend_header\n",
                "ply\nformat ascii 1.0\nelement face 2\nproperty list uchar int f\nelement vertex 2\nproperty int x\nproperty float y\nproperty char z\nend_header\n",
            ];
            let mut bytes = headers[head].as_bytes().to_vec();
            bytes.extend_from_slice(&body);
            let _ = decode(&bytes);
        }
    }
}
