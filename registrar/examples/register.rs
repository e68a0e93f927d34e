//! Registers two clouds in-process, stage by stage, without a service:
//!
//! ```sh
//! cargo run -p cofinet-registrar --example register -- SRC.ply TGT.ply [WEIGHTS]
//! ```
//!
//! WEIGHTS: an official `.pth` (preset `indoor_3dmatch`) or a project `.safetensors` (preset
//! `indoor_light`); default: the weights shipped in `weights/`.

use cofinet_network::backend::{DeviceChoice, select};
use cofinet_registrar::{Registrar, RegistrarSettings};
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [src, tgt, rest @ ..] = args.as_slice() else {
        return Err("usage: register SRC TGT [WEIGHTS]".into());
    };
    let weights = match rest.first() {
        Some(w) => PathBuf::from(w),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../weights/cofinet-indoor-light.safetensors"),
    };
    let settings = match weights.extension().and_then(|e| e.to_str()) {
        Some("pth") => RegistrarSettings::indoor_3dmatch(),
        _ => RegistrarSettings::indoor_light(),
    };
    let (src, tgt) = (cofinet_io::read_points(src)?, cofinet_io::read_points(tgt)?);
    let device = select(DeviceChoice::Auto)?.device;
    let registrar = Registrar::new(settings, &weights, &device)?;
    // Stage 1 (CPU): checks, voxel grid, cap, pyramid. The value can be kept and reused.
    let prepared = registrar.prepare(&src, &tgt)?;
    // Stage 2 (device): the network, correspondences with c_global.
    let matches = registrar.run_network(&prepared)?;
    // Stage 3 (CPU): sampling by c_global, RANSAC, ICP, the confidence verdict.
    let reg = registrar.estimate_pose(&prepared, &matches)?;
    println!("{} correspondences, {} inliers, confident: {}", reg.num_correspondences, reg.inliers, reg.confident());
    if let Some(doubt) = reg.verdict.doubt() {
        println!("{doubt}");
    }
    println!("T (tgt = T * src) = {}", reg.transform);
    Ok(())
}
