use cofinet::features::*;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use std::time::Instant;
fn main() {
    let path = std::env::args().nth(1).unwrap();
    let pts = cofinet::io::read_points(std::path::Path::new(&path)).unwrap();
    let pts = cofinet::geometry::grid_subsample(&pts, 0.05);
    println!("{} points", pts.len());
    let t = Instant::now();
    let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&pts).unwrap();
    println!("tree {:?}", t.elapsed());
    let s = GeometricSettings::for_voxel(0.05);
    let t = Instant::now();
    let n = estimate_normals(&pts, &tree, s.normal_radius, s.normal_max_nn, [0.0; 3]);
    println!("normals {:?}", t.elapsed());
    let t = Instant::now();
    let k = std::num::NonZeroUsize::new(101).unwrap();
    let r2 = s.feature_radius * s.feature_radius;
    let c: usize = pts
        .iter()
        .map(|p| {
            tree.query(p).nearest_n::<SquaredEuclidean<f32>>(k).within::<SquaredEuclidean<f32>>(r2).execute().len()
        })
        .sum();
    println!("nn101 within sorted {:?} avg {}", t.elapsed(), c as f64 / pts.len() as f64);
    let t = Instant::now();
    let c: usize =
        pts.iter().map(|p| tree.query(p).within::<SquaredEuclidean<f32>>(r2).unsorted().execute().len()).sum();
    println!("within unsorted {:?} avg {}", t.elapsed(), c as f64 / pts.len() as f64);
    let t = Instant::now();
    let f = fpfh(&pts, &n, &tree, s.feature_radius, s.feature_max_nn);
    println!("fpfh {:?}", t.elapsed());
    if std::env::args().nth(2).is_some() {
        return;
    }
    let t = Instant::now();
    let m = mutual_matches(&f, &f);
    println!("mutual self {:?} {}", t.elapsed(), m.len());
}
