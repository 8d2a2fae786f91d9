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
use serde::{Deserialize, Serialize};

/// Most cables a sample can carry. The robot file may declare fewer; the
/// count travels in each sample (`n_cables`) and unused slots are zero.
pub const MAX_CABLES: usize = 8;

/// Length of the fixed node-name field in [`Health`].
pub const NAME_LEN: usize = 24;

/// The common header of every sample.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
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

/// `camera`: one frame of the camera stream as it entered the control chain: in the robot
/// frame (after the camera transform), with its control tick, the camera's own marks and
/// the receive time. Published by mocap for every frame its source delivered (whatever
/// the validation made of it), so the log holds the raw stream and `replay:` reads it
/// back.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("taut.CameraFrame.v2")]
#[repr(C)]
pub struct CameraFrame {
    /// `t_meas_ns` is the **receive time** on the monotonic clock: end-to-end latency
    /// starts here. `tick` is the control tick derived from the camera's frame time.
    pub header: Header,
    /// Platform position in the robot frame, m.
    pub position_m: [f64; 3],
    /// Platform orientation as a unit quaternion, x, y, z, w.
    pub orientation_xyzw: [f64; 4],
    /// Measured platform velocity in the robot frame, m/s; meaningful only when
    /// `velocity_valid` is 1 (a sim whose world hands out its true velocity).
    pub velocity_mps: [f64; 3],
    /// The camera system's own time of the frame, ns on its clock (VRPN: the report's
    /// time; NatNet: the frame timestamp); meaningful only when `has_frame_time` is 1.
    pub t_frame_ns: u64,
    /// The camera system's frame counter (NatNet); meaningful only when `has_frame_seq` is 1.
    pub frame_seq: u64,
    /// 1 when the tracker reports the body as tracked, 0 when tracking is lost.
    pub tracked: u32,
    /// 1 when `velocity_mps` holds a measured velocity.
    pub velocity_valid: u32,
    /// 1 when `t_frame_ns` holds the camera's frame time.
    pub has_frame_time: u32,
    /// 1 when `frame_seq` holds the camera's frame counter.
    pub has_frame_seq: u32,
    /// The source's session: +1 at every reconnect (the camera's clock and counter may
    /// restart across sessions).
    pub epoch: u32,
    pub _pad: u32,
}

impl CameraFrame {
    /// The camera's frame time, if the protocol carried one.
    pub fn frame_time_ns(&self) -> Option<u64> {
        (self.has_frame_time != 0).then_some(self.t_frame_ns)
    }
    /// The camera's frame counter, if the protocol carried one.
    pub fn frame_counter(&self) -> Option<u64> {
        (self.has_frame_seq != 0).then_some(self.frame_seq)
    }
    /// The measured velocity, m/s, if the frame carries one.
    pub fn velocity(&self) -> Option<[f64; 3]> {
        (self.velocity_valid != 0).then_some(self.velocity_mps)
    }
}

/// Outcome of the mocap validity checks for one pose sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum PoseStatus {
    /// Passed every check.
    Valid = 0,
    /// Tracking lost or no fresh frame: the position is the last valid one.
    Stale = 1,
    /// Tracking has been lost for longer than the timing contract allows
    /// ([`crate::timing::LOST_TRACKING_S`]): latched by mocap until an operator re-arms.
    /// The position is the last valid one. Planner and tension read the latch from here.
    Lost = 2,
}

/// `pose`: the validated platform pose.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("taut.Pose.v2")]
#[repr(C)]
pub struct Pose {
    pub header: Header,
    /// Platform position, m.
    pub position_m: [f64; 3],
    /// Platform orientation, unit quaternion x, y, z, w.
    pub orientation_xyzw: [f64; 4],
    /// Measured platform velocity, m/s, carried from the camera frame; meaningful only
    /// when `velocity_valid` is 1 (never on a Stale or Lost pose).
    pub velocity_mps: [f64; 3],
    /// [`PoseStatus`] as u32.
    pub status: u32,
    /// 1 when `velocity_mps` holds a measured velocity.
    pub velocity_valid: u32,
    /// Frames rejected so far (non-finite, jump, duplicate, out of order, stale).
    pub rejected_total: u64,
}

impl Pose {
    /// The measured velocity, m/s, if the pose carries one.
    pub fn velocity(&self) -> Option<[f64; 3]> {
        (self.velocity_valid != 0).then_some(self.velocity_mps)
    }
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
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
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
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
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
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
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
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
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
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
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
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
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

/// What driveio's drives are: the simulator's topics, or a PLC over an ADS link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum DriveLinkKind {
    /// The simulator's topics (`drive/command`, `sim/sensors`): no link figures.
    Sim = 0,
    /// A TwinCAT PLC (or the simulator's own ADS server) over ADS.
    Ads = 1,
}

