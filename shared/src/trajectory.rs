//! Reference trajectories: x_d, ẋ_d, ẍ_d, all analytic (never differentiated
//! numerically), relative to the robot's home and returned in frame
//! coordinates, SI units.
//!
//! Presets:
//! - `spiral-sim`: the paper's eq. 32 (mm, s): x = 10t cos πt, y = 10t sin πt,
//!   z = 20t. The paper gives no duration; we run it for **10 s**, which
//!   reaches a 100 mm radius and 200 mm height (the extent of Fig. 4's spiral
//!   within our frame) and five full turns.
//! - `spiral-exp`: eq. 35: x = 0.5t cos 0.05πt, y = 0.5t sin 0.05πt, z = t, 200 s.
//! - `triangle`: A(0,0,0) → B(−140,−80,300) → C(100,150,100) → A mm (section 5.3),
//!   each leg with a sinusoidal speed rise to 10 mm/s, a hold, and a
//!   sinusoidal fall to 0 (2 s ramps).
//! - `hold`: stay at home for 10 s.
//! - a waypoint file (TOML, see [`WaypointFile`]) with the same leg profile.

use crate::config::{load_toml, Checker, ConfigError};
use crate::kinematics::{model_wrench, structure_matrix};
use crate::msg::TensionStatus;
use crate::robot::Robot;
use crate::tension::{TensionSettings, TensionSolver};
use nalgebra::Vector3;
use serde::Deserialize;
use std::f64::consts::PI;
use std::path::Path;

/// One point of a reference: x_d, ẋ_d, ẍ_d in frame coordinates (m, m/s, m/s²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefPoint {
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub acceleration: Vector3<f64>,
}

impl RefPoint {
    /// At rest at `p`.
    pub fn rest(p: Vector3<f64>) -> Self {
        Self {
            position: p,
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
        }
    }
}

/// An Archimedes spiral in x-y with uniform rise in z (eqs. 32 and 35), in SI:
/// x = a t cos ωt, y = a t sin ωt, z = c t.
#[derive(Debug, Clone, PartialEq)]
pub struct Spiral {
    /// Radial growth rate a, m/s.
    pub a_mps: f64,
    /// Angular rate ω, rad/s.
    pub omega_rps: f64,
    /// Vertical speed c, m/s.
    pub c_mps: f64,
    pub duration_s: f64,
}

/// Straight legs through waypoints, each leg with a sinusoidal speed profile.
#[derive(Debug, Clone, PartialEq)]
pub struct Legs {
    /// Waypoints relative to home, m. The path starts at the first.
    pub points: Vec<Vector3<f64>>,
    /// Cruise speed, m/s.
    pub speed_mps: f64,
    /// Duration of each sinusoidal speed rise (and fall), s.
    pub ramp_s: f64,
    /// Per leg: start time, duration, peak speed, ramp time actually used.
    legs: Vec<LegTiming>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct LegTiming {
    t0: f64,
    duration: f64,
    v_peak: f64,
    ramp: f64,
}

/// The kinds of reference path.
#[derive(Debug, Clone, PartialEq)]
pub enum Path3 {
    Spiral(Spiral),
    Legs(Legs),
    Hold { duration_s: f64 },
}

/// A named trajectory anchored at the robot's home.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    name: String,
    home: Vector3<f64>,
    path: Path3,
}

/// A waypoint file (`--trajectory my-path.toml`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointFile {
    /// Waypoints relative to home, mm. The first is where the path starts.
    pub waypoints_mm: Vec<[f64; 3]>,
    /// Cruise speed on every leg, mm/s. Default 10 (the paper's triangle).
    #[serde(default = "default_speed")]
    pub speed_mm_s: f64,
    /// Sinusoidal speed rise/fall time of each leg, s. Default 2.
    #[serde(default = "default_ramp")]
    pub ramp_s: f64,
}

fn default_speed() -> f64 {
    10.0
}
fn default_ramp() -> f64 {
    2.0
}

/// Names of the built-in presets, for `--help` and errors.
pub const PRESETS: &[&str] = &["spiral-sim", "spiral-exp", "triangle", "hold"];

/// Duration of `spiral-sim` (the paper leaves it open), s.
pub const SPIRAL_SIM_DURATION_S: f64 = 10.0;

