//! MCAP logging of a run: the schemas, writer and reader live in the `us_log`
//! crate (so `us_py` can read logs without depending on the runtime); this
//! module re-exports them for the recorder and the CLI.
//!
//! Writer: [`LogWriter`] (`create`, `begin_episode`, `write_sample`,
//! `end_episode`, `finish`). Reader: [`read_episodes`] (columnar, per
//! episode) and [`inspect()`] (what `us-runtime inspect` prints).

pub use us_log::*;

use us_core::config::LoggingConfig;

/// Writer options from the run's `[logging]` section, the config embedded as TOML.
pub fn options_from_config(
    logging: &LoggingConfig,
    joint_names: Vec<String>,
    config_toml: Option<String>,
) -> Result<LogOptions, LogError> {
    Ok(LogOptions {
        compression: Compression::parse(&logging.compression)?,
        chunk_size_bytes: logging.chunk_size_bytes,
        library: format!("us-runtime {}", env!("CARGO_PKG_VERSION")),
        joint_names,
        config_toml,
    })
}
