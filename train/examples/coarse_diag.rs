//! Diagnostic: per pair, node counts, coarse pairs selected, their precision (node distance under the ground
//! truth below one node cell), the precision of the 50 most confident, and the fine inlier ratio at 0.1 m.
//! `cargo run -p cofinet-train --example coarse_diag -- WEIGHTS PAIRS_DIR [TAU_M]`

use burn::prelude::*;
use cofinet::geometry::se3::apply;
use cofinet_model::registrar::Registrar;
use cofinet_train::eval::{load_inputs, settings_for};
use std::path::PathBuf;

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f32>().sqrt()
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
    println!("{:40} {:>5} {:>5} {:>6} {:>6} {:>6} {:>6} {:>7} {:>6}", "pair", "n", "m", "pairs", "tau", "prec", "top50", "fine", "IR");
    for p in &pairs {
        let prep = settings.prepare(&p.src, &p.tgt)?;
        let out = reg.run_network(&prep)?;
        let gt = prep.to_prepared_units(&p.gt);
        let nodes = prep.pyramid.nodes();
        let (ns, nt) = (nodes.src_points(), nodes.tgt_points());
        let ok: Vec<(f32, bool)> = (0..out.coarse.len())
            .map(|i| (out.coarse.conf[i], dist(apply(&gt, ns[out.coarse.src[i]]), nt[out.coarse.tgt[i]]) < cell))
            .collect();
        let prec = ok.iter().filter(|o| o.1).count() as f32 / ok.len().max(1) as f32;
        let mut sorted = ok.clone();
        sorted.sort_by(|a, b| b.0.total_cmp(&a.0));
        let top = sorted.iter().take(50).filter(|o| o.1).count() as f32 / sorted.len().clamp(1, 50) as f32;
        let l0 = &prep.pyramid.levels[0];
        let (ps, pt) = (l0.src_points(), l0.tgt_points());
        let fine_ok = (0..out.fine.len()).filter(|&i| dist(apply(&gt, ps[out.fine.src[i]]), pt[out.fine.tgt[i]]) < 0.1).count();
        println!(
            "{:40} {:>5} {:>5} {:>6} {:>6.3} {:>6.3} {:>6.2} {:>7} {:>6.3}",
            p.name, out.nodes[0], out.nodes[1], out.coarse.len(), out.coarse.tau, prec, top, out.fine.len(), fine_ok as f32 / out.fine.len().max(1) as f32
        );
    }
    Ok(())
}
