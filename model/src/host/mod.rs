//! Host kernels of the CPU inference path: the network's modules call them on the CPU backend without
//! autodiff, and use their tensor versions elsewhere (training, the GPU).

pub(crate) mod attention;
pub(crate) mod dense;
pub(crate) mod kpconv;
pub mod memory;
pub mod sinkhorn;
pub(crate) mod softmax;
