//! Reference trajectories: x_d, ẋ_d, ẍ_d and q_d, ω_d, α_d, all analytic (never
//! differentiated numerically), relative to the robot's home and returned in frame
//! coordinates, SI units, angular rates in the world frame.
//!
//! Presets:
//! - `spiral-sim`: the paper's eq. 32 (mm, s): x = 10t cos πt, y = 10t sin πt,
//!   z = 20t. The paper gives no duration; we run it for **10 s**, which
//!   reaches a 100 mm radius and 200 mm height (the extent of Fig. 4's spiral
//!   within our frame) and five full turns.
//! - `spiral-6d`: `spiral-sim` with the platform tilting ±10° about x and y, 90° apart
//!   in phase at the spiral's π rad/s, the amplitude raised over the first second
//!   ([`spiral::Tilt`]).
//! - `spiral-exp`: eq. 35: x = 0.5t cos 0.05πt, y = 0.5t sin 0.05πt, z = t, 200 s.
//! - `triangle`: A(0,0,0) → B(−140,−80,300) → C(100,150,100) → A mm (section 5.3),
//!   each leg with a sinusoidal speed rise to 10 mm/s, a hold, and a
//!   sinusoidal fall to 0 (2 s ramps).
//! - `hold`: stay at home for 10 s.
//! - a waypoint file (TOML, see [`WaypointFile`]) with the same leg profile, driving
//!   the orientation too when the waypoints carry one ([`legs`]).
//!
//! A trajectory never steps the reference (FAULTS 23): one whose first point is not
//! where the platform starts (the robot's home, where the sim starts it and where the
//! operator homes the real one) first approaches it along a straight leg with the same
//! sinusoidal speed profile, at [`APPROACH_SPEED_MPS`] with [`APPROACH_RAMP_S`] ramps
//! ([`Trajectory::starting_at`]); the feasibility check covers the approach too.
//!
//! Every number of a waypoint file is bounded ([`MAX_WAYPOINTS`], [`MIN_SPEED_MM_S`],
//! the drives' cable speed, [`MIN_RAMP_S`]..=[`MAX_RAMP_S`], [`MAX_DURATION_S`]), so
//! no input makes a run, a check or `taut sim` last for ever.

use crate::robot::Robot;
use nalgebra::{UnitQuaternion, Vector3};
use std::f64::consts::PI;
use std::path::Path;

mod check;
mod file;
pub mod legs;
pub mod spiral;
mod stop;

pub use check::{
    check_feasible, check_feasible_with, check_workspace_margin, CheckSettings, Infeasible,
    CHECK_SAMPLES_PER_PIECE, DEFAULT_WORKSPACE_MARGIN_N, MAX_WORKSPACE_MARGIN_N,
};
pub use file::{WaypointFile, MAX_RATE_DEG_S, MIN_RATE_DEG_S};
pub use legs::Legs;
pub use spiral::{Spiral, Tilt};
pub use stop::{StopRamp, STOP_ANGULAR_DECEL_RPS2, STOP_DECEL_MPS2};

/// One point of a reference: x_d, ẋ_d, ẍ_d in frame coordinates (m, m/s, m/s²) and
/// q_d (body → world), ω_d, α_d (world frame, rad/s, rad/s²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefPoint {
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub acceleration: Vector3<f64>,
    pub orientation: UnitQuaternion<f64>,
    pub angular_velocity: Vector3<f64>,
    pub angular_acceleration: Vector3<f64>,
}

impl RefPoint {
    /// At rest at `p`, unrotated.
    pub fn rest(p: Vector3<f64>) -> Self {
        Self::translational(p, Vector3::zeros(), Vector3::zeros())
    }

    /// A translation only (the orientation the identity, at rest).
    pub fn translational(p: Vector3<f64>, v: Vector3<f64>, a: Vector3<f64>) -> Self {
        Self {
            position: p,
            velocity: v,
            acceleration: a,
            orientation: UnitQuaternion::identity(),
            angular_velocity: Vector3::zeros(),
            angular_acceleration: Vector3::zeros(),
        }
    }
}

