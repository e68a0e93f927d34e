//! Build script of the crates whose tests read the reference data beside the checkout (`../shared`: the
//! reference implementation's outputs, checkpoints and real scan pairs). It sets `cfg(shared_data)` when the
//! data is there and `COFINET_SHARED_DIR` to where it is looked for, so that those tests are compiled as
//! ignored, with the reason cargo prints, on a checkout without it, instead of passing without running.
//! After adding or removing `../shared`, `touch build-support/shared_data.rs` re-runs it.

use std::path::PathBuf;

fn main() {
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_default());
    // `COFINET_SHARED_DIR=/elsewhere cargo test` points the tests at another copy (or at none, to see what
    // a checkout without the data reports).
    let shared = match std::env::var_os("COFINET_SHARED_DIR").filter(|d| !d.is_empty()) {
        Some(dir) => PathBuf::from(dir),
        None => manifest.join("../../shared"),
    };
    println!("cargo::rustc-check-cfg=cfg(shared_data)");
    println!("cargo::rerun-if-changed=../build-support/shared_data.rs");
    println!("cargo::rerun-if-env-changed=COFINET_SHARED_DIR");
    println!("cargo::rustc-env=COFINET_SHARED_DIR={}", shared.display());
    let marker = shared.join("reference/cofinet/parity_manifest.json");
    if marker.is_file() && shared.join("data/pairs.json").is_file() {
        println!("cargo::rerun-if-changed={}", marker.display());
        println!("cargo::rustc-cfg=shared_data");
    }
}
