//! Message contracts: one `#[repr(C)]`, `Copy`, `ZeroCopySend` type per topic.
//!
//! Every type here is defined once and linked by every process. Each carries
//! an explicit, versioned iceoryx2 type name (`taut.<Type>.v<N>`): two
//! processes built from different layouts refuse to connect
//! (`IncompatibleTypes`) instead of reading garbage. Bump the version when a
//! layout changes.
//!
//! Every sample starts with the same [`Header`]. Units are in the field names
//! and are SI throughout.
//!
//! The topic names and their QoS live in [`crate::topics`]; this file holds
//! only the payloads.

use iceoryx2::prelude::ZeroCopySend;
use schemars::JsonSchema;
use serde::Serialize;

/// Most cables a sample can carry. The robot file may declare fewer; the
/// count travels in each sample (`n_cables`) and unused slots are zero.
pub const MAX_CABLES: usize = 8;

/// Length of the fixed node-name field in [`Health`].
pub const NAME_LEN: usize = 24;

/// The common header of every sample.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, JsonSchema)]
#[type_name("taut.Header.v1")]
#[repr(C)]
pub struct Header {
    /// Sequence number of this publisher: 0 for its first sample, +1 for each next one.
    pub seq: u64,
    /// Control tick this sample belongs to: the camera frame number that started the tick,
    /// carried unchanged down the chain.
    pub tick: u64,
    /// Monotonic time (CLOCK_MONOTONIC, ns) of the measurement that started this tick,
    /// carried unchanged down the chain. End-to-end latency is `t_pub_ns - t_meas_ns`.
    pub t_meas_ns: u64,
    /// Monotonic time (ns) at which this sample was published.
    pub t_pub_ns: u64,
}

impl Header {
    /// The header of a sample a downstream stage makes from this one: the same tick and
    /// measurement time (carried unchanged down the chain); `seq` and `t_pub_ns` are
    /// stamped when it is published.
    pub fn downstream(&self) -> Header {
        Header {
            tick: self.tick,
            t_meas_ns: self.t_meas_ns,
            ..Header::default()
        }
    }
}

/// `camera`: one frame of the camera stream, as the tracking system (or the sim) reports it.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, JsonSchema)]
#[type_name("taut.CameraFrame.v1")]
#[repr(C)]
pub struct CameraFrame {
    pub header: Header,
    /// Platform position in the frame coordinates, m.
    pub position_m: [f64; 3],
    /// Platform orientation as a unit quaternion, x, y, z, w.
    pub orientation_xyzw: [f64; 4],
    /// 1 when the tracker reports the body as tracked, 0 when tracking is lost.
    pub tracked: u32,
    pub _pad: u32,
}

/// Outcome of the mocap validity checks for one pose sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum PoseStatus {
    /// Passed every check.
    Valid = 0,
    /// Tracking lost or no fresh frame: the position is the last valid one.
    Stale = 1,
}

/// `pose`: the validated platform pose.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, JsonSchema)]
#[type_name("taut.Pose.v1")]
#[repr(C)]
pub struct Pose {
    pub header: Header,
    /// Platform position, m.
    pub position_m: [f64; 3],
    /// Platform orientation, unit quaternion x, y, z, w.
    pub orientation_xyzw: [f64; 4],
    /// [`PoseStatus`] as u32.
    pub status: u32,
    pub _pad: u32,
    /// Frames rejected so far (non-finite, jump, duplicate, out of order, stale).
    pub rejected_total: u64,
}

/// Phase of the planner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum PlanPhase {
    /// Holding at the start point, waiting to be armed.
    Waiting = 0,
    /// Moving along the trajectory.
    Running = 1,
    /// The trajectory has ended; holding its last point.
    Finished = 2,
    /// Stopped by an operator or a fault; holding where the stop happened.
    Stopped = 3,
}

/// `reference`: desired motion x_d, ẋ_d, ẍ_d for one tick.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, JsonSchema)]
#[type_name("taut.Reference.v1")]
#[repr(C)]
pub struct Reference {
    pub header: Header,
    /// Desired position x_d, m.
    pub position_m: [f64; 3],
    /// Desired velocity ẋ_d, m/s.
    pub velocity_mps: [f64; 3],
    /// Desired acceleration ẍ_d, m/s².
    pub acceleration_mps2: [f64; 3],
    /// Time along the trajectory, s.
    pub t_traj_s: f64,
    /// Duration of the whole trajectory, s.
    pub duration_s: f64,
    /// [`PlanPhase`] as u32.
    pub phase: u32,
    pub _pad: u32,
}