/// The kinds of reference path.
#[derive(Debug, Clone, PartialEq)]
pub enum Path3 {
    Spiral(Spiral),
    Legs(Legs),
    /// Rest at home (or where `from_rest_at_pose` put it) at `orientation`.
    Hold {
        duration_s: f64,
        orientation: UnitQuaternion<f64>,
    },
}

/// A named trajectory anchored at the robot's home.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    name: String,
    home: Vector3<f64>,
    /// The approach from where the platform starts to the path's first point, relative
    /// to home (`None`: the path starts where the platform is).
    approach: Option<Legs>,
    path: Path3,
}

/// Cruise speed of the approach to a path's first point, m/s: 20 mm/s, twice the
/// paper's triangle and a fifteenth of the fastest paper path, so the law tracks it
/// within its usual error.
pub const APPROACH_SPEED_MPS: f64 = 0.020;
/// Cruise angular rate of the approach to a path's first orientation, rad/s (10°/s).
pub const APPROACH_RATE_RPS: f64 = 10.0 * PI / 180.0;
/// Sinusoidal speed rise (and fall) of the approach, s: a peak acceleration of
/// π·v/(2T) = 0.031 m/s², 0.3 % of gravity.
pub const APPROACH_RAMP_S: f64 = 1.0;
/// A path whose first point is closer than this to the platform starts there with no
/// approach, m: 2 mm is ten times the lab camera's noise (σ = 0.2 mm).
pub const APPROACH_TOLERANCE_M: f64 = 0.002;
/// ... and whose first orientation is closer than this, rad (0.5°, 25 times the lab
/// camera's orientation noise).
pub const APPROACH_TOLERANCE_RAD: f64 = 0.5 * PI / 180.0;
/// Most waypoints a file may hold (the feasibility check samples each leg).
pub const MAX_WAYPOINTS: usize = 1000;
/// Slowest cruise speed of a waypoint file, mm/s (slower legs would run for days).
pub const MIN_SPEED_MM_S: f64 = 0.1;
/// Shortest speed ramp, s: shorter ones are acceleration steps.
pub const MIN_RAMP_S: f64 = 0.01;
/// Longest speed ramp, s.
pub const MAX_RAMP_S: f64 = 600.0;
/// Longest trajectory, approach included, s: one hour (the longest paper path,
/// `spiral-exp`, takes 200 s).
pub const MAX_DURATION_S: f64 = 3600.0;

/// Names of the built-in presets, for `--help` and errors.
pub const PRESETS: &[&str] = &["spiral-sim", "spiral-6d", "spiral-exp", "triangle", "hold"];

/// Duration of `spiral-sim` (the paper leaves it open), s.
pub const SPIRAL_SIM_DURATION_S: f64 = 10.0;

/// `spiral-6d`'s tilt amplitude, rad (10°).
pub const SPIRAL_6D_TILT_RAD: f64 = 10.0 * PI / 180.0;

