//! `us-runtime inspect LOG.mcap [--json]`: episodes, channels, force, labels,
//! quality, compression and damage of a recording.
//!
//! Exit status: 0 the file is complete; 2 it is damaged or unfinished but
//! something was recovered (the report lists what and what is wrong); 1 it
//! could not be read at all.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

use crate::log;

/// Arguments of `inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The MCAP recording.
    pub log: PathBuf,
    /// Print the report as one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// A recording that was only partly readable (exit status 2).
#[derive(Debug, thiserror::Error)]
#[error("{path}: partially recovered ({problems} problems, listed above)")]
pub struct PartialLog {
    /// The file.
    pub path: String,
    /// How many problems were found.
    pub problems: usize,
}

/// Prints the report; a partial file is a [`PartialLog`] error, an unreadable one a plain error.
pub fn run(args: &InspectArgs) -> anyhow::Result<()> {
    let report = log::inspect(&args.log)?;
    let mut out = std::io::stdout().lock();
    if args.json {
        serde_json::to_writer_pretty(&mut out, &report).context("writing the report")?;
        writeln!(out)?;
    } else {
        write!(out, "{}", report.to_text())?;
    }
    out.flush()?;
    match report.status {
        log::Status::Complete => Ok(()),
        log::Status::Partial => Err(PartialLog {
            path: report.path.clone(),
            problems: report.problems.len(),
        }
        .into()),
        log::Status::Unreadable => {
            let why: Vec<&str> = report.problems.iter().map(|p| p.message.as_str()).collect();
            anyhow::bail!("{}: nothing readable: {}", report.path, why.join("; "))
        }
    }
}
