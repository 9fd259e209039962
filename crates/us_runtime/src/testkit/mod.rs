//! `us-testkit`: the tools the tests (and a person checking a live session) run as their own
//! processes, kept out of the product binary `us-runtime`: an image-topic subscriber and
//! publisher (`ipc-echo`, `ipc-publish`) and a writer of synthetic recordings whose every value
//! is known (`log-selftest`).

pub mod ipc;
pub mod log_selftest;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Test tools of `us`: IPC peers and synthetic recordings.
#[derive(Debug, Parser)]
#[command(
    name = "us-testkit",
    version,
    about = "Test tools of `us`: IPC peers and synthetic recordings (what the tests run).",
    long_about = None
)]
pub struct TestkitCli {
    /// The tool to run.
    #[command(subcommand)]
    pub tool: Tool,
}

/// The tools.
#[derive(Debug, Subcommand)]
pub enum Tool {
    /// Print a checksum line per received image.
    IpcEcho(ipc::EchoArgs),
    /// Publish synthetic images of known content.
    IpcPublish(ipc::PublishArgs),
    /// Write a synthetic recording of known content.
    LogSelftest(log_selftest::LogSelftestArgs),
}

/// Parses the command line, runs the tool, and maps errors to a message and exit code 1.
pub fn main() -> ExitCode {
    let cli = TestkitCli::parse();
    let res = match cli.tool {
        Tool::IpcEcho(args) => ipc::echo(&args),
        Tool::IpcPublish(args) => ipc::publish(&args),
        Tool::LogSelftest(args) => log_selftest::run(&args),
    };
    match res {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
