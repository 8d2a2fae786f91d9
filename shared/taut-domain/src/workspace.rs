//! What a robot's geometry can carry: the stiffness its pretension gives the platform,
//! and the capacity margin of a path (how large a disturbance wrench it can add and stay
//! realisable within [f_min, f_max]).
//!
//! **Pretension stiffness.** With force-source drives (tensions fixed) the cables' wrench
//! still changes with the pose, w(x) = J(x) f; K = −∂w/∂x (x = [p; θ], θ a world-frame
//! rotation) is the stiffness the pretension alone gives the platform, with no feedback.
//! Crossed cables make its rotational block *negative*: the platform tips over unless a
//! law closes the rotation. [`rotation_open_loop_allowed`] refuses the laws that leave
//! the rotation open (the paper's 3-DOF laws, `olc-6d`) on a 6-DOF robot where it is.
//! (The drives' tension loops and the cables' elasticity are left out: over the tilt's
//! own time scale the drives are force sources; a drive of several cables splits its
//! tension elastically and may stiffen a tilt, which this bound does not credit.)
//!
//! **Capacity margin.** At each sample of a path, the largest scale s such that every
//! vertex of s × a disturbance box (±`force_n` per axis, ±`moment_nm` per axis) added to
//! the path's own model wrench is still realisable: the wrench-feasible set is convex, so
//! its 2^rows vertices suffice; each test is the tension QP's feasibility, and s is found
//! by bisection.
//!
//! **The workspace** (`taut workspace`): [`Analyzer`] judges one pose (the capacity
//! margin of weight + a [`WrenchSet`] by hyperplane shifting, `margin`; the cable
//! interference and frame clearances, `interference`); [`sweep`] runs it over a [`Grid`]
//! filling the frame; [`slice`] over a plane through home.

mod analysis;
mod grid;
pub mod interference;
pub mod margin;
mod points;
mod wrench_set;
#[cfg(test)]
mod ws_tests;

pub use analysis::{moment_scale, Analyzer, Binding, Limit, PointResult, Settings, Witness};
pub use grid::{
    slice, sweep, Grid, MarginStats, Plane, Slice, Sweep, MAX_GRID_POINTS, MIN_GRID_MM,
};
pub use points::{from_rpy_deg, parse_points};
pub use wrench_set::{WrenchSet, DEFAULT_FORCE_N, DEFAULT_MOMENT_NM};

use crate::control::LawKind;
use crate::kinematics::{model_wrench_6, structure_matrix_6dof, PlatformPose};
use crate::robot::Robot;
use crate::so3::exp;
use crate::tension::{TensionSettings, TensionSolver};
use crate::trajectory::Trajectory;
use nalgebra::{Matrix3, SMatrix, Vector3, Vector6};
use taut_core::msg::TensionStatus;

/// The pretension's stiffness at `pose` with drive tensions `f`: the eigenvalues of the
/// symmetric part of its translational block (N/m) and of its rotational block
/// (N·m/rad), each sorted ascending.
pub fn pretension_stiffness(robot: &Robot, pose: &PlatformPose, f: &[f64]) -> ([f64; 3], [f64; 3]) {
    let w = |p: &PlatformPose| {
        let j = structure_matrix_6dof(robot, p);
        (0..robot.n_drives()).fold(Vector6::zeros(), |acc, d| acc + j.column(d) * f[d])
    };
    let h = 1e-6;
    let mut k = SMatrix::<f64, 6, 6>::zeros();
    for a in 0..6 {
        let mut d = Vector3::zeros();
        d[a % 3] = h;
        let step = |s: f64| {
            if a < 3 {
                PlatformPose {
                    position: pose.position + d * s,
                    ..*pose
                }
            } else {
                PlatformPose {
                    rotation: exp(&(d * s)) * pose.rotation,
                    ..*pose
                }
            }
        };
        k.set_column(a, &(-(w(&step(1.0)) - w(&step(-1.0))) / (2.0 * h)));
    }
    let eig = |m: Matrix3<f64>| {
        let mut v: Vec<f64> = ((m + m.transpose()) * 0.5)
            .symmetric_eigen()
            .eigenvalues
            .iter()
            .copied()
            .collect();
        v.sort_by(f64::total_cmp);
        [v[0], v[1], v[2]]
    };
    (
        eig(k.fixed_view::<3, 3>(0, 0).into_owned()),
        eig(k.fixed_view::<3, 3>(3, 3).into_owned()),
    )
}

