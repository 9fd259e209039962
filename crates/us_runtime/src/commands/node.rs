//! `us-runtime node NAME --config sim.toml --prefix P`: runs one node of a
//! session as its own process, on the services under `P`. Four terminals:
//!
//! ```sh
//! us-runtime node logger     --config configs/sim.toml --prefix us/demo
//! us-runtime node controller --config configs/sim.toml --prefix us/demo
//! us-runtime node policy     --config configs/sim.toml --prefix us/demo
//! us-runtime node sim        --config configs/sim.toml --prefix us/demo
//! ```
//!
//! Any start order works: the sim waits (up to a minute) for the other
//! three, and every node exits when the sim announces the end of the
//! session. Each prints its report as one JSON line on stdout.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use us_core::config::Config;

use super::session::session_log_path;
use crate::ipc::IpcConfig;
use crate::nodes::controller::ControllerNode;
use crate::nodes::logger::{free_log_path, LoggerNode};
use crate::nodes::policy::{source_for, PolicyNode};
use crate::nodes::sim::{SimNode, PEERS};
use crate::nodes::{NodeKind, StopFlag};

/// Arguments of `us-runtime node`.
#[derive(Debug, Args)]
pub struct NodeArgs {
    /// Which node to run.
    #[arg(value_enum)]
    pub name: NodeKind,
    /// Service-name prefix shared by the session's nodes, e.g. `us/demo`.
    #[arg(long)]
    pub prefix: String,
    /// iceoryx2 domain (resource file prefix) to isolate the session.
    #[arg(long)]
    pub domain: Option<String>,
    /// Logger only: the MCAP file, which must not exist yet (default:
    /// `logging.dir/session-<prefix>.mcap`, or `...-2.mcap` etc. if that exists).
    #[arg(long)]
    pub log: Option<PathBuf>,
}

/// Runs the named node until the session ends and prints its JSON report.
pub fn run(args: &NodeArgs, config: Option<&Path>) -> anyhow::Result<()> {
    let path = config.context("no --config given: pass --config configs/sim.toml")?;
    let cfg = Config::from_file(path)?;
    let ipc = IpcConfig {
        prefix: args.prefix.clone(),
        domain: args.domain.clone(),
    };
    // Fail on a bad prefix before any node waits for peers.
    ipc.service_name("image")?;
    let stop = StopFlag::new();
    let report = match args.name {
        NodeKind::Sim => serde_json::to_value(SimNode::new(&cfg, &ipc)?.run(&stop, PEERS)?)?,
        NodeKind::Controller => serde_json::to_value(ControllerNode::new(&cfg, &ipc)?.run(&stop)?)?,
        NodeKind::Policy => {
            serde_json::to_value(PolicyNode::new(&ipc, source_for(&cfg)?)?.run(&stop)?)?
        }
        NodeKind::Logger => {
            let log = args
                .log
                .clone()
                .unwrap_or_else(|| free_log_path(&session_log_path(&cfg, &args.prefix)));
            serde_json::to_value(LoggerNode::new(&cfg, &ipc, &log)?.run(&stop)?)?
        }
    };
    println!(
        "{}",
        serde_json::json!({ "node": args.name.name(), "report": report })
    );
    Ok(())
}
