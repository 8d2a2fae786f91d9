//! One pose of `taut workspace`: its capacity margin against the platform's weight plus
//! the disturbance box, its clearances, and the verdict.

use super::interference::{Clearances, Geometry};
use super::margin::{CapacityMargin, Margin};
use super::WrenchSet;
use crate::kinematics::{drive_column, PlatformPose};
use crate::robot::Robot;
use crate::tension::{TensionSettings, TensionSolver};
use nalgebra::{UnitQuaternion, Vector3};
use taut_core::msg::{TensionStatus, MAX_CABLES};

/// The first condition a pose fails, in the order they are checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Limit {
    /// Feasible: every condition holds.
    None,
    /// The platform body comes closer to the frame than the clearance.
    Frame,
    /// Some vertex of weight + disturbance box needs a tension outside [f_min, f_max].
    Wrench,
    /// Two cables come closer than the clearance.
    CableCable,
    /// A cable runs into the platform body or past another attachment too closely.
    CableBody,
}

impl Limit {
    /// Every value, in order.
    pub const ALL: [Limit; 5] = [
        Limit::None,
        Limit::Frame,
        Limit::Wrench,
        Limit::CableCable,
        Limit::CableBody,
    ];

    /// A name for tables and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Limit::None => "feasible",
            Limit::Frame => "frame",
            Limit::Wrench => "wrench",
            Limit::CableCable => "cable-cable",
            Limit::CableBody => "cable-platform",
        }
    }
}

/// The verdict on one pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointResult {
    /// Every condition holds.
    pub feasible: bool,
    /// The first condition that fails ([`Limit::None`] when feasible).
    pub limit: Limit,
    /// The capacity margin (see `margin`), N: negative where the wrench set is not
    /// feasible, whatever the other conditions.
    pub margin_n: f64,
    /// The margin's binding facet and worst vertex.
    pub margin: Margin,
    /// The distances of the interference checks.
    pub clearances: Clearances,
}

/// Drive tensions realising one required wrench.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Witness {
    /// The tensions, N (the first n_drives entries).
    pub tension_n: [f64; MAX_CABLES],
    /// Found by the active set (else by the clarabel path after the active set gave up).
    pub active_set: bool,
}

/// The drive a failing pose leans on most: in the tensions nearest the middle of
/// [f_min, f_max] that give the worst vertex exactly (the least-norm solution about the
/// middle), the one farthest past, or nearest to, a bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Binding {
    /// The drive's index.
    pub drive: usize,
    /// Its tension in that solution, N.
    pub tension_n: f64,
    /// It is at the low end (slack) rather than the high end (over its limit).
    pub slack: bool,
}

/// How `taut workspace` looks at every pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// The disturbance box on top of the weight.
    pub wrench_set: WrenchSet,
    /// The platform's orientation at every grid point (identity for a 3-DOF robot).
    pub rotation: UnitQuaternion<f64>,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            wrench_set: WrenchSet::default(),
            rotation: UnitQuaternion::identity(),
        }
    }
}

/// Evaluates poses of one robot; holds its scratch, allocates nothing per pose.
pub struct Analyzer<'r> {
    robot: &'r Robot,
    rows: usize,
    settings: Settings,
    margin: CapacityMargin,
    geometry: Geometry,
    gravity: [f64; 6],
    cols: [[f64; 6]; MAX_CABLES],
    attach: Vec<Vector3<f64>>,
}

/// The scale of the moment rows (m⁻¹) that makes the margin a force: the box's force
/// half-width over its moment half-width (a cube), or, without a moment box, one over
/// the platform's radius (a moment as the force at the platform's rim).
pub fn moment_scale(robot: &Robot, set: &WrenchSet) -> f64 {
    let f = set.half[..3].iter().copied().fold(0.0, f64::max);
    let m = set.half[3..].iter().copied().fold(0.0, f64::max);
    if f > 0.0 && m > 0.0 {
        f / m
    } else {
        let r = robot.attach_m.iter().map(|a| a.norm()).fold(0.0, f64::max);
        if r > 1e-3 {
            1.0 / r
        } else {
            1.0
        }
    }
}

