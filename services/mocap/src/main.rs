//! taut-mocap: reads a camera source and validates its frames (NaN, jumps, order,
//! tracking) into poses.
//!
//! Its logic is [`taut::stages::mocap`]. The source is one string (`--source`, the same
//! as the launch file's `run.mocap` and `taut up --mocap`):
//! - `sim` (the default): the simulator's VRPN server, found on the prefix through its
//!   `sim/camera-server` announcement, read by the same VRPN client as a lab tracker;
//! - `sim:topic`: the simulator's frames on the `camera` topic (iceoryx2, no sockets);
//! - `vrpn:NAME@HOST[:PORT]`, `vrpn:NAME@tcp://HOST[:PORT]`, `natnet:...`,
//!   `replay:LOG.mcap` (see [`taut::camera::source`]).

mod cli;

use anyhow::{Context, Result};
use clap::Parser;
use cli::{find_sim_server, open_options, settings};
use taut::args::MocapArgs;
use taut::camera::source::{open, CameraSource, SourceSpec};
use taut::exec::FdHandle;
use taut::node::NodeBuilder;
use taut::stages::mocap::MocapStage;

fn main() -> Result<()> {
    let args = MocapArgs::parse();
    let (settings, fk, parsed, topic_camera) = settings(&args)?;

    let node = NodeBuilder::new("mocap")
        .create()
        .context("starting the node")?;
    let source: Option<Box<dyn CameraSource>> = match parsed {
        None => None,
        Some(SourceSpec::Sim) => {
            let spec = find_sim_server(&node)?;
            eprintln!("mocap: reading the sim's camera at {spec}");
            Some(open(&spec, open_options(&args)).context("--source sim")?)
        }
        Some(spec) => Some(open(&spec, open_options(&args)).context("--source")?),
    };
    let fd = source.as_ref().and_then(|s| s.fd());
    let mut stage = MocapStage::new(settings, source).with_fk(fk);
    let mut ports = taut::stages::graph::mocap(topic_camera);
    if let Some(fd) = fd {
        // The source owns the fd and lives (in the stage) as long as the driver runs.
        ports = ports.wake_on("camera-source", FdHandle::borrowed_raw(fd)?);
    }
    taut::exec::run(&node, args.common.clock(), &mut stage, ports)?;
    Ok(())
}
