//! taut-sim: the simulated robot (plant, drives, force sensors, encoders, camera) and
//! the clock of the whole set.
//!
//! Its logic is [`taut::stages::sim`]: frozen and idling until the operator's Arm takes
//! effect, then one tick per period (real time) or per drive command (lockstep). Stops
//! on Shutdown, SIGINT/SIGTERM or `--duration`.
//!
//! With `--drives ads:HOST/NET.ID:PORT` it serves its drives over ADS at that address,
//! as a PLC with the symbol map of `--drives-map` (driveio given the same spec talks
//! to it), and says at its end what taut last wrote to `enable`.
//!
//! Its camera is served over VRPN by default (the project's own server, body
//! `Platform`, announced on `sim/camera-server`), so mocap reads it through the same
//! client as a lab tracker; `--mocap sim:topic` publishes it on the `camera` topic
//! instead (the direct iceoryx2 path).

mod ads;
mod cli;

use anyhow::{Context, Result};
use clap::Parser;
use cli::stage;
use taut::args::SimArgs;
use taut::exec::FdHandle;
use taut::node::NodeBuilder;

fn main() -> Result<()> {
    let a = SimArgs::parse();
    let (mut stage, fd) = stage(&a)?;

    let node = NodeBuilder::new("sim")
        .create()
        .context("starting the node")?;
    let ports = taut::stages::graph::sim(fd.is_none());
    let ports = match fd {
        // The server owns the fd and lives (in the stage) as long as the driver runs.
        Some(fd) => ports.wake_on("camera-server", FdHandle::borrowed_raw(fd)?),
        None => ports,
    };
    let res = taut::exec::run(&node, a.common.clock(), &mut stage, ports);
    if let Some(p) = stage.ads() {
        // Like a PLC, outlive driveio: its last `enable := FALSE` at exit still lands.
        if !p.linger(std::time::Duration::from_millis(500)) {
            eprintln!("sim: a drive client was still connected 0.5 s after the shutdown");
        }
        ads::report_enable(p);
    }
    res?;
    Ok(())
}
