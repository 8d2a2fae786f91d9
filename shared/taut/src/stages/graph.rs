//! The process graph: what each stage reads and writes, declared once.
//!
//! Each function gives a stage's ports as topics of the table (no transport); the inputs
//! on the camera → drive path that make a stage produce for the next one are its
//! triggers (`Ports::trigger`: the controller's pose, tension's wrench, driveio's
//! setpoint), which the low-latency wake pre-wakes for. A service
//! hands them to [`taut_runtime::exec::run`] (its own process), a group to one
//! [`taut_runtime::exec::Set`], and `taut sim` to one set run in process
//! ([`crate::simulate`]): the same wiring everywhere.
//!
//! ```text
//! sim ──camera──▶ mocap ──pose──▶ planner ──reference──▶ controller ──wrench/a|b──▶ tension
//!                       └──pose──▶ controller, tension
//! tension ──tension──▶ driveio ──drive/command──▶ sim
//! sim ──sim/sensors──▶ driveio ──drive/feedback──▶ mocap (unwoken), logger, view
//! mocap ──mocap/fk──▶ (logger, status)
//! ```

use super::controller::ControllerIn;
use super::driveio::{DriveIn, DriveOut};
use super::mocap::{MocapIn, MocapOut};
use super::planner::PlannerIn;
use super::sim::SimOut;
use super::tension::TensionIn;
use taut_core::msg::{DriveCommand, Reference, Slot, TensionSetpoint, WrenchCommand};
use taut_core::topics;
use taut_runtime::exec::Ports;

/// The sim: takes `drive/command`; publishes its camera on `camera` (`camera_topic`) or
/// announces where it serves it over VRPN (`sim/camera-server`), and `sim/sensors`,
/// `sim/truth`.
pub fn sim(camera_topic: bool) -> Ports<DriveCommand, SimOut> {
    let ports = Ports::new().input(&topics::DRIVE_COMMAND, |c| c);
    let ports = if camera_topic {
        ports.output(&topics::CAMERA, |o| match o {
            SimOut::Camera(c) => Some(*c),
            _ => None,
        })
    } else {
        ports.output(&topics::CAMERA_SERVER, |o| match o {
            SimOut::CameraServer(c) => Some(*c),
            _ => None,
        })
    };
    ports
        .output(&topics::SIM_SENSORS, |o| match o {
            SimOut::Sensors(s) => Some(*s),
            _ => None,
        })
        .output(&topics::SIM_TRUTH, |o| match o {
            SimOut::Truth(t) => Some(*t),
            _ => None,
        })
}

/// mocap: reads `camera` (`camera_topic`: a sim that publishes its camera) or publishes
/// there every frame its own source delivered; reads `drive/feedback` without being
/// woken by it (the lengths of its forward kinematics, newest wins); publishes `pose`,
/// `mocap/stats` and `mocap/fk`.
pub fn mocap(camera_topic: bool) -> Ports<MocapIn, MocapOut> {
    let ports = if camera_topic {
        Ports::new().input(&topics::CAMERA, MocapIn::Frame)
    } else {
        Ports::new().output(&topics::CAMERA, |o| match o {
            MocapOut::Camera(c) => Some(*c),
            _ => None,
        })
    };
    ports
        .input_unwoken(&topics::DRIVE_FEEDBACK, MocapIn::Feedback)
        .output(&topics::POSE, |o| match o {
            MocapOut::Pose(p) => Some(*p),
            _ => None,
        })
        .output(&topics::MOCAP_STATS, |o| match o {
            MocapOut::Stats(s) => Some(**s),
            _ => None,
        })
        .output(&topics::MOCAP_FK, |o| match o {
            MocapOut::Fk(c) => Some(**c),
            _ => None,
        })
}

/// The planner: reads `pose` and `planner/goal` (pose first: a goal of the same tick
/// reaches it after the pose); publishes `reference`.
pub fn planner() -> Ports<PlannerIn, Reference> {
    Ports::new()
        .input(&topics::POSE, PlannerIn::Pose)
        .input(&topics::PLANNER_GOAL, PlannerIn::Goal)
        .output(&topics::REFERENCE, |r| Some(*r))
}

/// A controller in `slot`: reads `reference` and `pose`, and the other slot's commands
/// when it takes over from it (`follows`: the active one is never woken by its shadow);
/// publishes its slot's `wrench/*`.
pub fn controller(slot: Slot, follows: bool) -> Ports<ControllerIn, WrenchCommand> {
    let ports = Ports::new()
        .input(&topics::REFERENCE, ControllerIn::Reference)
        .trigger(&topics::POSE, ControllerIn::Pose);
    let ports = if follows {
        ports.input(&topics::wrench(slot.other()), ControllerIn::Other)
    } else {
        ports
    };
    ports.output(&topics::wrench(slot), |c| Some(*c))
}

/// Tension: reads both `wrench/*` slots and `pose` (commands before poses: for one tick,
/// a command is followed before its pose is held); publishes `tension`.
pub fn tension() -> Ports<TensionIn, TensionSetpoint> {
    Ports::new()
        .trigger(&topics::WRENCH_A, |w| TensionIn::Wrench(Slot::A, w))
        .trigger(&topics::WRENCH_B, |w| TensionIn::Wrench(Slot::B, w))
        .input(&topics::POSE, TensionIn::Pose)
        .output(&topics::TENSION, |s| Some(*s))
}

/// driveio: reads `tension`, and `sim/sensors` when its drives are the simulator's
/// topics (`sensors_on_topic`; over ADS the measurements come with each tick's sum-read);
/// publishes `drive/command` and `drive/feedback`.
pub fn driveio(sensors_on_topic: bool) -> Ports<DriveIn, DriveOut> {
    let ports = Ports::new().trigger(&topics::TENSION, DriveIn::Setpoint);
    let ports = if sensors_on_topic {
        ports.input(&topics::SIM_SENSORS, DriveIn::Sensors)
    } else {
        ports
    };
    ports
        .output(&topics::DRIVE_COMMAND, |o| match o {
            DriveOut::Command(c) => Some(*c),
            DriveOut::Feedback(_) => None,
        })
        .output(&topics::DRIVE_FEEDBACK, |o| match o {
            DriveOut::Feedback(f) => Some(*f),
            DriveOut::Command(_) => None,
        })
}
