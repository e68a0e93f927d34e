//! Copying a request's points out of the client's shared memory without trusting their extent. The
//! payload's length is the element count in iceoryx2's request header, which the client writes: a count
//! that runs past the client's data segment (or a segment the client shrank after sending) would make a
//! plain copy fault and kill the service, and one that runs into a neighbouring mapping would read memory
//! that is not the client's. So a range must lie within one readable mapping of this process (the client's
//! segment, as `/proc/self/maps` lists it), and the copy survives a fault: a memory copy with a fault
//! handler ([`fault_guard`](crate::fault_guard)) that turns a page past the file's end, or a hole, into
//! a refused request; where that handler cannot be installed, through the kernel (`process_vm_readv(2)`
//! on this process, or `pread(2)` on `/proc/self/mem` where a seccomp profile refuses that call), which
//! reports an unreadable range as an error. The kernel's copy pins every page it reads, which makes it
//! several times slower than the memory copy.

use crate::fault_guard;
use std::fmt;
use std::ops::Range as Span;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The range a request claims is not readable memory of this process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Unreadable;

impl fmt::Display for Unreadable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("the points lie outside the client's shared memory")
    }
}

/// `n` points at a pointer of this process, and the buffer they are copied into.
pub(crate) type Range<'a> = (*const [f32; 3], usize, &'a mut Vec<[f32; 3]>);

/// How a range is copied once it is known to lie within one mapping.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Copier {
    /// A memory copy whose faults are caught ([`fault_guard`]).
    Guarded,
    /// Through the kernel, which reports an unreadable range as an error.
    Kernel,
}

