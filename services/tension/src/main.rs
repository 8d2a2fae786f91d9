//! taut-tension: cable tensions for the active controller's wrench.
//!
//! Woken by `wrench/a`, `wrench/b` and `pose`. The active slot comes from
//! `system/command` (slot a before any command); only an Active command from that slot is
//! followed: J at `cmd.jacobian_position_m`, `TensionSolver::solve`, published on
//! `tension` with the command's tick/t_meas. Hold (FAULTS 1, [`hold::HoldGate`]): when 3
//! ticks pass without an active command (its controller is late, dead, in standby, or
//! absent), or 3 periods after a pose that got none, the tensions are gravity
//! compensation at the newest pose, status Hold, and every later pose is held at once
//! until an active command is followed again. Commands are read before poses, and every
//! pose is looked at in order, so the count is in ticks whatever the scheduling.

mod hold;

use anyhow::{Context, Result};
use clap::Parser;
use std::time::Duration;
use taut::kinematics::fill_structure_matrix;
use taut::mocap::TrackingWatch;
use taut::msg::{Command, ControllerMode, Header, NodeState, TensionSetpoint, TensionStatus};
use taut::node::{now_ns, CommandTracker, NodeBuilder, Wake};
use taut::service::CommonArgs;
use taut::tension::{TensionSettings, TensionSolution, TensionSolver};
use taut::topics;

#[derive(Parser, Debug)]
#[command(
    about = "Tension distribution: wrench command to cable tensions, gravity hold when stale."
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn setpoint(sol: &TensionSolution, header: Header, controller_id: u64) -> TensionSetpoint {
    TensionSetpoint {
        header: header.downstream(),
        controller_id,
        n_cables: sol.n_cables as u32,
        status: sol.status as u32,
        tension_n: sol.tension_n,
        residual_n: sol.residual_n,
        solve_time_us: sol.solve_time_us,
    }
}

fn main() -> Result<()> {
    let args = Args::parse();
    let robot = args.common.robot()?;
    let mut solver = TensionSolver::new(robot.n_cables(), TensionSettings::from_robot(&robot))
        .map_err(|e| anyhow::anyhow!("tension solver: {e}"))?;
    let period_ns = args.common.period_ns();
    // Lockstep: ticks advance only when commands arrive, so only time can tell a dead
    // controller; 1 s (as driveio's lockstep watchdog) so a busy machine never holds a
    // healthy one and lockstep stays deterministic.
    let stale_ns = if args.common.lockstep {
        period_ns.saturating_mul(3).max(1_000_000_000)
    } else {
        period_ns.saturating_mul(3)
    };

    let node = NodeBuilder::new("tension")
        .create()
        .context("starting the node")?;
    let wrench = [
        node.subscriber(&topics::WRENCH_A)?,
        node.subscriber(&topics::WRENCH_B)?,
    ];
    let pose = node.subscriber(&topics::POSE)?;
    let system = node.subscriber(&topics::SYSTEM_COMMAND)?;
    let out = node.publisher(&topics::TENSION)?;
    let ws = node.waitset()?;
    let mut waiter = node.waiter(&ws, &[&wrench[0], &wrench[1], &pose, &system])?;
    let mut cmds = CommandTracker::default();
    let mut gate = hold::HoldGate::new(3, stale_ns);
    let mut tracking = TrackingWatch::new(args.common.rate);
    // The structure matrix, reused every tick (no allocation on the control path).
    let mut j = nalgebra::Matrix3xX::zeros(robot.n_cables());
    node.set_state(NodeState::Ready);
    loop {
        let timeout = Duration::from_nanos(gate.timeout_ns(now_ns(), 1_000_000_000));
        if waiter.wait(timeout)? == Wake::Shutdown {
            break;
        }
        if cmds.update(&system)? {
            match cmds.command() {
                Some(Command::Shutdown) => break,
                // Only the operator clears a latched loss of tracking.
                Some(Command::Arm) => tracking.rearm(),
                _ => {}
            }
        }
        let active = cmds.latest.map_or(0, |c| c.active_slot as usize).min(1);
        let _ = wrench[1 - active].latest()?; // the other slot is not followed
        while let Some(c) = wrench[active].receive()? {
            // Lost tracking latched: hold (the gate holds every tick without a command).
            let lost = tracking.latched();
            if lost || c.mode != ControllerMode::Active as u32 || !gate.accepts(c.header.tick) {
                continue;
            }
            let w = [c.wrench_n[0], c.wrench_n[1], c.wrench_n[2]].into();
            fill_structure_matrix(&robot, &c.jacobian_position_m.into(), &mut j);
            let sol = solver.solve(&j, &w);
            out.publish(setpoint(&sol, c.header, c.controller_id))?;
            gate.followed(c.header.tick);
            node.add_ticks(1);
            node.set_state(NodeState::Running);
        }
        loop {
            let p = pose.receive()?;
            if let Some(p) = p {
                tracking.on_pose(&p);
                gate.on_pose(p, now_ns());
            }
            if let Some(at) = gate.due(now_ns()) {
                // Hold: gravity compensation at the newest pose.
                fill_structure_matrix(&robot, &at.position_m.into(), &mut j);
                let mut sol = solver.solve(&j, &robot.gravity_load());
                sol.status = TensionStatus::Hold;
                out.publish(setpoint(&sol, at.header, 0))?;
                gate.held(at.header.tick);
                node.set_state(NodeState::Holding);
            }
            if p.is_none() {
                break;
            }
        }
    }
    node.set_state(NodeState::Stopping);
    node.heartbeat()?;
    Ok(())
}
