//! The system's own topics: heartbeats and node states, faults, the operator's command,
//! the planner's goals, and the camera link's diagnostics.

use super::log_form::text;
use super::wire::*;
use super::*;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

wire_enum! {
    /// The state of a camera source's link, as `mocap/stats` carries it.
    pub enum LinkState {
        /// Trying to reach the server (connect, connect-back request, NatNet hello).
        Connecting = 0 => "connecting",
        /// Connected; the handshake is not finished.
        Handshaking = 1 => "handshaking",
        /// Frames arrive.
        Streaming = 2 => "streaming",
        /// Connected, but no frame of the body for longer than the staleness bound.
        Stale = 3 => "stale",
        /// The link failed; waiting before the next attempt.
        Backoff = 4 => "backoff",
        /// A finite source (a replay) has delivered everything.
        Finished = 5 => "finished",
    }
}

wire_enum! {
    /// What kind of problem a camera source has (the camera crate's `LinkProblem`), as
    /// `mocap/stats` carries it.
    pub enum ProblemKind {
        /// No problem.
        None = 0 => "none",
        /// Nothing listens at the server's address.
        Refused = 1 => "refused",
        /// The server speaks another major version of the protocol.
        VersionMismatch = 2 => "version_mismatch",
        /// The peer's first bytes are not the protocol's greeting.
        Handshake = 3 => "handshake",
        /// The server streams other bodies but not the one asked for.
        NoSuchBody = 4 => "no_such_body",
        /// The link is up but no frame arrived.
        NoData = 5 => "no_data",
        /// The server did not answer in time.
        Timeout = 6 => "timeout",
        /// Any other socket error.
        Io = 7 => "io",
    }
}