/// Copies each range of points (`n` points at a pointer) into its buffer (emptied first, its allocation
/// reused), or [`Unreadable`] when any byte of them is not readable.
pub(crate) fn copy_clouds<const K: usize>(ranges: [Range<'_>; K]) -> Result<(), Unreadable> {
    let copier = if fault_guard::install() { Copier::Guarded } else { Copier::Kernel };
    copy_clouds_with(copier, ranges)
}

fn copy_clouds_with<const K: usize>(copier: Copier, ranges: [Range<'_>; K]) -> Result<(), Unreadable> {
    let mut ranges = ranges;
    let mut total = 0usize;
    for (ptr, n, out) in &mut ranges {
        let bytes = n.checked_mul(size_of::<[f32; 3]>()).ok_or(Unreadable)?;
        if !within_one_mapping(ptr.addr(), bytes) {
            return Err(Unreadable);
        }
        total = total.checked_add(bytes).ok_or(Unreadable)?;
        out.clear();
        out.try_reserve_exact(*n).map_err(|_| Unreadable)?;
    }
    match copier {
        Copier::Guarded => {
            for (ptr, n, out) in ranges {
                // SAFETY: `out` has room for the range (reserved above); the source lies within one
                // mapping, the client's segment, and a page of it that faults fails the copy.
                if !unsafe { fault_guard::copy(out.as_mut_ptr().cast(), ptr.cast(), n * size_of::<[f32; 3]>()) } {
                    return Err(Unreadable);
                }
                // SAFETY: every byte of the range was written, and every bit pattern is a valid `f32`.
                unsafe { out.set_len(n) };
            }
        }
        Copier::Kernel => {
            let iov =
                |ptr: *mut libc::c_void, n: usize| libc::iovec { iov_base: ptr, iov_len: n * size_of::<[f32; 3]>() };
            let local = ranges.each_mut().map(|(_, n, out)| iov(out.as_mut_ptr().cast(), *n));
            let remote = ranges.each_ref().map(|(ptr, n, _)| iov(ptr.cast_mut().cast(), *n));
            // SAFETY: each local iovec covers capacity reserved above; the kernel checks the remote ranges.
            let whole = unsafe { read_self_vectored(&local, &remote) };
            for (ptr, n, out) in ranges {
                if whole != Some(total) {
                    // A partial read, a fault, or no such system call: range by range, in pieces.
                    copy_in_pieces(ptr, n, out)?;
                }
                // SAFETY: all of the range's bytes were written (by the one call or piece by piece), and
                // every bit pattern is a valid `f32`.
                unsafe { out.set_len(n) };
            }
        }
    }
    Ok(())
}

/// The readable mappings of this process as `/proc/self/maps` last listed them, and when.
static MAPPINGS: Mutex<Option<(Instant, Vec<Span<usize>>)>> = Mutex::new(None);

/// How long a listing of the mappings is trusted for ranges that fit it. A range that does not fit is
/// checked against a fresh listing at once, so a client segment mapped since is found; one unmapped and
/// replaced at the same address by a smaller mapping goes unseen for at most this long (the copy then
/// still survives a hole or a page past a file's end, and reads a neighbouring mapping at worst).
const MAPPINGS_FRESH: Duration = Duration::from_secs(1);

/// Whether the `len` bytes at `start` lie within one readable mapping of this process.
fn within_one_mapping(start: usize, len: usize) -> bool {
    if len == 0 {
        return true;
    }
    let Some(end) = start.checked_add(len) else { return false };
    // The listing is in address order: the first mapping ending past `start` is the only candidate.
    let fits = |maps: &[Span<usize>]| {
        maps.get(maps.partition_point(|m| m.end <= start)).is_some_and(|m| m.start <= start && end <= m.end)
    };
    let Ok(mut cached) = MAPPINGS.lock() else { return false };
    if let Some((at, maps)) = cached.as_ref()
        && at.elapsed() < MAPPINGS_FRESH
        && fits(maps)
    {
        return true;
    }
    let Some(maps) = readable_mappings() else { return false };
    let ok = fits(&maps);
    *cached = Some((Instant::now(), maps));
    ok
}

/// The readable mappings of this process, from `/proc/self/maps`.
fn readable_mappings() -> Option<Vec<Span<usize>>> {
    let text = std::fs::read_to_string("/proc/self/maps").ok()?;
    let span = |line: &str| -> Option<Span<usize>> {
        let mut fields = line.split_ascii_whitespace();
        let (lo, hi) = fields.next()?.split_once('-')?;
        let readable = fields.next()?.starts_with('r');
        let span = usize::from_str_radix(lo, 16).ok()?..usize::from_str_radix(hi, 16).ok()?;
        readable.then_some(span)
    };
    Some(text.lines().filter_map(span).collect())
}

/// The bytes `process_vm_readv(2)` read into `local` from `remote` (both in this process) in one call;
/// `None` when it failed.
///
/// # Safety
/// Every local iovec must be valid for writes of its length.
unsafe fn read_self_vectored(local: &[libc::iovec], remote: &[libc::iovec]) -> Option<usize> {
    let count = |v: &[libc::iovec]| libc::c_ulong::try_from(v.len()).ok();
    // SAFETY: the iovecs are as declared; the kernel checks the remote ranges.
    let r = unsafe {
        libc::process_vm_readv(libc::getpid(), local.as_ptr(), count(local)?, remote.as_ptr(), count(remote)?, 0)
    };
    usize::try_from(r).ok()
}

/// The copy of one range into `out`'s reserved capacity, resumed after partial reads.
fn copy_in_pieces(ptr: *const [f32; 3], n: usize, out: &mut Vec<[f32; 3]>) -> Result<(), Unreadable> {
    let bytes = n * size_of::<[f32; 3]>();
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
    Ok(())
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

    /// Both ways of copying, the memory copy first (its handler installed).
    fn copiers() -> [Copier; 2] {
        assert!(fault_guard::install());
        [Copier::Guarded, Copier::Kernel]
    }

    #[test]
    fn readable_points_are_copied_and_unmapped_ones_refused() {
        let v: Vec<[f32; 3]> = (0..5000).map(|i| [i as f32, 1.0, -2.0]).collect();
        for copier in copiers() {
            let copy = |ptr, n| {
                let mut out = vec![[9.0; 3]; 3];
                copy_clouds_with(copier, [(ptr, n, &mut out)]).map(|()| out)
            };
            assert_eq!(copy(v.as_ptr(), v.len()), Ok(v.clone()));
            assert_eq!(copy(v[17..].as_ptr(), 100).as_deref(), Ok(&v[17..117]));
            assert_eq!(copy(std::ptr::dangling(), 0), Ok(Vec::new()));
            let low = std::ptr::null::<[f32; 3]>().wrapping_add(400);
            assert_eq!(copy(low, 10), Err(Unreadable), "the first pages are never mapped");
            assert_eq!(copy(v.as_ptr(), usize::MAX / 4), Err(Unreadable), "a range past the address space");
        }
    }

    #[test]
    fn a_range_running_into_the_next_mapping_is_refused() {
        // Two adjacent anonymous mappings with different protections (so the kernel keeps them apart):
        // a range that starts in the first and ends in the second is readable, yet not one mapping.
        let page = 4096;
        // SAFETY: a fresh private anonymous mapping of three pages, unmapped below; only its own
        // protections change.
        let base = unsafe {
            libc::mmap(std::ptr::null_mut(), 3 * page, libc::PROT_READ, libc::MAP_PRIVATE | libc::MAP_ANONYMOUS, -1, 0)
        };
        assert_ne!(base, libc::MAP_FAILED);
        // SAFETY: the last page of the mapping above.
        assert_eq!(
            unsafe { libc::mprotect(base.cast::<u8>().add(2 * page).cast(), page, libc::PROT_READ | libc::PROT_WRITE) },
            0
        );
        let start = base.cast::<[f32; 3]>().cast_const();
        let mut out = Vec::new();
        let first = 2 * page / 12;
        for copier in copiers() {
            assert_eq!(copy_clouds_with(copier, [(start, first, &mut out)]), Ok(()), "within the first mapping");
            assert_eq!(out.len(), first);
            let r = copy_clouds_with(copier, [(start, first + 10, &mut out)]);
            assert_eq!(r, Err(Unreadable), "into the second one");
        }
        // SAFETY: the mapping made above, no longer used.
        unsafe { libc::munmap(base, 3 * page) };
    }

    #[test]
    fn two_ranges_are_copied_in_one_call_and_a_bad_one_fails_the_copy() {
        let v: Vec<[f32; 3]> = (0..3000).map(|i| [i as f32, 0.5, 7.0]).collect();
        let low = std::ptr::null::<[f32; 3]>().wrapping_add(400);
        for copier in copiers() {
            let (mut a, mut b) = (vec![[9.0; 3]; 2], Vec::new());
            let both = copy_clouds_with(copier, [(v.as_ptr(), 1000, &mut a), (v[1000..].as_ptr(), 2000, &mut b)]);
            assert_eq!(both, Ok(()));
            assert_eq!((&a[..], &b[..]), (&v[..1000], &v[1000..]));
            assert_eq!(copy_clouds_with(copier, [(v.as_ptr(), 10, &mut a), (low, 10, &mut b)]), Err(Unreadable));
            assert_eq!(copy_clouds_with(copier, [(low, 10, &mut a), (v.as_ptr(), 10, &mut b)]), Err(Unreadable));
        }
    }

    /// A segment the client cut after sending: its mapping is as long as before, the pages past the
    /// file's end fault. Both copiers refuse the range and the process lives on (each on a segment of
    /// its own: the memory copy leaves zeros where the pages faulted).
    #[test]
    fn a_segment_cut_after_sending_is_refused() {
        for copier in copiers() {
            let (base, page) = crate::test_support::truncated_mapping(0);
            let start = base.cast::<[f32; 3]>().cast_const();
            let mut out = Vec::new();
            assert_eq!(copy_clouds_with(copier, [(start, page / 12, &mut out)]), Ok(()), "the page still in the file");
            assert_eq!(copy_clouds_with(copier, [(start, 3 * page / 12, &mut out)]), Err(Unreadable), "{copier:?}");
            // SAFETY: the mapping made above, no longer used.
            unsafe { libc::munmap(base.cast(), 3 * page) };
        }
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
