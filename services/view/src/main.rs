//! taut-view: the running robot in Foxglove (Open connection → Foxglove WebSocket →
//! the address it prints), drawn from the robot file and the newest samples.
//!
//! Its logic is [`taut::stages::view`]: it only subscribes, is woken by nothing but its
//! own rate, and never holds a publisher back. A port in use moves it to the next one
//! up (it says which); with no port at all it runs on without a view, saying so, since
//! a view must never end the run. Its flags: [`taut::args::ViewArgs`].

use anyhow::{Context, Result};
use clap::Parser;
use taut::args::ViewArgs;
use taut::node::NodeBuilder;
use taut::stages::view::{self, ViewStage};
use taut::view::control::InFlight;
use taut::view::server::ServerSettings;

fn main() -> Result<()> {
    let a = ViewArgs::parse();
    let robot = match &a.robot {
        Some(p) => taut::robot::Robot::from_arg(&p.to_string_lossy())?,
        None => taut::robot::Robot::lab_default()?,
    };
    let node = NodeBuilder::new("view")
        .create()
        .context("starting the node")?;
    let name = format!("taut view: {} on prefix {}", robot.name, node.prefix());
    let calls = InFlight::default();
    let settings = ServerSettings::at(a.bind, &name);
    let server = view::serve(&settings, a.control, node.prefix(), &calls);
    let wall = taut::view::server::wall_minus_monotonic_ns(taut::timing::now_ns());
    let mut stage = ViewStage::new(view::model(&robot), a.rate, server, wall)
        .with_workspace(view::workspace(&robot));
    taut::exec::run(&node, view::clock(a.rate), &mut stage, view::ports())?;
    // A call's answer (a `stop`'s above all) reaches its client before the server goes.
    calls.settle(std::time::Duration::from_secs(2));
    eprintln!("view: {}", stage.drawn());
    Ok(())
}
