//! `us-runtime --config sim.toml`: runs the session the config describes.

use std::path::Path;

use anyhow::Context;
use us_core::config::Config;

/// Loads and validates the config, then runs its session.
pub fn run(config: Option<&Path>) -> anyhow::Result<()> {
    let path = config.context("no --config given: pass --config configs/sim.toml")?;
    let cfg = Config::from_file(path)?;
    anyhow::bail!(
        "config {} is valid (policy.kind = {:?}), but running a session is not implemented yet",
        path.display(),
        cfg.policy.kind
    )
}
