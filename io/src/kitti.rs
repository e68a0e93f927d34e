//! KITTI velodyne scans: raw little-endian `f32` records of `x, y, z, intensity`.

use std::path::Path;

use super::error::{Fault, IoError, read_file, write_file};

/// Bytes per KITTI record (four `f32`).
const RECORD: usize = 16;

/// Decodes an in-memory KITTI scan into points and intensities; `source` names it in errors.
pub fn decode_kitti_bin(bytes: &[u8], source: &Path) -> Result<(Vec<[f32; 3]>, Vec<f32>), IoError> {
    if !bytes.len().is_multiple_of(RECORD) {
        return Err(Fault::Data(format!(
            "length {} is not a multiple of {RECORD} (x, y, z, intensity as f32)",
            bytes.len()
        ))
        .at(source));
    }
    let n = bytes.len() / RECORD;
    let mut points = Vec::with_capacity(n);
    let mut intensities = Vec::with_capacity(n);
    for record in bytes.chunks_exact(RECORD) {
        // Each 4-byte chunk is one little-endian f32.
        let mut v = [0f32; 4];
        for (value, word) in v.iter_mut().zip(record.chunks_exact(4)) {
            *value = f32::from_le_bytes([word[0], word[1], word[2], word[3]]);
        }
        points.push([v[0], v[1], v[2]]);
        intensities.push(v[3]);
    }
    Ok((points, intensities))
}

/// Reads the points of a KITTI velodyne `.bin` scan, dropping intensities.
pub fn read_kitti_bin(path: impl AsRef<Path>) -> Result<Vec<[f32; 3]>, IoError> {
    read_kitti_bin_with_intensity(path).map(|(points, _)| points)
}

/// Reads the points and per-point intensities of a KITTI velodyne `.bin` scan.
pub fn read_kitti_bin_with_intensity(path: impl AsRef<Path>) -> Result<(Vec<[f32; 3]>, Vec<f32>), IoError> {
    let path = path.as_ref();
    decode_kitti_bin(&read_file(path)?, path)
}

/// Encodes points (and intensities, 0 when `None`) as KITTI records.
///
/// Returns `None` when `intensity` is given with a length other than `points.len()`.
pub fn encode_kitti_bin(points: &[[f32; 3]], intensity: Option<&[f32]>) -> Option<Vec<u8>> {
    if intensity.is_some_and(|i| i.len() != points.len()) {
        return None;
    }
    let mut out = Vec::with_capacity(points.len() * RECORD);
    for (k, p) in points.iter().enumerate() {
        let i = intensity.map_or(0.0, |values| values[k]);
        for v in [p[0], p[1], p[2], i] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    Some(out)
}

/// Writes a KITTI velodyne `.bin` scan; intensities default to 0 when `None`.
pub fn write_kitti_bin(path: impl AsRef<Path>, points: &[[f32; 3]], intensity: Option<&[f32]>) -> Result<(), IoError> {
    let path = path.as_ref();
    let bytes = encode_kitti_bin(points, intensity).ok_or_else(|| IoError::InvalidInput {
        path: path.to_path_buf(),
        reason: format!("{} points but {} intensities", points.len(), intensity.map_or(0, <[f32]>::len)),
    })?;
    write_file(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::TempFile;

    #[test]
    fn round_trips_points_and_intensities() {
        let points = vec![[1.0, -2.0, 3.5], [0.125, 1e-9, -7e5]];
        let file = TempFile::new("kitti", "bin");
        write_kitti_bin(file.path(), &points, Some(&[0.5, 0.25])).expect("write");
        assert_eq!(read_kitti_bin_with_intensity(file.path()).expect("read"), (points.clone(), vec![0.5, 0.25]));
        write_kitti_bin(file.path(), &points, None).expect("write");
        assert_eq!(read_kitti_bin(file.path()).expect("read"), points);
        write_kitti_bin(file.path(), &[], None).expect("write empty");
        assert!(read_kitti_bin(file.path()).expect("read empty").is_empty());
    }

    #[test]
    fn rejects_lengths_that_are_not_whole_records() {
        let file = TempFile::with_bytes("kitti-bad", "bin", &[0u8; 20]);
        let msg = read_kitti_bin(file.path()).expect_err("must fail").to_string();
        assert!(msg.contains("length 20 is not a multiple of 16") && msg.contains("kitti-bad"), "{msg}");
    }

    #[test]
    fn refuses_to_write_mismatched_intensities() {
        let file = TempFile::new("kitti-mismatch", "bin");
        let err = write_kitti_bin(file.path(), &[[0.0; 3]], Some(&[])).expect_err("must fail");
        assert!(matches!(err, IoError::InvalidInput { .. }), "{err}");
    }
}