impl Trajectory {
    /// A preset by name (see [`PRESETS`]).
    pub fn preset(name: &str, robot: &Robot) -> Result<Self, taut_core::config::ConfigError> {
        let mm = 1e-3;
        let spiral_sim = |tilt| {
            Path3::Spiral(Spiral {
                a_mps: 10.0 * mm,
                omega_rps: PI,
                c_mps: 20.0 * mm,
                duration_s: SPIRAL_SIM_DURATION_S,
                tilt,
            })
        };
        let path = match name {
            "spiral-sim" => spiral_sim(None),
            "spiral-6d" => spiral_sim(Some(Tilt {
                amplitude_rad: SPIRAL_6D_TILT_RAD,
                omega_rps: PI,
                ramp_s: 1.0,
            })),
            "spiral-exp" => Path3::Spiral(Spiral {
                a_mps: 0.5 * mm,
                omega_rps: 0.05 * PI,
                c_mps: 1.0 * mm,
                duration_s: 200.0,
                tilt: None,
            }),
            "triangle" => {
                let pts = [
                    [0.0, 0.0, 0.0],
                    [-140.0, -80.0, 300.0],
                    [100.0, 150.0, 100.0],
                    [0.0, 0.0, 0.0],
                ];
                Path3::Legs(Legs::new(
                    pts.iter().map(|p| Vector3::from(*p) * mm).collect(),
                    10.0 * mm,
                    2.0,
                ))
            }
            "hold" => Path3::Hold {
                duration_s: 10.0,
                orientation: UnitQuaternion::identity(),
            },
            other => {
                return Err(taut_core::config::ConfigError::new(
                    "--trajectory",
                    "trajectory",
                    format!(
                        "unknown preset `{other}`; presets are {}, or give a .toml waypoint file",
                        PRESETS.join(", ")
                    ),
                ))
            }
        };
        Ok(Self {
            name: name.to_string(),
            home: robot.home_m,
            approach: None,
            path,
        })
    }

    /// A preset name, or a path to a waypoint TOML file.
    pub fn from_arg(arg: &str, robot: &Robot) -> Result<Self, taut_core::config::ConfigError> {
        if PRESETS.contains(&arg) {
            return Self::preset(arg, robot);
        }
        let p = Path::new(arg);
        if arg.ends_with(".toml") || p.exists() {
            return Self::load(p, robot);
        }
        Self::preset(arg, robot)
    }

    /// A trajectory of `path` named `name` at `robot`'s home.
    pub(crate) fn of_path(name: String, robot: &Robot, path: Path3) -> Self {
        Self {
            name,
            home: robot.home_m,
            approach: None,
            path,
        }
    }

    /// This trajectory run from a platform at `start_m` (frame coordinates), unrotated
    /// (see [`Self::starting_at_pose`]).
    pub fn starting_at(self, start_m: Vector3<f64>) -> Self {
        self.starting_at_pose(start_m, UnitQuaternion::identity())
    }

    /// This trajectory run from a platform at `start_m` with orientation `start_q`: when
    /// its first point is more than [`APPROACH_TOLERANCE_M`] away or its first
    /// orientation more than [`APPROACH_TOLERANCE_RAD`], it first approaches them along
    /// a straight leg (and a slerp) at [`APPROACH_SPEED_MPS`] and [`APPROACH_RATE_RPS`]
    /// (sinusoidal ramps of [`APPROACH_RAMP_S`]), at rest at both ends; otherwise
    /// unchanged. Replaces any earlier approach. The path keeps its own timing after it.
    pub fn starting_at_pose(mut self, start_m: Vector3<f64>, start_q: UnitQuaternion<f64>) -> Self {
        self.approach = None;
        let first = self.sample(0.0);
        let far = (first.position - start_m).norm() > APPROACH_TOLERANCE_M
            || first.orientation.angle_to(&start_q) > APPROACH_TOLERANCE_RAD;
        self.approach = far.then(|| {
            Legs::with_orientations(
                vec![start_m - self.home, first.position - self.home],
                vec![start_q, first.orientation],
                APPROACH_SPEED_MPS,
                APPROACH_RATE_RPS,
                APPROACH_RAMP_S,
            )
        });
        self
    }

    /// This trajectory run from a platform at rest at `at_m`: a `hold` holds there (in
    /// `taut go` and `taut up --idle` it means "hold where you are"); any other path
    /// gets the approach of [`Trajectory::starting_at`].
    pub fn from_rest_at(self, at_m: Vector3<f64>) -> Self {
        self.from_rest_at_pose(at_m, UnitQuaternion::identity())
    }

