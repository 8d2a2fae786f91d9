//! taut-controller: one control law on one slot (`wrench/a` or `wrench/b`).
//!
//! Its logic is [`taut::stages::controller`]: it starts in standby and drives only once
//! an operator command selects its slot, so a restarted controller never takes control
//! by itself. The gains are fitted to the loop first (an observer cutoff the rate cannot
//! carry is lowered, with a notice) and refused if the sampled loop is unstable.

use anyhow::{Context, Result};
use clap::Parser;
use taut::control::{Controller, Gains, LawKind, LoopSpec};
use taut::msg::{Slot, WrenchCommand};
use taut::node::{now_ns, NodeBuilder, Ports};
use taut::plant::World;
use taut::service::CommonArgs;
use taut::stages::controller::{ControllerIn, ControllerStage};
use taut::topics;

#[derive(Parser, Debug)]
#[command(
    about = "Controller: one control law (smc-ht, pid, olc, smc-ht-dob) publishing wrench commands."
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Control law: smc-ht | pid | olc | smc-ht-dob.
    #[arg(long, default_value = "smc-ht")]
    law: String,
    /// Gains: sim | exp | a TOML file.
    #[arg(long, default_value = "sim")]
    gains: String,
    /// The world the law runs in: lab | paper | a world file. It says where the law's
    /// velocity comes from and the measurement latency the law is told.
    #[arg(long, default_value = "lab")]
    world: String,
    /// Run gains whose sampled loop is unstable at this rate (an expert's override).
    #[arg(long)]
    allow_unstable_gains: bool,
    /// Controller slot: a (`wrench/a`) or b (`wrench/b`).
    #[arg(long, default_value = "a")]
    slot: Slot,
    /// Hot-swap: the law of the controller this one takes over from (in the other
    /// slot). While in standby it runs a replica of that law seeded from the active
    /// commands, and after the switch blends from it to its own law (docs/swap.md).
    #[arg(long)]
    follow_law: Option<String>,
    /// Hot-swap: the gains of the controller this one takes over from (with
    /// --follow-law; default `sim`).
    #[arg(long, default_value = "sim")]
    follow_gains: String,
    /// TEST ONLY: inject a fault to test the hot-swap's refusals: `exit` (exit at once
    /// with code 3), `nan` (every wrench NaN from the 20th command on), `slow-start`
    /// (sleep 60 s before opening any port).
    #[arg(long, hide = true)]
    test_fault: Option<TestFault>,
}

/// Test-only faults (`--test-fault`, hidden): never used outside the tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum TestFault {
    Exit,
    Nan,
    SlowStart,
}

/// A law fitted to this loop, as the controller runs it.
fn fitted(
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

fn main() -> Result<()> {
    let a = Args::parse();
    let robot = a.common.robot()?;
    let law: LawKind = a
        .law
        .parse()
        .map_err(|e: String| anyhow::anyhow!("--law: {e}"))?;
    match a.test_fault {
        Some(TestFault::Exit) => {
            eprintln!("controller: --test-fault exit: exiting at once");
            std::process::exit(3);
        }
        Some(TestFault::SlowStart) => {
            eprintln!("controller: --test-fault slow-start: sleeping 60 s");
            std::thread::sleep(std::time::Duration::from_secs(60));
        }
        _ => {}
    }
    let world = World::from_arg(&a.world).context("--world")?;
    let controller = fitted(&a, law, &a.gains, &robot, &world)?;
    // Unique per process start: the pid and the low bits of the start time.
    let id = (u64::from(std::process::id()) << 32) ^ (now_ns() & 0xffff_ffff);
    let mut stage = ControllerStage::new(controller, a.slot, id);
    if let Some(old) = &a.follow_law {
        let old_law: LawKind = old
            .parse()
            .map_err(|e: String| anyhow::anyhow!("--follow-law: {e}"))?;
        let replica =
            fitted(&a, old_law, &a.follow_gains, &robot, &world).context("--follow-gains")?;
        stage = stage.taking_over_from(replica);
    }
    if a.test_fault == Some(TestFault::Nan) {
        stage = stage.inject_nan_after(20);
    }

    let node = NodeBuilder::new(&format!("controller-{}", a.slot)).create()?;
    let mut ports = Ports::new()
        .input(&node, &topics::REFERENCE, ControllerIn::Reference)?
        .input(&node, &topics::POSE, ControllerIn::Pose)?;
    if a.follow_law.is_some() {
        // Only a controller that takes over reads the other slot: the active one is
        // never woken by its shadow.
        ports = ports.input(&node, &topics::wrench(a.slot.other()), ControllerIn::Other)?;
    }
    let ports = ports.output(&node, &topics::wrench(a.slot), |c: &WrenchCommand| Some(*c))?;
    taut::node::run(&node, a.common.clock(), &mut stage, ports)?;
    Ok(())
}
