//! `taut`: the lab's command-line tool.

use anyhow::Result;
use clap::{Parser, Subcommand};

mod sim;

/// taut: real-time control of a cable-driven parallel robot (CDPR).
///
/// `taut sim` runs the closed loop in one process, faster than real time.
#[derive(Debug, Parser)]
#[command(name = "taut", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Closed loop in one process, faster than real time; prints the paper's Table I.
    Sim(sim::SimArgs),
}

fn main() {
    let cli = Cli::parse();
    let res: Result<()> = match cli.cmd {
        Cmd::Sim(a) => sim::run_sim(a),
    };
    if let Err(e) = res {
        eprintln!("taut: error: {e:#}");
        std::process::exit(1);
    }
}
