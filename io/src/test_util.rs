//! Test helpers: a path in a fresh temporary directory (the `tempfile` crate's), removed with it.

use std::path::{Path, PathBuf};

/// A path `<tag>.<ext>` in a directory of its own, not yet created; the directory goes when this drops.
pub(crate) struct TempFile {
    _dir: tempfile::TempDir,
    path: PathBuf,
}

impl TempFile {
    /// A fresh, unused path.
    pub(crate) fn new(tag: &str, ext: &str) -> Self {
        let dir = tempfile::Builder::new().prefix("cofinet-io-").tempdir().expect("temp dir");
        let path = dir.path().join(format!("{tag}.{ext}"));
        Self { _dir: dir, path }
    }

    /// A fresh path holding `bytes`.
    pub(crate) fn with_bytes(tag: &str, ext: &str, bytes: &[u8]) -> Self {
        let file = Self::new(tag, ext);
        std::fs::write(&file.path, bytes).expect("write temp file");
        file
    }

    /// The path.
    pub(crate) fn path(&self) -> &Path {
        &self.path
    }
}
