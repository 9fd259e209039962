//! `us-runtime inspect LOG.mcap [--json]`: episodes, channels, force, labels,
//! quality, compression and damage of a recording.
//!
//! Exit status: 0 the file is complete and every check passed (chunk, data
//! and summary CRCs, end magic, nothing after it); 2 it is damaged or
//! unfinished but something was recovered (the report lists what and what
//! is wrong); 1 it could not be read at all (or is not a regular file).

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

/// A recording that was only partly readable or failed a check (exit status 2).
#[derive(Debug, thiserror::Error)]
#[error("{path}: partially recovered: {first} ({problems} problems, listed above)")]
pub struct PartialLog {
    /// The file.
    pub path: String,
    /// How many problems were found.
    pub problems: usize,
    /// The first problem, in words.
    pub first: String,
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
            first: report
                .problems
                .first()
                .map_or_else(String::new, |p| p.message.clone()),
        }
        .into()),
        log::Status::Unreadable => {
            let why: Vec<&str> = report.problems.iter().map(|p| p.message.as_str()).collect();
            anyhow::bail!("{}: nothing readable: {}", report.path, why.join("; "))
        }
    }
}
