//! Shared access to the reference parity data in `../shared` (tests skip cleanly when it is absent).

#![allow(dead_code)]

use cofinet::io::{NpyArray, read_npz};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::OnceLock;

/// Folder of the reference data, if this checkout has `../shared` beside it.
pub fn reference_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/reference/cofinet");
    dir.join("parity_3dmatch.npz").exists().then_some(dir)
}

/// The parity arrays, loaded once per test binary; `None` (with a message) when `../shared` is absent.
pub fn parity() -> Option<&'static BTreeMap<String, NpyArray>> {
    static DATA: OnceLock<Option<BTreeMap<String, NpyArray>>> = OnceLock::new();
    DATA.get_or_init(|| {
        let Some(dir) = reference_dir() else {
            eprintln!("SKIP: ../shared/reference/cofinet/parity_3dmatch.npz not found; parity test skipped");
            return None;
        };
        Some(read_npz(dir.join("parity_3dmatch.npz")).expect("parity npz must parse"))
    })
    .as_ref()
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
