//! Camera input: the sources the mocap process reads, and the boundary they
//! pass before anything is published.
//!
//! - [`vrpn`]: a VRPN tracker client (the Nokov, Vicon, Motive and Qualisys
//!   stream) for both connection forms, and the project's own VRPN tracker
//!   server (the simulator's camera, and the client's test peer);
//! - [`natnet`]: OptiTrack NatNet rigid-body frames over UDP;
//! - [`replay`]: a recorded run's `camera` channel, at its recorded timing or
//!   in lockstep;
//! - [`transform`]: camera frame → robot frame (axes, handedness, offset, units);
//! - [`source`]: the source string (`vrpn:Tracker0@10.1.1.198`, ...) and the one
//!   trait every source implements;
//! - [`ingest`]: a source frame → transform → control tick → validation →
//!   the pose to publish.
//!
//! Every network source is non-blocking and driven from outside: it owns an
//! epoll fd that becomes readable when it has something to do
//! ([`source::CameraSource::fd`]), reports its next timer
//! ([`source::CameraSource::next_deadline_ns`]) and reads without blocking in
//! [`source::CameraSource::poll`]. Time is passed in (monotonic ns), never read
//! inside.
//!
//! **Never run against real hardware.** The VRPN client has run only against
//! the project's own VRPN server and a hand-made peer, never against a real
//! Nokov, Vicon, Motive or Qualisys server; the NatNet decoder only against
//! frames the project encodes itself, never against real Motive.
//! Every protocol fact they rely on was checked against the reference
//! sources (VRPN 07.38, the NatNet SDK samples); the first lab session must
//! confirm them with `taut track`.

pub mod exercise;
pub mod ingest;
pub mod io;
pub mod natnet;
pub mod replay;
pub mod source;
pub mod transform;
pub mod vrpn;

#[cfg(test)]
mod fuzz;
#[cfg(test)]
mod tests;

/// One frame of one rigid body as a source delivers it, before the transform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SourceFrame {
    /// Position in the camera's frame and unit (see [`transform`]).
    pub position: [f64; 3],
    /// Orientation in the camera's frame, unit quaternion x, y, z, w.
    pub orientation_xyzw: [f64; 4],
    /// The camera system's own time of the frame, ns on its clock, where the
    /// protocol carries one (VRPN: the report's time; NatNet: the frame timestamp).
    pub t_frame_ns: Option<u64>,
    /// The camera system's frame counter, where the protocol carries one (NatNet).
    pub frame_seq: Option<u64>,
    /// A control tick the source itself carries (a replay of a recorded run);
    /// `None`: the tick is derived from the frame time ([`ingest::TickClock`]).
    pub tick: Option<u64>,
    /// When the frame was received, monotonic ns (end-to-end latency starts here).
    pub t_recv_ns: u64,
    /// A measured velocity in the camera's frame and unit per second, where the
    /// source carries one (VRPN `vrpn_Tracker Velocity` reports of the same time).
    pub velocity: Option<[f64; 3]>,
    /// A measured angular velocity in the camera's axes, rad/s, where the source carries
    /// one (VRPN: the velocity report's incremental quaternion over its interval).
    pub angular_velocity: Option<[f64; 3]>,
    /// The protocol's tracking flag (VRPN has none: true for every report).
    pub tracked: bool,
    /// Increments with each new session of the source (a reconnect, a server
    /// restart): the camera's clock and counter may have restarted.
    pub epoch: u32,
}

/// What a source has counted since it was opened.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct SourceCounters {
    /// Frames of the selected body delivered.
    pub received: u64,
    /// Input that could not be decoded (bad framing, bad lengths, unknown system
    /// types, garbage datagrams). Each also goes to the log line of the source.
    pub malformed: u64,
    /// Reports whose sender or type was not described yet (dropped, as the
    /// reference client does).
    pub unknown_sender: u64,
    /// Reports of other bodies on the same link (ignored, not an error).
    pub other_bodies: u64,
    /// Sessions established (handshake completed).
    pub sessions: u64,
    /// Sessions lost (peer closed, timeout, framing lost).
    pub disconnects: u64,
    /// The body's sensors seen, as a bit mask (bit N: sensor N, for N < 64; VRPN: a
    /// tracker may send several sensors per frame).
    pub sensors_seen: u64,
    /// The sensor read: the one asked for (`?sensor=N`), else the first one seen.
    pub sensor: Option<i32>,
    /// Reports of the body's other sensors (ignored: one sensor is one pose).
    pub other_sensors: u64,
}

pub use taut_core::msg::{LinkState, ProblemKind};

/// Why a source delivers nothing, for `taut track`'s exit message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LinkProblem {
    /// Nothing listens at the server's address.
    #[error("connection refused by {addr}")]
    Refused { addr: String },
    /// The server speaks another major version of the protocol.
    #[error("handshake version mismatch: the server speaks {got:?}")]
    VersionMismatch { got: String },
    /// The peer's first bytes are not the protocol's greeting.
    #[error("handshake failed: {reason}")]
    Handshake { reason: String },
    /// The server streams other bodies but not the one asked for.
    #[error("no such rigid body {body:?}; the server offered {offered:?}")]
    NoSuchBody { body: String, offered: Vec<String> },
    /// The link is up but no frame arrived.
    #[error("no data from {addr}")]
    NoData { addr: String },
    /// The server did not answer in time (connect, callback, handshake, liveness).
    #[error("no answer from {addr}: {what}")]
    Timeout { addr: String, what: &'static str },
    /// Any other socket error.
    #[error("link error with {addr}: {reason}")]
    Io { addr: String, reason: String },
}

impl LinkProblem {
    /// Its kind, as `mocap/stats` carries it.
    pub fn kind(&self) -> ProblemKind {
        match self {
            LinkProblem::Refused { .. } => ProblemKind::Refused,
            LinkProblem::VersionMismatch { .. } => ProblemKind::VersionMismatch,
            LinkProblem::Handshake { .. } => ProblemKind::Handshake,
            LinkProblem::NoSuchBody { .. } => ProblemKind::NoSuchBody,
            LinkProblem::NoData { .. } => ProblemKind::NoData,
            LinkProblem::Timeout { .. } => ProblemKind::Timeout,
            LinkProblem::Io { .. } => ProblemKind::Io,
        }
    }
}
