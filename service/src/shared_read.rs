//! Copying a request's points out of the client's shared memory without trusting their extent. The
//! payload's length is the element count in iceoryx2's request header, which the client writes: a count
//! that runs past the client's data segment (or a segment the client shrank after sending) would make a
//! plain copy fault and kill the service. The copy goes through the kernel instead (`process_vm_readv(2)`
//! on this process, or `pread(2)` on `/proc/self/mem` where a seccomp profile refuses that call), which
//! reports an unreadable range as an error.

use std::fmt;

/// The range a request claims is not readable memory of this process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Unreadable;

impl fmt::Display for Unreadable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("the points lie outside the client's shared memory")
    }
}

/// A copy of the `n` points at `ptr`, or [`Unreadable`] when any byte of them is not mapped readable.
pub(crate) fn copy_points(ptr: *const [f32; 3], n: usize) -> Result<Vec<[f32; 3]>, Unreadable> {
    let bytes = n.checked_mul(size_of::<[f32; 3]>()).ok_or(Unreadable)?;
    let mut out: Vec<[f32; 3]> = Vec::with_capacity(n);
    let mut done = 0;
    while done < bytes {
        // SAFETY: `out` has room for `bytes` bytes; the kernel writes at most `bytes - done` of them from
        // `done` on, and reads the source range itself, failing instead of faulting.
        let r = unsafe {
            read_self(out.as_mut_ptr().cast::<u8>().add(done), ptr.cast::<u8>().wrapping_add(done), bytes - done)
        };
        match r {
            Ok(0) | Err(_) => return Err(Unreadable),
            Ok(k) => done += k,
        }
    }
    // SAFETY: all `bytes` bytes were written above, and every bit pattern is a valid `f32`.
    unsafe { out.set_len(n) };
    Ok(out)
}

/// Reads `len` bytes at `from` (an address of this process) into `to`; the count read, 0 at a fault.
///
/// # Safety
/// `to` must be valid for writes of `len` bytes.
unsafe fn read_self(to: *mut u8, from: *const u8, len: usize) -> std::io::Result<usize> {
    let local = libc::iovec { iov_base: to.cast(), iov_len: len };
    let remote = libc::iovec { iov_base: from.cast_mut().cast(), iov_len: len };
    loop {
        // SAFETY: one local and one remote iovec as declared; the kernel checks the remote range.
        let r = unsafe { libc::process_vm_readv(libc::getpid(), &local, 1, &remote, 1, 0) };
        if r >= 0 {
            return Ok(r as usize);
        }
        let e = std::io::Error::last_os_error();
        match e.raw_os_error() {
            Some(libc::EINTR) => continue,
            Some(libc::EFAULT) => return Ok(0),
            Some(libc::ENOSYS | libc::EPERM) => return unsafe { read_proc_mem(to, from, len) },
            _ => return Err(e),
        }
    }
}

/// The fallback of [`read_self`]: `pread` on `/proc/self/mem`, which answers EIO for unmapped pages.
unsafe fn read_proc_mem(to: *mut u8, from: *const u8, len: usize) -> std::io::Result<usize> {
    use std::os::unix::fs::FileExt;
    static MEM: std::sync::OnceLock<std::io::Result<std::fs::File>> = std::sync::OnceLock::new();
    let file = match MEM.get_or_init(|| std::fs::File::open("/proc/self/mem")) {
        Ok(f) => f,
        Err(e) => return Err(std::io::Error::new(e.kind(), e.to_string())),
    };
    // SAFETY: the caller guarantees `to` is valid for `len` bytes of writes.
    let buf = unsafe { std::slice::from_raw_parts_mut(to, len) };
    match file.read_at(buf, from as u64) {
        Ok(k) => Ok(k),
        Err(e) if e.raw_os_error() == Some(libc::EIO) => Ok(0),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readable_points_are_copied_and_unmapped_ones_refused() {
        let v: Vec<[f32; 3]> = (0..5000).map(|i| [i as f32, 1.0, -2.0]).collect();
        assert_eq!(copy_points(v.as_ptr(), v.len()), Ok(v.clone()));
        assert_eq!(copy_points(v[17..].as_ptr(), 100).as_deref(), Ok(&v[17..117]));
        assert_eq!(copy_points(std::ptr::dangling(), 0), Ok(Vec::new()));
        let low = std::ptr::null::<[f32; 3]>().wrapping_add(400);
        assert_eq!(copy_points(low, 10), Err(Unreadable), "the first pages are never mapped");
        assert_eq!(copy_points(v.as_ptr(), usize::MAX / 4), Err(Unreadable), "a range past the address space");
    }

    #[test]
    fn the_proc_mem_fallback_reads_and_refuses_alike() {
        let v = [1u8, 2, 3, 4, 5];
        let mut out = [0u8; 5];
        // SAFETY: `out` holds 5 bytes.
        assert_eq!(unsafe { read_proc_mem(out.as_mut_ptr(), v.as_ptr(), 5) }.ok(), Some(5));
        assert_eq!(out, v);
        // SAFETY: as above.
        assert_eq!(
            unsafe { read_proc_mem(out.as_mut_ptr(), std::ptr::null::<u8>().wrapping_add(4096), 5) }.ok(),
            Some(0)
        );
    }
}
