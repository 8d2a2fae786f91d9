//! What each service builds from its typed command line ([`crate::args`]) before its
//! loop runs: its stage and its ports ([`crate::stages::graph`]), named as it beats on
//! `health`. A service hands the one it built to [`crate::exec::run`] (a process of its
//! own); taut-group builds several the same way and runs them in one
//! [`crate::exec::Set`] ([`group`]), so a stage is the same whether it runs alone or in a
//! group.

mod controller;
mod driveio;
pub mod group;

pub use controller::{controller, start_faults};
pub use driveio::{driveio, CONNECT_WITHIN};

use crate::args::{PlannerArgs, TensionArgs};
use crate::stages::graph;
use crate::stages::planner::PlannerStage;
use crate::stages::tension::TensionStage;
use anyhow::{Context, Result};
use taut_domain::trajectory::{check_feasible_with, CheckSettings, Trajectory};
use taut_runtime::exec::Ports;
use taut_runtime::stage::Stage;

/// A stage built from its command line, with its ports and the name it beats under.
pub struct Built<S: Stage> {
    /// Its node name on `health` (`controller-a`, `tension`, ...).
    pub name: String,
    pub stage: S,
    pub ports: Ports<S::In, S::Out>,
}

/// The planner: the whole path checked first (an infeasible one is refused, naming the
/// first offending point and why: FAULTS 13).
pub fn planner(a: &PlannerArgs) -> Result<Built<PlannerStage>> {
    let robot = a.common.robot()?;
    let traj = Trajectory::from_arg(&a.trajectory, &robot).context("loading the trajectory")?;
    let dt_s = a.common.dt_s();
    let ws = CheckSettings::with_margin(a.workspace_margin_n)
        .map_err(|why| anyhow::anyhow!("--workspace-margin-n: {why}"))?;
    check_feasible_with(&robot, &traj, dt_s, &ws)
        .context("refusing the trajectory before any motion")?;
    Ok(Built {
        name: "planner".into(),
        stage: PlannerStage::new(traj, robot, dt_s).with_check(ws),
        ports: graph::planner(),
    })
}

/// Tension.
pub fn tension(a: &TensionArgs) -> Result<Built<TensionStage>> {
    let robot = a.common.robot()?;
    let c = &a.common;
    Ok(Built {
        name: "tension".into(),
        stage: TensionStage::new(robot, c.rate, c.lockstep)?,
        ports: graph::tension(),
    })
}
