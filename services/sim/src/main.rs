//! taut-sim: the simulated robot (plant, drives, force sensors, encoders, camera) and
//! the clock of the whole set.
//!
//! Its logic is [`taut::stages::sim`]: frozen and idling until the operator's Arm takes
//! effect, then one tick per period (real time) or per drive command (lockstep). Stops
//! on Shutdown, SIGINT/SIGTERM or `--duration`.

use anyhow::{Context, Result};
use clap::Parser;
use std::path::PathBuf;
use taut::node::{NodeBuilder, Ports};
use taut::plant::World;
use taut::service::CommonArgs;
use taut::stages::sim::{SimOptions, SimOut, SimStage};
use taut::topics;

#[derive(Parser, Debug)]
#[command(about = "The simulated robot: plant, drives, force sensors, encoders and camera.")]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// The world: lab | paper | a world file (its plant, drives and camera).
    #[arg(long, default_value = "lab")]
    world: String,
    /// Plant file (TOML): its keys override the world's plant.
    #[arg(long)]
    plant: Option<PathBuf>,
    /// Stop after this much simulated time once armed, s.
    #[arg(long)]
    duration: Option<f64>,
    /// Fault injection: the camera loses the platform this many seconds after Arm
    /// (frames report tracked = 0) ...
    #[arg(long, value_name = "S")]
    lose_tracking_at: Option<f64>,
    /// ... for this long, s.
    #[arg(long, value_name = "S", default_value_t = 0.5)]
    lose_tracking_for: f64,
}

fn main() -> Result<()> {
    let a = Args::parse();
    let dt = a.common.dt_s();
    let opts = SimOptions::from_flags(a.duration, a.lose_tracking_at, a.lose_tracking_for, dt)?;
    let robot = a.common.robot()?;
    let mut world = World::from_arg(&a.world).context("--world")?;
    if let Some(p) = &a.plant {
        world = world.with_plant_file(p).context("loading the plant")?;
    }
    let mut stage = SimStage::new(robot, world.plant, opts);

    let node = NodeBuilder::new("sim")
        .create()
        .context("starting the node")?;
    let ports = Ports::new()
        .input(&node, &topics::DRIVE_COMMAND, |c| c)?
        .output(&node, &topics::CAMERA, |o| match o {
            SimOut::Camera(c) => Some(*c),
            _ => None,
        })?
        .output(&node, &topics::SIM_SENSORS, |o| match o {
            SimOut::Sensors(s) => Some(*s),
            _ => None,
        })?
        .output(&node, &topics::SIM_TRUTH, |o| match o {
            SimOut::Truth(t) => Some(*t),
            _ => None,
        })?;
    taut::node::run(&node, a.common.clock(), &mut stage, ports)?;
    Ok(())
}