/// `drive/feedback`: driveio's report of the drive side, one per tick with a measurement.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("taut.DriveFeedback.v2")]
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
    /// [`DriveLinkKind`] as u32: which drives; the link figures below are an ADS link's
    /// (all zero for the simulator's topics).
    pub link: u32,
    /// The PLC's status word as read this tick (bit 0 enabled, 1 watchdog tripped,
    /// 2 drive error).
    pub plc_status: u32,
    /// The PLC's heartbeat as read this tick.
    pub plc_heartbeat: u32,
    pub _pad: u32,
    /// Round trip of this tick's ADS sum-read (the feedback), µs.
    pub read_rtt_us: f64,
    /// Round trip of this tick's ADS sum-write (the command), µs; 0 when none was sent
    /// (a latched link fault).
    pub write_rtt_us: f64,
    /// ADS calls so far slower than the link's overrun budget (within its timeout).
    pub link_overruns: u64,
}

/// `sim/truth`: the simulated platform's true state, for evaluation only.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("taut.Truth.v1")]
#[repr(C)]
pub struct Truth {
    pub header: Header,
    /// True platform position, m.
    pub position_m: [f64; 3],
    /// True platform velocity, m/s.
    pub velocity_mps: [f64; 3],
}

/// `sim/camera-server`: where the sim serves its camera over VRPN (the project's own
/// server), announced a few times a second so a mocap started later (or restarted) finds
/// it on the prefix (`--source sim`).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("taut.CameraServer.v1")]
#[repr(C)]
pub struct CameraServer {
    pub header: Header,
    /// IPv4 address the server listens on (TCP and UDP), as a big-endian u32
    /// (127.0.0.1 = 0x7f000001); 0.0.0.0 means every interface: connect to the loopback.
    pub ipv4: u32,
    /// The port (TCP and UDP).
    pub port: u32,
    /// The rigid body's sender name, NUL-padded ASCII.
    pub body: [u8; 32],
}

impl CameraServer {
    /// The body name as text.
    pub fn body_str(&self) -> String {
        read_text(&self.body)
    }
    /// Writes `name` into the body field (truncated to fit, NUL-padded).
    pub fn set_body(&mut self, name: &str) {
        self.body = [0; 32];
        for (d, s) in self.body.iter_mut().zip(name.bytes().take(31)) {
            *d = s;
        }
    }
}

/// Length of [`MocapStats::problem_text`], bytes.
pub const PROBLEM_TEXT_LEN: usize = 256;

/// `mocap/stats`: what mocap's camera source and its validation have counted since the
/// process started, published a few times a second ([`crate::timing::MOCAP_STATS_PERIOD_NS`])
/// and logged; `taut track` (and `taut status`) read it.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[type_name("taut.MocapStats.v1")]
#[repr(C)]
pub struct MocapStats {
    /// `tick`: the newest frame's tick; `t_meas_ns`: its receive time (0 before any).
    pub header: Header,
    /// Frames of the body the source delivered.
    pub received: u64,
    /// Poses published (Valid, Stale and Lost).
    pub published: u64,
    /// Frames refused: NaN or infinite values.
    pub non_finite: u64,
    /// Frames dropped: the same camera time, sequence or tick as an earlier one.
    pub duplicate: u64,
    /// Frames dropped: older than an earlier one.
    pub out_of_order: u64,
    /// Frames refused: farther than `v_max·dt + margin`.
    pub jump: u64,
    /// Lost: the protocol's tracking flag, or a tick of silence.
    pub lost: u64,
    /// Frames a newer one of the same burst overtook (after a stall): recorded, no pose.
    pub overtaken: u64,
    /// Input the source could not decode (each also a log line of the mocap process).
    pub malformed: u64,
    /// Reports before their sender or type was described (dropped).
    pub unknown_sender: u64,
    /// Reports of other bodies on the same link (ignored).
    pub other_bodies: u64,
    /// Sessions established with the server.
    pub sessions: u64,
    /// Sessions lost.
    pub disconnects: u64,
    /// Frames per second the source delivered over the last stats period.
    pub rate_hz: f64,
    /// The newest frame's position in the robot frame, m (zero before any).
    pub last_position_m: [f64; 3],
    /// [`crate::camera::LinkState`] as u32.
    pub link: u32,
    /// [`crate::camera::ProblemKind`] as u32 (0: none).
    pub problem_kind: u32,
    /// Why the source delivers nothing, if it does not (a person's words, with the
    /// bodies the server offered), NUL-padded UTF-8.
    #[serde(with = "text_field")]
    #[schemars(with = "String")]
    pub problem_text: [u8; PROBLEM_TEXT_LEN],
}