/// Which control law produced a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum LawId {
    SmcHt = 0,
    Pid = 1,
    Olc = 2,
    /// SMC-HT with an online payload and friction estimate (`control::dob`).
    SmcHtDob = 3,
}

/// Whether a controller's command is meant to drive the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum ControllerMode {
    /// Computing, but not selected to drive (just started, or shadowing).
    Standby = 0,
    /// Selected by the operator; tension follows this controller.
    Active = 1,
}

/// The internal state of a control law, enough to seed a second instance so
/// that it takes over without a jump in the commanded wrench
/// (`control::transfer`). Every law keeps the velocity observer and the last
/// tick's inputs running, whatever it uses, so any law can continue from any
/// other's state.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, JsonSchema)]
#[type_name("taut.LawState.v2")]
#[repr(C)]
pub struct LawState {
    /// Integral of the position error, m·s (PID).
    pub integral_ms: [f64; 3],
    /// Velocity-observer state: filtered position, m.
    pub filt_position_m: [f64; 3],
    /// Velocity-observer state: filtered velocity, m/s.
    pub filt_velocity_mps: [f64; 3],
    /// Velocity-observer state: filtered acceleration, m/s².
    pub filt_acceleration_mps2: [f64; 3],
    /// Last tick: the measured position the law used, m.
    pub last_measured_m: [f64; 3],
    /// Last tick: the velocity the law used (observer or measured, per the velocity source), m/s.
    pub last_velocity_mps: [f64; 3],
    /// Last tick: desired position x_d, m.
    pub last_ref_position_m: [f64; 3],
    /// Last tick: desired velocity ẋ_d, m/s.
    pub last_ref_velocity_mps: [f64; 3],
    /// Last tick: desired acceleration ẍ_d, m/s².
    pub last_ref_acceleration_mps2: [f64; 3],
    /// smc-ht-dob: estimated payload, the mass the model lacks, kg.
    pub est_mass_kg: f64,
    /// smc-ht-dob: estimated viscous friction per axis, N·s/m.
    pub est_viscous_ns_per_m: [f64; 3],
    /// smc-ht-dob: estimated Coulomb friction per axis, N.
    pub est_coulomb_n: [f64; 3],
    /// smc-ht-dob: estimated constant disturbance per axis, N.
    pub est_bias_n: [f64; 3],
    /// Bumpless transfer: the wrench offset taken over at the transfer, N (decays to 0).
    pub transfer_offset_n: [f64; 3],
    /// Bumpless transfer: time since the transfer, s.
    pub transfer_age_s: f64,
    /// 1 once the estimator has seen a first measurement.
    pub initialized: u32,
    pub _pad: u32,
}

/// `wrench/a`, `wrench/b`: a controller's wrench command and its internal state.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, JsonSchema)]
#[type_name("taut.WrenchCommand.v2")]
#[repr(C)]
pub struct WrenchCommand {
    pub header: Header,
    /// Id of the controller instance (unique per process start).
    pub controller_id: u64,
    /// [`LawId`] as u32.
    pub law: u32,
    /// [`ControllerMode`] as u32.
    pub mode: u32,
    /// Commanded wrench w the cables must apply: force x, y, z in N, then torque (unused in 3-DOF), N·m.
    pub wrench_n: [f64; 6],
    /// Position at which the structure matrix J is to be evaluated, m: the measured pose for
    /// closed-loop laws, the desired pose for open loop.
    pub jacobian_position_m: [f64; 3],
    /// Tracking error e = x_d − x, m.
    pub error_m: [f64; 3],
    /// Estimated platform velocity, m/s.
    pub velocity_est_mps: [f64; 3],
    /// Internal state after this tick.
    pub state: LawState,
}

/// Outcome of a tension solve, carried on every setpoint sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[repr(u32)]
pub enum TensionStatus {
    /// The QP optimum (either the analytic interior optimum or the active-set/solver optimum).
    Optimal = 0,
    /// The QP failed or would overrun; pseudoinverse solution (eq. 14), inside bounds.
    Fallback = 1,
    /// The fallback solution violated the bounds and was clamped: J f ≠ w.
    Saturated = 2,
    /// No tension inside the bounds realises the wrench; best clamped effort.
    Infeasible = 3,
    /// Holding gravity at the current pose (controller output stale or not selected).
    Hold = 4,
}

