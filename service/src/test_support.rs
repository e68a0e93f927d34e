//! Helpers of this crate's unit tests.

use std::process::{Command, ExitStatus, Stdio};

/// A file of three pages filled with `fill`, mapped shared, then cut to one page: the mapping is as long
/// as before and reading its last two pages faults (SIGBUS). Returns the mapping and the page size;
/// the caller unmaps it (`3 * page` bytes).
pub(crate) fn truncated_mapping(fill: u8) -> (*mut u8, usize) {
    // SAFETY: sysconf has no preconditions.
    let page = usize::try_from(unsafe { libc::sysconf(libc::_SC_PAGESIZE) }).expect("a page size");
    // SAFETY: a fresh memfd, sized, mapped, filled and cut; nothing else uses it.
    unsafe {
        let fd = libc::memfd_create(c"cofinet-service-test".as_ptr(), 0);
        assert!(fd >= 0);
        assert_eq!(libc::ftruncate(fd, (3 * page) as libc::off_t), 0);
        let prot = libc::PROT_READ | libc::PROT_WRITE;
        let p = libc::mmap(std::ptr::null_mut(), 3 * page, prot, libc::MAP_SHARED, fd, 0);
        assert_ne!(p, libc::MAP_FAILED);
        std::ptr::write_bytes(p.cast::<u8>(), fill, 3 * page);
        assert_eq!(libc::ftruncate(fd, page as libc::off_t), 0);
        libc::close(fd);
        (p.cast(), page)
    }
}

/// Runs the test `name` (its full path) once more in a child process of the test binary, with the
/// environment variable `var` set to `value` (the test's child branch looks for it), its output
/// discarded; how the child ended.
pub(crate) fn run_as_child(name: &str, var: &str, value: &str) -> ExitStatus {
    Command::new(std::env::current_exe().expect("the test binary"))
        .args(["--exact", name])
        .env(var, value)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .expect("the child")
}