impl Default for MocapStats {
    fn default() -> Self {
        Self {
            header: Header::default(),
            received: 0,
            published: 0,
            non_finite: 0,
            duplicate: 0,
            out_of_order: 0,
            jump: 0,
            lost: 0,
            overtaken: 0,
            malformed: 0,
            unknown_sender: 0,
            other_bodies: 0,
            sessions: 0,
            disconnects: 0,
            rate_hz: 0.0,
            last_position_m: [0.0; 3],
            link: 0,
            problem_kind: 0,
            problem_text: [0; PROBLEM_TEXT_LEN],
        }
    }
}

impl MocapStats {
    /// The problem text (empty when there is none).
    pub fn problem_message(&self) -> String {
        read_text(&self.problem_text)
    }
    /// Sets the problem text, cut at a character boundary to fit.
    pub fn set_problem_message(&mut self, s: &str) {
        let mut end = s.len().min(PROBLEM_TEXT_LEN);
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        self.problem_text = [0; PROBLEM_TEXT_LEN];
        self.problem_text[..end].copy_from_slice(&s.as_bytes()[..end]);
    }
}

/// A NUL-padded text field serialized as a JSON string (serde derives arrays only up to
/// 32 elements).
mod text_field {
    use super::PROBLEM_TEXT_LEN;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &[u8; PROBLEM_TEXT_LEN], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&super::read_text(v))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(
        d: D,
    ) -> Result<[u8; PROBLEM_TEXT_LEN], D::Error> {
        let text = String::deserialize(d)?;
        let mut out = [0u8; PROBLEM_TEXT_LEN];
        let mut end = text.len().min(PROBLEM_TEXT_LEN);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        out[..end].copy_from_slice(&text.as_bytes()[..end]);
        Ok(out)
    }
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

/// What latched a fault. A fault stops motion until an operator re-arms (FAULTS 21).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[repr(u32)]
pub enum FaultKind {
    /// No fault latched.
    None = 0,
    /// driveio: no setpoint within the watchdog while armed. Value: ms since the last one.
    DriveWatchdog = 1,
    /// mocap: the platform was not tracked for too long. Value: ms without a valid pose.
    LostTracking = 2,
    /// tension: held gravity for longer than the bound (a stalled or missing controller).
    /// Value: ticks held.
    HoldTimeout = 3,
    /// driveio: a measured tension left [f_min, f_max]. Value: the tension, N.
    TensionLimit = 4,
    /// tension: too many ticks infeasible or saturated. Value: their share, %.
    Saturation = 5,
    /// driveio: the drive link failed, timed out or answered late. Value: an error code.
    DriveLink = 6,
    /// launcher: a process crashed again and again and was given up. Value: restarts.
    CrashLoop = 7,
    /// A stage failed (an error it cannot ride through). Value: 0.
    StageError = 8,
    /// Another node's fault, relayed by the launcher: stop motion and hold. Value: 0.
    Relayed = 9,
    /// driveio: started while the set was armed (its predecessor died): the drives stay
    /// safe until an operator re-arms. Value: 0.
    Restarted = 10,
}

impl FaultKind {
    /// A person's words for the fault and its value, e.g. "no setpoint for 52 ms".
    pub fn describe(&self, value: f64) -> String {
        match self {
            Self::None => "no fault".into(),
            Self::DriveWatchdog => format!("drive watchdog: no setpoint for {value:.0} ms"),
            Self::LostTracking => format!("lost tracking: no valid pose for {value:.0} ms"),
            Self::HoldTimeout => {
                format!("hold timeout: no active controller command for {value:.0} ticks")
            }
            Self::TensionLimit => format!("tension limit: a cable measured {value:.1} N"),
            Self::Saturation => {
                format!("saturation: {value:.1} % of ticks saturated or infeasible")
            }
            Self::DriveLink => format!("drive link failed (code {value:.0})"),
            Self::CrashLoop => format!("crash loop: given up after {value:.0} restarts"),
            Self::StageError => "stage error".into(),
            Self::Relayed => "fault relayed from another node".into(),
            Self::Restarted => {
                "restarted while the set was armed: safe until an operator re-arms".into()
            }
        }
    }
}

/// A controller slot: which `wrench/*` topic a controller publishes on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[repr(u32)]
pub enum Slot {
    /// `wrench/a`.
    A = 0,
    /// `wrench/b`.
    B = 1,
}