impl Trajectory {
    /// A preset by name (see [`PRESETS`]).
    pub fn preset(name: &str, robot: &Robot) -> Result<Self, ConfigError> {
        let mm = 1e-3;
        let path = match name {
            "spiral-sim" => Path3::Spiral(Spiral {
                a_mps: 10.0 * mm,
                omega_rps: PI,
                c_mps: 20.0 * mm,
                duration_s: SPIRAL_SIM_DURATION_S,
            }),
            "spiral-exp" => Path3::Spiral(Spiral {
                a_mps: 0.5 * mm,
                omega_rps: 0.05 * PI,
                c_mps: 1.0 * mm,
                duration_s: 200.0,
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
            "hold" => Path3::Hold { duration_s: 10.0 },
            other => {
                return Err(ConfigError::new(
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
            path,
        })
    }

    /// A preset name, or a path to a waypoint TOML file.
    pub fn from_arg(arg: &str, robot: &Robot) -> Result<Self, ConfigError> {
        if PRESETS.contains(&arg) {
            return Self::preset(arg, robot);
        }
        let p = Path::new(arg);
        if arg.ends_with(".toml") || p.exists() {
            return Self::load(p, robot);
        }
        Self::preset(arg, robot)
    }

    /// Loads and validates a waypoint file.
    pub fn load(path: &Path, robot: &Robot) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let w: WaypointFile = load_toml(path)?;
        let c = Checker { file: &file };
        if w.waypoints_mm.len() < 2 {
            return c.fail("waypoints_mm", "needs at least two waypoints");
        }
        for (i, p) in w.waypoints_mm.iter().enumerate() {
            c.finite_all(&format!("waypoints_mm[{i}]"), p)?;
        }
        c.positive("speed_mm_s", w.speed_mm_s)?;
        c.positive("ramp_s", w.ramp_s)?;
        let pts = w
            .waypoints_mm
            .iter()
            .map(|p| Vector3::from(*p) * 1e-3)
            .collect();
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or(file);
        Ok(Self {
            name,
            home: robot.home_m,
            path: Path3::Legs(Legs::new(pts, w.speed_mm_s * 1e-3, w.ramp_s)),
        })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn path(&self) -> &Path3 {
        &self.path
    }

    /// Total duration, s.
    pub fn duration_s(&self) -> f64 {
        match &self.path {
            Path3::Spiral(s) => s.duration_s,
            Path3::Legs(l) => l.legs.last().map(|g| g.t0 + g.duration).unwrap_or(0.0),
            Path3::Hold { duration_s } => *duration_s,
        }
    }

    /// The reference at time `t_s` (clamped to [0, duration]: before the start it
    /// rests at the start point, after the end at the end point).
    pub fn sample(&self, t_s: f64) -> RefPoint {
        let t = t_s.clamp(0.0, self.duration_s());
        let mut r = match &self.path {
            Path3::Spiral(s) => s.sample(t),
            Path3::Legs(l) => l.sample(t),
            Path3::Hold { .. } => RefPoint::rest(Vector3::zeros()),
        };
        if t_s > self.duration_s() || t_s < 0.0 {
            r.velocity = Vector3::zeros();
            r.acceleration = Vector3::zeros();
        }
        r.position += self.home;
        r
    }
}

impl Spiral {
    fn sample(&self, t: f64) -> RefPoint {
        let (a, w, c) = (self.a_mps, self.omega_rps, self.c_mps);
        let (s, co) = (w * t).sin_cos();
        RefPoint {
            position: Vector3::new(a * t * co, a * t * s, c * t),
            velocity: Vector3::new(a * co - a * w * t * s, a * s + a * w * t * co, c),
            acceleration: Vector3::new(
                -2.0 * a * w * s - a * w * w * t * co,
                2.0 * a * w * co - a * w * w * t * s,
                0.0,
            ),
        }
    }
}

impl Legs {
    /// Builds the leg timing. A leg too short to reach `speed` in two ramps gets a
    /// lower peak speed with the same ramp shape.
    pub fn new(points: Vec<Vector3<f64>>, speed_mps: f64, ramp_s: f64) -> Self {
        let mut legs = Vec::new();
        let mut t0 = 0.0;
        for w in points.windows(2) {
            let len = (w[1] - w[0]).norm();
            // Distance covered by one ramp at peak speed v: v·T/2; two ramps: v·T.
            let (v_peak, ramp, duration) = if len <= 0.0 {
                (0.0, 0.0, 0.0)
            } else if len >= speed_mps * ramp_s {
                (speed_mps, ramp_s, ramp_s + len / speed_mps)
            } else {
                // No cruise: ramps of T with v = len / T.
                (len / ramp_s, ramp_s, 2.0 * ramp_s)
            };
            legs.push(LegTiming {
                t0,
                duration,
                v_peak,
                ramp,
            });
            t0 += duration;
        }
        Self {
            points,
            speed_mps,
            ramp_s,
            legs,
        }
    }

    fn sample(&self, t: f64) -> RefPoint {
        let i = self
            .legs
            .iter()
            .rposition(|g| t >= g.t0)
            .unwrap_or(0)
            .min(self.legs.len().saturating_sub(1));
        let (Some(g), Some(p0), Some(p1)) =
            (self.legs.get(i), self.points.get(i), self.points.get(i + 1))
        else {
            return RefPoint::rest(self.points.first().copied().unwrap_or_default());
        };
        let len = (p1 - p0).norm();
        if len <= 0.0 || g.duration <= 0.0 {
            return RefPoint::rest(*p0);
        }
        let dir = (p1 - p0) / len;
        let (s, v, a) = leg_profile(g, (t - g.t0).clamp(0.0, g.duration), len);
        RefPoint {
            position: p0 + dir * s,
            velocity: dir * v,
            acceleration: dir * a,
        }
    }
}

/// Distance, speed and acceleration along one leg at local time τ.
/// Rise: v = V/2 (1 − cos πτ/T); cruise at V; fall mirrors the rise.
fn leg_profile(g: &LegTiming, tau: f64, len: f64) -> (f64, f64, f64) {
    let (vp, tr, d) = (g.v_peak, g.ramp, g.duration);
    let k = PI / tr;
    let ramp_dist = vp * tr / 2.0;
    if tau < tr {
        let s = vp / 2.0 * (tau - (k * tau).sin() / k);
        (
            s,
            vp / 2.0 * (1.0 - (k * tau).cos()),
            vp / 2.0 * k * (k * tau).sin(),
        )
    } else if tau <= d - tr {
        (ramp_dist + vp * (tau - tr), vp, 0.0)
    } else {
        let r = d - tau; // time left
        let s_left = vp / 2.0 * (r - (k * r).sin() / k);
        (
            len - s_left,
            vp / 2.0 * (1.0 - (k * r).cos()),
            -vp / 2.0 * k * (k * r).sin(),
        )
    }
}

/// Deceleration of a controlled stop, m/s² (peak of the ramp). 2 m/s² stops the
/// fastest paper path (0.31 m/s at the end of `spiral-sim`) in 0.25 s and 39 mm.
pub const STOP_DECEL_MPS2: f64 = 2.0;

/// A controlled stop: from a moving reference to rest without a jump in
/// position or velocity. The speed falls as v(τ) = v₀ (1 + cos πτ/T)/2 over
/// T = π‖v₀‖ / (2 a_max), so the deceleration peaks at a_max mid-way and is
/// zero at both ends. Used when a trajectory ends in motion (the spirals) and
/// when an operator stops a moving robot: holding the last point instead
/// would be a velocity step (the sliding-mode law answers a 0.3 m/s step with
/// tens of newtons).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StopRamp {
    start: Vector3<f64>,
    v0: Vector3<f64>,
    duration_s: f64,
}

impl StopRamp {
    /// A stop from `r` with peak deceleration `decel_mps2` (non-positive or
    /// non-finite values fall back to [`STOP_DECEL_MPS2`]).
    pub fn from(r: &RefPoint, decel_mps2: f64) -> Self {
        let a = if decel_mps2.is_finite() && decel_mps2 > 0.0 {
            decel_mps2
        } else {
            STOP_DECEL_MPS2
        };
        let speed = r.velocity.norm();
        let duration_s = if speed.is_finite() {
            PI * speed / (2.0 * a)
        } else {
            0.0
        };
        let v0 = if speed.is_finite() {
            r.velocity
        } else {
            Vector3::zeros()
        };
        Self {
            start: r.position,
            v0,
            duration_s,
        }
    }

    /// How long the stop takes, s.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// The reference τ seconds into the stop (at rest at the end point after it).
    pub fn sample(&self, tau_s: f64) -> RefPoint {
        let t_end = self.duration_s;
        if t_end <= 0.0 {
            return RefPoint::rest(self.start);
        }
        let tau = tau_s.clamp(0.0, t_end);
        let k = PI / t_end;
        let p = self.start + self.v0 * (tau / 2.0 + (k * tau).sin() / (2.0 * k));
        if tau_s >= t_end {
            return RefPoint::rest(p);
        }
        RefPoint {
            position: p,
            velocity: self.v0 * (1.0 + (k * tau).cos()) / 2.0,
            acceleration: -self.v0 * (k / 2.0) * (k * tau).sin(),
        }
    }
}

/// Why a trajectory was refused before motion (FAULTS row 13).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("trajectory `{name}` is infeasible at t = {t_s:.3} s, point ({x:.1}, {y:.1}, {z:.1}) mm: {reason}",
        x = point_m[0] * 1e3, y = point_m[1] * 1e3, z = point_m[2] * 1e3)]
pub struct Infeasible {
    pub name: String,
    /// Time of the first offending point, s.
    pub t_s: f64,
    /// The first offending point, frame coordinates, m.
    pub point_m: [f64; 3],
    pub reason: String,
}

/// Checks the whole path before any motion, including the controlled stop that
/// follows its end ([`StopRamp`]): at every point (every `dt_s`, and the
/// end) the platform stays inside the frame and the tensions needed for
/// M ẍ_d + G exist inside [f_min, f_max] (the QP is feasible and its optimum
/// needs no clamping).
pub fn check_feasible(robot: &Robot, traj: &Trajectory, dt_s: f64) -> Result<(), Infeasible> {
    let fail = |t: f64, p: &Vector3<f64>, reason: String| Infeasible {
        name: traj.name().to_string(),
        t_s: t,
        point_m: [p.x, p.y, p.z],
        reason,
    };
    let mut solver = TensionSolver::new(robot.n_cables(), TensionSettings::from_robot(robot))
        .map_err(|e| fail(0.0, &robot.home_m, format!("tension settings: {e}")))?;
    let dt = if dt_s.is_finite() && dt_s > 0.0 {
        dt_s
    } else {
        1e-3
    };
    let dur = traj.duration_s();
    let tail = StopRamp::from(&traj.sample(dur), STOP_DECEL_MPS2);
    let end = dur + tail.duration_s();
    let steps = (end / dt).ceil() as usize;
    for k in 0..=steps {
        let t = (k as f64 * dt).min(end);
        let r = if t <= dur {
            traj.sample(t)
        } else {
            tail.sample(t - dur)
        };
        let p = r.position;
        if !(p.iter().all(|x| x.is_finite()) && r.acceleration.iter().all(|x| x.is_finite())) {
            return Err(fail(t, &p, "non-finite reference".into()));
        }
        if !robot.inside_frame(&p) {
            return Err(fail(t, &p, "outside the frame".into()));
        }
        let j = structure_matrix(robot, &p);
        let w = model_wrench(robot, &r.acceleration);
        let sol = solver.solve(&j, &w);
        if sol.status != TensionStatus::Optimal {
            let f = &sol.tension_n[..sol.n_cables];
            return Err(fail(
                t,
                &p,
                format!(
                    "no cable tensions in [{}, {}] N give the wrench ({:.2}, {:.2}, {:.2}) N (solver: {:?}, tensions {:.1?} N)",
                    robot.f_min_n, robot.f_max_n, w.x, w.y, w.z, sol.status, f
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot() -> Robot {
        Robot::lab_default().unwrap_or_else(|e| panic!("{e}"))
    }

    /// Central differences of position and velocity must match the analytic
    /// velocity and acceleration.
    fn assert_derivatives_consistent(tr: &Trajectory) {
        let h = 1e-5;
        let n = 400;
        for k in 1..n {
            let t = tr.duration_s() * k as f64 / n as f64;
            let (a, b, c) = (tr.sample(t - h), tr.sample(t), tr.sample(t + h));
            let v_fd = (c.position - a.position) / (2.0 * h);
            let a_fd = (c.velocity - a.velocity) / (2.0 * h);
            assert!(
                (v_fd - b.velocity).norm() < 1e-6,
                "{} t={t}: v {v_fd} vs {}",
                tr.name(),
                b.velocity
            );
            assert!(
                (a_fd - b.acceleration).norm() < 1e-4,
                "{} t={t}: a {a_fd} vs {}",
                tr.name(),
                b.acceleration
            );
        }
    }

    #[test]
    fn spiral_sim_follows_eq_32() {
        let r = robot();
        let tr = Trajectory::preset("spiral-sim", &r).unwrap_or_else(|e| panic!("{e}"));
        let p = tr.sample(2.5).position - r.home_m;
        // x = 10·2.5·cos(2.5π) = 0, y = 25 mm, z = 50 mm.
        assert!((p - Vector3::new(0.0, 0.025, 0.05)).norm() < 1e-12, "{p}");
        assert_eq!(tr.duration_s(), 10.0);
        assert_derivatives_consistent(&tr);
    }

    #[test]
    fn spiral_exp_follows_eq_35() {
        let r = robot();
        let tr = Trajectory::preset("spiral-exp", &r).unwrap_or_else(|e| panic!("{e}"));
        let p = tr.sample(40.0).position - r.home_m;
        // x = 0.5·40·cos(2π) = 20 mm, y = 0, z = 40 mm.
        assert!((p - Vector3::new(0.020, 0.0, 0.040)).norm() < 1e-12, "{p}");
        assert_eq!(tr.duration_s(), 200.0);
        assert_derivatives_consistent(&tr);
    }

    #[test]
    fn triangle_visits_the_vertices_at_rest_with_peak_speed_10_mm_s() {
        let r = robot();
        let tr = Trajectory::preset("triangle", &r).unwrap_or_else(|e| panic!("{e}"));
        assert_derivatives_consistent(&tr);
        let Path3::Legs(legs) = tr.path() else {
            panic!("triangle is legs")
        };
        let verts = [
            [0.0, 0.0, 0.0],
            [-0.140, -0.080, 0.300],
            [0.100, 0.150, 0.100],
            [0.0, 0.0, 0.0],
        ];
        for (i, g) in legs.legs.iter().enumerate() {
            let end = tr.sample(g.t0 + g.duration);
            assert!((end.position - r.home_m - Vector3::from(verts[i + 1])).norm() < 1e-9);
            assert!(end.velocity.norm() < 1e-12);
            let mid = tr.sample(g.t0 + g.duration / 2.0);
            assert!((mid.velocity.norm() - 0.010).abs() < 1e-12);
        }
        let mut vmax: f64 = 0.0;
        let mut t = 0.0;
        while t < tr.duration_s() {
            vmax = vmax.max(tr.sample(t).velocity.norm());
            t += 0.01;
        }
        assert!(vmax <= 0.010 + 1e-12);
    }

    #[test]
    fn hold_stays_at_home() {
        let r = robot();
        let tr = Trajectory::preset("hold", &r).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(tr.sample(3.0), RefPoint::rest(r.home_m));
    }

    #[test]
    fn short_leg_lowers_peak_speed_and_keeps_profile_smooth() {
        let l = Legs::new(
            vec![Vector3::zeros(), Vector3::new(0.005, 0.0, 0.0)],
            0.010,
            2.0,
        );
        let g = l.legs[0];
        assert!((g.v_peak - 0.0025).abs() < 1e-12 && (g.duration - 4.0).abs() < 1e-12);
        let end = l.sample(4.0);
        assert!((end.position.x - 0.005).abs() < 1e-12);
    }

    #[test]
    fn unknown_preset_names_the_choices() {
        let e = Trajectory::from_arg("spiral", &robot())
            .err()
            .map(|e| e.reason);
        assert!(e.map(|r| r.contains("spiral-sim")).unwrap_or(false));
    }

    #[test]
    fn waypoint_file_errors_name_the_field() {
        let dir = std::env::temp_dir().join(format!("taut-wp-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let f = dir.join("bad.toml");
        let _ = std::fs::write(&f, "waypoints_mm = [[0,0,0],[10,0,nan]]\n");
        let e = Trajectory::load(&f, &robot()).err().map(|e| e.key);
        assert_eq!(e.as_deref(), Some("waypoints_mm[1]"));
        let _ = std::fs::write(&f, "waypoints_mm = [[0,0,0],[10,0,0]]\nspeed_mm_s = -1\n");
        let e = Trajectory::load(&f, &robot()).err().map(|e| e.key);
        assert_eq!(e.as_deref(), Some("speed_mm_s"));
        let _ = std::fs::write(&f, "waypoints_mm = [[0,0,0],[50,0,0]]\n");
        let ok = Trajectory::load(&f, &robot());
        assert!(ok
            .map(|t| (t.duration_s() - 7.0).abs() < 1e-9)
            .unwrap_or(false));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn stop_ramp_brings_the_spiral_end_to_rest_smoothly() {
        let r = robot();
        let tr = Trajectory::preset("spiral-sim", &r).unwrap_or_else(|e| panic!("{e}"));
        let end = tr.sample(tr.duration_s());
        let stop = StopRamp::from(&end, STOP_DECEL_MPS2);
        // Continuous position and velocity at the hand-over.
        let s0 = stop.sample(0.0);
        assert!((s0.position - end.position).norm() < 1e-12);
        assert!((s0.velocity - end.velocity).norm() < 1e-12);
        // T = π v / (2 a); distance v T / 2; peak deceleration a.
        let v = end.velocity.norm();
        assert!((stop.duration_s() - PI * v / 4.0).abs() < 1e-12);
        let fin = stop.sample(stop.duration_s() + 1.0);
        assert!(fin.velocity.norm() == 0.0 && fin.acceleration.norm() == 0.0);
        assert!(((fin.position - end.position).norm() - v * stop.duration_s() / 2.0).abs() < 1e-9);
        let mut peak: f64 = 0.0;
        let h = 1e-6;
        for i in 1..200 {
            let tau = stop.duration_s() * i as f64 / 200.0;
            let (a, b, c) = (stop.sample(tau - h), stop.sample(tau), stop.sample(tau + h));
            assert!(((c.position - a.position) / (2.0 * h) - b.velocity).norm() < 1e-6);
            assert!(((c.velocity - a.velocity) / (2.0 * h) - b.acceleration).norm() < 1e-4);
            peak = peak.max(b.acceleration.norm());
        }
        assert!(
            (peak - STOP_DECEL_MPS2).abs() < 0.01,
            "peak deceleration {peak}"
        );
    }

    #[test]
    fn feasibility_covers_the_stop_after_a_path_that_ends_in_motion() {
        // A straight run along +x at a constant 0.5 m/s (a spiral with ω = 0) that ends
        // 50 mm short of the first statically infeasible point: the path fits, its
        // controlled stop (~98 mm) does not, and the refusal must come after the end.
        let r = robot();
        let mut solver = TensionSolver::new(r.n_cables(), TensionSettings::from_robot(&r))
            .unwrap_or_else(|e| panic!("{e}"));
        let limit_m = (0..700)
            .map(|mm| f64::from(mm) * 1e-3)
            .find(|x| {
                let p = r.home_m + Vector3::new(*x, 0.0, 0.0);
                let sol = solver.solve(&structure_matrix(&r, &p), &r.gravity_load());
                !r.inside_frame(&p) || sol.status != TensionStatus::Optimal
            })
            .unwrap_or(0.7);
        let speed = 0.5;
        let duration_s = (limit_m - 0.05) / speed;
        let tr = Trajectory {
            name: "run-out".into(),
            home: r.home_m,
            path: Path3::Spiral(Spiral {
                a_mps: speed,
                omega_rps: 0.0,
                c_mps: 0.0,
                duration_s,
            }),
        };
        assert!(
            (tr.sample(duration_s).velocity.x - speed).abs() < 1e-12,
            "ends moving"
        );
        let e = check_feasible(&r, &tr, 0.001).err();
        let e = e.unwrap_or_else(|| panic!("the stop beyond the workspace must be refused"));
        assert!(e.t_s > duration_s, "{e}");
    }

    #[test]
    fn stop_ramp_from_rest_is_an_immediate_hold() {
        let p = Vector3::new(0.1, 0.2, 0.3);
        let s = StopRamp::from(&RefPoint::rest(p), STOP_DECEL_MPS2);
        assert_eq!(s.duration_s(), 0.0);
        assert_eq!(s.sample(0.5), RefPoint::rest(p));
    }

    #[test]
    fn paper_paths_are_feasible() {
        let r = robot();
        for name in ["spiral-sim", "spiral-exp", "triangle", "hold"] {
            let tr = Trajectory::preset(name, &r).unwrap_or_else(|e| panic!("{e}"));
            let res = check_feasible(&r, &tr, 0.01);
            assert!(res.is_ok(), "{name}: {res:?}");
        }
    }

    #[test]
    fn path_leaving_the_frame_is_refused_with_the_first_offending_point() {
        let r = robot();
        let tr = Trajectory {
            name: "too-high".into(),
            home: r.home_m,
            path: Path3::Legs(Legs::new(
                vec![Vector3::zeros(), Vector3::new(0.0, 0.0, 0.9)],
                0.1,
                1.0,
            )),
        };
        let e = check_feasible(&r, &tr, 0.01).err();
        let e = e.unwrap_or_else(|| panic!("must be refused"));
        // The frame top is at 1200 mm, home at 450 mm: the first point out is near 750 mm up,
        // or earlier if the tensions run out first.
        assert!(e.point_m[2] <= 1.2 + 1e-9 && e.point_m[2] > 0.9, "{e}");
        assert!(e.to_string().contains("too-high"));
    }
}
