//! The topic table: every topic taut exchanges, its sample type and its QoS.
//!
//! A topic is a typed constant ([`Topic<T>`]): opening a port with the wrong
//! sample type is a compile error, and every process opens a topic with the
//! same QoS because they all read it from this one table. Each topic lives at
//! the iceoryx2 service name `<prefix>/<name>` (see the runtime crate), and has a
//! pub-sub service plus an event service of the same name, so a subscriber
//! can be woken by the arrival of a sample.
//!
//! Common rules, applied to every row:
//! - publishers never block: safe overflow is on and the backpressure
//!   strategy is "discard" (a full subscriber buffer loses its *oldest*
//!   sample), so a stalled subscriber such as a logger on a slow disk cannot
//!   slow the control path (FAULTS 14);
//! - the service-wide subscriber buffer is [`MAX_BUFFER`] deep so the logger
//!   can ask for a deep buffer; each control-path subscriber asks for
//!   [`Qos::subscriber_buffer`] only (newest-wins, a stale backlog is useless).

use crate::msg::{
    CameraFrame, CameraServer, DriveCommand, DriveFeedback, FkCheck, Health, LauncherRequest,
    LauncherResponse, MocapStats, PlannerGoal, Pose, Reference, Sample, SensorFrame, Slot,
    SystemCommand, TensionSetpoint, Truth, WrenchCommand,
};
use core::marker::PhantomData;

/// Deepest subscriber buffer a service allows (the logger's), samples. 2048 samples
/// are 2 s of a 1 kHz topic and ~250 ms of a lockstep run (~8 kHz): the logger can
/// be starved of CPU that long without losing a sample. The cost is shared memory:
/// each publisher preallocates max_subscribers × (buffer + 2) samples (~3 MB for a
/// 200-byte sample with 8 subscribers), ~40 MB for the whole process set.
pub const MAX_BUFFER: usize = 2048;

/// Quality of service of one topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Most publishers the service accepts at once; 1 on command topics so a rogue
    /// second publisher is refused (FAULTS 18).
    pub max_publishers: usize,
    /// Most subscribers the service accepts at once.
    pub max_subscribers: usize,
    /// Samples a late-joining subscriber receives from each publisher's history (0 = none).
    pub history: usize,
    /// Buffer a subscriber gets unless it asks for another one, samples.
    pub subscriber_buffer: usize,
}

/// Command topics: one publisher only, a few readers (tension, logger, shadow).
const COMMAND: Qos = Qos {
    max_publishers: 1,
    max_subscribers: 8,
    history: 0,
    subscriber_buffer: 2,
};

/// Streams: one publisher at a time (a restarted process reclaims the slot once the
/// dead node is cleaned up) but up to two so a replacement can start before the old
/// one is reaped.
const STREAM: Qos = Qos {
    max_publishers: 2,
    max_subscribers: 8,
    history: 0,
    subscriber_buffer: 2,
};

/// A topic: its name (below the prefix), its sample type and its QoS.
#[derive(Debug)]
pub struct Topic<T> {
    /// Name below the prefix, e.g. `drive/command`.
    pub name: &'static str,
    /// The topic's QoS.
    pub qos: Qos,
    _t: PhantomData<fn() -> T>,
}

impl<T> Clone for Topic<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Topic<T> {}

impl<T: Sample> Topic<T> {
    /// A topic called `name` with `qos` (the table below is the place for taut's own).
    pub const fn new(name: &'static str, qos: Qos) -> Self {
        Self {
            name,
            qos,
            _t: PhantomData,
        }
    }
}

