//! The error type shared by every reader and writer.

use std::path::{Path, PathBuf};

/// An I/O or format error; every message starts with the offending file's path.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    /// The operating system could not open, read or write the file.
    #[error("{}: {source}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The header is malformed or lacks required information.
    #[error("{}: bad header: {reason}", .path.display())]
    Header {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The file ends before all the data its header promises.
    #[error("{}: {reason}", .path.display())]
    Truncated {
        /// The file.
        path: PathBuf,
        /// What was expected and what was found.
        reason: String,
    },
    /// The data section holds an invalid value or is inconsistent with the header.
    #[error("{}: bad data: {reason}", .path.display())]
    Data {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A line of a text file could not be parsed.
    #[error("{}: line {line}: {reason}", .path.display())]
    Line {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// The file is well formed but uses a variant this module does not read.
    #[error("{}: unsupported: {reason}", .path.display())]
    Unsupported {
        /// The file.
        path: PathBuf,
        /// The unsupported feature.
        reason: String,
    },
    /// The zip container of an `.npz` file is unreadable.
    #[error("{}: bad zip archive: {reason}", .path.display())]
    Archive {
        /// The archive.
        path: PathBuf,
        /// The zip library's message.
        reason: String,
    },
    /// An `.npz` archive has no member of the requested name.
    #[error("{}: no array named {name:?} (archive holds: {available})", .path.display())]
    MissingMember {
        /// The archive.
        path: PathBuf,
        /// The requested array name.
        name: String,
        /// Comma-separated names of the arrays present.
        available: String,
    },
    /// [`crate::read_points`] does not know the file extension.
    #[error(
        "{}: unknown point-cloud extension {extension:?}; supported extensions are .ply, .pcd, .bin, .npy, .pth",
        .path.display()
    )]
    UnknownExtension {
        /// The file.
        path: PathBuf,
        /// The lower-cased extension found (empty when there is none).
        extension: String,
    },
    /// A writer was given data it cannot encode.
    #[error("{}: cannot write: {reason}", .path.display())]
    InvalidInput {
        /// The file that was to be written.
        path: PathBuf,
        /// Why the data cannot be written.
        reason: String,
    },
}

/// A path-less error raised inside decoders; [`Fault::at`] attaches the file.
#[derive(Debug)]
pub(super) enum Fault {
    /// See [`IoError::Header`].
    Header(String),
    /// See [`IoError::Truncated`].
    Truncated(String),
    /// See [`IoError::Data`].
    Data(String),
    /// See [`IoError::Line`].
    Line(usize, String),
    /// See [`IoError::Unsupported`].
    Unsupported(String),
}

impl Fault {
    /// Turns the fault into an [`IoError`] naming `path`.
    pub(super) fn at(self, path: &Path) -> IoError {
        let path = path.to_path_buf();
        match self {
            Fault::Header(reason) => IoError::Header { path, reason },
            Fault::Truncated(reason) => IoError::Truncated { path, reason },
            Fault::Data(reason) => IoError::Data { path, reason },
            Fault::Line(line, reason) => IoError::Line { path, line, reason },
            Fault::Unsupported(reason) => IoError::Unsupported { path, reason },
        }
    }
}

/// Reads a whole file, wrapping failures with its path.
pub(super) fn read_file(path: &Path) -> Result<Vec<u8>, IoError> {
    std::fs::read(path).map_err(|source| IoError::Io { path: path.to_path_buf(), source })
}

/// Writes a whole file, wrapping failures with its path.
pub(super) fn write_file(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    std::fs::write(path, bytes).map_err(|source| IoError::Io { path: path.to_path_buf(), source })
}
