//! The camera vs cable-length cross-check's figures (`mocap/fk`): over every camera pose
//! mocap compared with its forward kinematics, the whole run long (the check does not
//! depend on the trajectory running: at rest it compares as well).

use serde::Serialize;
use taut_core::msg::FkCheck;

/// RMS and largest divergence, mm, and over how many camera poses.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Divergence {
    pub rms: f64,
    pub max: f64,
    /// Camera poses compared.
    pub poses: u64,
    /// RMS and largest angle between the orientations, degrees (6-DOF robots only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rms_deg: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_deg: Option<f64>,
}

/// Sums over the compared checks.
#[derive(Debug, Default)]
pub(super) struct FkSums {
    n: u64,
    sq: f64,
    max: f64,
    sq_deg: f64,
    max_deg: f64,
    any_deg: bool,
}

impl FkSums {
    pub(super) fn add(&mut self, c: &FkCheck) {
        if c.compared == 0 || !c.divergence_mm.is_finite() {
            return;
        }
        self.n += 1;
        self.sq += c.divergence_mm * c.divergence_mm;
        self.max = self.max.max(c.divergence_mm);
        if c.divergence_deg.is_finite() && c.divergence_deg != 0.0 {
            self.any_deg = true;
        }
        let deg = if c.divergence_deg.is_finite() {
            c.divergence_deg
        } else {
            0.0
        };
        self.sq_deg += deg * deg;
        self.max_deg = self.max_deg.max(deg);
    }

    pub(super) fn finish(&self) -> Option<Divergence> {
        (self.n > 0).then(|| Divergence {
            rms: (self.sq / self.n as f64).sqrt(),
            max: self.max,
            poses: self.n,
            rms_deg: self.any_deg.then(|| (self.sq_deg / self.n as f64).sqrt()),
            max_deg: self.any_deg.then_some(self.max_deg),
        })
    }
}

/// The human line.
pub fn line(d: &Option<Divergence>) -> String {
    match d {
        None => "fk divergence  - (no camera pose compared with the cable lengths)".into(),
        Some(d) => {
            let deg = match (d.rms_deg, d.max_deg) {
                (Some(r), Some(m)) => format!("; angle rms {r:.4}° max {m:.4}°"),
                _ => String::new(),
            };
            format!(
                "fk divergence  rms {:.3} mm  max {:.3} mm over {} camera poses (camera vs cable lengths){deg}",
                d.rms, d.max, d.poses
            )
        }
    }
}
