//! Point-to-node grouping and patches (Sec. 3.2, Eq. 3).

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// Lanes of the node scan: eight nodes per step, one 256-bit register per coordinate.
const LANES: usize = 8;

/// Nodes in structure-of-arrays form, padded to whole blocks of [`LANES`] with nodes no point is nearest
/// to (an infinite norm).
struct NodeLanes {
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
    norm: Vec<f32>,
}

/// Index of the nearest node of every point, with the reference's float32 expanded-form distance
/// (-2 p.n + |p|^2 + |n|^2, clamped at 1e-12); ties go to the lower node index.
pub fn point_to_node(points: &[[f32; 3]], nodes: &[[f32; 3]]) -> Vec<usize> {
    use rayon::prelude::*;
    let padded = nodes.len().div_ceil(LANES) * LANES;
    let coord = |k: usize| (0..padded).map(|j| nodes.get(j).map_or(0.0, |n| n[k])).collect::<Vec<f32>>();
    let lanes = NodeLanes {
        x: coord(0),
        y: coord(1),
        z: coord(2),
        norm: (0..padded)
            .map(|j| nodes.get(j).map_or(f32::INFINITY, |n| n[0] * n[0] + n[1] * n[1] + n[2] * n[2]))
            .collect(),
    };
    let wide = crate::host::wide_lanes();
    points
        .par_iter()
        .map(|p| {
            if wide {
                // SAFETY: `wide` is true only where the CPU has AVX2 and FMA.
                #[cfg(target_arch = "x86_64")]
                return unsafe { nearest_node_avx2(p, &lanes) };
            }
            nearest_node(p, &lanes)
        })
        .collect()
}

/// [`nearest_node`] compiled for AVX2 + FMA (no fused multiply-adds are formed: the same result).
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn nearest_node_avx2(p: &[f32; 3], nodes: &NodeLanes) -> usize {
    nearest_node(p, nodes)
}

/// The nearest node of `p`: the lowest index of the smallest distance, found lane by lane (each lane keeps
/// its first smallest) and then across the lanes.
#[inline(always)]
fn nearest_node(p: &[f32; 3], nodes: &NodeLanes) -> usize {
    let pp = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
    let (mut best, mut index) = ([f32::INFINITY; LANES], [0u32; LANES]);
    let blocks = nodes.x.chunks_exact(LANES).zip(nodes.y.chunks_exact(LANES)).zip(nodes.z.chunks_exact(LANES));
    for (b, (((x, y), z), norm)) in blocks.zip(nodes.norm.chunks_exact(LANES)).enumerate() {
        let base = (b * LANES) as u32; // a multiple of LANES: `base | l` is base + l without a checked add
        for l in 0..LANES {
            let dot = p[0] * x[l] + p[1] * y[l] + p[2] * z[l];
            let d = (-2.0 * dot + pp + norm[l]).max(1e-12);
            let better = d < best[l];
            best[l] = if better { d } else { best[l] };
            index[l] = if better { base | l as u32 } else { index[l] };
        }
    }
    let mut winner = (f32::INFINITY, 0u32);
    for (&d, &j) in best.iter().zip(&index) {
        if d < winner.0 || (d == winner.0 && j < winner.1) {
            winner = (d, j);
        }
    }
    winner.1 as usize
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
