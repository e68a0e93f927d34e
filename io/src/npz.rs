//! NumPy `.npz` archives: zip files (stored or deflated) of `.npy` members.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read, Write};
use std::path::{Path, PathBuf};

use zip::ZipArchive;
use zip::write::{SimpleFileOptions, ZipWriter};

use super::error::IoError;
use super::npy::{NpyArray, decode_npy, encode_npy};

/// An open archive.
type Archive = ZipArchive<BufReader<File>>;

/// Wraps a zip-library error with the archive path.
fn archive_error(path: &Path, error: impl std::fmt::Display) -> IoError {
    IoError::Archive { path: path.to_path_buf(), reason: error.to_string() }
}

/// Opens an archive for reading.
fn open(path: &Path) -> Result<Archive, IoError> {
    let file = File::open(path).map_err(|source| IoError::Io { path: path.to_path_buf(), source })?;
    ZipArchive::new(BufReader::new(file)).map_err(|e| archive_error(path, e))
}

/// The array name of a member: its file name without the `.npy` suffix.
fn array_name(member: &str) -> &str {
    member.strip_suffix(".npy").unwrap_or(member)
}

/// Reads and decodes member `index`; `None` for directory entries.
fn read_member(archive: &mut Archive, index: usize, path: &Path) -> Result<Option<(String, NpyArray)>, IoError> {
    let mut member = archive.by_index(index).map_err(|e| archive_error(path, e))?;
    if member.is_dir() {
        return Ok(None);
    }
    let name = member.name().map_err(|e| archive_error(path, e))?.into_owned();
    // The declared size is only a hint; cap it so a lying header cannot force a huge allocation.
    let mut bytes = Vec::with_capacity(member.size().min(1 << 26) as usize);
    member.read_to_end(&mut bytes).map_err(|e| archive_error(path, format!("member {name:?}: {e}")))?;
    let source: PathBuf = path.join(&name);
    let array = decode_npy(&bytes, &source)?;
    Ok(Some((array_name(&name).to_string(), array)))
}

/// Reads every array of an `.npz` archive, keyed by member name without `.npy`.
pub fn read_npz(path: impl AsRef<Path>) -> Result<BTreeMap<String, NpyArray>, IoError> {
    let path = path.as_ref();
    let mut archive = open(path)?;
    let mut arrays = BTreeMap::new();
    for index in 0..archive.len() {
        if let Some((name, array)) = read_member(&mut archive, index, path)? {
            arrays.insert(name, array);
        }
    }
    Ok(arrays)
}

/// Reads one array (`name`, with or without `.npy`) from an `.npz` archive, decompressing only that member.
pub fn read_npz_array(path: impl AsRef<Path>, name: &str) -> Result<NpyArray, IoError> {
    let path = path.as_ref();
    let mut archive = open(path)?;
    let index = archive.index_for_name(&format!("{name}.npy")).or_else(|| archive.index_for_name(name));
    let Some(index) = index else {
        let available: Vec<String> =
            archive.file_names().filter_map(Result::ok).map(|n| array_name(&n).to_string()).collect();
        return Err(IoError::MissingMember {
            path: path.to_path_buf(),
            name: name.to_string(),
            available: available.join(", "),
        });
    };
    match read_member(&mut archive, index, path)? {
        Some((_, array)) => Ok(array),
        None => Err(archive_error(path, format!("member {name:?} is a directory"))),
    }
}

