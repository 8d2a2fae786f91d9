//! The flags of taut-controller and what is built from them before the driver runs.

use anyhow::Result;
use clap::Parser;
use taut::control::{Controller, Gains, LawKind, LoopSpec};
use taut::msg::Slot;
use taut::plant::World;
use taut::service::CommonArgs;
#[derive(Parser, Debug)]
#[command(
    about = "Controller: one control law (smc-ht, pid, olc, smc-ht-dob) publishing wrench commands."
)]
pub(crate) struct Args {
    #[command(flatten)]
    pub(crate) common: CommonArgs,
    /// Control law: smc-ht | pid | olc | smc-ht-dob.
    #[arg(long, default_value = "smc-ht")]
    pub(crate) law: String,
    /// Gains: sim | exp | a TOML file.
    #[arg(long, default_value = "sim")]
    pub(crate) gains: String,
    /// The world the law runs in: lab | paper | a world file. It says where the law's
    /// velocity comes from and the measurement latency the law is told.
    #[arg(long, default_value = "lab")]
    pub(crate) world: String,
    /// Run gains whose sampled loop is unstable at this rate (an expert's override).
    #[arg(long)]
    pub(crate) allow_unstable_gains: bool,
    /// Controller slot: a (`wrench/a`) or b (`wrench/b`).
    #[arg(long, default_value = "a")]
    pub(crate) slot: Slot,
    /// Hot-swap: the law of the controller this one takes over from (in the other
    /// slot). While in standby it runs a replica of that law seeded from the active
    /// commands, and after the switch blends from it to its own law (docs/swap.md).
    #[arg(long)]
    pub(crate) follow_law: Option<String>,
    /// Hot-swap: the gains of the controller this one takes over from (with
    /// --follow-law; default `sim`).
    #[arg(long, default_value = "sim")]
    pub(crate) follow_gains: String,
    /// TEST ONLY: inject a fault to test the hot-swap's refusals: `exit` (exit at once
    /// with code 3), `nan` (every wrench NaN from the 20th command on), `slow-start`
    /// (sleep 60 s before opening any port).
    #[arg(long, hide = true)]
    pub(crate) test_fault: Option<TestFault>,
}

/// Test-only faults (`--test-fault`, hidden): never used outside the tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum TestFault {
    Exit,
    Nan,
    SlowStart,
}

/// A law fitted to this loop, as the controller runs it.
pub(crate) fn fitted(
    a: &Args,
    law: LawKind,
    gains: &str,
    robot: &taut::robot::Robot,
    world: &World,
) -> Result<Controller> {
    let file = Gains::file_for_arg(gains);
    let spec = LoopSpec {
        file: &file,
        law,
        rate_hz: a.common.rate,
        velocity: world.velocity,
        allow_unstable: a.allow_unstable_gains,
    };
    let fitted = Gains::from_arg(gains)?.for_loop(robot, &spec)?;
    fitted
        .notices
        .iter()
        .for_each(|n| eprintln!("controller: {n}"));
    Ok(Controller::new(law, &fitted.gains, robot)
        .with_velocity_source(world.velocity)
        .with_measurement_delay(world.measurement_delay_at(a.common.rate)))
}
