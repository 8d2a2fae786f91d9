//! taut-planner: publishes the reference x_d, ẋ_d, ẍ_d one tick ahead.
//!
//! Before any motion the whole path is checked with `trajectory::check_feasible`; an
//! infeasible path is refused (exit non-zero, naming the first offending point and why:
//! FAULTS 13). Woken by `pose`: on pose tick k it publishes the reference for tick k+1
//! (and, for the very first pose, also for k), so the controller finds it waiting.
//! Phases: Waiting (hold the start) until Arm; Running with t = (k − k_arm)·dt, so lockstep
//! is deterministic; Finished (hold the last point); Stopped on Stop (hold where stopped).

use anyhow::{bail, Context, Result};
use clap::Parser;
use std::path::PathBuf;
use std::time::Duration;
use taut::msg::{Command, NodeState, PlanPhase, Reference};
use taut::node::{CommandTracker, NodeBuilder, Wake};
use taut::robot::Robot;
use taut::topics;
use taut::trajectory::{check_feasible, Trajectory};

#[derive(Parser, Debug)]
#[command(
    about = "Trajectory planner: checks the whole path, then publishes the reference per tick."
)]
struct Args {
    /// Robot file (TOML); default: the built-in lab robot.
    #[arg(long)]
    robot: Option<PathBuf>,
    /// Tick rate, Hz (t_traj advances by 1/rate per tick).
    #[arg(long, default_value_t = 1000.0)]
    rate: f64,
    /// Lockstep mode (accepted for a uniform command line; the planner is tick driven).
    #[arg(long)]
    lockstep: bool,
    /// Trajectory preset name or TOML file.
    #[arg(long, default_value = "spiral-sim")]
    trajectory: String,
}

/// Where the plan is, per tick.
struct Plan {
    traj: Trajectory,
    dt_s: f64,
    k_arm: Option<u64>,
    stopped_at_s: Option<f64>,
}

impl Plan {
    fn reference(&self, k: u64) -> Reference {
        let dur = self.traj.duration_s();
        let (t, phase) = match (self.k_arm, self.stopped_at_s) {
            (_, Some(ts)) => (ts, PlanPhase::Stopped),
            (None, None) => (0.0, PlanPhase::Waiting),
            (Some(ka), None) => {
                let t = k.saturating_sub(ka) as f64 * self.dt_s;
                if t >= dur {
                    (dur, PlanPhase::Finished)
                } else {
                    (t, PlanPhase::Running)
                }
            }
        };
        let p = self.traj.sample(t);
        let mut r = Reference {
            position_m: p.position.into(),
            velocity_mps: p.velocity.into(),
            acceleration_mps2: p.acceleration.into(),
            t_traj_s: t,
            duration_s: dur,
            phase: phase as u32,
            ..Reference::default()
        };
        if phase != PlanPhase::Running {
            // Holding: no feed-forward motion.
            r.velocity_mps = [0.0; 3];
            r.acceleration_mps2 = [0.0; 3];
        }
        r.header.tick = k;
        r
    }

    /// Follows the operator: Arm starts at tick `next`, Stop freezes where it is.
    fn on_command(&mut self, c: Option<Command>, next: u64) {
        match c {
            Some(Command::Arm) if self.k_arm.is_none() => self.k_arm = Some(next),
            Some(Command::Stop) if self.stopped_at_s.is_none() => {
                self.stopped_at_s = Some(self.reference(next).t_traj_s)
            }
            _ => {}
        }
    }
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
    let traj = Trajectory::from_arg(&args.trajectory, &robot).context("loading the trajectory")?;
    let dt_s = 1.0 / args.rate;
    check_feasible(&robot, &traj, dt_s).context("refusing the trajectory before any motion")?;
    let mut plan = Plan {
        traj,
        dt_s,
        k_arm: None,
        stopped_at_s: None,
    };

    let node = NodeBuilder::new("planner")
        .create()
        .context("starting the node")?;
    let pose = node.subscriber(&topics::POSE)?;
    let system = node.subscriber(&topics::SYSTEM_COMMAND)?;
    let reference = node.publisher(&topics::REFERENCE)?;
    let ws = node.waitset()?;
    let mut waiter = node.waiter(&ws, &[&pose, &system])?;
    let mut cmds = CommandTracker::default();
    let mut last_sent: Option<u64> = None;
    node.set_state(NodeState::Ready);
    loop {
        if waiter.wait(Duration::from_secs(1))? == Wake::Shutdown {
            break;
        }
        cmds.update(&system)?;
        if cmds.command() == Some(Command::Shutdown) {
            break;
        }
        while let Some(p) = pose.receive()? {
            let k = p.header.tick;
            plan.on_command(cmds.command(), k + 1);
            let first = if last_sent.is_none() { k } else { k + 1 };
            for tick in first..=k + 1 {
                if last_sent.is_some_and(|s| tick <= s) {
                    continue;
                }
                let mut r = plan.reference(tick);
                r.header.t_meas_ns = p.header.t_meas_ns;
                reference.publish(r)?;
                last_sent = Some(tick);
            }
            node.add_ticks(1);
            node.set_state(match plan.reference(k + 1).phase {
                x if x == PlanPhase::Running as u32 => NodeState::Running,
                _ => NodeState::Holding,
            });
        }
    }
    node.set_state(NodeState::Stopping);
    node.heartbeat()?;
    Ok(())
}
