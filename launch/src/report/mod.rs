//! `taut report LOG.mcap [--json] [--plot DIR] [--extract DIR]`: the run summary,
//! recomputed from the log alone.
//!
//! Layering, one way only:
//! - [`taut::runlog`] reads the log (typed samples, attachments, completeness);
//! - [`summary`] computes the figures from a [`RunLog`];
//! - [`format`] writes them as a table for a person; this module prints that or JSON
//!   and is the `taut report` command; [`extract`] writes the run's files back out;
//! - [`plot`] draws from a [`RunLog`] too; it never imports the summary, and this
//!   module only calls it for `--plot`.
//!
//! What is not a taut run (another tool's MCAP, a bare MCAP magic, a taut topic holding
//! other JSON, a taut log without samples) is refused, saying what the file is: the
//! command exits non-zero. A run that faulted is still summarised, fault first, and
//! exits 0: `taut up` decides its own exit status from the summary's `faults`.

mod extract;
mod format;
mod parts;
mod plot;
mod segments;
mod summary;

pub use format::print_summary;
pub use summary::{summarize as summarize_log, Summary};

use std::path::{Path, PathBuf};

use anyhow::Context;
use taut::runlog::RunLog;

/// Arguments of `taut report`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReportArgs {
    /// The MCAP log of a run.
    pub log: PathBuf,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Also write SVG plots (tracking error, path, tensions) into this directory.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// Instead of the summary, write the files the run was made from (robot, gains, launch
    /// file, trajectory), stored in the log, into this directory, and print how to rerun it.
    #[arg(long, value_name = "DIR")]
    pub extract: Option<PathBuf>,
    /// With --extract: overwrite files that already exist in DIR (without it, an existing
    /// file refuses the extraction and nothing is written).
    #[arg(long, requires = "extract")]
    pub force: bool,
}

/// Entry point of `taut report`.
pub fn run_report(args: ReportArgs) -> anyhow::Result<()> {
    let log = RunLog::read(&args.log)?;
    if let Some(dir) = &args.extract {
        return extract::extract(&log, dir, args.json, args.force);
    }
    let summary = summary::summarize(&log)?;
    if args.json {
        crate::out::json_pretty(&summary)?;
    } else {
        print_summary(&summary);
    }
    if let Some(dir) = &args.plot {
        let files = plot::write_plots(&log, dir)
            .with_context(|| format!("writing plots into {}", dir.display()))?;
        if !args.json {
            for f in files {
                println!("plot: {}", f.display());
            }
        }
    }
    // A damaged log is summarised from what could be read, and the exit says so.
    if let Some(why) = summary.corrupt.as_ref().or(summary.unfinished.as_ref()) {
        let what = if summary.corrupt.is_some() {
            "corrupt"
        } else {
            "unfinished"
        };
        anyhow::bail!("{}: the log is {what}: {why}", args.log.display());
    }
    Ok(())
}

/// Reads the log at `path` and computes its summary (the launcher calls this after a run).
pub fn summarize(path: &Path) -> anyhow::Result<Summary> {
    summary::summarize(&RunLog::read(path)?)
}

#[cfg(test)]
mod tests;