impl Slot {
    /// The other slot.
    pub fn other(self) -> Slot {
        match self {
            Slot::A => Slot::B,
            Slot::B => Slot::A,
        }
    }
    /// `a` or `b`.
    pub fn letter(self) -> &'static str {
        match self {
            Slot::A => "a",
            Slot::B => "b",
        }
    }
}

impl core::str::FromStr for Slot {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "a" | "A" => Ok(Slot::A),
            "b" | "B" => Ok(Slot::B),
            other => Err(format!(
                "unknown controller slot `{other}` (expected `a` or `b`)"
            )),
        }
    }
}

impl core::fmt::Display for Slot {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.letter())
    }
}

/// The wire value of [`Health::slot`] for a node that has no controller slot.
pub const NO_SLOT: u32 = u32::MAX;

/// `health`: a heartbeat every node publishes a few times a second, and at once when its
/// state or latched fault changes.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("taut.Health.v3")]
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
    /// [`FaultKind`] of the latched fault as u32 (0 = none).
    pub fault: u32,
    /// Controller [`Slot`] as u32, or [`NO_SLOT`].
    pub slot: u32,
    /// Tick at which the fault latched.
    pub fault_tick: u64,
    /// Monotonic time (ns) at which the fault latched.
    pub fault_time_ns: u64,
    /// The fault's value, in the unit [`FaultKind`] gives.
    pub fault_value: f64,
    /// Ticks per second over the last heartbeat period.
    pub rate_hz: f64,
    /// 99th percentile of this node's hop (input published → output published) over the
    /// last second, µs (0 when the node has no hop).
    pub hop_p99_us: f64,
    /// Operator commands that arrived after their `at_tick` had passed (applied late).
    pub late_commands: u64,
    /// Median compute time of this node's stage step over the last second, µs: each
    /// step that published an output (the law step, the tension solve, the drive limiter
    /// with its backend write, ...), timed by the driver on the monotonic clock around
    /// `Stage::step` (wall time, so a preemption counts); 0 when it made none.
    #[serde(default)]
    pub step_p50_us: f64,
    /// 99th percentile of the stage step over the last second, µs (0 when none).
    #[serde(default)]
    pub step_p99_us: f64,
    /// Longest stage step over the last second, µs (0 when none).
    #[serde(default)]
    pub step_max_us: f64,
    /// Stage steps since the node was first Running (0 before it ran).
    #[serde(default)]
    pub run_steps: u64,
    /// Median of the stage step since the node was first Running, µs (0 before).
    #[serde(default)]
    pub run_step_p50_us: f64,
    /// 99th percentile of the stage step since the node was first Running, µs (0 before).
    #[serde(default)]
    pub run_step_p99_us: f64,
    /// Longest stage step since the node was first Running, µs (0 before).
    #[serde(default)]
    pub run_step_max_us: f64,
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
    /// Switch the active controller slot to `active_slot` at `at_tick`; nothing else changes.
    Select = 4,
    /// A fault latched somewhere (relayed by the launcher): the planner makes a controlled
    /// stop, tension holds, until an operator re-arms.
    Fault = 5,
}

/// `system/command`: the operator's word, broadcast by the launcher.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema,
)]
#[type_name("taut.SystemCommand.v2")]
#[repr(C)]
pub struct SystemCommand {
    pub header: Header,
    /// [`Command`] as u32.
    pub command: u32,
    /// Controller [`Slot`] that drives from `at_tick` on, as u32.
    pub active_slot: u32,
    /// Incremented at every deliberate change, so a re-sent command is recognised.
    pub epoch: u64,
    /// Tick at which the command takes effect: every process applies it before it handles
    /// the first sample of this tick, so all switch at the same tick boundary (0 = at once).
    pub at_tick: u64,
}

/// What a client asks a running `taut up` on its request channel
/// ([`crate::topics::LAUNCHER`]). 0 is no request, so a zeroed sample never acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum RequestKind {
    /// Ordered stop, as Ctrl-C: the planner stops, the controller holds, the drives go
    /// safe, the logger flushes (`taut stop`). No arguments.
    Stop = 1,
    /// The state of the set (`taut status`). No arguments.
    Status = 2,
    /// Replace a controller (`taut swap`): `text[0]` the law, `text[1]` the gains,
    /// `text[2]` the binary (empty = the default), `slot` the slot to start it in.
    Swap = 3,
    /// Clear latched faults and re-arm at a tick (`taut arm`). No arguments.
    Arm = 4,
    /// Start a trajectory on an armed set (`taut go`): `text[0]` the trajectory.
    Go = 5,
    /// Controlled stop of the current trajectory, the set stays armed (`taut hold`).
    Hold = 6,
}

