//! Reads of tensors back to the host. Inside the network every read goes through [`to_host`], which counts
//! them per thread, so a test can hold the device path to the reads the algorithm needs: the coarse
//! confidences for the tau_c schedule and the fine matrices for the final correspondences.

use burn::prelude::*;
use std::cell::Cell;

thread_local! {
    static READS: Cell<usize> = const { Cell::new(0) };
}

/// Copies `t` to the host as f32 values, row-major, and counts the read.
pub fn to_host<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    READS.with(|r| r.set(r.get() + 1));
    t.into_data().try_into_vec_as::<f32>().unwrap_or_default()
}

/// Reads made through [`to_host`] on this thread so far.
pub fn host_reads() -> usize {
    READS.with(Cell::get)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_are_counted_per_thread() {
        let before = host_reads();
        let t = Tensor::<1>::from_floats([1.0, 2.0], &Device::flex());
        assert_eq!(to_host(t.clone()), vec![1.0, 2.0]);
        assert_eq!(host_reads(), before + 1);
        let other = std::thread::spawn(move || {
            to_host(t);
            host_reads()
        });
        assert_eq!(other.join().expect("thread"), 1);
        assert_eq!(host_reads(), before + 1, "another thread's read is not counted here");
    }
}
