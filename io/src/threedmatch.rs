//! 3DMatch benchmark ground truth: `gt.log` (poses) and `gt.info` (information matrices).
//!
//! Both files are sequences of records. Each record starts with a line `i j n` (two
//! fragment indices and the number of fragments in the scene), followed by the rows of a
//! matrix: 4 rows of 4 numbers in `gt.log`, 6 rows of 6 numbers in `gt.info`. Blank lines
//! are ignored.
//!
//! In the 3DMatch benchmark the transform of record `i j` maps points of fragment `j`
//! into the frame of fragment `i`: `p_i = T · p_j`. So for registration, fragment `j` is
//! the source and fragment `i` the target; [`GtLogEntry::src`] and [`GtLogEntry::tgt`]
//! name this.

use std::path::Path;

use nalgebra::{Matrix4, Matrix6};

use super::error::{Fault, IoError, read_file, write_file};

/// One `gt.log` record: the ground-truth pose between two fragments.
#[derive(Clone, Debug, PartialEq)]
pub struct GtLogEntry {
    /// First index on the record line (`i`): the target fragment.
    pub first: usize,
    /// Second index on the record line (`j`): the source fragment.
    pub second: usize,
    /// Number of fragments in the scene.
    pub n_fragments: usize,
    /// Rigid transform mapping fragment `second` into the frame of fragment `first`.
    pub transform: Matrix4<f64>,
}

impl GtLogEntry {
    /// The source fragment (`j`, the one [`Self::transform`] moves).
    pub fn src(&self) -> usize {
        self.second
    }

    /// The target fragment (`i`, whose frame [`Self::transform`] maps into).
    pub fn tgt(&self) -> usize {
        self.first
    }
}

/// One `gt.info` record: the 6×6 information matrix of a fragment pair.
#[derive(Clone, Debug, PartialEq)]
pub struct GtInfoEntry {
    /// First index on the record line (`i`): the target fragment.
    pub first: usize,
    /// Second index on the record line (`j`): the source fragment.
    pub second: usize,
    /// Number of fragments in the scene.
    pub n_fragments: usize,
    /// Information matrix used by the benchmark's RMSE-based recall.
    pub information: Matrix6<f64>,
}

impl GtInfoEntry {
    /// The source fragment (`j`), as for [`GtLogEntry::src`].
    pub fn src(&self) -> usize {
        self.second
    }

    /// The target fragment (`i`), as for [`GtLogEntry::tgt`].
    pub fn tgt(&self) -> usize {
        self.first
    }
}

/// A parsed record: `[i, j, n]` and the matrix values in row-major order.
type Record = ([usize; 3], Vec<f64>);

/// Parses records whose matrices have `dim` rows of `dim` numbers.
fn parse_records(bytes: &[u8], dim: usize) -> Result<Vec<Record>, Fault> {
    let text = std::str::from_utf8(bytes).map_err(|e| Fault::Data(format!("not UTF-8 text: {e}")))?;
    let mut lines = text.lines().enumerate().map(|(i, line)| (i + 1, line)).filter(|(_, line)| !line.trim().is_empty());
    let mut records = Vec::new();
    while let Some((header_line, line)) = lines.next() {
        // Record header: exactly three non-negative integers.
        let ids: Vec<usize> =
            line.split_ascii_whitespace().map(str::parse).collect::<Result<_, _>>().map_err(|_| {
                Fault::Line(header_line, format!("expected a record header 'i j n', found {:?}", line.trim()))
            })?;
        let ids: [usize; 3] = ids.try_into().map_err(|_| {
            Fault::Line(header_line, format!("expected a record header 'i j n', found {:?}", line.trim()))
        })?;
        let mut values = Vec::with_capacity(dim * dim);
        for row in 0..dim {
            let (line_no, line) = lines.next().ok_or_else(|| {
                Fault::Line(
                    header_line,
                    format!("record '{} {} {}' ends after {row} of {dim} matrix rows", ids[0], ids[1], ids[2]),
                )
            })?;
            let before = values.len();
            for token in line.split_ascii_whitespace() {
                let value = token.parse().map_err(|_| Fault::Line(line_no, format!("bad number {token:?}")))?;
                values.push(value);
            }
            if values.len() - before != dim {
                return Err(Fault::Line(line_no, format!("expected {dim} numbers, found {}", values.len() - before)));
            }
        }
        records.push((ids, values));
    }
    Ok(records)
}

/// Decodes in-memory `gt.log` text; `source` names it in errors.
pub fn decode_gt_log(bytes: &[u8], source: &Path) -> Result<Vec<GtLogEntry>, IoError> {
    let records = parse_records(bytes, 4).map_err(|f| f.at(source))?;
    Ok(records
        .into_iter()
        .map(|([first, second, n_fragments], m)| GtLogEntry {
            first,
            second,
            n_fragments,
            transform: Matrix4::from_row_slice(&m),
        })
        .collect())
}

/// Decodes in-memory `gt.info` text; `source` names it in errors.
pub fn decode_gt_info(bytes: &[u8], source: &Path) -> Result<Vec<GtInfoEntry>, IoError> {
    let records = parse_records(bytes, 6).map_err(|f| f.at(source))?;
    Ok(records
        .into_iter()
        .map(|([first, second, n_fragments], m)| GtInfoEntry {
            first,
            second,
            n_fragments,
            information: Matrix6::from_row_slice(&m),
        })
        .collect())
}

/// Reads a 3DMatch `gt.log` file.
pub fn read_gt_log(path: impl AsRef<Path>) -> Result<Vec<GtLogEntry>, IoError> {
    let path = path.as_ref();
    decode_gt_log(&read_file(path)?, path)
}