/// How the launcher answered a [`LauncherRequest`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum ResponseStatus {
    /// Being carried out; a request that takes time is answered again with `Done`
    /// (`value` = the longest it may take, s).
    Accepted = 1,
    /// Carried out; `text` says how it went.
    Done = 2,
    /// Not carried out; `text` says why. Nothing changed.
    Refused = 3,
    /// This launcher does not serve the request kind (yet). Nothing changed.
    Unsupported = 4,
}

/// Length of each text argument of a [`LauncherRequest`], bytes (NUL-padded UTF-8).
pub const REQUEST_TEXT_LEN: usize = 256;
/// Number of text arguments of a [`LauncherRequest`].
pub const REQUEST_TEXTS: usize = 3;
/// Length of the text of a [`LauncherResponse`], bytes (NUL-padded UTF-8).
pub const RESPONSE_TEXT_LEN: usize = 512;

/// A text that does not fit its fixed-size field.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TextError {
    /// Longer than the field (bytes of UTF-8).
    #[error("text argument {index} is {len} bytes; at most {max} fit")]
    TooLong {
        index: usize,
        len: usize,
        max: usize,
    },
    /// A NUL byte would end the text early.
    #[error("text argument {index} contains a NUL byte")]
    Nul { index: usize },
    /// There is no such field.
    #[error("a request has {REQUEST_TEXTS} text arguments, not {index}")]
    NoSuchField { index: usize },
}

/// A request into a running `taut up` (request-response service
/// [`crate::topics::LAUNCHER`]).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("taut.LauncherRequest.v1")]
#[repr(C)]
pub struct LauncherRequest {
    /// [`RequestKind`] as u32.
    pub kind: u32,
    /// Controller [`Slot`] as u32 for a request about one slot, else [`NO_SLOT`].
    pub slot: u32,
    /// Chosen by the client; every response to this request echoes it.
    pub id: u64,
    /// OS process id of the client (for the launcher's log line).
    pub client_pid: u32,
    pub _pad: u32,
    /// A number argument, in the unit the request kind gives (unused so far).
    pub value: f64,
    /// Text arguments, NUL-padded UTF-8; what each means depends on the kind.
    pub text: [[u8; REQUEST_TEXT_LEN]; REQUEST_TEXTS],
}

impl Default for LauncherRequest {
    fn default() -> Self {
        Self {
            kind: 0,
            slot: NO_SLOT,
            id: 0,
            client_pid: 0,
            _pad: 0,
            value: 0.0,
            text: [[0; REQUEST_TEXT_LEN]; REQUEST_TEXTS],
        }
    }
}

impl LauncherRequest {
    /// A request of `kind` with no arguments.
    pub fn new(kind: RequestKind, id: u64) -> Self {
        Self {
            kind: kind.wire(),
            id,
            client_pid: std::process::id(),
            ..Self::default()
        }
    }

    /// Sets text argument `index`.
    pub fn set_text(&mut self, index: usize, s: &str) -> Result<(), TextError> {
        let field = self
            .text
            .get_mut(index)
            .ok_or(TextError::NoSuchField { index })?;
        if s.len() > REQUEST_TEXT_LEN {
            return Err(TextError::TooLong {
                index,
                len: s.len(),
                max: REQUEST_TEXT_LEN,
            });
        }
        if s.bytes().any(|b| b == 0) {
            return Err(TextError::Nul { index });
        }
        *field = [0; REQUEST_TEXT_LEN];
        field[..s.len()].copy_from_slice(s.as_bytes());
        Ok(())
    }

    /// Text argument `index` (empty when unset or out of range; invalid UTF-8 replaced).
    pub fn text(&self, index: usize) -> String {
        self.text
            .get(index)
            .map(|t| read_text(t))
            .unwrap_or_default()
    }
}

/// The launcher's answer to a [`LauncherRequest`]. A request may be answered more than
/// once (`Accepted`, then `Done`).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("taut.LauncherResponse.v1")]
#[repr(C)]
pub struct LauncherResponse {
    /// The request's `id`.
    pub id: u64,
    /// The request's [`RequestKind`] as u32.
    pub kind: u32,
    /// [`ResponseStatus`] as u32.
    pub status: u32,
    /// Tick at which the request takes effect (`SystemCommand::at_tick`), 0 when none.
    pub at_tick: u64,
    /// `Accepted`: the longest the request may take, s. `Done` of a stop: the run's exit
    /// code. Else 0.
    pub value: f64,
    /// [`FaultKind`] of the run's first latched fault as u32 (0 = none).
    pub fault: u32,
    pub _pad: u32,
    /// Tick at which that fault latched.
    pub fault_tick: u64,
    /// A person's words: what was done, or why not (NUL-padded UTF-8).
    pub text: [u8; RESPONSE_TEXT_LEN],
}

