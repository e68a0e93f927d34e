//! Small building blocks in the reference's tensor layouts: bias-free dense layers (`nn.Linear`), 1x1
//! convolutions (`nn.Conv1d(k=1)`), InstanceNorm without affine parameters, LeakyReLU.

use crate::host::dense::{self, Rows};
use burn::module::Param;
use burn::prelude::*;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// InstanceNorm epsilon (torch default).
pub const NORM_EPS: f64 = 1e-5;
/// LeakyReLU slope of the KPConv backbone.
pub const LEAKY_SLOPE: f64 = 0.1;

/// A parameter tensor drawn uniformly from (-bound, bound), as torch's default (Kaiming-uniform) init.
pub fn uniform_param<const D: usize>(
    rng: &mut ChaCha8Rng,
    shape: [usize; D],
    bound: f32,
    device: &Device,
) -> Param<Tensor<D>> {
    let n: usize = shape.iter().product();
    let values: Vec<f32> = (0..n).map(|_| rng.random_range(-bound..bound)).collect();
    Param::from_tensor(Tensor::from_data(TensorData::new(values, shape), device))
}

/// A parameter tensor filled with one value.
pub fn constant_param<const D: usize>(shape: [usize; D], value: f32, device: &Device) -> Param<Tensor<D>> {
    Param::from_tensor(Tensor::full(shape, value, device))
}

/// `nn.Linear(in, out, bias=False)`: weight stored as torch does, (out, in); y = x W^T.
#[derive(Module, Debug)]
pub struct Dense {
    /// (C_out, C_in)
    pub weight: Param<Tensor<2>>,
}

impl Dense {
    /// Random init (uniform, bound 1/sqrt(in)).
    pub fn new(rng: &mut ChaCha8Rng, c_in: usize, c_out: usize, device: &Device) -> Self {
        Self { weight: uniform_param(rng, [c_out, c_in], 1.0 / (c_in as f32).sqrt(), device) }
    }

    /// (..., C_in) -> (..., C_out)
    pub fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        x.matmul(self.weight.val().transpose().unsqueeze::<D>())
    }
}

/// `nn.Conv1d(in, out, 1)` with bias, applied to row-major features: weight (out, in, 1), bias (out).
#[derive(Module, Debug)]
pub struct Conv1x1 {
    /// (C_out, C_in, 1)
    pub weight: Param<Tensor<3>>,
    /// (C_out)
    pub bias: Param<Tensor<1>>,
}

/// Settings of a [`Conv1x1`]: `Conv1x1Config::new(c_in, c_out).with_zero_bias(true)`.
#[derive(Config, Debug, Copy)]
pub struct Conv1x1Config {
    /// Input channels.
    pub c_in: usize,
    /// Output channels.
    pub c_out: usize,
    /// Start the bias at 0 (the layers the reference initialises so) instead of uniform.
    #[config(default = false)]
    pub zero_bias: bool,
}

impl Conv1x1Config {
    /// Random init (uniform, bound 1/sqrt(in)), drawing from `rng`.
    pub fn init(&self, rng: &mut ChaCha8Rng, device: &Device) -> Conv1x1 {
        let (c_in, c_out) = (self.c_in, self.c_out);
        let bound = 1.0 / (c_in as f32).sqrt();
        let bias = if self.zero_bias {
            constant_param([c_out], 0.0, device)
        } else {
            uniform_param(rng, [c_out], bound, device)
        };
        Conv1x1 { weight: uniform_param(rng, [c_out, c_in, 1], bound, device), bias }
    }
}

impl Conv1x1 {
    /// An independent copy with the same values (torch's `copy.deepcopy`): new tensors in new parameters
    /// with their own ids. `clone()` keeps the ids, and the optimiser, which keys gradients and state by
    /// id, would then train one tensor for all copies; a new parameter around the same tensor would still
    /// share that tensor's gradient.
    pub fn deep_copy(&self) -> Self {
        fn copy<const D: usize>(p: &Param<Tensor<D>>) -> Param<Tensor<D>> {
            let t = p.val();
            Param::from_tensor(Tensor::from_data(t.to_data(), &t.device()))
        }
        Self { weight: copy(&self.weight), bias: copy(&self.bias) }
    }

    /// The host version of [`Conv1x1::forward`]: (N, C_in) -> (N, C_out).
    pub(crate) fn forward_host(&self, x: &Rows) -> Rows {
        let [c_out, _, _] = self.weight.dims();
        let mut y = dense::linear(x, &crate::readback::to_host(self.weight.val()), c_out);
        let bias = crate::readback::to_host(self.bias.val());
        y.data.chunks_exact_mut(c_out.max(1)).for_each(|row| row.iter_mut().zip(&bias).for_each(|(v, b)| *v += b));
        y
    }

