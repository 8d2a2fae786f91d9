//! The feasibility check before motion (FAULTS 13): every piece of the trajectory
//! (each leg of the approach and of the path, a spiral, a hold, and the controlled stop
//! after its end) is sampled at the control period but at most
//! [`CHECK_SAMPLES_PER_PIECE`] times, plus the times where its speed profile changes,
//! so its cost is bounded by the number of legs, never by a duration.
//!
//! At every sample the path must stay inside the region `taut workspace` calls
//! feasible, with the same code ([`crate::workspace::Analyzer`]): the capacity margin of
//! the path's own model wrench (weight and inertia) plus the disturbance box is at least
//! [`CheckSettings::margin_n`] (`[run] workspace_margin_n`), no two cables come closer
//! than the robot's clearance, and neither do a cable and the platform, nor the
//! platform body and the frame. A refusal names the drive the worst disturbance leans
//! on, and whether it would go slack or over its limit.

use super::{Piece, StopRamp, Trajectory, STOP_DECEL_MPS2};
use crate::kinematics::{cable_vector, model_wrench_6, PlatformPose};
use crate::robot::{Robot, MIN_CABLE_LENGTH_M};
use crate::tension::{TensionSettings, TensionSolver};
use crate::workspace::{self, Analyzer, Limit, PointResult, WrenchSet};
use nalgebra::Vector3;
use taut_core::config::human_number;
use taut_core::msg::TensionStatus;

/// Most evenly spaced samples the check takes of one piece (a leg, a spiral, the
/// final stop): 1000 samples of a 2 m leg are 2 mm apart.
pub const CHECK_SAMPLES_PER_PIECE: usize = 1000;

/// The default least capacity margin along a path, N: 0, so every sample carries its
/// own wrench plus the whole default box (±2 N, ±0.1 N·m), as `taut workspace` asks of a
/// feasible point.
pub const DEFAULT_WORKSPACE_MARGIN_N: f64 = 0.0;
/// The bound on |`workspace_margin_n`|, N.
pub const MAX_WORKSPACE_MARGIN_N: f64 = 1000.0;

/// The workspace condition of the check (`[run] workspace_margin_n`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckSettings {
    /// The least capacity margin every sample must keep, N: how far the worst vertex
    /// of the path's wrench plus `wrench_set` stays from needing a tension outside
    /// [f_min, f_max] (see `workspace::margin`). Negative lets a sample carry less than
    /// the box (the plain tension check still holds: its own wrench must be realisable).
    pub margin_n: f64,
    /// The disturbance box (the default of `taut workspace`).
    pub wrench_set: WrenchSet,
}

impl Default for CheckSettings {
    fn default() -> Self {
        Self {
            margin_n: DEFAULT_WORKSPACE_MARGIN_N,
            wrench_set: WrenchSet::default(),
        }
    }
}

impl CheckSettings {
    /// The default box with a least margin of `margin_n`, checked
    /// ([`check_workspace_margin`]).
    pub fn with_margin(margin_n: f64) -> Result<Self, String> {
        check_workspace_margin(margin_n)?;
        Ok(Self {
            margin_n,
            ..Self::default()
        })
    }
}

/// A `workspace_margin_n` must be finite and within ±[`MAX_WORKSPACE_MARGIN_N`].
pub fn check_workspace_margin(v: f64) -> Result<(), String> {
    if v.is_finite() && v.abs() <= MAX_WORKSPACE_MARGIN_N {
        Ok(())
    } else {
        Err(format!(
            "must be a capacity margin in N from -{m} to {m}, got {}",
            human_number(v),
            m = human_number(MAX_WORKSPACE_MARGIN_N)
        ))
    }
}

/// Why a trajectory was refused before motion (FAULTS 13).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("trajectory `{name}` is infeasible at t = {t_s:.3} s{on}, point ({x:.1}, {y:.1}, {z:.1}) mm: {reason}",
        x = point_m[0] * 1e3, y = point_m[1] * 1e3, z = point_m[2] * 1e3,
        on = if *approach { " (on the approach from where the platform starts to the first waypoint)" } else { "" })]
pub struct Infeasible {
    pub name: String,
    /// Time of the first offending point, s.
    pub t_s: f64,
    /// The first offending point, frame coordinates, m.
    pub point_m: [f64; 3],
    /// The point lies on the approach to the path's first point.
    pub approach: bool,
    pub reason: String,
}