/// Reads a 3DMatch `gt.info` file.
pub fn read_gt_info(path: impl AsRef<Path>) -> Result<Vec<GtInfoEntry>, IoError> {
    let path = path.as_ref();
    decode_gt_info(&read_file(path)?, path)
}

/// Appends one record given its matrix in row-major order.
fn push_record(out: &mut String, ids: [usize; 3], dim: usize, row_major: &[f64]) {
    out.push_str(&format!("{}\t{}\t{}\n", ids[0], ids[1], ids[2]));
    for row in row_major.chunks(dim) {
        // Display prints the shortest text that parses back to the same f64.
        let text: Vec<String> = row.iter().map(f64::to_string).collect();
        out.push_str(&text.join(" "));
        out.push('\n');
    }
}

/// Encodes entries as `gt.log` text.
pub fn encode_gt_log(entries: &[GtLogEntry]) -> String {
    let mut out = String::new();
    for e in entries {
        // nalgebra stores column-major, so the transpose's storage is row-major.
        push_record(&mut out, [e.first, e.second, e.n_fragments], 4, e.transform.transpose().as_slice());
    }
    out
}

/// Encodes entries as `gt.info` text.
pub fn encode_gt_info(entries: &[GtInfoEntry]) -> String {
    let mut out = String::new();
    for e in entries {
        push_record(&mut out, [e.first, e.second, e.n_fragments], 6, e.information.transpose().as_slice());
    }
    out
}

/// Writes a `gt.log` file.
pub fn write_gt_log(path: impl AsRef<Path>, entries: &[GtLogEntry]) -> Result<(), IoError> {
    write_file(path.as_ref(), encode_gt_log(entries).as_bytes())
}

/// Writes a `gt.info` file.
pub fn write_gt_info(path: impl AsRef<Path>, entries: &[GtInfoEntry]) -> Result<(), IoError> {
    write_file(path.as_ref(), encode_gt_info(entries).as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::TempFile;
    use nalgebra::{Rotation3, Translation3, Vector3};
    use proptest::prelude::*;

    /// Decodes log text under a fixed fake name.
    fn log(text: &str) -> Result<Vec<GtLogEntry>, IoError> {
        decode_gt_log(text.as_bytes(), Path::new("gt.log"))
    }

    /// Asserts decoding fails and the message contains `needle`.
    fn fails_with(text: &str, needle: &str) {
        let msg = log(text).expect_err("must fail").to_string();
        assert!(msg.starts_with("gt.log: ") && msg.contains(needle), "{msg}");
    }

    #[test]
    fn round_trips_log_and_info_files() {
        let pose =
            (Translation3::new(0.5, -1.25, 2.0) * Rotation3::from_axis_angle(&Vector3::z_axis(), 0.3)).to_homogeneous();
        let entries = vec![
            GtLogEntry { first: 0, second: 1, n_fragments: 60, transform: pose },
            GtLogEntry { first: 3, second: 17, n_fragments: 60, transform: Matrix4::identity() },
        ];
        let file = TempFile::new("gt", "log");
        write_gt_log(file.path(), &entries).expect("write");
        assert_eq!(read_gt_log(file.path()).expect("read"), entries);
        let info = vec![GtInfoEntry {
            first: 2,
            second: 5,
            n_fragments: 37,
            information: Matrix6::from_fn(|r, c| (r * 6 + c) as f64 * 0.1 - 1.0),
        }];
        let file = TempFile::new("gt", "info");
        write_gt_info(file.path(), &info).expect("write");
        assert_eq!(read_gt_info(file.path()).expect("read"), info);
    }

    #[test]
    fn reads_benchmark_formatting_and_names_src_and_tgt() {
        let text = "0\t2\t60\n  9.99e-01   0.0  0.0  1.5 \n 0 1 0 -2\n0 0 1 0.25\n0 0 0 1\n\n";
        let entries = log(text).expect("read");
        assert_eq!(entries.len(), 1);
        assert_eq!((entries[0].src(), entries[0].tgt(), entries[0].n_fragments), (2, 0, 60));
        assert_eq!(entries[0].transform[(0, 0)], 0.999);
        assert_eq!(entries[0].transform[(1, 3)], -2.0);
        assert!(log("").expect("empty").is_empty());
    }

    #[test]
    fn rejects_malformed_records_with_line_numbers() {
        fails_with("0 1 60\n1 0 0 0\n0 1 0 0\n", "line 1: record '0 1 60' ends after 2 of 4 matrix rows");
        fails_with("0 1 60\n1 0 0 0\n0 1 x 0\n0 0 1 0\n0 0 0 1\n", "line 3: bad number \"x\"");
        fails_with("0 1 60\n1 0 0 0\n0 1 0\n0 0 1 0\n0 0 0 1\n", "line 3: expected 4 numbers, found 3");
        fails_with("0 1\n", "line 1: expected a record header");
        fails_with("a b c\n", "line 1: expected a record header");
        let info = decode_gt_info(b"0 1 5\n1 2 3 4 5 6\n", Path::new("gt.info")).expect_err("short");
        assert!(info.to_string().contains("ends after 1 of 6 matrix rows"), "{info}");
    }

    proptest! {
        #[test]
        fn arbitrary_text_never_panics(text in "[0-9a-z .\\-\n\t]{0,200}") {
            let _ = log(&text);
            let _ = decode_gt_info(text.as_bytes(), Path::new("gt.info"));
        }
    }
}
