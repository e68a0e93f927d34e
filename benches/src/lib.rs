//! Shared inputs of the `cofinet-bench` harness and the criterion micro-benchmarks (`benches/kernels.rs`).

pub mod data;
