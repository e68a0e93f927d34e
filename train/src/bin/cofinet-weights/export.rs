//! `cofinet-weights export`.

use cofinet_network::CoFiNet;
use cofinet_train::error::TrainError;
use cofinet_train::eval::settings_for;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub(crate) struct ExportArgs {
    /// Input weights: an official .pth (3DMatch architecture) or a .safetensors (its .json next to it gives
    /// the architecture, and is copied next to the output).
    #[arg(long)]
    weights: PathBuf,
    /// Output .safetensors.
    #[arg(long)]
    out: PathBuf,
    /// Store float16 (half the size; loaded back as float32).
    #[arg(long)]
    f16: bool,
}

pub(crate) fn export(a: ExportArgs) -> Result<(), TrainError> {
    // Step 1: the architecture (from the JSON next to the weights, else the 3DMatch model) and the weights.
    let settings = settings_for(&a.weights, None);
    let model = cofinet_network::checkpoint::load(
        CoFiNet::new(&settings.model, 0, &burn::prelude::Device::flex()),
        &a.weights,
    )?;
    // Step 2: write, then carry the training JSON along (naming the new file).
    if a.f16 {
        cofinet_network::checkpoint::save_safetensors_f16(&model, &a.out)?;
    } else {
        cofinet_network::checkpoint::save_safetensors(&model, &a.out)?;
    }
    let json = a.weights.with_extension("json");
    if let Ok(text) = std::fs::read_to_string(&json) {
        let mut v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| TrainError::Config(format!("{}: {e}", json.display())))?;
        v["weights"] = a.out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default().into();
        let out_json = a.out.with_extension("json");
        std::fs::write(&out_json, serde_json::to_string_pretty(&v).unwrap_or_default())
            .map_err(|e| TrainError::Config(format!("{}: {e}", out_json.display())))?;
    }
    let bytes = std::fs::metadata(&a.out).map(|m| m.len()).unwrap_or(0);
    println!("wrote {} ({}, {:.1} MB)", a.out.display(), if a.f16 { "float16" } else { "float32" }, bytes as f64 / 1e6);
    Ok(())
}
