//! `taut sim`: the process set's own stages, run in one thread in lockstep.
//!
//! [`run`] builds the sim, mocap, planner, controller, tension and driveio stages as
//! their services build them, wires them with the process graph of
//! [`crate::stages::graph`], adds a stage that reads the run's results off the topics
//! (what the logger and `taut report` do for a process set), and runs the set with
//! [`taut_runtime::exec::Set::run_inproc`]: the same stages, the same turn, on a
//! simulated clock. So `taut sim` and `taut up --lockstep` agree by construction; the
//! only thing replaced is the transport (and the camera goes over the `camera` topic
//! instead of a VRPN socket, which carries the same numbers).
//!
//! The run ends a few ticks after the trajectory's reference turns Finished (its last
//! Running tick's samples are all in by then), or at the first fault a stage latches,
//! which the set relays as the launcher would (FAULTS 21): the figures cover what ran
//! before it.
//!
//! A library call with a report struct, so a gain search (`taut tune`, later) can run it
//! hundreds of times.

use serde::Serialize;
use taut_core::msg::{
    DriveFeedback, FkCheck, PlanPhase, Pose, Reference, Slot, TensionSetpoint, Truth,
};
use taut_core::timing;
use taut_core::topics;
use taut_domain::control::{Controller, Gains, LawKind, VelocitySource};
use taut_domain::limiter::DriveSettings;
use taut_domain::plant::World;
use taut_domain::robot::Robot;
use taut_domain::trajectory::Trajectory;
use taut_io::camera::transform::FrameTransform;
use taut_io::drive::SimTopics;
use taut_io::mocap::ValidatorSettings;
use taut_log::results::{Angles, Axes, MinMax, Results, ResultsBuilder};
use taut_runtime::exec::{InprocEnd, Ports, RunError, Set};
use taut_runtime::stage::{Clock, Context, Stage, StageError};

use crate::stages::controller::ControllerStage;
use crate::stages::driveio::{home_limiter, DriveioStage};
use crate::stages::graph;
use crate::stages::mocap::fk::{self, FkSetup};
use crate::stages::mocap::{MocapSettings, MocapStage, Watch};
use crate::stages::planner::PlannerStage;
use crate::stages::sim::camera::SimCamera;
use crate::stages::sim::{SimOptions, SimStage};
use crate::stages::tension::TensionStage;
use taut_domain::fk::FkSettings;

/// The tick the set is armed at: the sim publishes frame 0 at start, then idles; the
/// planner publishes one tick ahead, so a command for tick 1 would reach it after it had
/// sent that tick's reference. The launcher keeps the same lead
/// (`timing::command_lead_ticks`, never fewer than 2).
pub const ARM_TICK: u64 = 2;

/// Ticks the run goes on after the reference turns Finished, so every sample of its last
/// Running tick is in (the planner publishes one tick ahead).
const END_AFTER_TICKS: u64 = 3;

/// One closed-loop run.
#[derive(Debug, Clone)]
pub struct RunSetup {
    pub law: LawKind,
    /// Gains fitted to this loop (`Gains::for_loop`).
    pub gains: Gains,
    pub trajectory: Trajectory,
    /// Control rate, Hz (default 1000; the paper: 40 in simulation, 25 on hardware).
    pub rate_hz: f64,
    /// The world: the true plant, the law's velocity source and measurement latency.
    pub world: World,
}

impl RunSetup {
    /// A run of `law` in `world`.
    pub fn new(
        law: LawKind,
        gains: Gains,
        trajectory: Trajectory,
        rate_hz: f64,
        world: &World,
    ) -> Self {
        Self {
            law,
            gains,
            trajectory,
            rate_hz,
            world: world.clone(),
        }
    }
}

/// A fault a stage latched, which ended the run (FAULTS 21).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimFault {
    /// The stage (the process of the set) that latched it, e.g. `tension`, `driveio`.
    pub node: String,
    /// The tick at which it latched, counted from the Arm.
    pub tick: u64,
    /// Its time after the Arm, s.
    pub t_s: f64,
    /// What latched, in a person's words.
    pub reason: String,
}

impl std::fmt::Display for SimFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "`{}` latched a fault {:.3} s after the Arm (tick {}): {}",
            self.node, self.t_s, self.tick, self.reason
        )
    }
}

