//! The reference's pair lists (`configs/indoor/train_info.pkl`, `val_info.pkl`, `3DMatch.pkl`,
//! `3DLoMatch.pkl`): a pickled dict of equal-length columns `src`, `tgt` (fragment paths relative to the
//! data root), `rot` (N, 3, 3), `trans` (N, 3, 1) and `overlap` (N,). The pose maps the source fragment into
//! the target's frame: `tgt = R src + t`.

use std::path::Path;

use nalgebra::{Matrix3, Matrix4, Vector3};

use super::error::IoError;
use super::pickle::{PyObject, read_pickle};

/// One pair of a pair list.
#[derive(Clone, Debug, PartialEq)]
pub struct ListedPair {
    /// Source fragment, relative to the data root.
    pub src: String,
    /// Target fragment, relative to the data root.
    pub tgt: String,
    /// Maps src into tgt.
    pub transform: Matrix4<f64>,
    /// Overlap ratio, when the list has the column.
    pub overlap: Option<f64>,
}

/// Reads a pair-list pickle.
pub fn read_pair_list(path: impl AsRef<Path>) -> Result<Vec<ListedPair>, IoError> {
    let path = path.as_ref();
    let bad = |reason: String| IoError::Data { path: path.to_path_buf(), reason };
    let info = read_pickle(path)?;
    if !matches!(info, PyObject::Dict(_)) {
        return Err(bad(format!("expected a dict of src, tgt, rot, trans, overlap; found a {}", info.kind())));
    }
    let column = |key: &str| info.get(key).ok_or_else(|| bad(format!("no {key:?} entry")));
    // Step 1: the path columns.
    let strings = |key: &str| -> Result<Vec<String>, IoError> {
        match column(key)? {
            PyObject::List(v) | PyObject::Tuple(v) => v
                .iter()
                .map(|s| match s {
                    PyObject::Str(s) => Ok(s.clone()),
                    other => Err(bad(format!("{key}: a {} among the paths", other.kind()))),
                })
                .collect(),
            other => Err(bad(format!("{key}: expected a list of paths, found a {}", other.kind()))),
        }
    };
    let (src, tgt) = (strings("src")?, strings("tgt")?);
    let n = src.len();
    // Step 2: the numeric columns: one (N, ...) array, or a list of N arrays / numbers.
    let numbers = |key: &str, per: usize| -> Result<Vec<f64>, IoError> {
        let values: Vec<f64> = match column(key)? {
            PyObject::Array(a) => a.as_f64_vec(),
            PyObject::List(v) => v
                .iter()
                .map(|x| match x {
                    PyObject::Array(a) => Ok(a.as_f64_vec()),
                    PyObject::Float(f) => Ok(vec![*f]),
                    PyObject::Int(i) => Ok(vec![*i as f64]),
                    other => Err(bad(format!("{key}: a {} in the list", other.kind()))),
                })
                .collect::<Result<Vec<_>, _>>()?
                .concat(),
            other => Err(bad(format!("{key}: expected an array, found a {}", other.kind())))?,
        };
        if values.len() != n * per {
            return Err(bad(format!("{key}: {} numbers for {n} pairs, expected {}", values.len(), n * per)));
        }
        Ok(values)
    };
    let (rot, trans) = (numbers("rot", 9)?, numbers("trans", 3)?);
    let overlap = if info.get("overlap").is_some() { Some(numbers("overlap", 1)?) } else { None };
    if tgt.len() != n {
        return Err(bad(format!("{n} src paths but {} tgt paths", tgt.len())));
    }
    // Step 3: one pose per pair.
    Ok((0..n)
        .map(|i| {
            let r = Matrix3::from_row_slice(&rot[9 * i..9 * i + 9]);
            let t = Vector3::from_row_slice(&trans[3 * i..3 * i + 3]);
            ListedPair {
                src: src[i].clone(),
                tgt: tgt[i].clone(),
                transform: rigid(&r, &t),
                overlap: overlap.as_ref().map(|o| o[i]),
            }
        })
        .collect())
}

/// `[R | t]` as a 4x4 matrix, the rotation as stored (not re-orthonormalised).
fn rigid(r: &Matrix3<f64>, t: &Vector3<f64>) -> Matrix4<f64> {
    let mut m = r.to_homogeneous();
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(t);
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_reference_layout() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/pickle/info_p4.pkl");
        let pairs = read_pair_list(&path).expect("pair list");
        assert_eq!(pairs.len(), 2);
        assert_eq!(
            (pairs[0].src.as_str(), pairs[0].tgt.as_str()),
            ("train/scene-a/cloud_bin_1.pth", "train/scene-a/cloud_bin_0.pth")
        );
        assert_eq!(pairs[1].overlap, Some(0.3125));
        // Pair 0: 90 degrees about z, then (0.5, -0.25, 1): x -> y.
        let p = pairs[0].transform * nalgebra::Vector4::new(1.0, 0.0, 0.0, 1.0);
        assert!((p - nalgebra::Vector4::new(0.5, 0.75, 1.0, 1.0)).norm() < 1e-12, "{p}");
        let r = pairs[1].transform.fixed_view::<3, 3>(0, 0).into_owned();
        assert!((r.transpose() * r - Matrix3::identity()).amax() < 1e-9 && (r.determinant() - 1.0).abs() < 1e-9);
        assert_eq!(pairs[1].transform.row(3), nalgebra::RowVector4::new(0.0, 0.0, 0.0, 1.0));
    }

    #[test]
    fn refuses_what_is_not_a_pair_list() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("testdata/pickle/cloud_bin_0.pth");
        // A zip is not a pickle: an error naming the file, not a panic.
        let e = read_pair_list(&path).expect_err("not a pickle").to_string();
        assert!(e.contains("cloud_bin_0.pth"), "{e}");
    }
}
