//! taut-planner: publishes the reference x_d, ẋ_d, ẍ_d one tick ahead.
//!
//! Before any motion the whole path is checked with `trajectory::check_feasible`; an
//! infeasible path is refused (exit non-zero, naming the first offending point and why:
//! FAULTS 13). Woken by `pose`: on pose tick k it publishes the reference for tick k+1
//! (and, for the very first pose, also for k), so the controller finds it waiting.
//! Phases: Waiting (hold the start) until Arm; Running with t = (k − k_arm)·dt, so lockstep
//! is deterministic; Finished: a controlled stop from the last point (the spirals end in
//! motion), then rest; Stopped on Stop: a controlled stop from wherever the reference was.

use anyhow::{Context, Result};
use clap::Parser;
use std::time::Duration;
use taut::mocap::TrackingWatch;
use taut::msg::{Command, NodeState, PlanPhase, Reference, SystemCommand};
use taut::node::{CommandTracker, NodeBuilder, Wake};
use taut::service::CommonArgs;
use taut::topics;
use taut::trajectory::{check_feasible, RefPoint, StopRamp, Trajectory, STOP_DECEL_MPS2};

#[derive(Parser, Debug)]
#[command(
    about = "Trajectory planner: checks the whole path, then publishes the reference per tick."
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Trajectory preset name or TOML file.
    #[arg(long, default_value = "spiral-sim")]
    trajectory: String,
}

/// Where the plan is, per tick.
struct Plan {
    traj: Trajectory,
    dt_s: f64,
    k_arm: Option<u64>,
    /// Operator stop: the tick it took effect and the controlled stop from there.
    stopped: Option<(u64, StopRamp)>,
    /// The controlled stop after the trajectory's end (it may end in motion).
    end_ramp: StopRamp,
}

impl Plan {
    fn reference(&self, k: u64) -> Reference {
        let dur = self.traj.duration_s();
        let (t, phase, p) = match (self.k_arm, self.stopped) {
            (_, Some((ks, ramp))) => {
                let tau = k.saturating_sub(ks) as f64 * self.dt_s;
                (self.stop_time(), PlanPhase::Stopped, ramp.sample(tau))
            }
            // Before Arm, and between Arm and its tick: hold the start.
            (None, None) => (
                0.0,
                PlanPhase::Waiting,
                RefPoint::rest(self.traj.sample(0.0).position),
            ),
            (Some(ka), None) if k < ka => (
                0.0,
                PlanPhase::Waiting,
                RefPoint::rest(self.traj.sample(0.0).position),
            ),
            (Some(ka), None) => {
                let t = k.saturating_sub(ka) as f64 * self.dt_s;
                if t >= dur {
                    (dur, PlanPhase::Finished, self.end_ramp.sample(t - dur))
                } else {
                    (t, PlanPhase::Running, self.traj.sample(t))
                }
            }
        };
        let mut r = Reference {
            position_m: p.position.into(),
            velocity_mps: p.velocity.into(),
            acceleration_mps2: p.acceleration.into(),
            t_traj_s: t,
            duration_s: dur,
            phase: phase as u32,
            ..Reference::default()
        };
        r.header.tick = k;
        r
    }

    /// Trajectory time at which the operator's stop took effect.
    fn stop_time(&self) -> f64 {
        match (self.k_arm, self.stopped) {
            (Some(ka), Some((ks, _))) => {
                (ks.saturating_sub(ka) as f64 * self.dt_s).min(self.traj.duration_s())
            }
            _ => 0.0,
        }
    }

    /// The reference the plan would give at tick `k` as a motion point.
    fn point(&self, k: u64) -> RefPoint {
        let r = self.reference(k);
        RefPoint {
            position: r.position_m.into(),
            velocity: r.velocity_mps.into(),
            acceleration: r.acceleration_mps2.into(),
        }
    }

    /// Holds at the measured pose `p` from tick `k` on, and ignores every later Arm.
    fn hold_at(&mut self, p: &taut::msg::Pose, k: u64) {
        self.k_arm = Some(0);
        let ramp = StopRamp::from(&RefPoint::rest(p.position_m.into()), STOP_DECEL_MPS2);
        self.stopped = Some((k, ramp));
    }

    /// Brings the reference to rest from tick `next` (once; later calls keep the first).
    fn stop(&mut self, next: u64) {
        if self.stopped.is_none() {
            let ramp = StopRamp::from(&self.point(next), STOP_DECEL_MPS2);
            self.stopped = Some((next, ramp));
        }
    }

    /// Follows the operator: Arm starts at tick `next`; Stop brings the reference to
    /// rest from wherever it is, with a controlled stop (no velocity step).
    fn on_command(&mut self, c: Option<SystemCommand>, next: u64) {
        match c.and_then(|c| Command::from_u32(c.command).map(|k| (k, c.at_tick))) {
            // The start tick is the operator's (the sim moves from that tick on too);
            // a late Arm starts at the next tick.
            Some((Command::Arm, at)) if self.k_arm.is_none() => self.k_arm = Some(at.max(next)),
            Some((Command::Stop, _)) => self.stop(next),
            _ => {}
        }
    }
}

fn main() -> Result<()> {
    let args = Args::parse();
    let robot = args.common.robot()?;
    let traj = Trajectory::from_arg(&args.trajectory, &robot).context("loading the trajectory")?;
    let dt_s = args.common.dt_s();
    check_feasible(&robot, &traj, dt_s).context("refusing the trajectory before any motion")?;
    let end_ramp = StopRamp::from(&traj.sample(traj.duration_s()), STOP_DECEL_MPS2);
    let mut plan = Plan {
        traj,
        dt_s,
        k_arm: None,
        stopped: None,
        end_ramp,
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
    let started_ns = taut::node::now_ns();
    let mut tracking = TrackingWatch::new(args.common.rate);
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
            let old_arm = cmds.latest.is_some_and(|c| {
                c.header.t_pub_ns < started_ns && c.command == Command::Arm as u32
            });
            if last_sent.is_none() && old_arm {
                // Restarted while the robot is armed: an Arm from before this process must not
                // start the path again (from t = 0, far from where the platform is). Hold
                // where the platform is; only a new run moves it.
                plan.hold_at(&p, k);
            }
            plan.on_command(cmds.latest, k + 1);
            if tracking.on_pose(&p) {
                plan.stop(k + 1); // lost tracking: controlled stop (FAULTS 8)
            }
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