/// Sample times of `[t0, t1]`: every `dt` but at most [`CHECK_SAMPLES_PER_PIECE`],
/// both ends, and `marks` inside it, in order.
pub(super) fn sample_times(t0: f64, t1: f64, dt: f64, marks: &[f64]) -> Vec<f64> {
    let span = (t1 - t0).max(0.0);
    let n = ((span / dt).ceil() as usize).clamp(1, CHECK_SAMPLES_PER_PIECE);
    let mut v: Vec<f64> = (0..=n)
        .map(|k| t0 + span * k as f64 / n as f64)
        .chain(marks.iter().copied().filter(|m| (t0..=t1).contains(m)))
        .collect();
    v.sort_by(f64::total_cmp);
    v
}

/// Checks the whole path before any motion, including the approach to its first point
/// and the controlled stop that follows its end ([`StopRamp`]): at every sample (see
/// the module) the platform stays inside the frame and the drive tensions needed for
/// the model wrench exist inside [f_min, f_max] (the QP on the robot's wrench rows is
/// feasible and its optimum needs no clamping): M ẍ_d + G for a 3-DOF robot (eq. 13 at
/// R = I), and with the moment I_w α_d + ω_d × I_w ω_d at the pose q_d for a 6-DOF one
/// (eq. 11), so a path that turns the platform out of its wrench-feasible region is
/// refused too. Then the workspace condition of the default [`CheckSettings`] (see the
/// module).
pub fn check_feasible(robot: &Robot, traj: &Trajectory, dt_s: f64) -> Result<(), Infeasible> {
    check_feasible_with(robot, traj, dt_s, &CheckSettings::default())
}

/// [`check_feasible`] with the workspace condition of `ws`.
pub fn check_feasible_with(
    robot: &Robot,
    traj: &Trajectory,
    dt_s: f64,
    ws: &CheckSettings,
) -> Result<(), Infeasible> {
    let fail = |t: f64, p: &Vector3<f64>, approach: bool, reason: String| Infeasible {
        name: traj.name().to_string(),
        t_s: t,
        point_m: [p.x, p.y, p.z],
        approach,
        reason,
    };
    let rows = robot.control_dof;
    let mut analyzer = Analyzer::new(
        robot,
        workspace::Settings {
            wrench_set: ws.wrench_set,
            ..workspace::Settings::default()
        },
    );
    let mut solver =
        TensionSolver::for_rows(robot.n_drives(), rows, TensionSettings::from_robot(robot))
            .map_err(|e| fail(0.0, &robot.home_m, false, format!("tension settings: {e}")))?;
    let dt = if dt_s.is_finite() && dt_s > 0.0 {
        dt_s
    } else {
        1e-3
    };
    if rows == 3 && traj.has_rotation() {
        return Err(fail(
            0.0,
            &robot.home_m,
            false,
            format!(
                "the path turns the platform, but `{}` controls only its translation                  (control_dof = 3): the laws of a 3-DOF robot cannot follow an orientation",
                robot.name
            ),
        ));
    }
    let dur = traj.duration_s();
    if !dur.is_finite() {
        return Err(fail(
            0.0,
            &robot.home_m,
            false,
            "non-finite duration".into(),
        ));
    }
    let tail = StopRamp::from(&traj.sample(dur), STOP_DECEL_MPS2);
    let mut pieces = traj.pieces();
    pieces.push(Piece {
        t0: dur,
        t1: dur + tail.duration_s(),
        marks: vec![dur + tail.duration_s() / 2.0],
        approach: false,
    });
    for piece in &pieces {
        for t in sample_times(piece.t0, piece.t1, dt, &piece.marks) {
            let r = if t <= dur {
                traj.sample(t)
            } else {
                tail.sample(t - dur)
            };
            let p = r.position;
            let fail = |reason: String| fail(t, &p, piece.approach, reason);
            let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
            let all = [
                p,
                r.acceleration,
                r.angular_velocity,
                r.angular_acceleration,
            ];
            if !all.iter().all(finite) || !r.orientation.coords.iter().all(|x| x.is_finite()) {
                return Err(fail("non-finite reference".into()));
            }
            if !robot.inside_frame(&p) {
                return Err(fail("outside the frame".into()));
            }
            let accel = r.acceleration.norm();
            if accel > robot.max_accel_mps2 {
                return Err(fail(format!(
                    "the path asks {} m/s² of the platform, above the robot's \
                     max_accel_mps2 = {} m/s² (a slower speed or a longer ramp lowers it)",
                    human_number(round2(accel)),
                    human_number(robot.max_accel_mps2)
                )));
            }
            if let Some((i, len)) = shortest_cable(
                robot,
                &PlatformPose {
                    position: p,
                    rotation: r.orientation,
                },
            ) {
                if len < MIN_CABLE_LENGTH_M {
                    return Err(fail(format!(
                        "cable `{}` would be {} mm long: its attachment meets its pulley \
                         (at least {} mm)",
                        robot.cable_names[i],
                        human_number(round2(len * 1e3)),
                        human_number(MIN_CABLE_LENGTH_M * 1e3)
                    )));
                }
            }
            let w = model_wrench_6(
                robot,
                &r.acceleration,
                &r.orientation,
                &r.angular_velocity,
                &r.angular_acceleration,
            );
            let pose = PlatformPose {
                position: p,
                rotation: r.orientation,
            };
            let sol = solver.solve_pose(robot, &pose, &w);
            if sol.status != TensionStatus::Optimal {
                let f = &sol.tension_n[..sol.n_cables];
                let n = |v: f64| human_number(round2(v));
                let moment = if rows == 6 {
                    format!(" and ({}, {}, {}) N·m", n(w[3]), n(w[4]), n(w[5]))
                } else {
                    String::new()
                };
                return Err(fail(format!(
                    "no drive tensions in [{}, {}] N give the wrench ({}, {}, {}) N{moment}                      (solver: {:?}, tensions {:.1?} N)",
                    human_number(robot.f_min_n),
                    human_number(robot.f_max_n),
                    n(w[0]),
                    n(w[1]),
                    n(w[2]),
                    sol.status,
                    f
                )));
            }
            if !analyzer.classify_wrench(&pose, &w, ws.margin_n).feasible {
                let res = analyzer.evaluate_wrench(&pose, &w, ws.margin_n);
                return Err(fail(workspace_reason(&analyzer, &res, ws)));
            }
        }
    }
    Ok(())
}