/// The result of a run: the paper's Table I, and what went on underneath.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunReport {
    pub law: String,
    pub trajectory: String,
    pub world: String,
    /// `observer` or `measured`.
    pub velocity_source: String,
    pub rate_hz: f64,
    /// Running ticks.
    pub ticks: u64,
    /// Trajectory time covered, s.
    pub duration_s: f64,
    /// RMSE of x_d − x_measured per axis, mm.
    pub rmse_mm: Axes,
    /// RMSE of x_d − x_true per axis, mm.
    pub rmse_truth_mm: Axes,
    /// Largest |x_d − x_true| per axis, mm.
    pub max_error_truth_mm: Axes,
    /// RMSE of the rotation error R_dᵀ R_measured per angle (α, β, γ of
    /// R = Rz(γ) Ry(β) Rx(α)), degrees.
    pub rmse_rot_deg: Angles,
    /// RMSE of R_dᵀ R_true per angle, degrees.
    pub rmse_rot_truth_deg: Angles,
    /// Largest |angle of R_dᵀ R_true| per angle, degrees.
    pub max_error_rot_truth_deg: Angles,
    /// Per drive that winds two cables (a parallel pair), the RMS over the run of its
    /// first cable's true tension minus its second's, N (the paper's Fig. 6).
    pub pair_tension_diff_rms_n: Vec<f64>,
    /// Tension setpoints, N.
    pub tension_n: MinMax,
    /// Tensions the force sensors measured, N.
    pub measured_tension_n: MinMax,
    /// Setpoints that are not the QP's optimum nor a hold.
    pub fallbacks: u64,
    /// Of those, clamped to the bounds (J f ≠ w).
    pub saturated: u64,
    /// Of those, infeasible.
    pub infeasible: u64,
    /// Largest wrench residual ‖J f − w‖, N.
    pub max_residual_n: f64,
    /// Setpoints the drive limiter clamped or rate-limited.
    pub drive_limited: u64,
    /// Chattering: RMS over ticks and cables of the setpoints' tick-to-tick change, N.
    pub setpoint_step_rms_n: f64,
    /// Tension solve time over the run, µs (wall time).
    pub solve_time_us_p50: f64,
    pub solve_time_us_p99: f64,
    /// The fault that ended the run early; `None`: a clean run.
    pub fault: Option<SimFault>,
    /// The results as `taut up` and `taut report` compute them.
    #[serde(skip)]
    pub results: Results,
}

/// What the results stage reads.
#[derive(Debug, Clone, Copy)]
#[allow(clippy::large_enum_variant)]
enum Taken {
    Reference(Reference),
    Pose(Pose),
    Truth(Truth),
    Setpoint(TensionSetpoint),
    Feedback(DriveFeedback),
    Fk(FkCheck),
}

/// Reads the run's results off the topics, and ends the run after the trajectory.
struct ResultsStage {
    builder: ResultsBuilder,
    running: bool,
    finished_at: Option<u64>,
}

impl Stage for ResultsStage {
    type In = Taken;
    type Out = ();

    fn step(&mut self, input: Taken, cx: &mut Context<()>) -> Result<(), StageError> {
        match input {
            Taken::Reference(r) => {
                self.builder.reference(&r);
                match r.phase() {
                    Ok(PlanPhase::Running) => self.running = true,
                    Ok(PlanPhase::Finished) if self.running => {
                        let at = *self.finished_at.get_or_insert(r.header.tick);
                        if r.header.tick >= at + END_AFTER_TICKS {
                            cx.request_shutdown();
                        }
                    }
                    _ => {}
                }
            }
            Taken::Pose(p) => self.builder.pose(&p),
            Taken::Truth(t) => self.builder.truth(&t),
            Taken::Setpoint(s) => self.builder.setpoint(&s),
            Taken::Feedback(f) => self.builder.feedback(&f),
            Taken::Fk(c) => self.builder.fk_check(&c),
        }
        Ok(())
    }
}

fn results_ports() -> Ports<Taken, ()> {
    Ports::new()
        .input(&topics::REFERENCE, Taken::Reference)
        .input(&topics::POSE, Taken::Pose)
        .input(&topics::SIM_TRUTH, Taken::Truth)
        .input(&topics::TENSION, Taken::Setpoint)
        .input(&topics::DRIVE_FEEDBACK, Taken::Feedback)
        .input(&topics::MOCAP_FK, Taken::Fk)
}

fn failed(what: &str, e: impl std::fmt::Display) -> RunError {
    RunError::Stage(StageError::Failed(format!("{what}: {e}")))
}

/// The stages of the set, built as their services build them.
struct Stages {
    sim: SimStage,
    mocap: MocapStage,
    planner: PlannerStage,
    controller: ControllerStage,
    tension: TensionStage,
    driveio: DriveioStage,
}

impl Stages {
    fn new(robot: &Robot, s: &RunSetup) -> Result<Self, RunError> {
        let rate = s.rate_hz;
        let measured = s.world.velocity == VelocitySource::Measured;
        let sim = SimStage::new(
            robot.clone(),
            s.world.plant,
            SimOptions {
                duration_s: None,
                blind_ticks: None,
            },
        )
        .with_camera(SimCamera::topic(rate, measured));
        let validator = ValidatorSettings::default();
        let mocap = MocapStage::new(
            MocapSettings {
                validator,
                transform: FrameTransform::identity(),
                rate_hz: rate,
                lockstep: true,
                watch: Watch::Armed,
            },
            None,
        )
        .with_fk(FkSetup {
            robot: robot.clone(),
            settings: FkSettings::default(),
            threshold_mm: fk::DEFAULT_THRESHOLD_MM,
            stretch: false,
        });
        let planner = PlannerStage::new(s.trajectory.clone(), robot.clone(), 1.0 / rate);
        let law = Controller::new(s.law, &s.gains, robot)
            .with_velocity_source(s.world.velocity)
            .with_measurement_delay(s.world.measurement_delay_at(rate));
        let controller = ControllerStage::new(law, Slot::A, 1);
        let tension = TensionStage::new(robot.clone(), rate, true)?;
        let mut d = DriveSettings::from_robot(robot, rate);
        d.watchdog_ns = timing::drive_watchdog_ns(rate, true);
        d.validate("taut sim")
            .map_err(|e| failed("driveio settings", e))?;
        let driveio = DriveioStage::with_backend(
            home_limiter(robot, d)?,
            Box::new(SimTopics),
            robot.f_min_n,
            robot.f_max_n,
        );
        Ok(Self {
            sim,
            mocap,
            planner,
            controller,
            tension,
            driveio,
        })
    }
}

