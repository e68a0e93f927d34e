//! The allocator policy of a process that runs the CPU inference path: freed buffers stay with the
//! allocator for the next forward instead of going back to the kernel.
//!
//! One forward allocates and frees buffers of a few to tens of MiB per layer. glibc's malloc gives buffers
//! above its mmap threshold (adaptive, from 128 KiB) fresh mappings and returns a freed heap top above its
//! trim threshold to the kernel, so the next forward page-faults, and the kernel zeroes, the same memory
//! again. The daemon, the benches and the trainer call [`retain_freed_memory`] once at start.

/// Freed memory the allocator keeps at the top of a heap before it trims.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const TRIM_THRESHOLD: i32 = 1 << 30;

/// Largest mmap threshold glibc accepts on 64-bit: buffers up to it come from the heap.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const MMAP_THRESHOLD: i32 = 32 << 20;

/// Makes glibc's malloc serve buffers up to 32 MiB from its heaps and keep up to 1 GiB of freed memory per
/// heap for reuse (the process's resident size then stays near its peak). Returns whether the allocator
/// took the settings; elsewhere than glibc on Linux it does nothing and returns false.
pub fn retain_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only sets allocator parameters; both are documented for glibc's malloc.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    #[test]
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn glibc_takes_the_settings() {
        assert!(super::retain_freed_memory());
    }
}