/// `camera`: every frame mocap's camera source delivered, in the robot frame with its
/// tick, the camera's own time and the receive time, before validation: the raw record
/// the log keeps and `replay:` reads. A stream (only mocap writes it).
pub const CAMERA: Topic<CameraFrame> = Topic::new("camera", STREAM);
/// `sim/camera-server`: where the sim serves its camera over VRPN (address, port, body),
/// announced a few times a second for `taut-mocap --source sim`. A stream.
pub const CAMERA_SERVER: Topic<CameraServer> = Topic::new("sim/camera-server", STREAM);
/// `mocap/stats`: mocap's source and validation counters, a few times a second (read by
/// `taut track`). A stream.
pub const MOCAP_STATS: Topic<MocapStats> = Topic::new("mocap/stats", STREAM);
/// `mocap/fk`: mocap's forward kinematics from the drives' cable lengths, one per
/// camera pose (the cross-check: the divergence from the camera) or per tick of the
/// `encoders` source; logged, read by `taut status` and `taut report`. A stream.
pub const MOCAP_FK: Topic<FkCheck> = Topic::new("mocap/fk", STREAM);
/// `pose`: validated pose; wakes planner, controller and tension. A stream (only mocap writes).
pub const POSE: Topic<Pose> = Topic::new("pose", STREAM);
/// `reference`: x_d for the next tick. A command topic: a second planner is refused.
pub const REFERENCE: Topic<Reference> = Topic::new("reference", COMMAND);
/// `wrench/a`: controller slot a. A command topic: one controller per slot; a second
/// controller runs in the other slot for hot swap.
pub const WRENCH_A: Topic<WrenchCommand> = Topic::new("wrench/a", COMMAND);
/// `wrench/b`: controller slot b (see [`WRENCH_A`]).
pub const WRENCH_B: Topic<WrenchCommand> = Topic::new("wrench/b", COMMAND);
/// `tension`: cable setpoints. A command topic: only tension may command driveio.
pub const TENSION: Topic<TensionSetpoint> = Topic::new("tension", COMMAND);
/// `drive/command`: what reaches the drives. A command topic: only driveio may write it.
pub const DRIVE_COMMAND: Topic<DriveCommand> = Topic::new("drive/command", COMMAND);
/// `sim/sensors`: simulated force sensors and encoders. A stream (only the sim writes).
pub const SIM_SENSORS: Topic<SensorFrame> = Topic::new("sim/sensors", STREAM);
/// `drive/feedback`: driveio's report. A stream.
pub const DRIVE_FEEDBACK: Topic<DriveFeedback> = Topic::new("drive/feedback", STREAM);
/// `sim/truth`: the simulated true state, for evaluation. A stream.
pub const SIM_TRUTH: Topic<Truth> = Topic::new("sim/truth", STREAM);
/// `health`: heartbeats of every node. Many publishers (one per node); history 1 so a
/// late joiner (`taut status`) sees each node's latest beat at once.
pub const HEALTH: Topic<Health> = Topic::new(
    "health",
    Qos {
        max_publishers: 32,
        max_subscribers: 8,
        history: 1,
        subscriber_buffer: 32,
    },
);
/// `system/command`: the operator's word. A command topic (only the launcher) with
/// history 1 so a late joiner sees the latest command and epoch.
pub const SYSTEM_COMMAND: Topic<SystemCommand> = Topic::new(
    "system/command",
    Qos {
        max_publishers: 1,
        max_subscribers: 16,
        history: 1,
        subscriber_buffer: 4,
    },
);

/// `planner/goal`: the operator's goals for the planner (`taut go`, `taut hold`), each
/// at a tick. A command topic: only the launcher writes it; no history, so a restarted
/// planner never acts on a goal meant for its predecessor.
pub const PLANNER_GOAL: Topic<PlannerGoal> = Topic::new(
    "planner/goal",
    Qos {
        subscriber_buffer: 4,
        ..COMMAND
    },
);

/// A request-response service: its name below the prefix, its request and response
/// types, and who may use it. Clients wake the server through the event service of the
/// same name; the server wakes its clients through the event service `response_event`.
#[derive(Debug)]
pub struct RequestService<Req, Resp> {
    /// Name below the prefix of the request-response service and of the server's event
    /// service, e.g. `launcher/request`.
    pub name: &'static str,
    /// Name below the prefix of the event service that wakes the clients.
    pub response_event: &'static str,
    /// Most servers at once (1: one launcher per prefix).
    pub max_servers: usize,
    /// Most clients at once.
    pub max_clients: usize,
    /// Requests one client may have in flight.
    pub max_active_requests_per_client: usize,
    /// Responses buffered per request (a request may be answered more than once).
    pub max_response_buffer: usize,
    _t: PhantomData<fn() -> (Req, Resp)>,
}

impl<Req, Resp> Clone for RequestService<Req, Resp> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<Req, Resp> Copy for RequestService<Req, Resp> {}