/// Why a sample lies outside the workspace: the limit it fails and by how much.
fn workspace_reason(a: &Analyzer, res: &PointResult, ws: &CheckSettings) -> String {
    let r = a.robot();
    let n = |v: f64| human_number(round2(v));
    let clear = n(r.clearance_m * 1e3);
    let c = &res.clearances;
    match res.limit {
        Limit::Frame => format!(
            "the platform body comes within {} mm of the frame (clearance_mm = {clear})",
            n(c.frame_m * 1e3)
        ),
        Limit::CableCable => format!(
            "cables `{}` and `{}` come within {} mm of each other (clearance_mm = {clear})",
            r.cable_names[c.cable_pair.0],
            r.cable_names[c.cable_pair.1],
            n(c.cable_cable_m * 1e3)
        ),
        Limit::CableBody => format!(
            "cable `{}` comes within {} mm of the platform (clearance_mm = {clear})",
            r.cable_names[c.body_cable],
            n(c.cable_body_m * 1e3)
        ),
        Limit::Wrench | Limit::None => {
            let h = &ws.wrench_set.half;
            let moment = if r.control_dof == 6 {
                format!(", ±({}, {}, {}) N·m", n(h[3]), n(h[4]), n(h[5]))
            } else {
                String::new()
            };
            let who = match a.binding_drive(res) {
                Some(b) => {
                    let (what, bound, limit) = if b.slack {
                        ("goes slack", "f_min", r.f_min_n)
                    } else {
                        ("goes over its limit", "f_max", r.f_max_n)
                    };
                    let past = if b.slack {
                        b.tension_n < limit
                    } else {
                        b.tension_n > limit
                    };
                    let side = match (past, b.slack) {
                        (true, true) => "below".to_string(),
                        (true, false) => "above".to_string(),
                        (false, _) => format!("within {} N of", n((b.tension_n - limit).abs())),
                    };
                    let kind = if r.drive_cables[b.drive].len() > 1 {
                        "drive"
                    } else {
                        "cable"
                    };
                    format!(
                        ": {kind} `{}` {what} (the worst disturbance asks {} N of it, {side} \
                         {bound} = {} N)",
                        r.drive_name(b.drive),
                        n(b.tension_n),
                        n(limit)
                    )
                }
                None => String::new(),
            };
            format!(
                "outside the workspace: the capacity margin of the path's wrench plus a \
                 ±({}, {}, {}) N{moment} box is {} N, below workspace_margin_n = {} N{who}",
                n(h[0]),
                n(h[1]),
                n(h[2]),
                n(res.margin_n),
                n(ws.margin_n)
            )
        }
    }
}

/// Two decimals, for a message (large values as they are).
fn round2(v: f64) -> f64 {
    if v.abs() < 1e6 {
        (v * 100.0).round() / 100.0
    } else {
        v
    }
}

/// The shortest cable with the platform at `pose`: its index and length, m.
fn shortest_cable(robot: &Robot, pose: &PlatformPose) -> Option<(usize, f64)> {
    (0..robot.n_cables())
        .map(|i| (i, cable_vector(robot, pose, i).norm()))
        .min_by(|x, y| x.1.total_cmp(&y.1))
}
