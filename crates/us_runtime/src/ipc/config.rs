//! Where a session's topics live: the service-name prefix and the iceoryx2 domain.

use iceoryx2::prelude::*;

use super::IpcError;

/// Where the topics of a session live.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct IpcConfig {
    /// Service-name prefix, e.g. `us/<session>`; topics become `<prefix>/<topic>`.
    pub prefix: String,
    /// Optional iceoryx2 domain (the file prefix of all its resources): nodes
    /// in different domains never see each other, not even in `Node::list`.
    /// `None` uses iceoryx2's global configuration (`iox2_`).
    pub domain: Option<String>,
}

impl IpcConfig {
    /// A config with the given service prefix in the default domain.
    pub fn new(prefix: impl Into<String>) -> Self {
        Self {
            prefix: prefix.into(),
            domain: None,
        }
    }

    /// Same config in an isolated iceoryx2 domain.
    pub fn with_domain(mut self, domain: impl Into<String>) -> Self {
        self.domain = Some(domain.into());
        self
    }

    /// Full service name of `topic`; fails on an empty or malformed prefix or topic.
    pub fn service_name(&self, topic: &str) -> Result<String, IpcError> {
        validate_segments(&self.prefix, "prefix")?;
        validate_segments(topic, "topic")?;
        let name = format!("{}/{}", self.prefix, topic);
        ServiceName::new(&name).map_err(|e| IpcError::InvalidName {
            name: name.clone(),
            reason: format!("not a valid iceoryx2 service name ({e:?})"),
        })?;
        Ok(name)
    }

    /// The iceoryx2 configuration of this config's domain.
    pub fn iceoryx_config(&self) -> Result<Config, IpcError> {
        quiet_iceoryx_logs();
        let mut config = Config::global_config().clone();
        if let Some(domain) = &self.domain {
            let ok = !domain.is_empty()
                && domain
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
            let file_name = FileName::new(domain.as_bytes()).ok().filter(|_| ok);
            config.global.prefix = file_name.ok_or_else(|| IpcError::InvalidName {
                name: domain.clone(),
                reason: "an iceoryx2 domain must be a non-empty file name of ASCII letters, \
                         digits, '_' or '-'"
                    .into(),
            })?;
        }
        Ok(config)
    }
}

/// iceoryx2 logs warnings (e.g. "no config file") to stderr by default;
/// the runtime's output is its own, so only errors are shown unless
/// `IOX2_LOG_LEVEL` asks for more.
fn quiet_iceoryx_logs() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| set_log_level_from_env_or(LogLevel::Error));
}

/// Prefixes and topics are `/`-separated segments of letters, digits, `_`, `-`, `.`.
fn validate_segments(s: &str, what: &str) -> Result<(), IpcError> {
    let bad = |reason: &str| IpcError::InvalidName {
        name: s.to_string(),
        reason: format!("{what} {reason}"),
    };
    if s.is_empty() {
        return Err(bad("is empty; expected e.g. \"us/session1\""));
    }
    for seg in s.split('/') {
        if seg.is_empty() {
            return Err(bad(
                "has an empty segment (leading, trailing or double '/')",
            ));
        }
        if !seg
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
        {
            return Err(bad(&format!(
                "segment {seg:?} may only hold ASCII letters, digits, '_', '-' or '.'"
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ipc::{TopicMessage, WrenchMsg};

    #[test]
    fn service_names_derive_from_the_prefix() {
        let c = IpcConfig::new("us/run-1");
        assert_eq!(c.service_name("image").unwrap(), "us/run-1/image");
        assert_eq!(c.service_name(WrenchMsg::TOPIC).unwrap(), "us/run-1/wrench");
    }

    #[test]
    fn malformed_names_are_rejected_with_reason() {
        for bad in ["", "/us", "us/", "us//x", "us/a b"] {
            let err = IpcConfig::new(bad).service_name("image").unwrap_err();
            assert!(err.to_string().contains("prefix"), "{bad:?}: {err}");
        }
        let err = IpcConfig::new("us")
            .with_domain("a/b")
            .iceoryx_config()
            .unwrap_err();
        assert!(err.to_string().contains("domain"), "{err}");
    }

    #[test]
    fn domain_sets_the_iceoryx_file_prefix() {
        let c = IpcConfig::new("us").with_domain("us_test_dom");
        assert_eq!(
            c.iceoryx_config().unwrap().global.prefix.to_string(),
            "us_test_dom"
        );
    }
}