/// The drive tensions that hold the model's weight at `pose` (the QP optimum on the
/// robot's rows), N; `None` if there are none.
pub fn hold_tensions(robot: &Robot, pose: &PlatformPose) -> Option<Vec<f64>> {
    let mut s = TensionSolver::for_rows(
        robot.n_drives(),
        robot.control_dof,
        TensionSettings::from_robot(robot),
    )
    .ok()?;
    let mut w = [0.0; 6];
    w[2] = robot.mass_kg * robot.gravity_mps2;
    let sol = s.solve_pose(robot, pose, &w);
    (sol.status == TensionStatus::Optimal).then(|| sol.tension_n[..robot.n_drives()].to_vec())
}

/// Whether `law` may run on `robot`, and why not: a 6-DOF law needs a 6-DOF robot (the
/// structure matrix of a 3-DOF one is rank-deficient in the moment), and a law that
/// leaves the rotation open needs a positive rotational pretension stiffness at home.
pub fn rotation_open_loop_allowed(law: LawKind, robot: &Robot) -> Result<(), String> {
    if law.dof() == 6 && robot.control_dof == 3 {
        return Err(format!(
            "`{law}` closes the full pose, but `{}` controls only its translation \
             (control_dof = 3: its cables cannot give an arbitrary moment); use one of \
             smc-ht, pid, olc, smc-ht-dob",
            robot.name
        ));
    }
    let open = law.dof() == 3 || law == LawKind::Olc6d;
    if !(open && robot.control_dof == 6) {
        return Ok(());
    }
    let home = PlatformPose::translation(robot.home_m);
    let Some(f) = hold_tensions(robot, &home) else {
        return Ok(()); // the robot file's own check refuses such a robot
    };
    let (_, rot) = pretension_stiffness(robot, &home, &f);
    if rot[0] < 0.0 {
        return Err(format!(
            "`{law}` leaves the platform's rotation open loop, and on `{}` it tips over: \
             its crossed cables under their pretension give the platform a negative \
             rotational stiffness ({:.1} N·m/rad at home); use a law that closes the \
             rotation (smc-ht-6d, pid-6d, smc-ht-dob-6d)",
            robot.name, rot[0]
        ));
    }
    Ok(())
}

/// A path's tensions and capacity margin (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathCapacity {
    /// The QP optimum's range over the path, N.
    pub f_min_n: f64,
    pub f_max_n: f64,
    /// The smallest box scale over the path (capped at the search's upper end), and when.
    pub margin: f64,
    pub margin_at_s: f64,
    /// Samples whose own model wrench was not realisable.
    pub infeasible: usize,
}

