//! Everything that can go wrong loading or running a network, each naming what and where.

use std::path::PathBuf;

/// Why a network could not be loaded or a step could not produce a usable output.
#[derive(Debug, thiserror::Error)]
pub enum InferError {
    /// A file the network needs does not exist.
    #[error("{what} {path} does not exist (expected the file written by `us-train export`)")]
    Missing {
        /// Which file: `ONNX model` or `sidecar`.
        what: &'static str,
        /// The path that was looked up.
        path: PathBuf,
    },
    /// A file exists but could not be read.
    #[error("reading {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating-system error.
        source: std::io::Error,
    },
    /// The sidecar JSON does not parse or breaks the export contract.
    #[error("sidecar {path}: {msg}")]
    Sidecar {
        /// The sidecar file.
        path: PathBuf,
        /// What is wrong and what was expected.
        msg: String,
    },
    /// The ONNX file is not the one the sidecar describes (other weights, or altered bytes).
    #[error(
        "ONNX file {onnx} has SHA-256 {found}, but its sidecar {sidecar} expects {expected}: \
         the model and its sidecar come from different exports"
    )]
    HashMismatch {
        /// The ONNX file.
        onnx: PathBuf,
        /// The sidecar file.
        sidecar: PathBuf,
        /// `onnx_sha256` from the sidecar.
        expected: String,
        /// SHA-256 of the file on disk.
        found: String,
    },
    /// tract could not parse, type or optimise the ONNX graph.
    #[error("ONNX file {path}: {msg}")]
    Model {
        /// The ONNX file.
        path: PathBuf,
        /// tract's error chain.
        msg: String,
    },
    /// A tensor's name, shape or dtype differs between the contract, the sidecar, the graph
    /// or what the runtime produced.
    #[error("{source_of_truth}: tensor `{tensor}` {property}: expected {expected}, found {found}")]
    Mismatch {
        /// Where the mismatch was found (`sidecar ...`, `ONNX graph ...`, `runtime output`).
        source_of_truth: String,
        /// Tensor name (`image`, `orientation`, `wrench`, `action`, `quality`).
        tensor: String,
        /// `name`, `shape`, `dtype` or `count`.
        property: &'static str,
        /// What was expected.
        expected: String,
        /// What was found.
        found: String,
    },
    /// An observation cannot be fed to the network.
    #[error("observation {field}: {msg}")]
    InvalidInput {
        /// `image`, `orientation` or `wrench`.
        field: &'static str,
        /// What is wrong and what was expected.
        msg: String,
    },
    /// The network produced NaN or infinity: the caller should hold or retract, not act.
    #[error("{tensor} output is not finite: {values:?} (the network diverged or its weights are corrupt)")]
    NonFinite {
        /// `action` or `quality`.
        tensor: &'static str,
        /// The raw output.
        values: Vec<f64>,
    },
    /// The quality output is finite but outside the probability range [0, 1].
    #[error("quality output {value} is outside [0, 1]: expected a probability (sigmoid output)")]
    OutOfRange {
        /// The raw output.
        value: f64,
    },
    /// tract failed while running a step.
    #[error("running {path}: {msg}")]
    Runtime {
        /// The ONNX file being run.
        path: PathBuf,
        /// tract's error chain.
        msg: String,
    },
}

/// Result of this crate's operations.
pub type Result<T, E = InferError> = std::result::Result<T, E>;
