//! The taut command-line tool.

mod plot;
mod report;

use clap::{Parser, Subcommand};

/// taut: run, supervise and evaluate the cable robot's process set.
#[derive(Debug, Parser)]
#[command(name = "taut", version)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Summarise a run from its MCAP log: tracking error, tensions, latency, drops.
    Report(report::ReportArgs),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().cmd {
        Cmd::Report(args) => report::run_report(args),
    }
}
