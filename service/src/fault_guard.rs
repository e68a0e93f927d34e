//! A memory copy out of a client's shared memory that survives a fault (Linux). The client owns the file
//! behind its segment: a segment shrunk after the request was sent leaves pages past the file's end that
//! raise SIGBUS when read, and a count checked against a stale listing of the mappings could reach a
//! hole that raises SIGSEGV. The copy runs with this thread's source range registered; the fault handler
//! maps a page of zeros over a faulting page of that range (only a page past a file's end or in a hole,
//! never one that exists and is protected), notes the fault and returns, so the copy finishes and the
//! request is refused. Any other fault goes to the handler installed before (Rust's stack-overflow
//! report, or the default action), as if this one did not exist.
//!
//! Where the handler cannot be installed, [`install`] says so and the caller copies through the kernel.

use std::cell::Cell;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};

thread_local! {
    /// The source range `[start, end)` being copied on this thread; empty when none.
    static RANGE: Cell<(usize, usize)> = const { Cell::new((0, 0)) };
    /// Set by the handler when a page of that range faulted.
    static FAULTED: Cell<bool> = const { Cell::new(false) };
}

/// The actions of SIGBUS and SIGSEGV before [`install`], to pass other faults on to.
static PREVIOUS: OnceLock<Option<[libc::sigaction; 2]>> = OnceLock::new();
static PAGE: AtomicUsize = AtomicUsize::new(4096);

/// `si_code` of a SIGSEGV at an address that no mapping covers.
const SEGV_MAPERR: libc::c_int = 1;
const SIGNALS: [libc::c_int; 2] = [libc::SIGBUS, libc::SIGSEGV];

/// Installs the handler for SIGBUS and SIGSEGV once per process; whether it is in place.
pub(crate) fn install() -> bool {
    // SAFETY: `get_or_init` runs it once.
    PREVIOUS.get_or_init(|| unsafe { install_now() }).is_some()
}

/// # Safety
/// Changes the process's signal actions; called once, through [`install`].
unsafe fn install_now() -> Option<[libc::sigaction; 2]> {
    // SAFETY: sysconf has no preconditions.
    let page = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    PAGE.store(usize::try_from(page).ok().filter(|p| p.is_power_of_two())?, Ordering::Relaxed);
    // SAFETY: zeroed sigaction values are valid (no handler, empty mask) and are filled in by the calls.
    let mut previous: [libc::sigaction; 2] = unsafe { std::mem::zeroed() };
    for (sig, old) in SIGNALS.iter().zip(previous.iter_mut()) {
        // SAFETY: reads the current action into `old`.
        if unsafe { libc::sigaction(*sig, std::ptr::null(), old) } != 0 {
            return None;
        }
    }
    // SAFETY: as above; the handler is async-signal-safe (thread-local cells, mmap, sigaction).
    let mut action: libc::sigaction = unsafe { std::mem::zeroed() };
    action.sa_sigaction = on_fault as *const () as libc::sighandler_t;
    action.sa_flags = libc::SA_SIGINFO | libc::SA_ONSTACK;
    for (k, sig) in SIGNALS.iter().enumerate() {
        // SAFETY: installs `action`; on failure the ones installed so far are put back.
        if unsafe { libc::sigaction(*sig, &action, std::ptr::null_mut()) } != 0 {
            for (s, old) in SIGNALS.iter().zip(&previous).take(k) {
                // SAFETY: puts back the action read above.
                unsafe { libc::sigaction(*s, old, std::ptr::null_mut()) };
            }
            return None;
        }
    }
    Some(previous)
}

/// Copies `len` bytes from `from` to `to`; false when a page of the source faulted (the bytes copied
/// from it are zeros). Only after [`install`] returned true.
///
/// # Safety
/// `to` must be valid for writes of `len` bytes and not overlap the source; the source range must not
/// contain this process's own data that a page of zeros must not replace (it is a client's segment).
pub(crate) unsafe fn copy(to: *mut u8, from: *const u8, len: usize) -> bool {
    RANGE.with(|r| r.set((from.addr(), from.addr().saturating_add(len))));
    FAULTED.with(|f| f.set(false));
    // SAFETY: the caller guarantees the destination; a fault on the source is handled above.
    unsafe { std::ptr::copy_nonoverlapping(from, to, len) };
    RANGE.with(|r| r.set((0, 0)));
    !FAULTED.with(Cell::get)
}