/// `tension`: cable tension setpoints.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, JsonSchema)]
#[type_name("taut.TensionSetpoint.v1")]
#[repr(C)]
pub struct TensionSetpoint {
    pub header: Header,
    /// Controller instance whose command this is (0 when holding).
    pub controller_id: u64,
    /// Number of cables in use.
    pub n_cables: u32,
    /// [`TensionStatus`] as u32.
    pub status: u32,
    /// Tension setpoint per cable, N.
    pub tension_n: [f64; MAX_CABLES],
    /// Wrench residual ‖J f − w‖, N.
    pub residual_n: f64,
    /// Time the solve took, µs.
    pub solve_time_us: f64,
}

/// State of the drive side.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum DriveState {
    /// Not armed: holding the safe tensions.
    Safe = 0,
    /// Following setpoints.
    Armed = 1,
    /// A fault is latched; safe state until an operator re-arms.
    Fault = 2,
}

/// `drive/command`: what driveio sends to the drive backend (the sim, or the lab's drives).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, JsonSchema)]
#[type_name("taut.DriveCommand.v1")]
#[repr(C)]
pub struct DriveCommand {
    pub header: Header,
    pub n_cables: u32,
    /// [`DriveState`] as u32.
    pub state: u32,
    /// Tension to produce per cable after driveio's own clamp and rate limit, N.
    pub tension_n: [f64; MAX_CABLES],
}

/// `sim/sensors`: what the drive hardware reports: force sensors and encoders.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, JsonSchema)]
#[type_name("taut.SensorFrame.v1")]
#[repr(C)]
pub struct SensorFrame {
    pub header: Header,
    pub n_cables: u32,
    pub _pad: u32,
    /// Measured tension per cable (in-line force sensor), N.
    pub tension_n: [f64; MAX_CABLES],
    /// Cable length from the encoders, m.
    pub cable_length_m: [f64; MAX_CABLES],
}

/// `drive/feedback`: driveio's report of the drive side.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, JsonSchema)]
#[type_name("taut.DriveFeedback.v1")]
#[repr(C)]
pub struct DriveFeedback {
    pub header: Header,
    pub n_cables: u32,
    /// [`DriveState`] as u32.
    pub state: u32,
    /// Measured tension per cable, N.
    pub tension_n: [f64; MAX_CABLES],
    /// Cable length per cable, m.
    pub cable_length_m: [f64; MAX_CABLES],
    /// Setpoints clamped to [f_min, f_max] or rate-limited so far.
    pub clamped_total: u64,
    /// Setpoints that arrived later than one period after their measurement.
    pub deadline_misses: u64,
}

/// `sim/truth`: the simulated platform's true state, for evaluation only.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, JsonSchema)]
#[type_name("taut.Truth.v1")]
#[repr(C)]
pub struct Truth {
    pub header: Header,
    /// True platform position, m.
    pub position_m: [f64; 3],
    /// True platform velocity, m/s.
    pub velocity_mps: [f64; 3],
}

/// Life-cycle state a node reports in its heartbeat.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum NodeState {
    Starting = 0,
    /// Ports open, waiting to be armed.
    Ready = 1,
    /// Armed and working.
    Running = 2,
    /// Holding (stale input, or standby).
    Holding = 3,
    /// A fault is latched.
    Fault = 4,
    /// Shutting down.
    Stopping = 5,
}

/// `health`: a heartbeat every node publishes, a few times a second.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, JsonSchema)]
#[type_name("taut.Health.v1")]
#[repr(C)]
pub struct Health {
    pub header: Header,
    /// Node name, NUL-padded ASCII.
    pub name: [u8; NAME_LEN],
    /// OS process id.
    pub pid: u32,
    /// [`NodeState`] as u32.
    pub state: u32,
    /// Ticks processed since start.
    pub ticks: u64,
    /// Input samples rejected since start.
    pub rejected: u64,
    /// Deadline misses since start.
    pub deadline_misses: u64,
    /// Samples dropped (logger) since start.
    pub dropped: u64,
}

/// Operator commands, broadcast by the launcher.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Command {
    /// Stay ready; nothing moves.
    Standby = 0,
    /// Arm: drives follow setpoints, the planner starts the trajectory.
    Arm = 1,
    /// Ordered stop: planner stops, controller holds, drives go safe.
    Stop = 2,
    /// Shut down the process set.
    Shutdown = 3,
}