impl Default for LauncherResponse {
    fn default() -> Self {
        Self {
            id: 0,
            kind: 0,
            status: 0,
            at_tick: 0,
            value: 0.0,
            fault: 0,
            _pad: 0,
            fault_tick: 0,
            text: [0; RESPONSE_TEXT_LEN],
        }
    }
}

impl LauncherResponse {
    /// The answer of `status` to `req`, saying `text` (cut at a character boundary to fit).
    pub fn to(req: &LauncherRequest, status: ResponseStatus, text: &str) -> Self {
        let mut r = Self {
            id: req.id,
            kind: req.kind,
            status: status.wire(),
            ..Self::default()
        };
        r.set_text(text);
        r
    }

    /// Sets the text, cut at a character boundary to fit.
    pub fn set_text(&mut self, s: &str) {
        let mut end = s.len().min(RESPONSE_TEXT_LEN);
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        self.text = [0; RESPONSE_TEXT_LEN];
        self.text[..end].copy_from_slice(&s.as_bytes()[..end]);
    }

    /// The text (invalid UTF-8 replaced).
    pub fn text(&self) -> String {
        read_text(&self.text)
    }
}

/// What the launcher asks of the planner on `planner/goal` ([`PlannerGoal`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum GoalKind {
    /// Start the trajectory named in the goal's text at its tick (`taut go`): from
    /// where the reference rests, with an approach to its first point if needed.
    Go = 1,
    /// A controlled stop of the current trajectory; the set stays armed (`taut hold`).
    Hold = 2,
}

/// Length of [`PlannerGoal::trajectory`], bytes (the same as a request's text).
pub const GOAL_TEXT_LEN: usize = PROBLEM_TEXT_LEN;

/// `planner/goal`: the operator's next goal for the planner, published by the launcher
/// only (`taut go`, `taut hold`). It takes effect for the first reference of tick ≥
/// `at_tick`, as a `system/command` does.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize, JsonSchema)]
#[type_name("taut.PlannerGoal.v1")]
#[repr(C)]
pub struct PlannerGoal {
    /// `tick`: 0 (a goal belongs to no tick of the chain: `at_tick` says when it takes
    /// effect, so it never moves a stage's command schedule ahead).
    pub header: Header,
    /// +1 at every goal the launcher sends, so a re-sent one is recognised.
    pub epoch: u64,
    /// The tick the goal takes effect at.
    pub at_tick: u64,
    /// [`GoalKind`] as u32.
    pub kind: u32,
    pub _pad: u32,
    /// `Go`: the trajectory, a preset name or a waypoint file's absolute path
    /// (NUL-padded UTF-8); empty for `Hold`.
    #[serde(with = "text_field")]
    #[schemars(with = "String")]
    pub trajectory: [u8; GOAL_TEXT_LEN],
}

impl Default for PlannerGoal {
    fn default() -> Self {
        Self {
            header: Header::default(),
            epoch: 0,
            at_tick: 0,
            kind: 0,
            _pad: 0,
            trajectory: [0; GOAL_TEXT_LEN],
        }
    }
}

impl PlannerGoal {
    /// A goal of `kind` at `at_tick`; `trajectory` must fit [`GOAL_TEXT_LEN`] and hold no
    /// NUL (the same rule as a request's text).
    pub fn new(
        kind: GoalKind,
        epoch: u64,
        at_tick: u64,
        trajectory: &str,
    ) -> Result<Self, TextError> {
        if trajectory.len() > GOAL_TEXT_LEN {
            return Err(TextError::TooLong {
                index: 0,
                len: trajectory.len(),
                max: GOAL_TEXT_LEN,
            });
        }
        if trajectory.bytes().any(|b| b == 0) {
            return Err(TextError::Nul { index: 0 });
        }
        let mut g = Self {
            epoch,
            at_tick,
            kind: kind.wire(),
            ..Self::default()
        };
        g.trajectory[..trajectory.len()].copy_from_slice(trajectory.as_bytes());
        Ok(g)
    }

    /// The trajectory text (empty for a hold; invalid UTF-8 replaced).
    pub fn trajectory_text(&self) -> String {
        read_text(&self.trajectory)
    }
}

