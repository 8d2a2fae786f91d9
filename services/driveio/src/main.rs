//! taut-driveio: the last, independent check before the drives.
//!
//! Woken by `tension`. Every setpoint is clamped to [f_min, f_max], rate-limited and
//! checked for NaN by [`DriveLimiter`] without trusting upstream; a setpoint published
//! more than one period after its measurement counts as a deadline miss. Watchdog: no
//! setpoint within `--watchdog-periods` while armed → safe state (hold the last output)
//! and a latched fault; only an operator Arm with a new epoch re-arms. Before Arm the
//! drives hold the gravity-hold tensions at home. The drives are a [`DriveBackend`]
//! (the sim's topics today); `drive/feedback` reports them.

use anyhow::{Context, Result};
use clap::Parser;
use std::time::Duration;
use taut::drive::{DriveBackend, DriveLimiter, DriveSettings, SimBackend};
use taut::kinematics::structure_matrix;
use taut::msg::{Command, DriveFeedback, DriveState, Header, NodeState};
use taut::node::{now_ns, CommandTracker, NodeBuilder, Wake};
use taut::service::CommonArgs;
use taut::tension::{TensionSettings, TensionSolver};
use taut::topics;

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
    /// Watchdog: periods without a setpoint before the safe state and a latched fault.
    /// Default 50 (50 ms at 1 kHz): long enough for the scheduling spikes of a shared,
    /// non-real-time machine (10 ms seen), short enough that the platform, holding its
    /// last tensions meanwhile, barely moves.
    #[arg(long, default_value_t = 50)]
    watchdog_periods: u32,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let robot = args.common.robot()?;
    let mut s = DriveSettings::from_robot(&robot, args.common.rate);
    s.rate_limit_n_per_s = args.rate_limit;
    s.watchdog_ns = (f64::from(args.watchdog_periods) * s.period_s * 1e9) as u64;
    if args.common.lockstep {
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
            if !args.common.lockstep && now.saturating_sub(sp.header.t_meas_ns) > period_ns {
                node.add_deadline_misses(1);
            }
            if limiter.on_setpoint(&sp, now).is_err() {
                node.add_rejected(1);
            }
            last_header = sp.header.downstream();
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
                header: f.header.downstream(),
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