/// `launcher/request`: requests into a running `taut up` (stop today; swap, status, arm,
/// go and hold later), answered by the launcher, the one server per prefix (a second
/// `taut up` on the prefix is refused before it gets here: `system/command` has its one
/// publisher). The launcher stays the only publisher of `system/command`: a request
/// asks it to act, it never publishes for the client.
pub const LAUNCHER: RequestService<LauncherRequest, LauncherResponse> = RequestService {
    name: "launcher/request",
    response_event: "launcher/response",
    max_servers: 1,
    max_clients: 8,
    max_active_requests_per_client: 2,
    max_response_buffer: 4,
    _t: PhantomData,
};

/// The wrench topic of a controller slot: `wrench/a` or `wrench/b`.
pub fn wrench(slot: Slot) -> Topic<WrenchCommand> {
    match slot {
        Slot::A => WRENCH_A,
        Slot::B => WRENCH_B,
    }
}

/// Visits every topic with its sample type (the logger subscribes to each this way).
pub trait TopicVisitor {
    fn visit<T: Sample>(&mut self, topic: &Topic<T>);
}

/// Calls `v.visit` once for every topic of the table, in a fixed order.
pub fn for_each_topic(v: &mut impl TopicVisitor) {
    v.visit(&CAMERA);
    v.visit(&POSE);
    v.visit(&REFERENCE);
    v.visit(&WRENCH_A);
    v.visit(&WRENCH_B);
    v.visit(&TENSION);
    v.visit(&DRIVE_COMMAND);
    v.visit(&SIM_SENSORS);
    v.visit(&DRIVE_FEEDBACK);
    v.visit(&SIM_TRUTH);
    v.visit(&HEALTH);
    v.visit(&SYSTEM_COMMAND);
    v.visit(&CAMERA_SERVER);
    v.visit(&MOCAP_STATS);
    v.visit(&PLANNER_GOAL);
    v.visit(&MOCAP_FK);
}

/// Names of every topic, in the order of [`for_each_topic`].
pub fn all_names() -> Vec<&'static str> {
    struct Names(Vec<&'static str>);
    impl TopicVisitor for Names {
        fn visit<T: Sample>(&mut self, topic: &Topic<T>) {
            self.0.push(topic.name);
        }
    }
    let mut n = Names(Vec::new());
    for_each_topic(&mut n);
    n.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_topic_is_listed_once_and_fits_the_service_buffer() {
        struct Check(Vec<&'static str>);
        impl TopicVisitor for Check {
            fn visit<T: Sample>(&mut self, t: &Topic<T>) {
                assert!(t.qos.subscriber_buffer >= 1 && t.qos.subscriber_buffer <= MAX_BUFFER);
                assert!(t.qos.history <= t.qos.subscriber_buffer);
                assert!(!self.0.contains(&t.name), "{} listed twice", t.name);
                self.0.push(t.name);
            }
        }
        let mut c = Check(Vec::new());
        for_each_topic(&mut c);
        assert_eq!(c.0.len(), 16);
    }

    #[test]
    fn command_topics_allow_exactly_one_publisher() {
        for name in [
            "tension",
            "drive/command",
            "wrench/a",
            "wrench/b",
            "reference",
        ] {
            assert!(all_names().contains(&name));
        }
        assert_eq!(TENSION.qos.max_publishers, 1);
        assert_eq!(DRIVE_COMMAND.qos.max_publishers, 1);
        assert_eq!(WRENCH_A.qos.max_publishers, 1);
        assert_eq!(WRENCH_B.qos.max_publishers, 1);
        assert_eq!(REFERENCE.qos.max_publishers, 1);
        assert_eq!(PLANNER_GOAL.qos.max_publishers, 1);
        assert_eq!(SYSTEM_COMMAND.qos.max_publishers, 1);
        const { assert!(HEALTH.qos.max_publishers > 8) };
    }

    #[test]
    fn late_joiners_see_history_only_on_health_and_system_command() {
        assert_eq!(HEALTH.qos.history, 1);
        assert_eq!(SYSTEM_COMMAND.qos.history, 1);
        assert_eq!(POSE.qos.history, 0);
        assert_eq!(wrench(Slot::B).name, "wrench/b");
        assert_eq!(wrench(Slot::A).name, "wrench/a");
    }
}