/// A NUL-padded text field as a string.
fn read_text(field: &[u8]) -> String {
    let end = field.iter().position(|&b| b == 0).unwrap_or(field.len());
    String::from_utf8_lossy(&field[..end]).into_owned()
}

/// A wire `u32` that is no known value of the enum it encodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("unknown {what} value {value}")]
pub struct Unknown {
    /// The enum's name.
    pub what: &'static str,
    /// The value on the wire.
    pub value: u32,
}

macro_rules! u32_enum {
    ($t:ident { $($v:ident),* $(,)? }) => {
        impl $t {
            /// Decodes the wire value; `None` for an unknown value.
            pub fn from_u32(v: u32) -> Option<Self> {
                $( if v == $t::$v as u32 { return Some($t::$v); } )*
                None
            }
            /// Decodes the wire value, or says which value is unknown.
            pub fn decode(v: u32) -> Result<Self, $crate::msg::Unknown> {
                Self::from_u32(v).ok_or($crate::msg::Unknown { what: stringify!($t), value: v })
            }
            /// The wire value.
            pub fn wire(self) -> u32 {
                self as u32
            }
        }
    };
}
/// Wire-enum decoding for sample types declared beside their module (camera).
pub(crate) use u32_enum;
u32_enum!(PoseStatus { Valid, Stale, Lost });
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
u32_enum!(DriveLinkKind { Sim, Ads });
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
    Shutdown,
    Select,
    Fault
});
u32_enum!(FaultKind {
    None,
    DriveWatchdog,
    LostTracking,
    HoldTimeout,
    TensionLimit,
    Saturation,
    DriveLink,
    CrashLoop,
    StageError,
    Relayed,
    Restarted
});
u32_enum!(Slot { A, B });
u32_enum!(RequestKind {
    Stop,
    Status,
    Swap,
    Arm,
    Go,
    Hold
});
u32_enum!(GoalKind { Go, Hold });
u32_enum!(ResponseStatus {
    Accepted,
    Done,
    Refused,
    Unsupported
});

/// Typed getters: logic decodes the wire `u32`s through these, never by comparing numbers.
macro_rules! getter {
    ($s:ty, $field:ident, $t:ident) => {
        impl $s {
            #[doc = concat!("`", stringify!($field), "` decoded as [`", stringify!($t), "`].")]
            pub fn $field(&self) -> Result<$t, Unknown> {
                $t::decode(self.$field)
            }
        }
    };
}
getter!(Pose, status, PoseStatus);
getter!(Reference, phase, PlanPhase);
getter!(WrenchCommand, law, LawId);
getter!(WrenchCommand, mode, ControllerMode);
getter!(TensionSetpoint, status, TensionStatus);
getter!(DriveCommand, state, DriveState);
getter!(DriveFeedback, state, DriveState);
getter!(DriveFeedback, link, DriveLinkKind);
getter!(Health, state, NodeState);
getter!(Health, fault, FaultKind);
getter!(SystemCommand, command, Command);
getter!(SystemCommand, active_slot, Slot);
getter!(LauncherRequest, kind, RequestKind);
getter!(LauncherResponse, kind, RequestKind);
getter!(LauncherResponse, status, ResponseStatus);
getter!(LauncherResponse, fault, FaultKind);
getter!(PlannerGoal, kind, GoalKind);

impl Health {
    /// The controller slot, `None` for a node without one.
    pub fn controller_slot(&self) -> Option<Slot> {
        Slot::from_u32(self.slot)
    }

    /// The latched fault, `None` when there is none (or its kind is unknown).
    pub fn latched_fault(&self) -> Option<(FaultKind, u64, f64)> {
        match self.fault() {
            Ok(FaultKind::None) | Err(_) => None,
            Ok(k) => Some((k, self.fault_tick, self.fault_value)),
        }
    }
}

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