    /// (..., C_in) -> (..., C_out)
    pub fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        let [c_out, c_in, _] = self.weight.dims();
        let w = self.weight.val().reshape([c_out, c_in]).transpose(); // (C_in, C_out)
        x.matmul(w.unsqueeze::<D>()) + self.bias.val().unsqueeze::<D>()
    }
}

/// InstanceNorm1d (affine=False, biased variance) with statistics over axis `dim` (the slot/node axis of
/// (B, N, C) attention features). Two passes: the mean, then the mean of squared deviations.
pub fn instance_norm<const D: usize>(x: Tensor<D>, dim: usize) -> Tensor<D> {
    let centred = x.clone() - x.mean_dim(dim);
    let var = centred.clone().powi_scalar(2).mean_dim(dim);
    centred / (var + NORM_EPS).sqrt()
}

/// Rows summed in blocks of 256 and then the block sums: float32 error grows with ~(256 + N/256) instead
/// of N, close to torch's pairwise reductions over the ~35k stacked points of a level. (N, C) -> (1, C).
fn blocked_row_sum(x: Tensor<2>) -> Tensor<2> {
    const BLOCK: usize = 256;
    let [n, c] = x.dims();
    let full = n / BLOCK * BLOCK;
    if full == 0 {
        return x.sum_dim(0);
    }
    // Whole blocks as a (n / 256, 256, C) view, then the remaining rows.
    let blocks =
        x.clone().slice([0..full, 0..c]).reshape([full / BLOCK, BLOCK, c]).sum_dim(1).sum_dim(0).reshape([1, c]);
    if full == n { blocks } else { blocks + x.slice([full..n, 0..c]).sum_dim(0) }
}

/// InstanceNorm1d over all stacked rows of a (N, C) point-feature matrix (the backbone's "batch norm").
pub fn instance_norm_rows(x: Tensor<2>) -> Tensor<2> {
    let n = x.dims()[0] as f64;
    let centred = x.clone() - blocked_row_sum(x) / n;
    let var = blocked_row_sum(centred.clone().powi_scalar(2)) / n;
    centred / (var + NORM_EPS).sqrt()
}

/// LeakyReLU(0.1).
pub fn leaky(x: Tensor<2>) -> Tensor<2> {
    burn::tensor::activation::leaky_relu(x, LEAKY_SLOPE)
}

/// A UnaryBlock: dense (no bias) -> InstanceNorm over all stacked rows -> optional LeakyReLU.
#[derive(Module, Debug)]
pub struct Unary {
    /// The linear map.
    pub mlp: Dense,
    /// Whether InstanceNorm follows (false only for the decoder's last layer).
    pub norm: bool,
    /// Whether LeakyReLU follows the norm.
    pub relu: bool,
}

/// Settings of a [`Unary`] block: `UnaryConfig::new(c_in, c_out).with_relu(false)`.
#[derive(Config, Debug, Copy)]
pub struct UnaryConfig {
    /// Input channels.
    pub c_in: usize,
    /// Output channels.
    pub c_out: usize,
    /// InstanceNorm after the linear map (off only for the decoder's last layer).
    #[config(default = true)]
    pub norm: bool,
    /// LeakyReLU after the norm.
    #[config(default = true)]
    pub relu: bool,
}

impl UnaryConfig {
    /// Random init, drawing from `rng`.
    pub fn init(&self, rng: &mut ChaCha8Rng, device: &Device) -> Unary {
        Unary { mlp: Dense::new(rng, self.c_in, self.c_out, device), norm: self.norm, relu: self.relu }
    }
}

impl Unary {
    /// (N, C_in) -> (N, C_out). On the CPU without autodiff, [`Unary::forward_host`].
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let device = x.device();
        if host_fast_path(&device) {
            return self.forward_host(&Rows::from_tensor(x)).into_tensor(&device);
        }
        let mut x = self.mlp.forward(x);
        if self.norm {
            x = instance_norm_rows(x);
        }
        if self.relu { leaky(x) } else { x }
    }

    /// The host version: one matmul, then the norm and the activation in one pass. (N, C_in) -> (N, C_out).
    pub(crate) fn forward_host(&self, x: &Rows) -> Rows {
        let [c_out, _] = self.mlp.weight.dims();
        let mut y = dense::linear(x, &crate::readback::to_host(self.mlp.weight.val()), c_out);
        let slope = self.relu.then_some(LEAKY_SLOPE as f32);
        match (self.norm, slope) {
            (true, _) => dense::norm_rows(&mut y, NORM_EPS, slope),
            (false, Some(a)) => dense::leaky_in_place(&mut y.data, a),
            (false, None) => {}
        }
        y
    }
}

