//! taut-controller: one control law on one slot (`wrench/a` or `wrench/b`).
//!
//! Its logic is [`taut::stages::controller`]: it starts in standby and drives only once
//! an operator command selects its slot, so a restarted controller never takes control
//! by itself.

use anyhow::{Context, Result};
use clap::Parser;
use taut::control::{Controller, Gains, LawKind};
use taut::msg::{Slot, WrenchCommand};
use taut::node::{now_ns, NodeBuilder, Ports};
use taut::service::CommonArgs;
use taut::stages::controller::{ControllerIn, ControllerStage};
use taut::topics;

#[derive(Parser, Debug)]
#[command(about = "Controller: one control law (smc-ht, pid, olc) publishing wrench commands.")]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Control law: smc-ht | pid | olc.
    #[arg(long, default_value = "smc-ht")]
    law: String,
    /// Gains: sim | exp | a TOML file.
    #[arg(long, default_value = "sim")]
    gains: String,
    /// Controller slot: a (`wrench/a`) or b (`wrench/b`).
    #[arg(long, default_value = "a")]
    slot: Slot,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let robot = args.common.robot()?;
    let kind: LawKind = args
        .law
        .parse()
        .map_err(|e: String| anyhow::anyhow!("--law: {e}"))?;
    let gains = Gains::from_arg(&args.gains).context("loading the gains")?;
    // Unique per process start: the pid and the low bits of the start time.
    let id = (u64::from(std::process::id()) << 32) ^ (now_ns() & 0xffff_ffff);
    let mut stage = ControllerStage::new(Controller::new(kind, &gains, &robot), args.slot, id);

    let node = NodeBuilder::new(&format!("controller-{}", args.slot))
        .create()
        .context("starting the node")?;
    let ports = Ports::new()
        .input(&node, &topics::REFERENCE, ControllerIn::Reference)?
        .input(&node, &topics::POSE, ControllerIn::Pose)?
        .output(&node, &topics::wrench(args.slot), |c: &WrenchCommand| {
            Some(*c)
        })?;
    taut::node::run(&node, args.common.clock(), &mut stage, ports)?;
    Ok(())
}