/// Runs the closed loop of `setup` on `robot` (see the module docs).
pub fn run(robot: &Robot, setup: &RunSetup) -> Result<RunReport, RunError> {
    let mut st = Stages::new(robot, setup)?;
    let mut results = ResultsStage {
        builder: ResultsBuilder::new().with_pairs(cable_pairs(robot)),
        running: false,
        finished_at: None,
    };
    let clock = Clock {
        rate_hz: setup.rate_hz,
        lockstep: true,
        started_ns: 0,
    };
    let ended = Set::new(clock)
        .add("sim", &mut st.sim, graph::sim(true))
        .add("mocap", &mut st.mocap, graph::mocap(true))
        .add("planner", &mut st.planner, graph::planner())
        .add(
            "controller-a",
            &mut st.controller,
            graph::controller(Slot::A, false),
        )
        .add("tension", &mut st.tension, graph::tension())
        .add("driveio", &mut st.driveio, graph::driveio(true))
        .add("results", &mut results, results_ports())
        .absent(&topics::PLANNER_GOAL)
        .absent(&topics::WRENCH_B)
        .run_inproc(0, ARM_TICK)?;
    let dt = 1.0 / setup.rate_hz;
    let fault = match ended {
        InprocEnd::Fault { stage, fault } => {
            results.builder.fault_at(fault.tick);
            let tick = fault.tick.saturating_sub(ARM_TICK);
            Some(SimFault {
                node: stage,
                tick,
                t_s: tick as f64 * dt,
                reason: fault.kind.describe(fault.value),
            })
        }
        InprocEnd::Stage => None,
        InprocEnd::Quiet => {
            return Err(failed(
                "the in-process run",
                "ended with nothing left to do before the trajectory finished",
            ))
        }
    };
    Ok(report(setup, results.builder.finish(), fault))
}

/// The first two cables of each drive that winds several (a parallel pair).
pub fn cable_pairs(robot: &Robot) -> Vec<[usize; 2]> {
    robot
        .drive_cables
        .iter()
        .filter(|c| c.len() >= 2)
        .map(|c| [c[0], c[1]])
        .collect()
}

fn report(setup: &RunSetup, r: Results, fault: Option<SimFault>) -> RunReport {
    let zero = Axes {
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };
    let zero_rot = Angles {
        alpha: 0.0,
        beta: 0.0,
        gamma: 0.0,
    };
    let none = MinMax {
        min: f64::NAN,
        max: f64::NAN,
    };
    RunReport {
        law: setup.law.to_string(),
        trajectory: setup.trajectory.name().to_string(),
        world: setup.world.name.clone(),
        velocity_source: setup.world.velocity.to_string(),
        rate_hz: setup.rate_hz,
        ticks: r.ticks_running,
        duration_s: r.duration_s,
        rmse_mm: r.rmse_mm.unwrap_or(zero),
        rmse_truth_mm: r.rmse_truth_mm.unwrap_or(zero),
        max_error_truth_mm: r.max_abs_error_truth_mm.unwrap_or(zero),
        rmse_rot_deg: r.rmse_rot_deg.unwrap_or(zero_rot),
        rmse_rot_truth_deg: r.rmse_rot_truth_deg.unwrap_or(zero_rot),
        max_error_rot_truth_deg: r.max_abs_error_rot_truth_deg.unwrap_or(zero_rot),
        pair_tension_diff_rms_n: r.pair_tension_diff_rms_n.clone(),
        tension_n: r.tension_n.unwrap_or(none),
        measured_tension_n: r.tension_measured_n.unwrap_or(none),
        fallbacks: r.status.fallbacks(),
        saturated: r.status.saturated,
        infeasible: r.status.infeasible,
        max_residual_n: r.max_residual_n,
        drive_limited: r.drive_limited,
        setpoint_step_rms_n: r.setpoint_step_rms_n.unwrap_or(0.0),
        solve_time_us_p50: r.solve_time_us.map_or(0.0, |p| p.p50),
        solve_time_us_p99: r.solve_time_us.map_or(0.0, |p| p.p99),
        fault,
        results: r,
    }
}

#[cfg(test)]
mod tests;