    /// [`Self::from_rest_at`] for a platform at rest at `at_m` with orientation `q`: a
    /// hold holds there at `q`, any other path approaches its start from that pose.
    pub fn from_rest_at_pose(mut self, at_m: Vector3<f64>, q: UnitQuaternion<f64>) -> Self {
        if let Path3::Hold { orientation, .. } = &mut self.path {
            *orientation = q;
            self.home = at_m;
            self.approach = None;
            return self;
        }
        self.starting_at_pose(at_m, q)
    }

    /// True for a hold (the `hold` preset): no motion.
    pub fn is_hold(&self) -> bool {
        matches!(self.path, Path3::Hold { .. })
    }

    /// True when the reference ever leaves the identity orientation (`spiral-6d`, a
    /// waypoint file with orientations, an approach that turns).
    pub fn has_rotation(&self) -> bool {
        let turns = |l: &Legs| l.orientations.iter().any(|q| q.angle() > 0.0);
        self.approach.as_ref().is_some_and(turns)
            || match &self.path {
                Path3::Spiral(s) => s.tilt.is_some(),
                Path3::Legs(l) => turns(l),
                Path3::Hold { orientation, .. } => orientation.angle() > 0.0,
            }
    }

    /// How long the approach to the path's first point takes, s (0 without one).
    pub fn approach_s(&self) -> f64 {
        self.approach.as_ref().map_or(0.0, Legs::duration_s)
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn path(&self) -> &Path3 {
        &self.path
    }

    /// Total duration, the approach included, s.
    pub fn duration_s(&self) -> f64 {
        self.approach_s() + self.path_duration_s()
    }

    /// Duration of the path after the approach, s.
    fn path_duration_s(&self) -> f64 {
        match &self.path {
            Path3::Spiral(s) => s.duration_s,
            Path3::Legs(l) => l.duration_s(),
            Path3::Hold { duration_s, .. } => *duration_s,
        }
    }

    /// The pieces of the trajectory in time, for the feasibility check: each leg of the
    /// approach and of the path, or the whole spiral or hold, with the times where its
    /// speed profile changes (ends of ramps, peaks of acceleration).
    fn pieces(&self) -> Vec<Piece> {
        let ta = self.approach_s();
        let mut v: Vec<Piece> = self
            .approach
            .iter()
            .flat_map(|l| l.pieces(0.0, true))
            .collect();
        match &self.path {
            Path3::Legs(l) => v.extend(l.pieces(ta, false)),
            _ => v.push(Piece {
                t0: ta,
                t1: ta + self.path_duration_s(),
                marks: vec![],
                approach: false,
            }),
        }
        v
    }

    /// The reference at time `t_s` (clamped to [0, duration]: before the start it
    /// rests at the start point, after the end at the end point).
    pub fn sample(&self, t_s: f64) -> RefPoint {
        let t = t_s.clamp(0.0, self.duration_s());
        let ta = self.approach_s();
        let mut r = match (&self.approach, &self.path) {
            (Some(a), _) if t < ta => a.sample(t),
            (_, Path3::Spiral(s)) => s.sample(t - ta),
            (_, Path3::Legs(l)) => l.sample(t - ta),
            (_, Path3::Hold { orientation, .. }) => {
                let mut r = RefPoint::rest(Vector3::zeros());
                r.orientation = *orientation;
                r
            }
        };
        if t_s > self.duration_s() || t_s < 0.0 {
            r.velocity = Vector3::zeros();
            r.acceleration = Vector3::zeros();
            r.angular_velocity = Vector3::zeros();
            r.angular_acceleration = Vector3::zeros();
        }
        r.position += self.home;
        r
    }
}

/// A stretch of a trajectory in time that the feasibility check samples on its own.
#[derive(Debug, Clone, PartialEq)]
struct Piece {
    t0: f64,
    t1: f64,
    /// Times inside it where the speed profile changes, checked exactly.
    marks: Vec<f64>,
    /// Part of the approach to the first point.
    approach: bool,
}

#[cfg(test)]
mod check_tests;
#[cfg(test)]
mod tests;
