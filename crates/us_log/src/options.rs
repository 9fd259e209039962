//! Writer options from a run's config: what `us-runtime record`, the runtime's logger node
//! and `us_py.record_demos` all open their [`LogWriter`](crate::LogWriter) with.

use us_core::config::Config;

use crate::{Compression, LogError, LogOptions};

/// Writer options from the run's `[logging]` section (as the runtime's recorder uses).
pub fn log_options(cfg: &Config, joint_names: Vec<String>) -> Result<LogOptions, LogError> {
    Ok(LogOptions {
        compression: Compression::parse(&cfg.logging.compression)?,
        chunk_size_bytes: cfg.logging.chunk_size_bytes,
        zstd_level: cfg.logging.zstd_level,
        library: format!("us-runtime {}", env!("CARGO_PKG_VERSION")),
        joint_names,
        config_toml: Some(cfg.to_toml()),
        quality: writes_quality(cfg),
        loop_latency: false,
        start_time_ns: cfg.logging.start_time_ns,
    })
}

/// Whether a live session under `cfg` writes `/us/quality`: only a trained policy whose
/// state-quality network is given (`policy.kind = "onnx"`, `policy.quality_onnx` not empty).
pub fn writes_quality(cfg: &Config) -> bool {
    cfg.policy.kind == "onnx" && !cfg.policy.quality_onnx.is_empty()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_options_follow_the_logging_section() {
        let cfg = Config::default();
        let o = log_options(&cfg, vec!["j1".into()]).unwrap();
        assert_eq!(o.compression, Compression::Zstd);
        assert_eq!(o.chunk_size_bytes, cfg.logging.chunk_size_bytes);
        assert_eq!(o.zstd_level, cfg.logging.zstd_level);
        assert_eq!(o.config_toml.as_deref(), Some(cfg.to_toml().as_str()));
        assert_eq!(o.joint_names, ["j1"]);
        assert!(o.library.starts_with("us-runtime "));
        let mut lz4 = cfg.clone();
        lz4.logging.compression = "lz4".into();
        assert_eq!(
            log_options(&lz4, vec![]).unwrap().compression,
            Compression::Lz4
        );
        let mut bad = cfg;
        bad.logging.compression = "brotli".into();
        let err = log_options(&bad, vec![]).unwrap_err();
        assert!(err.to_string().contains("brotli"), "{err}");
    }

    #[test]
    fn quality_is_declared_only_where_a_quality_network_writes_it() {
        let mut cfg = Config::parse("[sim]\nmax_episode_s = 1.0\n", "test").unwrap();
        assert!(!log_options(&cfg, vec![]).unwrap().quality, "sonographer");
        assert!(!writes_quality(&cfg));
        cfg.policy.kind = "onnx".into();
        cfg.policy.policy_onnx = "policy.onnx".into();
        cfg.policy.quality_onnx = String::new();
        assert!(
            !log_options(&cfg, vec![]).unwrap().quality,
            "onnx without q"
        );
        cfg.policy.quality_onnx = "quality.onnx".into();
        assert!(log_options(&cfg, vec![]).unwrap().quality, "onnx with q");
        assert!(writes_quality(&cfg));
    }
}
