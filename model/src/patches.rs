//! Point-to-node grouping and patches (ARCHITECTURE.md section 8).

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// Index of the nearest node of every point, with the reference's float32 expanded-form distance
/// (-2 p.n + |p|^2 + |n|^2, clamped at 1e-12); ties go to the lower node index.
pub fn point_to_node(points: &[[f32; 3]], nodes: &[[f32; 3]]) -> Vec<usize> {
    use rayon::prelude::*;
    let norms: Vec<f32> = nodes.iter().map(|n| n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).collect();
    points
        .par_iter()
        .map(|p| {
            let pp = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
            let mut best = (f32::INFINITY, 0usize);
            for (j, n) in nodes.iter().enumerate() {
                let dot = p[0] * n[0] + p[1] * n[1] + p[2] * n[2];
                let d = (-2.0 * dot + pp + norms[j]).max(1e-12);
                if d < best.0 {
                    best = (d, j);
                }
            }
            best.1
        })
        .collect()
}

/// Per node, `k` patch slots of point indices (`-1` = empty). Points are scanned in ascending index order:
/// the first `k` of a node fill its slots in order, each later one overwrites a uniformly random slot
/// (the reference's CUDA kernel; here from a seeded RNG so results are reproducible).
pub fn build_patches(point_to_node: &[usize], n_nodes: usize, k: usize, rng: &mut ChaCha8Rng) -> Vec<Vec<i64>> {
    let mut slots = vec![vec![-1i64; k]; n_nodes];
    let mut counts = vec![0usize; n_nodes];
    for (i, &node) in point_to_node.iter().enumerate() {
        let c = counts[node];
        let slot = if c < k { c } else { rng.random_range(0..k) };
        slots[node][slot] = i as i64;
        counts[node] += 1;
    }
    slots
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn nearest_node_and_patch_fill() {
        let nodes = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
        let pts = [[0.1, 0.0, 0.0], [0.9, 0.0, 0.0], [0.2, 0.0, 0.0], [0.4, 0.0, 0.0]];
        let p2n = point_to_node(&pts, &nodes);
        assert_eq!(p2n, vec![0, 1, 0, 0]);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let patches = build_patches(&p2n, 2, 2, &mut rng);
        assert_eq!(patches[1], vec![1, -1]);
        // Node 0 has 3 points for 2 slots: the first two fill, the third overwrites one of them.
        assert!(patches[0].contains(&3));
        assert!(patches[0].contains(&0) || patches[0].contains(&2));
    }
}