/// `system/command`: the operator's word, broadcast by the launcher.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, JsonSchema)]
#[type_name("taut.SystemCommand.v2")]
#[repr(C)]
pub struct SystemCommand {
    pub header: Header,
    /// [`Command`] as u32.
    pub command: u32,
    /// Controller slot that drives: 0 = `wrench/a`, 1 = `wrench/b`.
    pub active_slot: u32,
    /// Incremented at every deliberate change, so a re-sent command is recognised.
    pub epoch: u64,
    /// Tick at which the command takes effect, so every process switches at the same
    /// tick boundary (0 = at once). Arm uses it: the sim's first moving tick and the
    /// planner's first Running tick are the same tick, whatever the scheduling.
    pub at_tick: u64,
}

macro_rules! u32_enum {
    ($t:ty { $($v:ident),* $(,)? }) => {
        impl $t {
            /// Decodes the wire value; `None` for an unknown value.
            pub fn from_u32(v: u32) -> Option<Self> {
                $( if v == <$t>::$v as u32 { return Some(<$t>::$v); } )*
                None
            }
        }
    };
}
u32_enum!(PoseStatus { Valid, Stale });
u32_enum!(PlanPhase {
    Waiting,
    Running,
    Finished,
    Stopped
});
u32_enum!(LawId {
    SmcHt,
    Pid,
    Olc,
    SmcHtDob
});
u32_enum!(ControllerMode { Standby, Active });
u32_enum!(TensionStatus {
    Optimal,
    Fallback,
    Saturated,
    Infeasible,
    Hold
});
u32_enum!(DriveState { Safe, Armed, Fault });
u32_enum!(NodeState {
    Starting,
    Ready,
    Running,
    Holding,
    Fault,
    Stopping
});
u32_enum!(Command {
    Standby,
    Arm,
    Stop,
    Shutdown
});

impl Health {
    /// Writes `name` into the fixed name field (truncated to fit, NUL-padded).
    pub fn set_name(&mut self, name: &str) {
        self.name = [0; NAME_LEN];
        for (d, s) in self.name.iter_mut().zip(name.bytes().take(NAME_LEN - 1)) {
            *d = s;
        }
    }

    /// The node name as text.
    pub fn name_str(&self) -> String {
        let end = self.name.iter().position(|&b| b == 0).unwrap_or(NAME_LEN);
        String::from_utf8_lossy(&self.name[..end]).into_owned()
    }
}

/// Every sample type starts with a [`Header`]; this gives generic code access to it.
pub trait Sample:
    Copy + Send + core::fmt::Debug + Serialize + JsonSchema + ZeroCopySend + 'static
{
    fn header(&self) -> &Header;
    fn header_mut(&mut self) -> &mut Header;
}

macro_rules! impl_sample {
    ($($t:ty),* $(,)?) => {
        $(impl Sample for $t {
            fn header(&self) -> &Header { &self.header }
            fn header_mut(&mut self) -> &mut Header { &mut self.header }
        })*
    };
}
impl_sample!(
    CameraFrame,
    Pose,
    Reference,
    WrenchCommand,
    TensionSetpoint,
    DriveCommand,
    SensorFrame,
    DriveFeedback,
    Truth,
    Health,
    SystemCommand,
);

/// True when every float in the slice is finite.
pub fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn health_name_round_trips_and_truncates() {
        let mut h = Health::default();
        h.set_name("controller");
        assert_eq!(h.name_str(), "controller");
        h.set_name("a-very-long-node-name-that-does-not-fit");
        assert_eq!(h.name_str().len(), NAME_LEN - 1);
    }

    #[test]
    fn enums_decode_only_known_values() {
        assert_eq!(TensionStatus::from_u32(1), Some(TensionStatus::Fallback));
        assert_eq!(TensionStatus::from_u32(99), None);
        assert_eq!(Command::from_u32(3), Some(Command::Shutdown));
    }

    #[test]
    fn layouts_are_padding_free_multiples_of_eight() {
        // repr(C) with explicit padding: every type is a multiple of 8 bytes, so the
        // layout is the same on every target we build for.
        assert_eq!(core::mem::size_of::<Header>(), 32);
        assert_eq!(core::mem::size_of::<CameraFrame>() % 8, 0);
        assert_eq!(core::mem::size_of::<WrenchCommand>() % 8, 0);
        assert_eq!(core::mem::size_of::<Health>() % 8, 0);
    }
}
