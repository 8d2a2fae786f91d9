//! taut-mocap: validates camera frames (NaN, jumps, order, tracking) into poses.
//!
//! Its logic is [`taut::stages::mocap`]; the frames come from the sim's `camera` topic.

use anyhow::{Context, Result};
use clap::Parser;
use taut::mocap::ValidatorSettings;
use taut::msg::Pose;
use taut::node::{NodeBuilder, Ports};
use taut::service::CommonArgs;
use taut::stages::mocap::{MocapIn, MocapStage};
use taut::topics;

#[derive(Parser, Debug)]
#[command(
    about = "Motion capture: validates camera frames (NaN, jumps, order, tracking) into poses."
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Fastest plausible platform speed, m/s.
    #[arg(long, default_value_t = 2.0)]
    v_max: f64,
    /// Extra jump allowance for camera noise, m.
    #[arg(long, default_value_t = 0.002)]
    noise_margin: f64,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let _robot = args.common.robot()?;
    let settings = ValidatorSettings {
        v_max_mps: args.v_max,
        noise_margin_m: args.noise_margin,
    };
    settings
        .validate("mocap command line")
        .context("mocap settings")?;
    let mut stage = MocapStage::new(settings, args.common.rate);

    let node = NodeBuilder::new("mocap")
        .create()
        .context("starting the node")?;
    let ports = Ports::new()
        .input(&node, &topics::CAMERA, MocapIn::Frame)?
        .output(&node, &topics::POSE, |p: &Pose| Some(*p))?;
    taut::node::run(&node, args.common.clock(), &mut stage, ports)?;
    Ok(())
}
