//! taut-driveio: the last, independent check before the drives: clamp, rate limit,
//! watchdog, arming.
//!
//! Its logic is [`taut::stages::driveio`]; its drives are chosen by `--drives`: the
//! simulator's topics (`sim`, the default: `drive/command` out, `sim/sensors` in) or a
//! TwinCAT PLC over ADS (`ads:HOST/NET.ID:PORT`, with the symbol map of
//! `--drives-map`), which it connects to and checks before it reports ready.

use anyhow::{Context, Result};
use clap::Parser;
use std::path::PathBuf;
use std::time::Duration;
use taut::drive::ads::AdsBackend;
use taut::drive::spec::DriveSpec;
use taut::drive::symbols::SymbolMap;
use taut::drive::{DriveBackend, DriveLimiter, DriveSettings, SimTopics};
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
    /// The drives: `sim` (the simulator's topics) or `ads:HOST[:TCP_PORT]/NET.ID:AMS_PORT`
    /// (a TwinCAT PLC, or the simulator serving ADS). Default sim.
    #[arg(long, default_value = "sim")]
    drives: String,
    /// Symbol map of an ADS target (TOML). Default: the built-in names of
    /// launch/twincat/symbols.toml.
    #[arg(long)]
    drives_map: Option<PathBuf>,
}

/// How long an ADS target may stay unreachable at start (it may still be starting).
const CONNECT_WITHIN: Duration = Duration::from_secs(5);

/// The backend `--drives` names, connected and checked.
fn backend(
    spec: &DriveSpec,
    a: &Args,
    robot: &taut::robot::Robot,
) -> Result<Box<dyn DriveBackend>> {
    Ok(match spec {
        DriveSpec::Sim => Box::new(SimTopics),
        DriveSpec::Ads(t) => {
            let map = match &a.drives_map {
                Some(p) => SymbolMap::load(p)?,
                None => SymbolMap::default(),
            };
            let b = AdsBackend::connect_within(t, &map, robot, CONNECT_WITHIN)
                .with_context(|| format!("connecting to the drives at {t}"))?;
            eprintln!("driveio: drives at {t}, symbols of {} checked", map.source);
            Box::new(b)
        }
    })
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
    let spec: DriveSpec = args.drives.parse().context("--drives")?;
    let backend = backend(&spec, &args, &robot)?;
    let on_topics = spec == DriveSpec::Sim;
    let mut stage = DriveioStage::with_backend(limiter, backend, robot.f_min_n, robot.f_max_n);

    let node = NodeBuilder::new("driveio")
        .create()
        .context("starting the node")?;
    let mut ports = Ports::new().input(&node, &topics::TENSION, DriveIn::Setpoint)?;
    if on_topics {
        // Over ADS the measurements come with each tick's sum-read instead.
        ports = ports.input(&node, &topics::SIM_SENSORS, DriveIn::Sensors)?;
    }
    let ports = ports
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
