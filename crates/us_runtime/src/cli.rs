//! The `us-runtime` command line: parses arguments and dispatches to one
//! module per subcommand under `commands/`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crate::commands;

/// Robotic ultrasound scanning runtime: simulator, controller, policy, logger.
#[derive(Debug, Parser)]
#[command(name = "us-runtime", version, about, long_about = None)]
pub struct Cli {
    /// Run configuration (TOML); see configs/sim.toml.
    #[arg(long, global = true, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Write the session's per-scan summary JSON here (overrides `policy.summary_json`).
    #[arg(long, value_name = "FILE")]
    pub summary: Option<PathBuf>,
    /// What to do; with none, run the session the config describes.
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Robot model: forward and inverse kinematics.
    #[command(subcommand)]
    Robot(commands::robot::RobotCommand),
    /// Summarise an MCAP recording: episodes, channels, force, labels, damage
    /// (exit 0 complete, 2 partially recovered, 1 unreadable).
    Inspect(commands::inspect::InspectArgs),
    /// Record sonographer demonstrations into one MCAP file (with a progress bar).
    Record(commands::record::RecordArgs),
    /// Render one B-mode image of a phantom to a PNG (standard plane if no pose is given).
    Render(commands::render::RenderArgs),
    /// Run one node of a session (sim, policy, controller, logger) as its own process.
    Node(commands::node::NodeArgs),
}

/// Parses the command line, runs it, and maps errors to a message and exit code 1.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            // A partly recovered log has its own status so scripts can tell it from a failure.
            if e.is::<commands::inspect::PartialLog>() {
                ExitCode::from(2)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Some(Command::Robot(cmd)) => commands::robot::run(cmd, cli.config.as_deref()),
        Some(Command::Inspect(args)) => commands::inspect::run(&args),
        Some(Command::Record(args)) => commands::record::run(&args, cli.config.as_deref()),
        Some(Command::Render(args)) => commands::render::run(&args, cli.config.as_deref()),
        Some(Command::Node(args)) => commands::node::run(&args, cli.config.as_deref()),
        None => commands::session::run(cli.config.as_deref(), cli.summary.as_deref()),
    }
}
