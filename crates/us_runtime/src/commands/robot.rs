//! `us-runtime robot fk|ik`: the robot model's kinematics, printed as JSON.

use std::path::Path;

use clap::Subcommand;

/// Kinematics subcommands.
#[derive(Debug, Subcommand)]
pub enum RobotCommand {
    /// Forward kinematics: pose of a link in `base`.
    Fk {
        /// Joint angles, radians, comma separated.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        joints: Vec<f64>,
        /// Link whose pose is printed.
        #[arg(long, default_value = "probe")]
        link: String,
    },
}

/// Runs a kinematics subcommand.
pub fn run(cmd: RobotCommand, _config: Option<&Path>) -> anyhow::Result<()> {
    match cmd {
        RobotCommand::Fk { .. } => anyhow::bail!("robot fk is not implemented yet"),
    }
}
