//! Shared access to the reference parity data in `../shared`; the tests that use it are ignored where it is
//! absent (`cfg(shared_data)`, set by the build script).

#![allow(dead_code)]

use cofinet_io::{NpyArray, read_npz};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::OnceLock;

/// Folder of the reference data (`../shared/reference/cofinet`).
pub fn reference_dir() -> PathBuf {
    PathBuf::from(env!("COFINET_SHARED_DIR")).join("reference/cofinet")
}

/// The parity arrays, loaded once per test binary.
pub fn parity() -> &'static BTreeMap<String, NpyArray> {
    static DATA: OnceLock<BTreeMap<String, NpyArray>> = OnceLock::new();
    DATA.get_or_init(|| {
        read_npz(reference_dir().join("parity_3dmatch.npz"))
            .expect("../shared/reference/cofinet/parity_3dmatch.npz must parse")
    })
}

/// An array as `[f32; 3]` rows.
pub fn points(data: &BTreeMap<String, NpyArray>, name: &str) -> Vec<[f32; 3]> {
    let a = &data[name];
    assert_eq!(a.shape.len(), 2, "{name}");
    assert_eq!(a.shape[1], 3, "{name}");
    a.as_f32_vec().chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

/// An integer array flattened to i64, with its shape.
pub fn ints(data: &BTreeMap<String, NpyArray>, name: &str) -> (Vec<usize>, Vec<i64>) {
    let a = &data[name];
    (a.shape.clone(), a.as_i64_vec())
}
