//! `us_log`: MCAP schemas, writer and reader of `us` recordings.
//!
//! - [`clock`]: the wall-clock start of a recording and its UTC date.
//! - [`schemas`]: topics, Foxglove and `us.*` JSON schemas, message types.
//! - [`proto`]: `/us/image` as Foxglove's protobuf `foxglove.RawImage`.
//! - [`writer`]: [`LogWriter`], one file per recording, episodes one after another.
//! - [`reader`]: a recovering scanner (files without footer, truncated, damaged chunks).
//! - [`episodes`]: [`read_episodes`], per-episode columnar arrays for training.
//! - [`inspect`](mod@inspect): [`inspect()`](fn@inspect::inspect), the report behind `us-runtime inspect`.
//! - [`latency`]: [`LatencyStats`], the control loop's latency percentiles (`/us/loop_latency`).
//! - [`synthetic`]: deterministic synthetic recordings for tests and benchmarks.
//! - [`options`]: [`log_options`], writer options from a run's `[logging]` section.
//!
//! The writer takes the simulator's sample type, [`us_core::Sample`], by reference (in a
//! [`SampleView`], with the image beside it), and the reader returns plain data; the crate
//! never runs the simulator (the `us_record` crate simulates sonographer demonstrations and
//! writes them through it).

#![warn(missing_docs)]

use std::path::Path;

pub mod clock;
pub mod episodes;
pub mod inspect;
pub mod latency;
pub mod options;
pub mod proto;
pub mod reader;
pub mod schemas;
pub mod synthetic;
pub mod writer;

pub use episodes::{read_episodes, EpisodeData};
pub use inspect::{inspect, InspectReport, Status};
pub use latency::LatencyStats;
pub use options::{log_options, writes_quality};
pub use writer::{
    Compression, EpisodeStart, LinkTransform, LogOptions, LogWriter, LoggedAction, SampleView,
    WriteStats,
};

/// Why a log could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The MCAP library refused a write.
    #[error("{path}: MCAP error: {source}")]
    Mcap {
        /// The file.
        path: String,
        /// The underlying error.
        source: mcap::McapError,
    },
    /// The file is not an MCAP file at all.
    #[error("{0}")]
    NotMcap(String),
    /// Nothing usable could be recovered from the file.
    #[error("{0}")]
    Unreadable(String),
    /// Bad input to the writer (names the field, the value and what was expected).
    #[error("invalid log input: {0}")]
    InvalidInput(String),
}

impl LogError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.display().to_string(),
            source,
        }
    }

    pub(crate) fn mcap(path: &Path, source: mcap::McapError) -> Self {
        Self::Mcap {
            path: path.display().to_string(),
            source,
        }
    }
}
