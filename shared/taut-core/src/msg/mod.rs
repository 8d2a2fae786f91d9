//! Message contracts: one `#[repr(C)]`, `Copy`, plain-data type per topic.
//!
//! Every type here is defined once and linked by every process. Each carries an
//! explicit, versioned type name (`taut.<Type>.v<N>`, [`Plain::TYPE_NAME`]): the
//! transport refuses to connect two processes built from different layouts
//! (`IncompatibleTypes`) instead of letting one read garbage. Bump the version when a
//! layout changes.
//!
//! Every sample starts with the same [`Header`]. Units are in the field names and are
//! SI throughout. By file:
//! - [`header`]: the header;
//! - [`chain`]: the control chain's samples (camera frame, pose, reference, wrench,
//!   tension setpoint);
//! - [`drive`]: drive command, sensors, feedback, the sim's truth;
//! - [`fk`]: mocap's forward-kinematics cross-check, the pose source, the
//!   divergence fault;
//! - [`drive_link`]: what latched a drive-link fault, packed into the fault's value;
//! - [`system`]: heartbeats, node states and faults, the operator's command, the
//!   planner's goals, the camera link's diagnostics;
//! - [`launcher`]: the launcher's request channel;
//! - [`wire`]: what they share ([`Plain`], [`Sample`], `wire_enum!`, typed getters);
//! - [`log_form`]: how each type's wire form maps to the JSON of the run log (enums as
//!   names, text as strings, cable arrays cut to the cable count, no padding).
//!
//! The topic names and their QoS live in [`crate::topics`]; this module holds only the
//! payloads.

pub mod chain;
mod describe;
pub mod drive;
pub mod drive_link;
pub mod fk;
pub mod header;
pub mod launcher;
pub mod log_form;
pub mod system;
pub mod wire;

pub use chain::*;
pub use drive::*;
pub use drive_link::*;
pub use fk::*;
pub use header::*;
pub use launcher::*;
pub use log_form::{AsName, WireEnum};
pub use system::*;
pub use wire::{all_finite, Plain, Sample, Unknown};

/// Most drives (tension channels) a sample can carry. The robot file may declare fewer;
/// the count travels in each sample (`n_cables`) and unused slots are zero. (A drive
/// may wind several of the plant's cables; the samples carry drives.)
pub const MAX_CABLES: usize = 8;

/// Most cables of the plant a [`Truth`] sample carries (a drive may wind several).
pub const MAX_PLANT_CABLES: usize = 16;

/// Length of the fixed node-name field in [`Health`].
pub const NAME_LEN: usize = 24;

#[cfg(test)]
mod tests;