/// `sim/camera-server`: where the sim serves its camera over VRPN (the project's own
/// server), announced a few times a second so a mocap started later (or restarted) finds
/// it on the prefix (`--source sim`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
pub struct CameraServer {
    pub header: Header,
    /// IPv4 address the server listens on (TCP and UDP), as a big-endian u32
    /// (127.0.0.1 = 0x7f000001); 0.0.0.0 means every interface: connect to the loopback.
    pub ipv4: u32,
    /// The port (TCP and UDP).
    pub port: u32,
    /// The rigid body's sender name, NUL-padded ASCII (a string in the log).
    #[serde(with = "text")]
    #[schemars(with = "String")]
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
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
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
    /// Frames refused: an orientation that is not a unit quaternion (FAULTS 27).
    #[serde(default)]
    pub non_unit: u64,
    /// Frames refused: turned by more than `w_max·dt + margin` (FAULTS 27).
    #[serde(default)]
    pub rotation_jump: u64,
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
    /// Valid poses published (one per valid frame that no newer frame overtook).
    #[serde(default)]
    pub published_valid: u64,
    /// Stale and Lost poses published: for a rejected frame of a new tick, and for
    /// each tick of silence.
    #[serde(default)]
    pub stale_published: u64,
    /// Ticks of silence (no frame for the staleness bound): poses, not frames.
    #[serde(default)]
    pub silence: u64,
    /// Valid frames a newer frame of the same burst overtook (no pose). The frames
    /// add up: `received = published_valid + rejected (by kind) + overtaken_valid`.
    #[serde(default)]
    pub overtaken_valid: u64,
    /// The body's sensors seen, as a bit mask (bit N: sensor N < 64).
    #[serde(default)]
    pub sensors_seen: u64,
    /// The sensor read (-1: none yet, or a source without sensors).
    #[serde(default)]
    pub sensor: i64,
    /// Reports of the body's other sensors, ignored.
    #[serde(default)]
    pub other_sensors: u64,
    /// Frames per second the source delivered over the last stats period.
    pub rate_hz: f64,
    /// The newest frame's position in the robot frame, m (zero before any).
    pub last_position_m: [f64; 3],
    /// [`LinkState`] as u32 (its name in the log).
    #[serde(with = "AsName::<LinkState>")]
    #[schemars(with = "AsName<LinkState>")]
    pub link: u32,
    /// [`ProblemKind`] as u32 (0: none; its name in the log).
    #[serde(with = "AsName::<ProblemKind>")]
    #[schemars(with = "AsName<ProblemKind>")]
    pub problem_kind: u32,
    /// Why the source delivers nothing, if it does not (a person's words, with the
    /// bodies the server offered), NUL-padded UTF-8.
    #[serde(with = "text")]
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
            non_unit: 0,
            rotation_jump: 0,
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
            published_valid: 0,
            stale_published: 0,
            silence: 0,
            overtaken_valid: 0,
            sensors_seen: 0,
            sensor: -1,
            other_sensors: 0,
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

wire_enum! {
    /// Life-cycle state a node reports in its heartbeat.
    pub enum NodeState {
        Starting = 0 => "starting",
        /// Ports open, waiting to be armed.
        Ready = 1 => "ready",
        /// Armed and working.
        Running = 2 => "running",
        /// Holding (stale input, or standby).
        Holding = 3 => "holding",
        /// A fault is latched.
        Fault = 4 => "fault",
        /// Shutting down.
        Stopping = 5 => "stopping",
    }
}

wire_enum! {
    /// What latched a fault. A fault stops motion until an operator re-arms (FAULTS 21).
    pub enum FaultKind {
        /// No fault latched.
        None = 0 => "none",
        /// driveio: no setpoint within the watchdog while armed. Value: ms since the last one.
        DriveWatchdog = 1 => "drive-watchdog",
        /// mocap: the platform was not tracked for too long. Value: ms without a valid pose.
        LostTracking = 2 => "lost-tracking",
        /// tension: held gravity for longer than the bound (a stalled or missing controller).
        /// Value: ticks held.
        HoldTimeout = 3 => "hold-timeout",
        /// driveio: a measured tension left [f_min, f_max]. Value: the tension, N.
        TensionLimit = 4 => "tension-limit",
        /// tension: too many ticks infeasible or saturated. Value: their share, %.
        Saturation = 5 => "saturation",
        /// driveio: the drive link failed, or its answers came late too often. Value: a
        /// [`super::DriveLinkFault`] packed into the number (what happened, in which call,
        /// its figures).
        DriveLink = 6 => "drive-link",
        /// launcher: a process crashed again and again and was given up. Value: restarts.
        CrashLoop = 7 => "crash-loop",
        /// A stage failed (an error it cannot ride through). Value: 0.
        StageError = 8 => "stage-error",
        /// Another node's fault, relayed by the launcher: stop motion and hold. Value: 0.
        Relayed = 9 => "relayed",
        /// driveio: started while the set was armed (its predecessor died): the drives stay
        /// safe until an operator re-arms. Value: 0.
        Restarted = 10 => "restarted",
        /// mocap: the camera pose and the pose from the drives' cable lengths diverged
        /// beyond `run.fk_divergence_fault_mm`. Value: a [`super::FkDivergenceFault`]
        /// packed into the number (the divergence and the threshold).
        FkDivergence = 11 => "fk-divergence",
    }
}

wire_enum! {
    /// A controller slot: which `wrench/*` topic a controller publishes on.
    pub enum Slot {
        /// `wrench/a`.
        A = 0 => "a",
        /// `wrench/b`.
        B = 1 => "b",
    }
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

/// The wire value of [`Health::slot`] for a node that has no controller slot.
pub const NO_SLOT: u32 = u32::MAX;

/// The names of [`Health::slot`] in the log: a [`Slot`]'s, or `none` for [`NO_SLOT`].
pub enum HealthSlot {}

impl WireEnum for HealthSlot {
    const WHAT: &'static str = "Slot";
    const VARIANTS: &'static [(u32, &'static str)] = &[(0, "a"), (1, "b"), (NO_SLOT, "none")];
}

