//! Diagnostic: per pair, node counts, coarse pairs selected, their precision (node distance under the ground
//! truth below one node cell), the precision of the 50 most confident, and the fine inlier ratio at 0.1 m.
//! `cargo run -p cofinet-train --example coarse_diag -- WEIGHTS PAIRS_DIR [TAU_M]`

use burn::prelude::*;
use cofinet_geometry::eval::inlier_ratio;
use cofinet_registrar::Registrar;
use cofinet_train::eval::{load_inputs, settings_for};
use std::path::PathBuf;

/// Inlier ratio of the pairs (`src[a[i]]`, `tgt[b[i]]`) under `gt` within `threshold` metres.
fn ratio(
    src: &[[f32; 3]],
    tgt: &[[f32; 3]],
    a: &[usize],
    b: &[usize],
    gt: &nalgebra::Isometry3<f64>,
    threshold: f32,
) -> f64 {
    let (s, t): (Vec<[f32; 3]>, Vec<[f32; 3]>) = a.iter().zip(b).map(|(&i, &j)| (src[i], tgt[j])).unzip();
    inlier_ratio(&s, &t, gt, threshold as f64)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let [_, weights, dir, ..] = args.as_slice() else {
        return Err("usage: coarse_diag WEIGHTS PAIRS_DIR [TAU_M]".into());
    };
    let (weights, dir) = (PathBuf::from(weights), PathBuf::from(dir));
    let mut settings = settings_for(&weights, None);
    if let Some(t) = args.get(3) {
        settings.matcher.tau_m = t.parse()?;
    }
    let (model, pairs) = load_inputs(&weights, &dir, None, &["indoor-rgbd".to_string()], &settings, 1.0)?;
    let cell = settings.matcher.pyramid.cell(settings.matcher.pyramid.num_levels - 2);
    let reg = Registrar::from_model(model, settings.clone(), &Device::flex());
    println!("node cell {cell} m, tau_m {}", settings.matcher.tau_m);
    println!(
        "{:40} {:>5} {:>5} {:>6} {:>6} {:>6} {:>6} {:>7} {:>6}",
        "pair", "n", "m", "pairs", "tau", "prec", "top50", "fine", "IR"
    );
    for p in &pairs {
        let prep = settings.prepare(&p.src, &p.tgt)?;
        let out = reg.run_network(&prep)?;
        let gt = prep.to_prepared_units(&p.gt);
        // Precision of a list of pairs = their inlier ratio under the ground truth.
        let nodes = prep.pyramid.nodes();
        let (ns, nt, c) = (nodes.src_points(), nodes.tgt_points(), &out.coarse);
        let prec = ratio(ns, nt, &c.src, &c.tgt, &gt, cell);
        let mut by_conf: Vec<usize> = (0..c.len()).collect();
        by_conf.sort_by(|&a, &b| c.conf[b].total_cmp(&c.conf[a]));
        by_conf.truncate(50);
        let (top_src, top_tgt): (Vec<usize>, Vec<usize>) = by_conf.iter().map(|&i| (c.src[i], c.tgt[i])).unzip();
        let top = ratio(ns, nt, &top_src, &top_tgt, &gt, cell);
        let l0 = &prep.pyramid.levels[0];
        let fine_ir = ratio(l0.src_points(), l0.tgt_points(), &out.fine.src, &out.fine.tgt, &gt, 0.1);
        println!(
            "{:40} {:>5} {:>5} {:>6} {:>6.3} {:>6.3} {:>6.2} {:>7} {:>6.3}",
            p.name,
            out.nodes[0],
            out.nodes[1],
            out.coarse.len(),
            out.coarse.tau,
            prec,
            top,
            out.fine.len(),
            fine_ir
        );
    }
    Ok(())
}