/// The capacity of `traj` on `robot` over `samples` + 1 evenly spaced samples, for a
/// disturbance box of ±`force_n` / ±`moment_nm`, searched up to `max_scale`.
pub fn path_capacity(
    robot: &Robot,
    traj: &Trajectory,
    samples: usize,
    force_n: f64,
    moment_nm: f64,
    max_scale: f64,
) -> Option<PathCapacity> {
    let rows = robot.control_dof;
    // No time budget: near the boundary clarabel decides, and a budget would count a
    // slow solve as infeasible.
    let settings = TensionSettings {
        qp_time_budget_us: 1e7,
        ..TensionSettings::from_robot(robot)
    };
    let mut s = TensionSolver::for_rows(robot.n_drives(), rows, settings).ok()?;
    let mut out = PathCapacity {
        f_min_n: f64::INFINITY,
        f_max_n: f64::NEG_INFINITY,
        margin: f64::INFINITY,
        margin_at_s: 0.0,
        infeasible: 0,
    };
    let d = traj.duration_s();
    for k in 0..=samples {
        let t = d * k as f64 / samples as f64;
        let r = traj.sample(t);
        let pose = PlatformPose {
            position: r.position,
            rotation: r.orientation,
        };
        let w = model_wrench_6(
            robot,
            &r.acceleration,
            &r.orientation,
            &r.angular_velocity,
            &r.angular_acceleration,
        );
        let sol = s.solve_pose(robot, &pose, &w);
        if sol.status != TensionStatus::Optimal {
            out.infeasible += 1;
            continue;
        }
        for f in &sol.tension_n[..robot.n_drives()] {
            out.f_min_n = out.f_min_n.min(*f);
            out.f_max_n = out.f_max_n.max(*f);
        }
        let mut ok = |scale: f64| {
            (0..1usize << rows).all(|v| {
                let mut wd = w;
                for (i, x) in wd.iter_mut().enumerate().take(rows) {
                    let sign = if v >> i & 1 == 1 { 1.0 } else { -1.0 };
                    *x += sign * scale * if i < 3 { force_n } else { moment_nm };
                }
                s.solve_pose(robot, &pose, &wd).status == TensionStatus::Optimal
            })
        };
        let scale = if ok(max_scale) {
            max_scale
        } else {
            let (mut lo, mut hi) = (0.0, max_scale);
            for _ in 0..20 {
                let mid = 0.5 * (lo + hi);
                if ok(mid) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            lo
        };
        if scale < out.margin {
            out.margin = scale;
            out.margin_at_s = t;
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn builtin(name: &str) -> Robot {
        Robot::builtin(name).unwrap_or_else(|e| panic!("{e}"))
    }

    /// Contract: lab-8c6d's file is right about its numbers: spiral-6d is feasible
    /// everywhere with the QP optimum inside 7..40 N, and a ±2 N / ±0.1 N·m disturbance
    /// box can grow more than 20× before a vertex becomes unrealisable (the file says
    /// 22.6×, at 9.53 s). A regression: a geometry change that eats the margin.
    #[test]
    fn lab_8c6d_carries_spiral_6d_with_a_wide_capacity_margin() {
        let r = builtin("lab-8c6d");
        let tr = Trajectory::preset("spiral-6d", &r).unwrap_or_else(|e| panic!("{e}"));
        let c =
            path_capacity(&r, &tr, 1000, 2.0, 0.1, 400.0).unwrap_or_else(|| panic!("no solver"));
        eprintln!("{c:?}");
        assert_eq!(c.infeasible, 0);
        assert!(c.f_min_n > 6.5 && c.f_max_n < 40.0, "{c:?}");
        assert!(c.margin > 20.0, "{c:?}");
    }

    /// Contract: the crossed cables of lab-8c6d give a negative rotational stiffness
    /// under their pretension (so the laws that leave the rotation open are refused there,
    /// saying why), while the translation is stiff; the 6-DOF laws are allowed, and no
    /// 6-DOF law runs on a 3-DOF robot. A regression: a refusal by name instead of by the
    /// geometry.
    #[test]
    fn open_rotation_laws_are_refused_where_the_pretension_tips_the_platform() {
        let r = builtin("lab-8c6d");
        let home = PlatformPose::translation(r.home_m);
        let f = hold_tensions(&r, &home).unwrap_or_else(|| panic!("no hold"));
        let (tr, rot) = pretension_stiffness(&r, &home, &f);
        eprintln!("lab-8c6d: translation {tr:.1?} N/m, rotation {rot:.2?} N·m/rad");
        assert!(rot[0] < -5.0 && tr[0] > 0.0, "{rot:?}");
        for law in [LawKind::Olc6d, LawKind::SmcHt, LawKind::Pid] {
            let e = rotation_open_loop_allowed(law, &r)
                .err()
                .unwrap_or_default();
            assert!(
                e.contains("tips over") && e.contains("N·m/rad"),
                "{law}: {e}"
            );
        }
        for law in [LawKind::SmcHt6d, LawKind::Pid6d, LawKind::SmcHtDob6d] {
            assert_eq!(rotation_open_loop_allowed(law, &r), Ok(()), "{law}");
        }
        let pairs = builtin("lab-6c3d-pairs");
        for law in LawKind::THREE_DOF {
            assert_eq!(rotation_open_loop_allowed(law, &pairs), Ok(()), "{law}");
        }
        let e = rotation_open_loop_allowed(LawKind::SmcHt6d, &pairs)
            .err()
            .unwrap_or_default();
        assert!(e.contains("control_dof = 3"), "{e}");
    }
}