/// Writes arrays as an `.npz` archive of `<name>.npy` members, deflated when `compressed`
/// (like `numpy.savez_compressed`) and stored otherwise (like `numpy.savez`).
pub fn write_npz(path: impl AsRef<Path>, arrays: &BTreeMap<String, NpyArray>, compressed: bool) -> Result<(), IoError> {
    let path = path.as_ref();
    let method = if compressed { zip::CompressionMethod::Deflated } else { zip::CompressionMethod::Stored };
    let file = File::create(path).map_err(|source| IoError::Io { path: path.to_path_buf(), source })?;
    let mut zip = ZipWriter::new(file);
    for (name, array) in arrays {
        let bytes = encode_npy(array).map_err(|reason| IoError::InvalidInput {
            path: path.to_path_buf(),
            reason: format!("array {name:?}: {reason}"),
        })?;
        let options = SimpleFileOptions::default()
            .compression_method(method)
            .large_file(bytes.len() as u64 >= u64::from(u32::MAX));
        zip.start_file(format!("{name}.npy"), options).map_err(|e| archive_error(path, e))?;
        zip.write_all(&bytes).map_err(|e| archive_error(path, e))?;
    }
    zip.finish().map_err(|e| archive_error(path, e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::npy::NpyData;
    use super::*;
    use crate::test_util::TempFile;

    /// A small set of arrays of several dtypes.
    fn arrays() -> BTreeMap<String, NpyArray> {
        BTreeMap::from([
            ("points".to_string(), NpyArray::from_points(&[[1.0, 2.0, 3.0], [-4.0, 5.5, 6.25]])),
            ("index".to_string(), NpyArray { shape: vec![2, 2], data: NpyData::I32(vec![0, 1, 2, -1]) }),
            ("scale".to_string(), NpyArray { shape: vec![], data: NpyData::F64(vec![0.025]) }),
            ("mask".to_string(), NpyArray { shape: vec![3], data: NpyData::U8(vec![1, 0, 1]) }),
        ])
    }

    #[test]
    fn round_trips_stored_and_deflated_archives() {
        for compressed in [false, true] {
            let file = TempFile::new("npz-rt", "npz");
            write_npz(file.path(), &arrays(), compressed).expect("write");
            assert_eq!(read_npz(file.path()).expect("read all"), arrays());
            assert_eq!(read_npz_array(file.path(), "index").expect("one"), arrays()["index"]);
            assert_eq!(read_npz_array(file.path(), "scale.npy").expect("suffix"), arrays()["scale"]);
        }
    }

    #[test]
    fn missing_member_lists_what_is_there() {
        let file = TempFile::new("npz-missing", "npz");
        write_npz(file.path(), &arrays(), true).expect("write");
        let err = read_npz_array(file.path(), "normals").expect_err("must fail");
        let msg = err.to_string();
        assert!(matches!(err, IoError::MissingMember { .. }), "{msg}");
        assert!(msg.contains("\"normals\"") && msg.contains("index, mask, points, scale"), "{msg}");
    }

    #[test]
    fn rejects_non_zip_files_and_bad_members() {
        let junk = TempFile::with_bytes("npz-junk", "npz", b"this is not a zip archive at all");
        assert!(matches!(read_npz(junk.path()), Err(IoError::Archive { .. })));
        let empty = TempFile::with_bytes("npz-empty", "npz", b"");
        assert!(read_npz(empty.path()).is_err());
        // A member whose bytes are not an npy file: the error names archive and member.
        let file = TempFile::new("npz-badmember", "npz");
        let mut zip = ZipWriter::new(File::create(file.path()).expect("create"));
        zip.start_file("broken.npy", SimpleFileOptions::default()).expect("start");
        zip.write_all(b"\x93NUMPY\x01\x00\x02\x00[]").expect("write");
        zip.finish().expect("finish");
        let msg = read_npz(file.path()).expect_err("must fail").to_string();
        assert!(msg.contains("broken.npy") && msg.contains("not a dict"), "{msg}");
    }

    #[test]
    #[cfg_attr(not(shared_data), ignore = "needs the reference data in ../shared")]
    fn reads_the_parity_reference_archive() {
        let path = Path::new(env!("COFINET_SHARED_DIR")).join("reference/cofinet/parity_3dmatch.npz");
        let path = path.as_path();
        let src = read_npz_array(path, "input_src_points").expect("src points");
        assert_eq!(src.shape, vec![15953, 3]);
        assert!(matches!(src.data, NpyData::F32(_)));
        assert_eq!(src.to_points().expect("points").len(), 15953);
        let neighbors = read_npz_array(path, "neighbors_l0").expect("neighbors");
        assert_eq!(neighbors.shape, vec![34930, 38]);
        assert!(matches!(neighbors.data, NpyData::I32(_)));
        let all = read_npz(path).expect("whole archive");
        assert_eq!(all["input_src_points"], src);
        assert_eq!(all["num_levels"].shape, Vec::<usize>::new());
        assert!(matches!(all["patch_src_mask"].data, NpyData::U8(_)));
        // A Fortran-ordered member: the RANSAC pose has a homogeneous bottom row in C order.
        let pose = all["ransac_tsfm_N5000"].as_f64_vec();
        assert_eq!(pose[12..], [0.0, 0.0, 0.0, 1.0]);
    }
}