/// Appends one row of `value` to a (N, C) tensor: the shadow row that padded neighbour indices point to.
pub fn with_shadow_row(x: Tensor<2>, value: f32) -> Tensor<2> {
    let [_, c] = x.dims();
    let device = x.device();
    Tensor::cat(vec![x, Tensor::full([1, c], value, &device)], 0)
}

/// Gathers rows of `x` (N, C) by a (M, H) index matrix whose shadow value is N: returns (M, H, C), shadow rows
/// filled with `shadow_value`.
pub fn gather_rows(x: Tensor<2>, index: Tensor<2, Int>, shadow_value: f32) -> Tensor<3> {
    let [m, h] = index.dims();
    let [_, c] = x.dims();
    select_rows(with_shadow_row(x, shadow_value), index.reshape([m * h])).reshape([m, h, c])
}

/// burn-wgpu 0.22.1 keeps only the first 65,535 indices of one `select` in its gradient (the forward is
/// right): gathers that train on a GPU are split into calls of at most this many indices.
pub const SELECT_GRADIENT_MAX: usize = 65_535;

/// `x.select(0, index)`: rows of x (N, C) by index (M,) -> (M, C). Under autodiff on a device other than the
/// CPU backend, split into calls of at most [`SELECT_GRADIENT_MAX`] indices.
pub fn select_rows(x: Tensor<2>, index: Tensor<1, Int>) -> Tensor<2> {
    let [m] = index.dims();
    let device = x.device();
    if m <= SELECT_GRADIENT_MAX || !device.is_autodiff() || device.without_autodiff() == Device::flex() {
        return x.select(0, index);
    }
    let parts = (0..m)
        .step_by(SELECT_GRADIENT_MAX)
        .map(|start| x.clone().select(0, index.clone().slice(start..(start + SELECT_GRADIENT_MAX).min(m))))
        .collect();
    Tensor::cat(parts, 0) // (M, C)
}

/// Largest single buffer the device path creates, bytes: half of wgpu's 128 MiB limit on one storage buffer.
pub const MAX_BUFFER_BYTES: usize = 64 << 20;

/// Rows of a chunk whose widest intermediate has `floats_per_row` f32 values per row: the largest that keeps
/// every buffer within [`MAX_BUFFER_BYTES`], at least 1.
pub fn device_rows(floats_per_row: usize) -> usize {
    (MAX_BUFFER_BYTES / (4 * floats_per_row.max(1))).max(1)
}

/// Whether `device` runs host-side fused kernels: the CPU backend without autodiff.
pub fn host_fast_path(device: &Device) -> bool {
    !device.is_autodiff() && *device == Device::flex()
}

/// Channel-wise max over each row's neighbours (shadow slots count as zero rows, as in the reference):
/// x (N, C), neighbours (M, H) -> (M, C).
/// On the device, in row chunks whose gathered (r, H, C) buffer stays within
/// [`MAX_BUFFER_BYTES`].
pub fn max_pool(x: Tensor<2>, neighbors: &cofinet_geometry::cloud::Neighbors, index: Tensor<2, Int>) -> Tensor<2> {
    let device = x.device();
    let [_, c] = x.dims();
    if !host_fast_path(&device) {
        let [m, h] = index.dims();
        let rows = device_rows(h * c);
        let chunks = (0..m)
            .step_by(rows)
            .map(|start| {
                let index = index.clone().slice([start..(start + rows).min(m), 0..h]);
                gather_rows(x.clone(), index, 0.0).max_dim(1).squeeze_dim::<2>(1) // (r, C)
            })
            .collect();
        return Tensor::cat(chunks, 0); // (M, C)
    }
    max_pool_host(&Rows::from_tensor(x), neighbors).into_tensor(&device)
}

/// The host version of [`max_pool`]: x (N, C), neighbours (M, H) -> (M, C).
pub(crate) fn max_pool_host(x: &Rows, neighbors: &cofinet_geometry::cloud::Neighbors) -> Rows {
    use rayon::prelude::*;
    let c = x.width;
    let mut out = vec![f32::NEG_INFINITY; neighbors.rows * c];
    out.par_chunks_mut(c.max(1)).enumerate().for_each(|(m, acc)| {
        for &j in neighbors.row(m) {
            if j == neighbors.shadow {
                acc.iter_mut().for_each(|a| *a = a.max(0.0));
                continue;
            }
            let row = &x.data[j as usize * c..(j as usize + 1) * c];
            for (a, &v) in acc.iter_mut().zip(row) {
                *a = a.max(v);
            }
        }
    });
    Rows { data: out, width: c }
}
