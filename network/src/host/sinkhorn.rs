//! The host (CPU inference) Sinkhorn solvers: the same results as `crate::sinkhorn`'s tensor versions,
//! iterated as float64 scalings in place of log-sum-exps.

/// Host (CPU inference) version of [`crate::sinkhorn::fine_log_ot`] with the same result: scores (K * k * k, row-major,
/// muted entries already set) -> log matrices (K * (k+1) * (k+1)).
///
/// It iterates the scalings U = exp(u), V = exp(v) on E = exp(S) in float64 instead of log-sum-exps:
/// one exp per entry instead of one per entry and iteration. This is stable here because the slack entries
/// are exp(0) = 1 with fixed potentials, so every row and column sum is >= 1 and U, V stay in (0, 1].
pub fn fine_log_ot_host(scores: &[f32], k: usize, iters: usize) -> Vec<f32> {
    use rayon::prelude::*;
    let w = k + 1;
    let count = scores.len() / (k * k).max(1);
    let mut out = vec![0.0f32; count * w * w];
    let wide = crate::host::wide_lanes();
    out.par_chunks_mut(w * w).enumerate().for_each(|(p, log_p)| {
        let s = &scores[p * k * k..(p + 1) * k * k];
        if wide {
            // SAFETY: `wide` is true only where the CPU has AVX2 and FMA.
            #[cfg(target_arch = "x86_64")]
            return unsafe { fine_patch_avx2(s, k, iters, log_p) };
        }
        fine_patch(s, k, iters, log_p);
    });
    out
}

/// [`fine_patch`] compiled for AVX2 + FMA.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn fine_patch_avx2(s: &[f32], k: usize, iters: usize, log_p: &mut [f32]) {
    fine_patch(s, k, iters, log_p);
}

/// One patch pair of [`fine_log_ot_host`]: scores s (k, k) -> log_p (k+1, k+1).
#[inline(always)]
fn fine_patch(s: &[f32], k: usize, iters: usize, log_p: &mut [f32]) {
    let w = k + 1;
    let e: Vec<f64> = s.iter().map(|&x| (x as f64).exp()).collect(); // (k, k)
    let (mut u, mut v, mut col) = (vec![1.0f64; k], vec![1.0f64; k], vec![1.0f64; k]);
    for _ in 0..iters {
        // Rows 0..k over all k+1 columns (the slack column contributes 1 * 1).
        for (ua, row) in u.iter_mut().zip(e.chunks_exact(k)) {
            *ua = 1.0 / (1.0 + dot(row, &v));
        }
        // Columns 0..k over all k+1 rows (the slack row contributes 1 * 1).
        col.fill(1.0);
        for (&ua, row) in u.iter().zip(e.chunks_exact(k)) {
            col.iter_mut().zip(row).for_each(|(c, x)| *c += x * ua);
        }
        v.iter_mut().zip(&col).for_each(|(vb, c)| *vb = 1.0 / c);
    }
    // log P = S + u + v on the real block; u on the slack column, v on the slack row, 0 in the corner.
    let (lu, lv): (Vec<f64>, Vec<f64>) = (u.iter().map(|x| x.ln()).collect(), v.iter().map(|x| x.ln()).collect());
    for a in 0..k {
        for b in 0..k {
            log_p[a * w + b] = (s[a * k + b] as f64 + lu[a] + lv[b]) as f32;
        }
        log_p[a * w + k] = lu[a] as f32;
    }
    for b in 0..k {
        log_p[k * w + b] = lv[b] as f32;
    }
    log_p[k * w + k] = 0.0;
}

/// a . b in eight partial sums (independent lanes the compiler keeps in vector registers).
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f64 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in ca.zip(cb) {
        acc.iter_mut().zip(x.iter().zip(y)).for_each(|(s, (x, y))| *s += x * y);
    }
    acc.iter().sum::<f64>() + tail
}

/// Host (CPU inference) version of [`crate::sinkhorn::coarse_log_ot`]: scores (n * m, row-major) and the slack score ->
/// log matrix ((n+1) * (m+1)), shifted by +log(n+m). Scalings in float64 on E = exp(Z - max Z).
pub fn coarse_log_ot_host(scores: &[f32], n: usize, m: usize, bin_score: f32, iters: usize) -> Vec<f32> {
    let (w, h) = (m + 1, n + 1);
    // Step 1: augmented logits and their exponentials, shifted by the maximum for range.
    let z: Vec<f64> = (0..h)
        .flat_map(|i| (0..w).map(move |j| if i < n && j < m { scores[i * m + j] as f64 } else { bin_score as f64 }))
        .collect();
    let zmax = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let e: Vec<f64> = z.iter().map(|x| (x - zmax).exp()).collect();
    // Step 2: SuperGlue marginals.
    let total = (n + m) as f64;
    let mu: Vec<f64> = (0..h).map(|i| if i < n { 1.0 / total } else { m as f64 / total }).collect();
    let nu: Vec<f64> = (0..w).map(|j| if j < m { 1.0 / total } else { n as f64 / total }).collect();
    // Step 3: alternate the scalings.
    let (mut u, mut v) = (vec![1.0f64; h], vec![1.0f64; w]);
    for _ in 0..iters {
        for i in 0..h {
            u[i] = mu[i] / dot(&e[i * w..(i + 1) * w], &v);
        }
        let mut col = vec![0.0f64; w];
        for i in 0..h {
            for (c, x) in col.iter_mut().zip(&e[i * w..(i + 1) * w]) {
                *c += x * u[i];
            }
        }
        for j in 0..w {
            v[j] = nu[j] / col[j];
        }
    }
    // Step 4: log P + log(n + m).
    let (lu, lv): (Vec<f64>, Vec<f64>) = (u.iter().map(|x| x.ln()).collect(), v.iter().map(|x| x.ln()).collect());
    (0..h * w).map(|ij| (z[ij] - zmax + lu[ij / w] + lv[ij % w] + total.ln()) as f32).collect()
}
