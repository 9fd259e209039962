//! `us_infer`: runs the trained policy and state-quality networks exported
//! from Python (ONNX through tract) with their normalisation sidecar.
//!
//! `us-train export` writes `policy.onnx` / `quality.onnx` (normalisation inside the graph)
//! and `policy.json` / `quality.json` sidecars. Loading checks the files exist, the sidecar
//! follows the export contract, the ONNX bytes hash to the sidecar's `onnx_sha256`, the graph's
//! inputs and output match the sidecar, and the runtime's output has the contract's shape.
//! A step is one observation (batch 1); a NaN or infinite output is
//! [`InferError::NonFinite`], so the caller can hold or retract instead of acting.
//! A step runs inside a [`recycling`] scope: with [`RecyclingAllocator`] installed as the
//! binary's global allocator, it makes no call into the system allocator after warm-up.

pub mod error;
pub mod network;
pub mod recycle;
pub mod sidecar;

pub use error::{InferError, Result};
pub use network::{check_inputs, sha256_hex, Network, PolicyNetwork, QualityNetwork};
pub use recycle::{
    pool_stats, recycling, release_pool, without_recycling, PoolStats, RecyclingAllocator,
};
pub use sidecar::{Dim, Dtype, Kind, Sidecar, TensorSpec};
