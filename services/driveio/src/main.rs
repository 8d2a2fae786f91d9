//! taut-driveio: the last, independent check before the drives: clamp, rate limit,
//! watchdog, arming.
//!
//! Its logic is [`taut::stages::driveio`]; the drives are the simulator's
//! (`drive/command` out, `sim/sensors` in).

use anyhow::{Context, Result};
use clap::Parser;
use taut::drive::{DriveLimiter, DriveSettings};
use taut::kinematics::structure_matrix;
use taut::node::{NodeBuilder, Ports};
use taut::service::CommonArgs;
use taut::stages::driveio::{DriveIn, DriveOut, DriveioStage};
use taut::tension::{TensionSettings, TensionSolver};
use taut::{timing, topics};

#[derive(Parser, Debug)]
#[command(
    about = "Drive I/O: clamps, rate-limits and watches setpoints, then commands the drives."
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Fastest setpoint change, N/s.
    #[arg(long, default_value_t = 2000.0)]
    rate_limit: f64,
    /// Watchdog in real time: periods without a setpoint while armed before the safe
    /// state and a latched fault (lockstep: 1 s). Default: `taut::timing`'s 50.
    #[arg(long, default_value_t = timing::DRIVE_WATCHDOG_PERIODS)]
    watchdog_periods: u64,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let c = &args.common;
    let robot = c.robot()?;
    let mut s = DriveSettings::from_robot(&robot, c.rate);
    s.rate_limit_n_per_s = args.rate_limit;
    s.watchdog_ns = if c.lockstep {
        timing::drive_watchdog_ns(c.rate, true)
    } else {
        args.watchdog_periods
            .saturating_mul(timing::period_ns(c.rate))
    };
    s.validate("driveio command line")
        .context("driveio settings")?;
    // Until armed, the drives hold gravity at home.
    let n = robot.n_cables();
    let mut solver = TensionSolver::new(n, TensionSettings::from_robot(&robot))
        .map_err(|e| anyhow::anyhow!("tension solver: {e}"))?;
    let hold = solver.solve(
        &structure_matrix(&robot, &robot.home_m),
        &robot.gravity_load(),
    );
    let limiter = DriveLimiter::new(s, &hold.tension_n[..n]);
    let mut stage = DriveioStage::new(limiter, robot.f_min_n, robot.f_max_n);

    let node = NodeBuilder::new("driveio")
        .create()
        .context("starting the node")?;
    let ports = Ports::new()
        .input(&node, &topics::TENSION, DriveIn::Setpoint)?
        .input(&node, &topics::SIM_SENSORS, DriveIn::Sensors)?
        .output(&node, &topics::DRIVE_COMMAND, |o| match o {
            DriveOut::Command(c) => Some(*c),
            DriveOut::Feedback(_) => None,
        })?
        .output(&node, &topics::DRIVE_FEEDBACK, |o| match o {
            DriveOut::Feedback(f) => Some(*f),
            DriveOut::Command(_) => None,
        })?;
    taut::node::run(&node, c.clock(), &mut stage, ports)?;
    Ok(())
}
