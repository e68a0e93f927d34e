//! Point-cloud and benchmark-file input/output.
//!
//! Points are `[f32; 3]` in metres; transforms are `nalgebra::Matrix4<f64>` as the files store them (rounded,
//! not re-orthonormalised: `cofinet_geometry::cloud::se3::from_matrix` gives the nearest rigid transform).
//! Every reader returns [`IoError`] on malformed input instead of panicking; error
//! messages name the file and what is wrong with it.
//!
//! Supported formats:
//! - PLY (`ascii`, `binary_little_endian`, `binary_big_endian`): [`read_ply`], [`write_ply`].
//! - PCD (`DATA ascii`, `binary`, `binary_compressed`): [`read_pcd`], [`write_pcd`].
//! - KITTI velodyne `.bin`: [`read_kitti_bin`], [`write_kitti_bin`].
//! - NumPy `.npy` / `.npz`: [`read_npy`], [`write_npy`], [`read_npz`], [`read_npz_array`].
//! - 3DMatch benchmark `gt.log` / `gt.info`: [`read_gt_log`], [`read_gt_info`].
//! - Pose graphs: g2o `VERTEX_SE3:QUAT` / `EDGE_SE3:QUAT` [`write_g2o`].
//! - Trajectories: KITTI odometry poses [`read_kitti_poses`], [`write_kitti_poses`]; TUM [`encode_tum_poses`].
//!
//! [`read_points`] picks a point reader from the file extension.

mod bytes;
mod error;
mod g2o;
mod kitti;
pub mod lzf;
mod npy;
mod npz;
mod pair_list;
mod pcd;
mod pickle;
mod ply;
mod poses;
mod pyliteral;
mod threedmatch;

#[cfg(test)]
mod test_util;

use std::path::Path;

pub use error::IoError;
pub use g2o::{G2oEdge, encode_g2o, write_g2o};
pub use kitti::{decode_kitti_bin, encode_kitti_bin, read_kitti_bin, read_kitti_bin_with_intensity, write_kitti_bin};
pub use npy::{NpyArray, NpyData, decode_npy, encode_npy, read_npy, read_npy_points, write_npy};
pub use npz::{read_npz, read_npz_array, write_npz};
pub use pair_list::{ListedPair, read_pair_list};
pub use pcd::{PcdEncoding, PcdField, PcdHeader, decode_pcd, encode_pcd, read_pcd, read_pcd_with_header, write_pcd};
pub use pickle::{PyObject, decode_pickle, read_pickle, read_torch_pickle};
pub use ply::{PlyFormat, decode_ply, encode_coloured_ply, encode_ply, read_ply, write_coloured_ply, write_ply};
pub use poses::{decode_kitti_poses, encode_kitti_poses, encode_tum_poses, read_kitti_poses, write_kitti_poses};
pub use threedmatch::{
    GtInfoEntry, GtLogEntry, decode_gt_info, decode_gt_log, encode_gt_info, encode_gt_log, read_gt_info, read_gt_log,
    write_gt_info, write_gt_log,
};

/// File extensions understood by [`read_points`], lower case, without the dot.
pub const POINT_EXTENSIONS: [&str; 5] = ["ply", "pcd", "bin", "npy", "pth"];

/// Reads the points of a cloud, choosing the reader from the file extension.
///
/// `.ply` → [`read_ply`], `.pcd` → [`read_pcd`], `.bin` → [`read_kitti_bin`],
/// `.npy` → [`read_npy_points`], `.pth` → a NumPy `(N, 3)` array saved by `torch.save` (the reference's
/// 3DMatch fragments, [`read_torch_pickle`]); the extension is matched case-insensitively.
/// Any other extension gives [`IoError::UnknownExtension`].
pub fn read_points(path: impl AsRef<Path>) -> Result<Vec<[f32; 3]>, IoError> {
    let path = path.as_ref();
    let extension = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    match extension.as_str() {
        "ply" => read_ply(path),
        "pcd" => read_pcd(path),
        "bin" => read_kitti_bin(path),
        "npy" => read_npy_points(path),
        "pth" => match read_torch_pickle(path)? {
            PyObject::Array(a) => a.to_points().ok_or_else(|| IoError::Data {
                path: path.to_path_buf(),
                reason: format!("a NumPy array of shape {:?}, not (N, 3) or (N, 4) points", a.shape),
            }),
            other => Err(IoError::Data {
                path: path.to_path_buf(),
                reason: format!("holds a {}, not a NumPy array of points", other.kind()),
            }),
        },
        _ => Err(IoError::UnknownExtension { path: path.to_path_buf(), extension }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::TempFile;

    #[test]
    fn dispatch_reads_every_format_case_insensitively() {
        let pts = vec![[1.0f32, 2.0, 3.0], [-4.5, 5.25, 6.0]];
        for ext in ["PLY", "pcd", "Bin", "NPY"] {
            let file = TempFile::new("dispatch", ext);
            match ext.to_ascii_lowercase().as_str() {
                "ply" => write_ply(file.path(), &pts, PlyFormat::Ascii),
                "pcd" => write_pcd(file.path(), &pts, PcdEncoding::Binary),
                "bin" => write_kitti_bin(file.path(), &pts, None),
                _ => write_npy(file.path(), &NpyArray::from_points(&pts)),
            }
            .expect("write");
            assert_eq!(read_points(file.path()).expect("read"), pts, "{ext}");
        }
    }

    #[test]
    fn dispatch_rejects_unknown_extension_and_lists_supported() {
        let err = read_points("/nonexistent/cloud.xyz").expect_err("must fail");
        let msg = err.to_string();
        assert!(msg.contains("cloud.xyz") && msg.contains(".ply") && msg.contains(".npy"), "{msg}");
        assert!(read_points("/nonexistent/noext").is_err());
    }

    #[test]
    fn missing_file_is_an_io_error_naming_the_path() {
        let err = read_points("/nonexistent/dir/cloud.ply").expect_err("must fail");
        assert!(matches!(err, IoError::Io { .. }));
        assert!(err.to_string().contains("/nonexistent/dir/cloud.ply"));
    }
}
