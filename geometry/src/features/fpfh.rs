//! Fast Point Feature Histograms (Rusu et al., ICRA 2009).
//!
//! For a point `p_s` with normal `n_s` and a neighbour `p_t` with normal `n_t` (the roles chosen so that the
//! source normal makes the smaller angle with the line between them), the Darboux frame `u = n_s`,
//! `v = u x d`, `w = u x v` with `d = (p_t - p_s) / |p_t - p_s|` gives three angles (Sec. III of the paper):
//!
//! - `alpha = v . n_t` in [-1, 1],
//! - `phi = u . d` in [-1, 1],
//! - `theta = atan2(w . n_t, u . n_t)` in [-pi, pi].
//!
//! The simplified histogram SPFH(p) bins each angle over the neighbours in 11 bins (33 in all, each block
//! summing to 100), and
//!
//! `FPFH(p) = SPFH(p) + sum_k w_k SPFH(p_k)`, `w_k = (1 / omega_k) / sum_j (1 / omega_j)`,
//!
//! the paper's distance weighting `1 / omega_k` (omega_k = |p - p_k|) normalised so that the neighbours'
//! part weighs as much as the point's own whatever the units.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Vector3;
use rayon::prelude::*;

/// Bins per angle.
const BINS: usize = 11;
/// Length of a descriptor: three angles of 11 bins.
pub const FPFH_BINS: usize = 3 * BINS;

/// One descriptor; all zeros where a point has no normal or no neighbour with one (matchers skip those).
pub type Fpfh = [f32; FPFH_BINS];

/// The FPFH of every point over its neighbours within `radius` (at most `max_nn`, the nearest), from unit
/// normals as [`super::estimate_normals`] gives them (zero: none).
pub fn fpfh(
    points: &[[f32; 3]],
    normals: &[[f32; 3]],
    tree: &ImmutableKdTree<f32, 3>,
    radius: f32,
    max_nn: usize,
) -> Vec<Fpfh> {
    let r2 = radius * radius;
    let has_normal = |i: usize| normals[i] != [0.0; 3];
    // Step 1: the neighbours of every point (itself and normal-less ones excluded), with their distances.
    let neighbours: Vec<Vec<(u32, f32)>> = points
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            if !has_normal(i) {
                return Vec::new();
            }
            // All within the radius (unsorted: faster), then the nearest `max_nn` of them.
            let nn = tree.query(p).within::<SquaredEuclidean<f32>>(r2).unsorted().execute();
            let mut nb: Vec<(u32, f32)> = nn
                .iter()
                .filter(|h| h.item as usize != i && h.distance > 0.0 && has_normal(h.item as usize))
                .map(|h| (h.item, h.distance))
                .collect();
            if nb.len() > max_nn {
                nb.select_nth_unstable_by(max_nn, |a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
                nb.truncate(max_nn);
            }
            nb.iter_mut().for_each(|x| x.1 = x.1.sqrt());
            nb
        })
        .collect();
    // Step 2: SPFH of every point.
    let v = |p: [f32; 3]| Vector3::new(p[0], p[1], p[2]);
    let spfh: Vec<Fpfh> = neighbours
        .par_iter()
        .enumerate()
        .map(|(i, nb)| {
            let mut h = [0.0f32; FPFH_BINS];
            let mut counted = 0usize;
            for &(j, _) in nb {
                let j = j as usize;
                if let Some([a, f, t]) = pair_features(v(points[i]), v(normals[i]), v(points[j]), v(normals[j])) {
                    h[bin(a, -1.0, 1.0)] += 1.0;
                    h[BINS + bin(f, -1.0, 1.0)] += 1.0;
                    h[2 * BINS + bin(t, -std::f32::consts::PI, std::f32::consts::PI)] += 1.0;
                    counted += 1;
                }
            }
            if counted > 0 {
                let s = 100.0 / counted as f32;
                h.iter_mut().for_each(|x| *x *= s);
            }
            h
        })
        .collect();
    // Step 3: FPFH = own SPFH + the neighbours' SPFH weighted by inverse distance (weights normalised).
    neighbours
        .par_iter()
        .enumerate()
        .map(|(i, nb)| {
            let mut f = spfh[i];
            if f.iter().all(|&x| x == 0.0) {
                return f;
            }
            let total: f32 = nb.iter().map(|&(_, d)| 1.0 / d).sum();
            for &(j, d) in nb {
                let w = (1.0 / d) / total;
                for (a, b) in f.iter_mut().zip(&spfh[j as usize]) {
                    *a += w * b;
                }
            }
            f
        })
        .collect()
}

/// The three angles `(alpha, phi, theta)` of a pair; `None` when the line between the points is parallel to
/// the source normal or the points coincide (no frame).
#[inline]
fn pair_features(pi: Vector3<f32>, ni: Vector3<f32>, pj: Vector3<f32>, nj: Vector3<f32>) -> Option<[f32; 3]> {
    let d = pj - pi;
    let len2 = d.dot(&d);
    if len2 <= 0.0 {
        return None;
    }
    let d = d / len2.sqrt();
    // The source is the point whose normal is closer to the line.
    let (u, nt, d) = if ni.dot(&d).abs() >= nj.dot(&d).abs() { (ni, nj, d) } else { (nj, ni, -d) };
    let v = u.cross(&d);
    let vn2 = v.dot(&v);
    if vn2 < 1e-12 {
        return None;
    }
    let v = v / vn2.sqrt();
    let w = u.cross(&v);
    Some([v.dot(&nt), u.dot(&d), atan2(w.dot(&nt), u.dot(&nt))])
}

