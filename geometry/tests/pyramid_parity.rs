//! Pyramid parity against the reference implementation on the 3DMatch parity pair
//! (`parity_3dmatch.npz`): point counts, subsampled points as sets, neighbours and pools as sets per row and
//! the nearest upsample node, exact except at genuine distance ties on the truncation boundary.

mod common;

use cofinet_geometry::cloud::{Neighbors, Pyramid, PyramidSettings};
use common::{ints, parity, points};

fn dist2(a: [f32; 3], b: [f32; 3]) -> f32 {
    (0..3).map(|k| (a[k] - b[k]) * (a[k] - b[k])).sum()
}

/// Compares a neighbour matrix with the reference's as sets per row. A row may differ only where the
/// reference truncated inside a group of equal distances: then every differing index must sit exactly at
/// the row's boundary distance. Returns the number of such tie rows.
fn compare_neighbors(
    name: &str,
    ours: &Neighbors,
    reference: (&[usize], &[i64]),
    queries: &[[f32; 3]],
    supports: &[[f32; 3]],
) -> usize {
    let (shape, data) = reference;
    assert_eq!(ours.rows, shape[0], "{name}: rows");
    assert_eq!(ours.cols, shape[1], "{name}: cols");
    let shadow = supports.len() as i64;
    let mut tie_rows = 0;
    for i in 0..ours.rows {
        let mut a: Vec<i64> = ours.row(i).iter().map(|&j| j as i64).filter(|&j| j != shadow).collect();
        let mut b: Vec<i64> = data[i * shape[1]..(i + 1) * shape[1]].iter().copied().filter(|&j| j != shadow).collect();
        assert_eq!(a.len(), b.len(), "{name}: row {i} has {} neighbours, reference {}", a.len(), b.len());
        a.sort_unstable();
        b.sort_unstable();
        if a == b {
            continue;
        }
        // A tie row: the boundary distance is the largest kept distance; all differences lie on it.
        let boundary = b.iter().map(|&j| dist2(queries[i], supports[j as usize])).fold(0.0f32, f32::max);
        for j in a.iter().filter(|j| !b.contains(j)).chain(b.iter().filter(|j| !a.contains(j))) {
            let d = dist2(queries[i], supports[*j as usize]);
            assert!((d - boundary).abs() <= 1e-7, "{name}: row {i}: index {j} at d2={d} is not a tie at {boundary}");
        }
        tie_rows += 1;
    }
    tie_rows
}

/// Largest distance from a point of `a` to its nearest point of `b`.
fn max_nearest(a: &[[f32; 3]], b: &[[f32; 3]]) -> f32 {
    let tree = kiddo::ImmutableKdTree::<f32, 3>::new_from_slice(b).expect("tree");
    a.iter()
        .map(|p| tree.query(p).nearest_one::<kiddo::SquaredEuclidean<f32>>().execute().distance.sqrt())
        .fold(0.0, f32::max)
}

#[test]
#[cfg_attr(not(shared_data), ignore = "needs the reference data in ../shared")]
fn level_counts_and_subsampled_points_match_as_sets() {
    let data = parity();
    let src = points(data, "input_src_points");
    let tgt = points(data, "input_tgt_points");
    let pyramid = Pyramid::build(&src, &tgt, &PyramidSettings::default());
    assert_eq!(pyramid.levels.len(), 4);
    for (l, level) in pyramid.levels.iter().enumerate() {
        let (_, lengths) = ints(data, &format!("stack_lengths_l{l}"));
        eprintln!("level {l}: ours {:?} reference {:?}", level.lengths, lengths);
        assert_eq!(level.lengths.map(|n| n as i64).to_vec(), lengths, "stack lengths at level {l}");
        // Per cloud, every point has a reference point within 1e-5 and vice versa (counts already equal).
        let reference = points(data, &format!("points_l{l}"));
        let n = level.lengths[0];
        let worst = [(0..n), (n..level.points.len())]
            .into_iter()
            .map(|rows| {
                max_nearest(&level.points[rows.clone()], &reference[rows.clone()])
                    .max(max_nearest(&reference[rows.clone()], &level.points[rows]))
            })
            .fold(0.0f32, f32::max);
        assert!(worst <= 1e-5, "level {l}: subsampled points differ by {worst}");
    }
}

#[test]
#[cfg_attr(not(shared_data), ignore = "needs the reference data in ../shared")]
fn neighbors_pools_upsamples_match_when_fed_the_reference_points() {
    let data = parity();
    let settings = PyramidSettings::default();
    let (_, limits) = ints(data, "neighborhood_limits");
    assert_eq!(limits, settings.neighbor_limits.iter().map(|&n| n as i64).collect::<Vec<_>>());
    // Feed the reference's own level points (their order is a hash-map order we do not emulate).
    let fed: Vec<(Vec<[f32; 3]>, [usize; 2])> = (0..4)
        .map(|l| {
            let (_, len) = ints(data, &format!("stack_lengths_l{l}"));
            (points(data, &format!("points_l{l}")), [len[0] as usize, len[1] as usize])
        })
        .collect();
    let pyramid = Pyramid::connect(fed.clone(), &settings);
    let mut report = Vec::new();
    for l in 0..4 {
        let level = &pyramid.levels[l];
        let (shape, nb) = ints(data, &format!("neighbors_l{l}"));
        let ties = compare_neighbors(&format!("neighbors_l{l}"), &level.neighbors, (&shape, &nb), &fed[l].0, &fed[l].0);
        report.push(format!("neighbors_l{l}: {ties} tie rows"));
        if l < 3 {
            let (shape, pools) = ints(data, &format!("pools_l{l}"));
            let ties =
                compare_neighbors(&format!("pools_l{l}"), &level.pools, (&shape, &pools), &fed[l + 1].0, &fed[l].0);
            report.push(format!("pools_l{l}: {ties} tie rows"));
            // The upsamples keep the reference's column 0 (the nearest node, the only column used): it
            // agrees except at exact ties.
            let (shape, ups) = ints(data, &format!("upsamples_l{l}"));
            let n = level.upsamples.rows;
            assert_eq!((n, level.upsamples.cols), (shape[0], 1), "upsamples_l{l}: shape");
            let differing: Vec<usize> =
                (0..n).filter(|&i| level.upsamples.row(i)[0] as i64 != ups[i * shape[1]]).collect();
            let beyond_ties = differing
                .iter()
                .filter(|&&i| {
                    let a = dist2(fed[l].0[i], fed[l + 1].0[level.upsamples.row(i)[0] as usize]);
                    let b = dist2(fed[l].0[i], fed[l + 1].0[ups[i * shape[1]] as usize]);
                    a != b
                })
                .count();
            assert_eq!(beyond_ties, 0, "upsamples_l{l}: nearest node differs beyond ties");
            report.push(format!("upsamples_l{l}: {} tie rows", differing.len()));
        }
    }
    eprintln!("pyramid parity: {}", report.join(", "));
}