impl<'r> Analyzer<'r> {
    /// An analyzer of `robot` under `settings`.
    pub fn new(robot: &'r Robot, settings: Settings) -> Self {
        let rows = robot.control_dof;
        let margin = CapacityMargin::new(
            rows,
            robot.n_drives(),
            robot.f_min_n,
            robot.f_max_n,
            &settings.wrench_set,
            moment_scale(robot, &settings.wrench_set),
        );
        let mut gravity = [0.0; 6];
        gravity[2] = robot.mass_kg * robot.gravity_mps2;
        Self {
            robot,
            rows,
            settings,
            margin,
            geometry: Geometry::new(robot),
            gravity,
            cols: [[0.0; 6]; MAX_CABLES],
            attach: vec![Vector3::zeros(); robot.n_cables()],
        }
    }

    /// The robot analysed.
    pub fn robot(&self) -> &Robot {
        self.robot
    }

    /// The settings in use.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Candidate facets per pose (the cost of the margin).
    pub fn facets(&self) -> usize {
        self.margin.facets()
    }

    /// The pose at `p` with the settings' orientation.
    pub fn pose(&self, p: Vector3<f64>) -> PlatformPose {
        PlatformPose {
            position: p,
            rotation: self.settings.rotation,
        }
    }

    /// The wrench the cables must apply at rest (the weight; no moment about the centre
    /// of mass), N and N·m.
    pub fn gravity_wrench(&self) -> [f64; 6] {
        self.gravity
    }

    /// The verdict at `pose` (3-DOF: the structure matrix at R = I, as the laws use it;
    /// the clearances at the pose's own rotation), every figure computed.
    pub fn evaluate(&mut self, pose: &PlatformPose) -> PointResult {
        let g = self.gravity;
        self.judge(pose, &g, 0.0, true)
    }

    /// The verdict at `pose` for the required wrench `g` (the weight plus the path's
    /// inertia: what the trajectory pre-check asks) plus the box, wanting a margin of
    /// at least `need_n`: the checks stop at the first that fails, as
    /// [`Self::classify`]; a pose that fails has its exact margin only after
    /// [`Self::evaluate_wrench`].
    pub fn classify_wrench(
        &mut self,
        pose: &PlatformPose,
        g: &[f64; 6],
        need_n: f64,
    ) -> PointResult {
        self.judge(pose, g, need_n, false)
    }

    /// [`Self::classify_wrench`] with every figure computed.
    pub fn evaluate_wrench(
        &mut self,
        pose: &PlatformPose,
        g: &[f64; 6],
        need_n: f64,
    ) -> PointResult {
        self.judge(pose, g, need_n, true)
    }

    /// The verdict at `pose` as a sweep needs it: the checks stop at the first that
    /// fails (frame, then wrench, then interference), so an infeasible point's
    /// `margin_n` is only some negative value (NaN when the frame ruled it out first)
    /// and its clearances may be +∞. A feasible point's figures are exact.
    pub fn classify(&mut self, pose: &PlatformPose) -> PointResult {
        let g = self.gravity;
        self.judge(pose, &g, 0.0, false)
    }

