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
        zstd_level: logging.zstd_level,
        library: format!("us-runtime {}", env!("CARGO_PKG_VERSION")),
        joint_names,
        config_toml,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_follow_the_logging_section() {
        let cfg = us_core::config::Config::default();
        let toml = cfg.to_toml();
        let o = options_from_config(&cfg.logging, vec!["j1".into()], Some(toml.clone())).unwrap();
        assert_eq!(o.compression, Compression::Zstd);
        assert_eq!(o.chunk_size_bytes, cfg.logging.chunk_size_bytes);
        assert_eq!(o.config_toml.as_deref(), Some(toml.as_str()));
        assert!(o.library.starts_with("us-runtime "));
        let lz4 = LoggingConfig {
            compression: "lz4".into(),
            ..cfg.logging.clone()
        };
        assert_eq!(
            options_from_config(&lz4, vec![], None).unwrap().compression,
            Compression::Lz4
        );
        let bad = LoggingConfig {
            compression: "brotli".into(),
            ..cfg.logging
        };
        let err = options_from_config(&bad, vec![], None).unwrap_err();
        assert!(err.to_string().contains("brotli"), "{err}");
    }
}
