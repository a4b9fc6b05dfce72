//! Errors: every failure a user can cause is one line that names the file (or the setting)
//! and the problem. `main` prints it to stderr and exits with code 2; nothing panics on bad
//! input.

use std::path::{Path, PathBuf};

/// A user-facing error. `Display` is always a single line.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A problem with a file: missing, unreadable, malformed.
    #[error("{}: {msg}", path.display())]
    File { path: PathBuf, msg: String },
    /// A bad value that does not come from a file (a command-line flag, a built-in name).
    #[error("{0}")]
    Invalid(String),
}

impl Error {
    pub fn file(path: impl AsRef<Path>, msg: impl std::fmt::Display) -> Self {
        Error::File { path: path.as_ref().to_path_buf(), msg: one_line(&msg.to_string()) }
    }
    pub fn invalid(msg: impl std::fmt::Display) -> Self {
        Error::Invalid(one_line(&msg.to_string()))
    }
}

/// Fold a possibly multi-line message (toml, exr) into one line.
pub fn one_line(s: &str) -> String {
    s.split('\n').map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join("; ")
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
