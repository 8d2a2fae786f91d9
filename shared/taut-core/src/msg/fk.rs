//! Forward kinematics in the chain: mocap's cross-check of the camera pose against the
//! pose the drives' cable lengths give (`mocap/fk`), where mocap's pose came from, and
//! the fault a divergence beyond the launch file's threshold latches.

use super::wire::*;
use super::*;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

wire_enum! {
    /// Where mocap's published pose came from.
    pub enum PoseSource {
        /// The camera (the default).
        Camera = 0 => "camera",
        /// Forward kinematics from the drives' cable lengths (`--mocap encoders`, or
        /// `run.on_lost_tracking = "encoder-hold"` after the camera lost the platform).
        Encoders = 1 => "encoders",
    }
}

/// `mocap/fk`: one forward-kinematics solve of mocap, on each camera pose (the
/// cross-check) or each tick of the `encoders` source: the pose the newest drive
/// lengths give, seeded by the previous solve, and how far it is from the camera's.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
pub struct FkCheck {
    /// The tick and measurement time of the pose it was made for.
    pub header: Header,
    /// The camera's position, m (the last valid one when the camera has none).
    pub camera_position_m: [f64; 3],
    /// The camera's orientation, unit quaternion x, y, z, w.
    pub camera_orientation_xyzw: [f64; 4],
    /// The pose the cable lengths give: position, m.
    pub fk_position_m: [f64; 3],
    /// The pose the cable lengths give: orientation, unit quaternion x, y, z, w (the
    /// seed's, the identity, on a robot controlled in position only).
    pub fk_orientation_xyzw: [f64; 4],
    /// ‖camera position − FK position‖, mm; meaningful when `compared` is 1.
    pub divergence_mm: f64,
    /// The angle between the two orientations, degrees (0 on a 3-DOF robot).
    pub divergence_deg: f64,
    /// RMS over the camera poses compared since the process started, mm.
    pub rms_mm: f64,
    /// Largest divergence since the process started, mm.
    pub max_mm: f64,
    /// Camera poses compared since the process started.
    pub compared_total: u64,
    /// The fault threshold, mm (0: no fault).
    pub threshold_mm: f64,
    /// RMS of the length residual at the solution, mm.
    pub residual_mm: f64,
    /// Pose error per length error at the solution (1/σ_min of the Jacobian).
    pub gain: f64,
    /// Wall time of the solve, µs.
    pub solve_us: f64,
    /// Tick of the drive feedback whose lengths were solved.
    pub lengths_tick: u64,
    /// Levenberg–Marquardt iterations.
    pub iterations: u32,
    /// 1 when the solve did not converge or its gain exceeds the bound.
    pub ill_conditioned: u32,
    /// 1 when this solve was compared with a valid camera pose.
    pub compared: u32,
    /// [`PoseSource`] of the pose mocap published this tick (its name in the log).
    #[serde(with = "AsName::<PoseSource>")]
    #[schemars(with = "AsName<PoseSource>")]
    pub source: u32,
}

getter!(FkCheck, source, PoseSource);

plain!(FkCheck = "taut.FkCheck.v1",);

impl_sample!(FkCheck);

/// What an `fk-divergence` fault latched on, packed into the fault's one number: the
/// divergence and the threshold, each in hundredths of a millimetre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FkDivergenceFault {
    /// The divergence that latched it, mm.
    pub divergence_mm: f64,
    /// The threshold it exceeded, mm.
    pub threshold_mm: f64,
}

/// Hundredths of a millimetre below the threshold's place in the packed value.
const THRESHOLD_PLACE: f64 = 1e8;

impl FkDivergenceFault {
    /// The fault's value: threshold (0.01 mm, ≤ 1e5) × 1e8 + divergence (0.01 mm,
    /// capped below 1e8): exact in an f64.
    pub fn value(&self) -> f64 {
        let cents = |x: f64| (x.max(0.0) * 100.0).round();
        cents(self.threshold_mm).min(1e5) * THRESHOLD_PLACE
            + cents(self.divergence_mm).min(THRESHOLD_PLACE - 1.0)
    }

    /// Unpacks [`Self::value`]; `None` for a value that is no such packing.
    pub fn from_value(v: f64) -> Option<Self> {
        if !(v.is_finite() && v >= 0.0) {
            return None;
        }
        let t = (v / THRESHOLD_PLACE).floor();
        let d = v - t * THRESHOLD_PLACE;
        Some(Self {
            divergence_mm: d / 100.0,
            threshold_mm: t / 100.0,
        })
    }

    /// In a person's words.
    pub fn describe(&self) -> String {
        format!(
            "fk divergence: the camera and the cable-length poses are {:.2} mm apart, beyond the threshold of {:.2} mm (run.fk_divergence_fault_mm): a slipped cable, a calibration error or a loose pulley",
            self.divergence_mm, self.threshold_mm
        )
    }
}
