//! Test helpers: uniquely named temporary files removed on drop.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Counter making temp names unique within the test process.
static COUNTER: AtomicUsize = AtomicUsize::new(0);

/// A temporary file path under `std::env::temp_dir()`, deleted when dropped.
pub(super) struct TempFile(PathBuf);

impl TempFile {
    /// A fresh, unused path `cofinet-io-<tag>-<pid>-<n>-<nanos>.<ext>`.
    pub(super) fn new(tag: &str, ext: &str) -> Self {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let nanos =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.subsec_nanos()).unwrap_or(0);
        let name = format!("cofinet-io-{tag}-{}-{n}-{nanos}.{ext}", std::process::id());
        TempFile(std::env::temp_dir().join(name))
    }

    /// A fresh path holding `bytes`.
    pub(super) fn with_bytes(tag: &str, ext: &str, bytes: &[u8]) -> Self {
        let file = Self::new(tag, ext);
        std::fs::write(&file.0, bytes).expect("write temp file");
        file
    }

    /// The path.
    pub(super) fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        // Best effort: a leftover temp file is harmless.
        let _ = std::fs::remove_file(&self.0);
    }
}
