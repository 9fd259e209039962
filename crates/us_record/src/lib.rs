//! `us_record`: sonographer demonstrations, simulated and written to an MCAP log; what
//! `us-runtime record` and `us_py.record_demos` both run, so they write the same files.
//!
//! - [`seeds`]: [`demo_seeds`], the phantom, start pose and sonographer of episode `k`
//!   (the runtime's sim and policy nodes seed a session's episodes by it too).
//! - [`sample`]: [`write_sample`], one sample's messages, shared with the runtime's logger
//!   node.
//! - [`demos`]: [`record_demos`], the demonstrations simulated in parallel and written in order.
//!
//! The crate sits above `us_sim` (the env and the sonographer) and `us_log` (the writer),
//! so that reading a log never compiles the simulator.

#![warn(missing_docs)]

use us_log::LogError;
use us_sim::env::EnvError;

pub mod demos;
pub mod sample;
pub mod seeds;

pub use demos::{record_demos, record_demos_with_progress, DemoSummary, RecordStats};
pub use sample::write_sample;
pub use seeds::{demo_seeds, mix, TRAINING_PHANTOMS};

/// Why a recording failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The env could not be built, reset or stepped.
    #[error("demonstration {demo}: {source}")]
    Env {
        /// Which demonstration.
        demo: u32,
        /// The env's error.
        source: EnvError,
    },
    /// The log could not be written.
    #[error(transparent)]
    Log(#[from] LogError),
    /// Bad arguments.
    #[error("{0}")]
    InvalidInput(String),
}