/// `health`: a heartbeat every node publishes a few times a second, and at once when its
/// state or latched fault changes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
pub struct Health {
    pub header: Header,
    /// Node name, NUL-padded ASCII (a string in the log).
    #[serde(with = "text")]
    #[schemars(with = "String")]
    pub name: [u8; NAME_LEN],
    /// OS process id.
    pub pid: u32,
    /// [`NodeState`] as u32 (its name in the log).
    #[serde(with = "AsName::<NodeState>")]
    #[schemars(with = "AsName<NodeState>")]
    pub state: u32,
    /// Ticks processed since start.
    pub ticks: u64,
    /// Input samples rejected since start.
    pub rejected: u64,
    /// Deadline misses since start.
    pub deadline_misses: u64,
    /// Samples dropped (logger) since start.
    pub dropped: u64,
    /// [`FaultKind`] of the latched fault as u32 (0 = none; its name in the log).
    #[serde(with = "AsName::<FaultKind>")]
    #[schemars(with = "AsName<FaultKind>")]
    pub fault: u32,
    /// Controller [`Slot`] as u32, or [`NO_SLOT`] (`a`, `b` or `none` in the log).
    #[serde(with = "AsName::<HealthSlot>")]
    #[schemars(with = "AsName<HealthSlot>")]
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

wire_enum! {
    /// Operator commands, broadcast by the launcher.
    pub enum Command {
        /// Stay ready; nothing moves.
        Standby = 0 => "standby",
        /// Arm: drives follow setpoints, the planner starts the trajectory.
        Arm = 1 => "arm",
        /// Ordered stop: planner stops, controller holds, drives go safe.
        Stop = 2 => "stop",
        /// Shut down the process set.
        Shutdown = 3 => "shutdown",
        /// Switch the active controller slot to `active_slot` at `at_tick`; nothing else changes.
        Select = 4 => "select",
        /// A fault latched somewhere (relayed by the launcher): the planner makes a controlled
        /// stop, tension holds, until an operator re-arms.
        Fault = 5 => "fault",
    }
}

/// `system/command`: the operator's word, broadcast by the launcher.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
pub struct SystemCommand {
    pub header: Header,
    /// [`Command`] as u32 (its name in the log).
    #[serde(with = "AsName::<Command>")]
    #[schemars(with = "AsName<Command>")]
    pub command: u32,
    /// Controller [`Slot`] that drives from `at_tick` on, as u32 (its name in the log).
    #[serde(with = "AsName::<Slot>")]
    #[schemars(with = "AsName<Slot>")]
    pub active_slot: u32,
    /// Incremented at every deliberate change, so a re-sent command is recognised.
    pub epoch: u64,
    /// Tick at which the command takes effect: every process applies it before it handles
    /// the first sample of this tick, so all switch at the same tick boundary (0 = at once).
    pub at_tick: u64,
}

wire_enum! {
    /// What the launcher asks of the planner on `planner/goal` ([`PlannerGoal`]).
    pub enum GoalKind {
        /// Start the trajectory named in the goal's text at its tick (`taut go`): from
        /// where the reference rests, with an approach to its first point if needed.
        Go = 1 => "go",
        /// A controlled stop of the current trajectory; the set stays armed (`taut hold`).
        Hold = 2 => "hold",
    }
}

/// Length of [`PlannerGoal::trajectory`], bytes (the same as a request's text).
pub const GOAL_TEXT_LEN: usize = PROBLEM_TEXT_LEN;

/// `planner/goal`: the operator's next goal for the planner, published by the launcher
/// only (`taut go`, `taut hold`). It takes effect for the first reference of tick ≥
/// `at_tick`, as a `system/command` does.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
pub struct PlannerGoal {
    /// `tick`: 0 (a goal belongs to no tick of the chain: `at_tick` says when it takes
    /// effect, so it never moves a stage's command schedule ahead).
    pub header: Header,
    /// +1 at every goal the launcher sends, so a re-sent one is recognised.
    pub epoch: u64,
    /// The tick the goal takes effect at.
    pub at_tick: u64,
    /// [`GoalKind`] as u32 (its name in the log).
    #[serde(with = "AsName::<GoalKind>")]
    #[schemars(with = "AsName<GoalKind>")]
    pub kind: u32,
    /// Padding (not logged).
    #[serde(skip)]
    pub _pad: u32,
    /// `Go`: the trajectory, a preset name or a waypoint file's absolute path
    /// (NUL-padded UTF-8); empty for `Hold`.
    #[serde(with = "text")]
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

getter!(Health, state, NodeState);

getter!(Health, fault, FaultKind);

getter!(SystemCommand, command, Command);

getter!(SystemCommand, active_slot, Slot);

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

impl MocapStats {
    /// `link` decoded.
    pub fn link_state(&self) -> Result<LinkState, Unknown> {
        LinkState::decode(self.link)
    }
    /// `problem_kind` decoded.
    pub fn problem(&self) -> Result<ProblemKind, Unknown> {
        ProblemKind::decode(self.problem_kind)
    }
}

plain!(
    CameraServer = "taut.CameraServer.v1",
    MocapStats = "taut.MocapStats.v2",
    Health = "taut.Health.v3",
    SystemCommand = "taut.SystemCommand.v2",
    PlannerGoal = "taut.PlannerGoal.v1",
);

impl_sample!(CameraServer, MocapStats, Health, SystemCommand, PlannerGoal);