/// `atan2(y, x)` within about 1e-5 rad (a minimax polynomial for atan on [0, 1] and the octant
/// symmetries): the angle only picks one of 11 bins.
#[inline]
fn atan2(y: f32, x: f32) -> f32 {
    use std::f32::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let (num, den) = if ax >= ay { (ay, ax) } else { (ax, ay) };
    if den == 0.0 {
        return 0.0;
    }
    let z = num / den;
    let z2 = z * z;
    // atan(z) on [0, 1].
    let mut a = ((((0.0208351 * z2 - 0.085133) * z2 + 0.180141) * z2 - 0.3302995) * z2 + 0.999866) * z;
    if ay > ax {
        a = FRAC_PI_2 - a;
    }
    if x < 0.0 {
        a = PI - a;
    }
    if y < 0.0 { -a } else { a }
}

/// The bin of `x` in `BINS` equal bins over [lo, hi].
fn bin(x: f32, lo: f32, hi: f32) -> usize {
    let b = ((x - lo) / (hi - lo) * BINS as f32).floor();
    (b.max(0.0) as usize).min(BINS - 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::se3::{apply_all, from_axis_angle, from_rotation_translation};
    use crate::features::estimate_normals;

    /// A wavy height field, jittered off any grid (no two neighbours at equal distances), seen from far
    /// above (no normal is ambiguous): curvature of both signs everywhere.
    fn shape() -> Vec<[f32; 3]> {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut pts = Vec::new();
        for i in 0..50 {
            for j in 0..50 {
                let x = i as f32 * 0.04 - 1.0 + rng.random_range(-0.01..0.01);
                let y = j as f32 * 0.04 - 1.0 + rng.random_range(-0.01..0.01);
                pts.push([x, y, 0.2 * (2.0 * x).sin() * (3.0 * y).cos()]);
            }
        }
        pts
    }

    const VIEW: [f32; 3] = [0.0, 0.0, 10.0];

    fn describe(points: &[[f32; 3]], view: [f32; 3]) -> Vec<Fpfh> {
        let tree = ImmutableKdTree::new_from_slice(points).expect("tree");
        let n = estimate_normals(points, &tree, 0.13, 30, view);
        fpfh(points, &n, &tree, 0.21, 100)
    }

    /// Each block of a descriptor sums to 200 (own SPFH 100 + the neighbours' 100).
    #[test]
    fn blocks_sum_to_two_hundred() {
        let f = describe(&shape(), VIEW);
        let valid: Vec<&Fpfh> = f.iter().filter(|d| d.iter().any(|&x| x != 0.0)).collect();
        assert!(valid.len() > f.len() * 9 / 10);
        for d in valid {
            for b in 0..3 {
                let s: f32 = d[b * BINS..(b + 1) * BINS].iter().sum();
                assert!((s - 200.0).abs() < 1e-2, "{s}");
            }
        }
    }

    /// The descriptor is invariant under a rigid motion of the cloud and its viewpoint.
    #[test]
    fn invariant_under_rigid_motion() {
        let pts = shape();
        let t = from_rotation_translation(
            &from_axis_angle(&Vector3::new(0.3, -1.0, 0.2).normalize(), 1.1),
            &Vector3::new(0.5, 2.0, -1.0),
        );
        let moved_view = apply_all(&t, &[VIEW])[0];
        let (a, b) = (describe(&pts, VIEW), describe(&apply_all(&t, &pts), moved_view));
        // Equal up to an angle that falls on the other side of a bin edge after rounding (a few pairs, each
        // spreading a little into its neighbours' descriptors): out of an L1 mass of 600 a descriptor.
        let l1: Vec<f32> = a.iter().zip(&b).map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q).abs()).sum()).collect();
        let mean = l1.iter().sum::<f32>() / l1.len() as f32;
        assert!(mean < 0.2, "mean L1 difference {mean}");
        assert!(l1.iter().all(|&d| d < 10.0), "{:?}", l1.iter().copied().fold(0.0, f32::max));
        // ... and not constant: a crest and a slope differ.
        let (crest, slope) = (25 * 50 + 25, 10 * 50 + 40);
        let diff: f32 = a[crest].iter().zip(&a[slope]).map(|(p, q)| (p - q).abs()).sum();
        assert!(diff > 10.0, "{diff}");
    }

    #[test]
    fn pair_features_of_a_known_pair() {
        // Two points on a plane with equal normals: alpha = 0, phi = 0, theta = 0.
        let n = Vector3::new(0.0, 0.0, 1.0);
        let f = pair_features(Vector3::zeros(), n, Vector3::new(1.0, 0.0, 0.0), n).expect("frame");
        assert!(f.iter().all(|x| x.abs() < 1e-6), "{f:?}");
        // The line along the source normal: no frame.
        assert!(pair_features(Vector3::zeros(), n, Vector3::new(0.0, 0.0, 1.0), n).is_none());
        assert_eq!((bin(-1.0, -1.0, 1.0), bin(1.0, -1.0, 1.0), bin(0.0, -1.0, 1.0)), (0, 10, 5));
    }

    #[test]
    fn fast_atan2_is_within_its_bound() {
        for k in 0..10_000 {
            let a = k as f32 * 0.000_628_3 - std::f32::consts::PI;
            for r in [0.01f32, 1.0, 100.0] {
                let (y, x) = (r * a.sin(), r * a.cos());
                assert!((atan2(y, x) - y.atan2(x)).abs() < 2e-5, "{a} {r}: {} vs {}", atan2(y, x), y.atan2(x));
            }
        }
        assert_eq!(atan2(0.0, 0.0), 0.0);
    }
}
