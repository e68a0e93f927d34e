//! Host kernels of the CPU inference path: the network's modules call them on the CPU backend without
//! autodiff, and use their tensor versions elsewhere (training, the GPU).

pub(crate) mod attention;
pub(crate) mod dense;
pub(crate) mod kpconv;
pub mod memory;
pub mod sinkhorn;
pub(crate) mod softmax;

/// Whether the host kernels may use 256-bit lanes (AVX2 + FMA, detected at run time; the crate is built for
/// baseline x86-64, whose 128-bit lanes halve the throughput of their per-lane loops). The KPConv
/// aggregation, the softmax, the fine Sinkhorn and the point-to-node scan pick their AVX2 builds by it.
pub(crate) fn wide_lanes() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