    fn judge(&mut self, pose: &PlatformPose, g: &[f64; 6], need_n: f64, full: bool) -> PointResult {
        let r = self.robot;
        let c = r.clearance_m;
        let frame_m = self.geometry.frame_clearance(r, pose);
        let mut out = PointResult {
            feasible: false,
            limit: Limit::Frame,
            margin_n: f64::NAN,
            margin: Margin {
                margin_n: f64::NAN,
                worst_vertex: [0.0; 6],
                normal: [0.0; 6],
            },
            clearances: Clearances {
                cable_cable_m: f64::INFINITY,
                cable_pair: (0, 0),
                cable_body_m: f64::INFINITY,
                body_cable: 0,
                frame_m,
            },
        };
        let frame_ok = frame_m >= c;
        if !frame_ok && !full {
            return out;
        }
        let model = if self.rows == 6 {
            *pose
        } else {
            PlatformPose::translation(pose.position)
        };
        for d in 0..r.n_drives() {
            self.cols[d] = drive_column(r, &model, d);
        }
        let stop = if full { f64::NEG_INFINITY } else { need_n };
        out.margin = self.margin.evaluate(&self.cols, g, stop);
        out.margin_n = out.margin.margin_n;
        let wrench_ok = out.margin_n >= need_n;
        if !frame_ok {
            out.limit = Limit::Frame;
        } else if !wrench_ok {
            out.limit = Limit::Wrench;
        }
        if !(frame_ok && wrench_ok) && !full {
            return out;
        }
        out.clearances = self.geometry.clearances(r, pose, &mut self.attach);
        let cl = &out.clearances;
        out.limit = if !frame_ok {
            Limit::Frame
        } else if !wrench_ok {
            Limit::Wrench
        } else if cl.cable_cable_m < c {
            Limit::CableCable
        } else if cl.cable_body_m < c {
            Limit::CableBody
        } else {
            Limit::None
        };
        out.feasible = out.limit == Limit::None;
        out
    }

    /// The drive the worst vertex of `r` (the last pose judged) leans on (see
    /// [`Binding`]); `None` when the drive columns span too few directions.
    pub fn binding_drive(&self, r: &PointResult) -> Option<Binding> {
        let (d, n) = (self.rows, self.robot.n_drives());
        let j = nalgebra::DMatrix::from_fn(d, n, |k, i| self.cols[i][k]);
        let f_c = 0.5 * (self.robot.f_min_n + self.robot.f_max_n);
        let v = nalgebra::DVector::from_fn(d, |k, _| r.margin.worst_vertex[k]);
        let mid = nalgebra::DVector::from_element(n, f_c);
        let rhs = v - &j * &mid;
        let y = (&j * j.transpose()).lu().solve(&rhs)?;
        let f = mid + j.transpose() * y;
        let (lo, hi) = (self.robot.f_min_n, self.robot.f_max_n);
        let past = |x: f64| (lo - x).max(x - hi);
        let drive = (0..n).max_by(|&a, &b| past(f[a]).total_cmp(&past(f[b])))?;
        f[drive].is_finite().then_some(Binding {
            drive,
            tension_n: f[drive],
            slack: f[drive] < f_c,
        })
    }

    /// The evidence behind a wrench-feasible verdict: for every vertex of weight +
    /// box, in [`WrenchSet::vertices`] order, the drive tensions that realise it (the
    /// QP optimum, inside [f_min, f_max], J f = w): from the tension solver's active
    /// set, or where that gives up (a free set of fewer than D independent drives, near
    /// the boundary) from its clarabel path. `Err(vertex)` at the first vertex with no
    /// optimum at all.
    pub fn witnesses(
        &self,
        solver: &mut TensionSolver,
        pose: &PlatformPose,
    ) -> Result<Vec<Witness>, [f64; 6]> {
        self.required_wrenches()
            .map(|w| {
                if let Some(f) = solver.solve_pose_active_set(self.robot, pose, &w) {
                    return Ok(Witness {
                        tension_n: f,
                        active_set: true,
                    });
                }
                let sol = solver.solve_pose(self.robot, pose, &w);
                (sol.status == TensionStatus::Optimal)
                    .then_some(Witness {
                        tension_n: sol.tension_n,
                        active_set: false,
                    })
                    .ok_or(w)
            })
            .collect()
    }

    /// The vertices of weight + box, wrench units.
    pub fn required_wrenches(&self) -> impl Iterator<Item = [f64; 6]> + '_ {
        self.settings.wrench_set.vertices(self.rows).map(|v| {
            let mut w = self.gravity;
            for k in 0..6 {
                w[k] += v[k];
            }
            w
        })
    }

    /// A tension solver for [`Self::witnesses`] (the robot's bounds and reference).
    pub fn witness_solver(&self) -> Option<TensionSolver> {
        let settings = TensionSettings {
            qp_time_budget_us: 1e7,
            ..TensionSettings::from_robot(self.robot)
        };
        TensionSolver::for_rows(self.robot.n_drives(), self.rows, settings).ok()
    }
}
