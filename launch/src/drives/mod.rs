//! `taut drives probe SPEC`: checks an ADS drive target without moving anything.
//!
//! Connects, checks that the PLC is in RUN, looks up and type-checks every symbol of
//! the map against the robot, then reads the feedback `--reads` times (default 1000)
//! to measure the round trip. It writes no PLC variable. Exits non-zero, with the
//! reason, when the target is unreachable, a route is missing, the PLC is not in RUN,
//! or a symbol is missing or mistyped.

mod report;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use report::{print_table, to_json};
use std::path::PathBuf;
use taut::drive::ads::probe::probe;
use taut::drive::spec::DriveSpec;
use taut::drive::symbols::SymbolMap;

/// Drive backends: check the link to the drives.
#[derive(Debug, Args)]
pub struct DrivesArgs {
    #[command(subcommand)]
    pub cmd: DrivesCmd,
}

#[derive(Debug, Subcommand)]
pub enum DrivesCmd {
    /// Connect to an ADS target, check every symbol, measure the round trip; writes nothing.
    Probe(ProbeArgs),
}

#[derive(Debug, Args)]
pub struct ProbeArgs {
    /// The target: `ads:HOST[:TCP_PORT]/AMS.NET.ID.x.y:AMS_PORT`, e.g.
    /// `ads:192.168.1.10/5.80.201.232.1.1:851`.
    pub spec: String,
    /// Symbol map (TOML; default: the built-in names of launch/twincat/symbols.toml).
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Robot file, for the number of cables and the load-cell calibration (default: the
    /// built-in lab robot).
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// Sum-reads of the feedback to time.
    #[arg(long, default_value_t = 1000)]
    pub reads: usize,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

pub fn run_drives(a: DrivesArgs) -> Result<()> {
    match a.cmd {
        DrivesCmd::Probe(p) => run_probe(p),
    }
}

fn run_probe(a: ProbeArgs) -> Result<()> {
    let target = match a.spec.parse::<DriveSpec>()? {
        DriveSpec::Ads(t) => t,
        DriveSpec::Sim => bail!("drive spec `sim`: nothing to probe; give an `ads:` target"),
    };
    let map = match &a.map {
        Some(p) => SymbolMap::load(p).context("symbol map")?,
        None => SymbolMap::default(),
    };
    let robot = crate::sim::load_robot(&a.robot).context("robot file")?;
    let r = probe(&target, &map, &robot, a.reads);
    if a.json {
        crate::out::json_pretty(&to_json(&r))?;
    } else {
        print_table(&r);
    }
    if !r.ok() {
        bail!(
            "{}",
            r.failure
                .clone()
                .unwrap_or_else(|| "a symbol is not usable".into())
        );
    }
    Ok(())
}
