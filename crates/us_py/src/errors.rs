//! How Rust errors become Python exceptions: bad input is `ValueError`, a
//! missing or unreadable file is `FileNotFoundError`/`OSError`, anything else
//! is `RuntimeError`; the Rust message is kept whole.

use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::PyErr;

/// A `ValueError` with the given message (bad argument value or shape).
pub fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

/// A `RuntimeError` carrying the `Display` of a Rust error.
pub fn runtime_error(e: impl std::fmt::Display) -> PyErr {
    PyRuntimeError::new_err(e.to_string())
}

/// Maps an I/O error to `FileNotFoundError` when the file is missing and to
/// `OSError` otherwise, with `context` (usually the path) in front.
pub fn io_error(context: &str, e: &std::io::Error) -> PyErr {
    let msg = format!("{context}: {e}");
    if e.kind() == std::io::ErrorKind::NotFound {
        PyFileNotFoundError::new_err(msg)
    } else {
        PyOSError::new_err(msg)
    }
}

/// Maps a config error: an unreadable file is an `OSError`, anything else
/// (syntax, unknown key, out of range) is a `ValueError`.
pub fn config_error(e: us_core::config::ConfigError) -> PyErr {
    match &e {
        us_core::config::ConfigError::Io { path, source } => io_error(path, source),
        _ => value_error(e.to_string()),
    }
}
