//! taut-driveio: the last, independent check before the drives.
//!
//! Woken by `tension`. Every setpoint is clamped to [f_min, f_max], rate-limited and
//! checked for NaN by [`DriveLimiter`] without trusting upstream; a setpoint published
//! more than one period after its measurement counts as a deadline miss. Watchdog: no
//! setpoint within `--watchdog-periods` while armed → safe state (hold the last output)
//! and a latched fault; only an operator Arm with a new epoch re-arms. Before Arm the
//! drives hold the gravity-hold tensions at home. The drives are a [`DriveBackend`]
//! (the sim's topics today); `drive/feedback` reports them.

use anyhow::{bail, Context, Result};
use clap::Parser;
use std::path::PathBuf;
use std::time::Duration;
use taut::drive::{DriveBackend, DriveLimiter, DriveSettings, SimBackend};
use taut::kinematics::structure_matrix;
use taut::msg::{Command, DriveFeedback, DriveState, Header, NodeState};
use taut::node::{now_ns, CommandTracker, NodeBuilder, Wake};
use taut::robot::Robot;
use taut::tension::{TensionSettings, TensionSolver};
use taut::topics;

#[derive(Parser, Debug)]
#[command(
    about = "Drive I/O: clamps, rate-limits and watches setpoints, then commands the drives."
)]
struct Args {
    /// Robot file (TOML); default: the built-in lab robot.
    #[arg(long)]
    robot: Option<PathBuf>,
    /// Control rate, Hz.
    #[arg(long, default_value_t = 1000.0)]
    rate: f64,
    /// Lockstep mode: no deadline-miss counting; the watchdog waits at least 1 s.
    #[arg(long)]
    lockstep: bool,
    /// Fastest setpoint change, N/s.
    #[arg(long, default_value_t = 2000.0)]
    rate_limit: f64,
    /// Watchdog: periods without a setpoint before the safe state.
    #[arg(long, default_value_t = 10)]
    watchdog_periods: u32,
}

fn main() -> Result<()> {
    let args = Args::parse();
    if !(args.rate.is_finite() && args.rate > 0.0) {
        bail!("--rate must be finite and > 0 Hz, got {}", args.rate);
    }
    let robot = match &args.robot {
        Some(p) => Robot::load(p).context("loading the robot")?,
        None => Robot::lab_default().context("the built-in robot")?,
    };
    let mut s = DriveSettings::from_robot(&robot, args.rate);
    s.rate_limit_n_per_s = args.rate_limit;
    s.watchdog_ns = (f64::from(args.watchdog_periods) * s.period_s * 1e9) as u64;
    if args.lockstep {
        s.watchdog_ns = s.watchdog_ns.max(1_000_000_000);
    }
    s.validate("driveio command line")
        .context("driveio settings")?;
    let n = robot.n_cables();
    let mut solver = TensionSolver::new(n, TensionSettings::from_robot(&robot))
        .map_err(|e| anyhow::anyhow!("tension solver: {e}"))?;
    let hold = solver.solve(
        &structure_matrix(&robot, &robot.home_m),
        &robot.gravity_load(),
    );
    let mut limiter = DriveLimiter::new(s, &hold.tension_n[..n], now_ns());

    let node = NodeBuilder::new("driveio")
        .create()
        .context("starting the node")?;
    let tension = node.subscriber(&topics::TENSION)?;
    let system = node.subscriber(&topics::SYSTEM_COMMAND)?;
    let feedback = node.publisher(&topics::DRIVE_FEEDBACK)?;
    let mut backend = SimBackend {
        command: node.publisher(&topics::DRIVE_COMMAND)?,
        sensors: node.subscriber(&topics::SIM_SENSORS)?,
    };
    let ws = node.waitset()?;
    let mut waiter = node.waiter(&ws, &[&tension, &system])?;
    let mut cmds = CommandTracker::default();
    let period_ns = (s.period_s * 1e9) as u64;
    let mut last_header = Header::default();
    node.set_state(NodeState::Ready);
    loop {
        let timeout = Duration::from_nanos(limiter.watchdog_remaining_ns(now_ns()));
        if waiter.wait(timeout)? == Wake::Shutdown {
            break;
        }
        if cmds.update(&system)? {
            if let Some(c) = cmds.latest {
                limiter.on_command(&c);
            }
            if cmds.command() == Some(Command::Shutdown) {
                break;
            }
        }
        while let Some(sp) = tension.receive()? {
            let now = now_ns();
            if !args.lockstep && now.saturating_sub(sp.header.t_meas_ns) > period_ns {
                node.add_deadline_misses(1);
            }
            if limiter.on_setpoint(&sp, now).is_err() {
                node.add_rejected(1);
            }
            last_header = Header {
                tick: sp.header.tick,
                t_meas_ns: sp.header.t_meas_ns,
                ..Header::default()
            };
            backend.command(&limiter.command(last_header))?;
            node.add_ticks(1);
        }
        if limiter.check_watchdog(now_ns()) {
            // Safe state at once, not at the next setpoint.
            backend.command(&limiter.command(last_header))?;
        }
        node.set_state(match limiter.state() {
            DriveState::Armed => NodeState::Running,
            DriveState::Safe => NodeState::Ready,
            DriveState::Fault => NodeState::Fault,
        });
        if let Some(f) = backend.feedback()? {
            let fb = DriveFeedback {
                header: Header {
                    tick: f.header.tick,
                    t_meas_ns: f.header.t_meas_ns,
                    ..Header::default()
                },
                n_cables: f.n_cables,
                state: limiter.state() as u32,
                tension_n: f.tension_n,
                cable_length_m: f.cable_length_m,
                clamped_total: limiter.clamped(),
                deadline_misses: node.deadline_misses(),
            };
            feedback.publish(fb)?;
        }
    }
    node.set_state(NodeState::Stopping);
    node.heartbeat()?;
    Ok(())
}
