//! taut-mocap: validates camera frames and publishes the platform pose.
//!
//! Woken by `camera`. Every frame goes through [`PoseValidator`]: a valid one becomes a
//! `pose` with the camera's tick and t_meas unchanged; a rejected one is counted, and
//! for a bad measurement of a new tick (non-finite, jump, lost tracking) a Stale pose at
//! the last valid position is published so the chain still gets that tick. Duplicate and
//! out-of-order frames publish nothing. The frames come from a [`PoseSource`] (the
//! `camera` topic today).

use anyhow::{Context, Result};
use clap::Parser;
use std::time::Duration;
use taut::mocap::{PoseSource, PoseValidator, ValidatorSettings};
use taut::msg::{Command, NodeState};
use taut::node::{now_ns, CommandTracker, NodeBuilder, Wake};
use taut::service::CommonArgs;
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
    let mut validator = PoseValidator::new(settings);

    let node = NodeBuilder::new("mocap")
        .create()
        .context("starting the node")?;
    let camera = node.subscriber(&topics::CAMERA)?;
    let system = node.subscriber(&topics::SYSTEM_COMMAND)?;
    let pose = node.publisher(&topics::POSE)?;
    let ws = node.waitset()?;
    let mut waiter = node.waiter(&ws, &[&camera, &system])?;
    let mut source = &camera;
    let mut cmds = CommandTracker::default();
    // Silence longer than this (e.g. between idle frames) reports Holding.
    let silence = Duration::from_secs(1);
    node.set_state(NodeState::Ready);
    loop {
        match waiter.wait(silence)? {
            Wake::Shutdown => break,
            Wake::Timeout => node.set_state(NodeState::Holding),
            Wake::Inputs(_) => {}
        }
        if cmds.update(&system)? && cmds.command() == Some(Command::Shutdown) {
            break;
        }
        while let Some(frame) = source.next_frame()? {
            node.set_state(NodeState::Running);
            node.add_ticks(1);
            match validator.step(&frame, now_ns()) {
                Ok(p) => pose.publish(p)?,
                Err(reject) => {
                    node.add_rejected(1);
                    if reject.publishes_stale() {
                        if let Some(p) = validator.stale_pose(&frame) {
                            pose.publish(p)?;
                        }
                    }
                }
            }
        }
    }
    node.set_state(NodeState::Stopping);
    node.heartbeat()?;
    Ok(())
}
