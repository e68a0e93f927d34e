//! Host kernels of the CPU inference path: the network's modules call them on the CPU backend without
//! autodiff, and use their tensor versions elsewhere (training, the GPU).

pub(crate) mod dense;
pub(crate) mod kpconv;
pub mod sinkhorn;