/// Every sample type starts with a [`Header`]; this gives generic code access to it. The
/// bounds let generic code log a sample and read it back ([`crate::runlog`]).
pub trait Sample:
    Copy
    + Send
    + Sync
    + core::fmt::Debug
    + Serialize
    + serde::de::DeserializeOwned
    + JsonSchema
    + ZeroCopySend
    + 'static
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
    CameraServer,
    MocapStats,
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
    PlannerGoal,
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
        let p = Pose {
            status: 7,
            ..Pose::default()
        };
        assert_eq!(
            p.status(),
            Err(Unknown {
                what: "PoseStatus",
                value: 7
            })
        );
        let c = SystemCommand {
            active_slot: 1,
            ..SystemCommand::default()
        };
        assert_eq!(c.active_slot(), Ok(Slot::B));
        assert_eq!(Slot::B.other(), Slot::A);
        let h = Health {
            slot: NO_SLOT,
            ..Health::default()
        };
        assert_eq!(h.controller_slot(), None);
        assert_eq!(h.latched_fault(), None);
    }

    #[test]
    fn fault_descriptions_say_what_and_how_much() {
        assert_eq!(
            FaultKind::DriveWatchdog.describe(52.4),
            "drive watchdog: no setpoint for 52 ms"
        );
        assert_eq!(FaultKind::decode(3), Ok(FaultKind::HoldTimeout));
    }

    #[test]
    fn request_texts_round_trip_and_refuse_what_does_not_fit() {
        let mut r = LauncherRequest::new(RequestKind::Swap, 7);
        assert_eq!(r.kind(), Ok(RequestKind::Swap));
        assert_eq!(r.slot, NO_SLOT);
        assert_eq!(r.set_text(0, "pid"), Ok(()));
        assert_eq!(r.text(0), "pid");
        assert_eq!(r.text(1), "");
        let long = "x".repeat(REQUEST_TEXT_LEN + 1);
        assert_eq!(
            r.set_text(1, &long),
            Err(TextError::TooLong {
                index: 1,
                len: REQUEST_TEXT_LEN + 1,
                max: REQUEST_TEXT_LEN
            })
        );
        assert_eq!(r.set_text(0, "a\0b"), Err(TextError::Nul { index: 0 }));
        assert_eq!(
            r.set_text(REQUEST_TEXTS, "a"),
            Err(TextError::NoSuchField {
                index: REQUEST_TEXTS
            })
        );
        assert_eq!(r.text(0), "pid", "a refused text leaves the field alone");
        assert_eq!(
            LauncherRequest::default().kind(),
            Err(Unknown {
                what: "RequestKind",
                value: 0
            })
        );
    }

    #[test]
    fn a_goal_carries_its_trajectory_and_refuses_what_does_not_fit() {
        let g = PlannerGoal::new(GoalKind::Go, 3, 900, "triangle");
        assert_eq!(
            g.map(|g| (g.kind(), g.trajectory_text(), g.at_tick)),
            Ok((Ok(GoalKind::Go), "triangle".into(), 900))
        );
        let long = "x".repeat(GOAL_TEXT_LEN + 1);
        assert!(matches!(
            PlannerGoal::new(GoalKind::Go, 1, 1, &long),
            Err(TextError::TooLong { .. })
        ));
        assert_eq!(
            PlannerGoal::new(GoalKind::Go, 1, 1, "a\0b"),
            Err(TextError::Nul { index: 0 })
        );
        assert_eq!(
            PlannerGoal::default().kind(),
            Err(Unknown {
                what: "GoalKind",
                value: 0
            })
        );
    }

    #[test]
    fn response_text_is_cut_at_a_character_boundary() {
        let req = LauncherRequest::new(RequestKind::Stop, 3);
        let long = "é".repeat(RESPONSE_TEXT_LEN);
        let r = LauncherResponse::to(&req, ResponseStatus::Done, &long);
        assert_eq!(
            (r.id, r.kind(), r.status()),
            (3, Ok(RequestKind::Stop), Ok(ResponseStatus::Done))
        );
        assert_eq!(r.text().len(), RESPONSE_TEXT_LEN);
        assert!(r.text().chars().all(|c| c == 'é'));
        assert_eq!(r.fault(), Ok(FaultKind::None));
    }

    #[test]
    fn layouts_are_padding_free_multiples_of_eight() {
        // repr(C) with explicit padding: every type is a multiple of 8 bytes, so the
        // layout is the same on every target we build for.
        assert_eq!(core::mem::size_of::<Header>(), 32);
        assert_eq!(core::mem::size_of::<CameraFrame>() % 8, 0);
        assert_eq!(core::mem::size_of::<Pose>() % 8, 0);
        assert_eq!(core::mem::size_of::<CameraServer>() % 8, 0);
        assert_eq!(core::mem::size_of::<MocapStats>() % 8, 0);
        assert_eq!(core::mem::size_of::<WrenchCommand>() % 8, 0);
        assert_eq!(core::mem::size_of::<Health>() % 8, 0);
        assert_eq!(core::mem::size_of::<DriveFeedback>() % 8, 0);
        assert_eq!(core::mem::size_of::<LauncherRequest>() % 8, 0);
        assert_eq!(core::mem::size_of::<LauncherResponse>() % 8, 0);
        assert_eq!(core::mem::size_of::<PlannerGoal>() % 8, 0);
    }
}
