//! The pyramid uploaded to the device once per registration.

use crate::kpconv::Neighborhood;
use burn::prelude::*;
use cofinet_geometry::cloud::{Neighbors, Pyramid};
use std::sync::Arc;

/// Device copies of a [`Pyramid`]: points (N_l, 3) and index matrices per level.
#[derive(Debug, Clone)]
pub struct PyramidTensors {
    /// Stacked points per level.
    pub points: Vec<Tensor<2>>,
    /// Conv neighbours per level, (N_l, H_l), shadow N_l.
    pub neighbors: Vec<Tensor<2, Int>>,
    /// Pools l -> l+1, (N_{l+1}, H_l), shadow N_l (levels 0..L-2).
    pub pools: Vec<Tensor<2, Int>>,
    /// Nearest next-level point of every level-l point, (N_l, 1) (column 0 of the upsamples; levels 0..L-2).
    pub upsamples: Vec<Tensor<2, Int>>,
    /// `[n_src, n_tgt]` per level.
    pub lengths: Vec<[usize; 2]>,
    /// The host pyramid (the CPU kernels read its points and neighbour lists).
    pub host: Arc<Pyramid>,
}

fn index_tensor(n: &Neighbors, device: &Device) -> Tensor<2, Int> {
    let data: Vec<i32> = n.data.iter().map(|&v| v as i32).collect();
    Tensor::from_data(TensorData::new(data, [n.rows, n.cols]), device)
}

fn first_column(n: &Neighbors, device: &Device) -> Tensor<2, Int> {
    let data: Vec<i32> = (0..n.rows).map(|i| n.row(i)[0] as i32).collect();
    Tensor::from_data(TensorData::new(data, [n.rows, 1]), device)
}

/// Points as a (N, 3) tensor.
pub fn points_tensor(points: &[[f32; 3]], device: &Device) -> Tensor<2> {
    let flat: Vec<f32> = points.iter().flatten().copied().collect();
    Tensor::from_data(TensorData::new(flat, [points.len(), 3]), device)
}

impl PyramidTensors {
    /// The convolution neighbourhood of level `l`: its points among themselves.
    pub fn conv(&self, l: usize) -> Neighborhood<'_> {
        let level = &self.host.levels[l];
        Neighborhood {
            queries: &level.points,
            supports: &level.points,
            neighbors: &level.neighbors,
            query_points: self.points[l].clone(),
            support_points: self.points[l].clone(),
            index: self.neighbors[l].clone(),
        }
    }

    /// The pooling neighbourhood from level `l` to `l + 1`: next-level points among level-`l` points.
    pub fn pool(&self, l: usize) -> Neighborhood<'_> {
        let (level, next) = (&self.host.levels[l], &self.host.levels[l + 1]);
        Neighborhood {
            queries: &next.points,
            supports: &level.points,
            neighbors: &level.pools,
            query_points: self.points[l + 1].clone(),
            support_points: self.points[l].clone(),
            index: self.pools[l].clone(),
        }
    }

    /// Uploads every level of `pyramid`.
    pub fn upload(pyramid: &Pyramid, device: &Device) -> Self {
        let last = pyramid.levels.len() - 1;
        Self {
            points: pyramid.levels.iter().map(|l| points_tensor(&l.points, device)).collect(),
            neighbors: pyramid.levels.iter().map(|l| index_tensor(&l.neighbors, device)).collect(),
            pools: pyramid.levels[..last].iter().map(|l| index_tensor(&l.pools, device)).collect(),
            upsamples: pyramid.levels[..last].iter().map(|l| first_column(&l.upsamples, device)).collect(),
            lengths: pyramid.levels.iter().map(|l| l.lengths).collect(),
            host: Arc::new(pyramid.clone()),
        }
    }
}