extern "C" fn on_fault(sig: libc::c_int, info: *mut libc::siginfo_t, context: *mut libc::c_void) {
    // SAFETY: the kernel passes a valid siginfo for SA_SIGINFO handlers.
    let (addr, code) = unsafe { ((*info).si_addr().addr(), (*info).si_code) };
    let (start, end) = RANGE.with(Cell::get);
    // SIGBUS: a page of a file mapping past the file's end; SIGSEGV_MAPERR: no mapping at all. Both are
    // safe to cover with zeros; a protected page (SEGV_ACCERR, e.g. a stack guard) is not touched.
    let coverable = sig == libc::SIGBUS || code == SEGV_MAPERR;
    if coverable && start <= addr && addr < end {
        let page = PAGE.load(Ordering::Relaxed);
        let base = addr & !(page - 1);
        // SAFETY: replaces the one page of the client's range that cannot be read (see above).
        let mapped = unsafe {
            libc::mmap(
                std::ptr::without_provenance_mut(base),
                page,
                libc::PROT_READ,
                libc::MAP_PRIVATE | libc::MAP_ANONYMOUS | libc::MAP_FIXED,
                -1,
                0,
            )
        };
        if mapped != libc::MAP_FAILED {
            FAULTED.with(|f| f.set(true));
            return;
        }
    }
    // SAFETY: hands the fault to the action installed before, with the arguments the kernel gave.
    unsafe { pass_on(sig, info, context) };
}

/// Runs the previous action of `sig`: its handler, or (default or ignored) the default action, by
/// restoring it and returning so that the faulting instruction faults again.
unsafe fn pass_on(sig: libc::c_int, info: *mut libc::siginfo_t, context: *mut libc::c_void) {
    let previous = PREVIOUS.get().copied().flatten();
    let old = previous.and_then(|p| SIGNALS.iter().position(|s| *s == sig).map(|k| p[k]));
    match old {
        Some(old) if old.sa_sigaction != libc::SIG_DFL && old.sa_sigaction != libc::SIG_IGN => {
            if old.sa_flags & libc::SA_SIGINFO != 0 {
                // SAFETY: an SA_SIGINFO handler has this signature.
                let handler: extern "C" fn(libc::c_int, *mut libc::siginfo_t, *mut libc::c_void) =
                    unsafe { std::mem::transmute(old.sa_sigaction) };
                handler(sig, info, context);
            } else {
                // SAFETY: a plain handler takes the signal number alone.
                let handler: extern "C" fn(libc::c_int) = unsafe { std::mem::transmute(old.sa_sigaction) };
                handler(sig);
            }
        }
        _ => {
            // SAFETY: a zeroed action is SIG_DFL with an empty mask.
            let mut default: libc::sigaction = unsafe { std::mem::zeroed() };
            default.sa_sigaction = libc::SIG_DFL;
            // SAFETY: restores the default action of `sig`; returning re-runs the faulting instruction.
            unsafe { libc::sigaction(sig, &default, std::ptr::null_mut()) };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{run_as_child, truncated_mapping};
    use std::os::unix::process::ExitStatusExt;

    #[test]
    fn a_segment_cut_under_the_copy_is_reported_and_survived() {
        assert!(install());
        let (p, page) = truncated_mapping(7);
        let mut out = vec![0u8; 3 * page];
        // SAFETY: `out` holds the bytes; the source is the test's own mapping.
        assert!(unsafe { copy(out.as_mut_ptr(), p, page) }, "the page within the file reads");
        assert!(out[..page].iter().all(|b| *b == 7));
        assert!(!unsafe { copy(out.as_mut_ptr(), p, 3 * page) }, "the pages past the file's end fault");
        assert!(out[page..].iter().all(|b| *b == 0), "and read as zeros");
        // SAFETY: the test's mapping, no longer used.
        unsafe { libc::munmap(p.cast(), 3 * page) };
    }

    #[test]
    fn a_hole_under_the_copy_is_reported_and_survived() {
        assert!(install());
        let page = PAGE.load(Ordering::Relaxed);
        // SAFETY: a fresh mapping whose middle page is unmapped again.
        let p = unsafe {
            let p = libc::mmap(
                std::ptr::null_mut(),
                3 * page,
                libc::PROT_READ,
                libc::MAP_PRIVATE | libc::MAP_ANONYMOUS,
                -1,
                0,
            );
            assert_ne!(p, libc::MAP_FAILED);
            assert_eq!(libc::munmap(p.cast::<u8>().add(page).cast(), page), 0);
            p.cast::<u8>()
        };
        let mut out = vec![1u8; 3 * page];
        assert!(!unsafe { copy(out.as_mut_ptr(), p, 3 * page) });
        assert!(out.iter().all(|b| *b == 0));
        unsafe { libc::munmap(p.cast(), 3 * page) };
    }

    const CHILD: &str = "COFINET_FAULT_GUARD_CHILD";

    /// The test binary runs this test once more as a child, which reads a page past a file's end outside
    /// any copy: the handler passes the fault on and the child dies of SIGBUS.
    #[test]
    fn a_fault_outside_a_copy_still_kills_the_process() {
        if std::env::var_os(CHILD).is_some() {
            assert!(install());
            let (p, page) = truncated_mapping(7);
            // SAFETY: deliberately not: this read faults and the process dies.
            let v = unsafe { std::ptr::read_volatile(p.add(2 * page)) };
            println!("read {v}");
            return;
        }
        let status = run_as_child("fault_guard::tests::a_fault_outside_a_copy_still_kills_the_process", CHILD, "1");
        assert_eq!(status.signal(), Some(libc::SIGBUS), "{status:?}");
    }
}
