//! The planner stage: the reference x_d, ẋ_d, ẍ_d, one tick ahead.
//!
//! On pose tick k it publishes the reference for tick k+1 (and, for the very first
//! pose, also for k), so the controller finds it waiting; operator commands therefore
//! take effect for the tick it is about to publish ([`Stage::next_tick`]).
//!
//! Phases, per tick:
//! - **Waiting**: before Arm, and between Arm and its tick: hold the start point.
//! - **Running** from the Arm's tick k₀: t = (k − k₀)·dt, so lockstep is deterministic;
//!   then **Finished**: a controlled stop from the last point (the spirals end in
//!   motion), then rest.
//! - **Stopped**: on Stop, on a relayed fault, or when mocap reports tracking Lost: a
//!   controlled stop from wherever the reference was (no velocity step). A later
//!   re-arm keeps it stopped: nothing moves again until a new trajectory is started.
//!   Should the platform have drifted meanwhile (the gravity hold of tension is open
//!   loop: a heavier payload sags) farther than [`REPLAN_TOLERANCE_M`] from the held
//!   reference, the re-arm moves the held reference to where the platform is, so the
//!   law does not pull it back: the reference steps, the platform does not move.
//! - A planner that starts while the set is already armed (a restart; the Arm is
//!   history) holds where the platform is: it never starts the path again from t = 0.
//! - The reference never steps (FAULTS 23). The trajectory already starts where the
//!   platform starts (home; [`Trajectory::starting_at`]). Should the platform be
//!   elsewhere at the Arm (more than [`REPLAN_TOLERANCE_M`] from the reference's
//!   start, by the last pose), the approach is planned again from that pose, at the same
//!   safe speed, and checked; an approach that is not feasible latches a fault and
//!   holds where the platform is.
//! - **Goals** (`planner/goal`, from the launcher: `taut go`, `taut hold`) take effect
//!   for the first reference of tick ≥ their `at_tick`. A Go on an armed planner whose
//!   reference is at rest loads the trajectory (a preset or a waypoint file), plans it
//!   from where the reference rests (or from the last pose when the platform is more
//!   than [`REPLAN_TOLERANCE_M`] away: an approach at the safe speed,
//!   [`Trajectory::from_rest_at`]), checks it and runs it from that tick; one that does
//!   not load or is not feasible latches a fault and holds. A Hold is the controlled
//!   stop of Stop, with the set still armed. A goal before the Arm, or a Go while the
//!   reference moves, is ignored (the launcher refuses both first).

use nalgebra::UnitQuaternion;
use nalgebra::Vector3;
use taut_core::msg::{
    Command, FaultKind, GoalKind, NodeState, PlanPhase, PlannerGoal, Pose, PoseStatus, Reference,
};
use taut_domain::robot::Robot;
use taut_domain::so3::{from_xyzw_or_identity, to_xyzw};
use taut_domain::trajectory::{
    check_feasible_with, CheckSettings, RefPoint, StopRamp, Trajectory, APPROACH_TOLERANCE_RAD,
    STOP_DECEL_MPS2,
};

/// At rest at `p` with orientation `q`.
fn rest(p: Vector3<f64>, q: UnitQuaternion<f64>) -> RefPoint {
    let mut r = RefPoint::rest(p);
    r.orientation = q;
    r
}
use taut_runtime::stage::{Context, Order, Stage, StageError};

/// A platform farther than this from the reference's start at the Arm gets a fresh
/// approach from where it is, m: 5 mm is 25 times the lab camera's noise, and more
/// than the platform moves while the set waits for the Arm.
pub const REPLAN_TOLERANCE_M: f64 = 0.005;

/// The sample spacing of the feasibility check of a `taut go`, s: the control period,
/// but at least 10 ms, as `taut up` checks before anything starts (the check runs
/// between two ticks; its cost is bounded per piece either way).
pub fn check_dt_s(dt_s: f64) -> f64 {
    dt_s.max(0.01)
}

/// The trajectory `taut go ARG` runs, checked: loaded (a preset or a waypoint file),
/// planned from where the reference rests at `rest_m`, or from the last valid pose when
/// the platform is more than [`REPLAN_TOLERANCE_M`] away (then with an approach), and
/// feasible at the control period `dt_s` with the workspace condition `ws`
/// (`run.workspace_margin_n`). The planner runs exactly this; the launcher
/// answers `taut go` with it (same inputs, same code), so the answer's duration and
/// approach are the planner's.
///
/// `rest` is the reference's position (m) and orientation, `last_pose` the last valid
/// measured pose's (its orientation as measured: [`plan_orientation`] is applied here).
pub fn plan_go(
    robot: &Robot,
    arg: &str,
    rest: (Vector3<f64>, UnitQuaternion<f64>),
    last_pose: Option<(Vector3<f64>, UnitQuaternion<f64>)>,
    dt_s: f64,
    ws: &CheckSettings,
) -> Result<Trajectory, String> {
    let (from, from_q) = match last_pose {
        Some((p, q)) if (p - rest.0).norm() > REPLAN_TOLERANCE_M => (p, plan_orientation(robot, q)),
        _ => rest,
    };
    let t = Trajectory::from_arg(arg, robot)
        .map_err(|e| e.to_string())?
        .from_rest_at_pose(from, from_q);
    check_feasible_with(robot, &t, check_dt_s(dt_s), ws).map_err(|e| e.to_string())?;
    Ok(t)
}

/// The orientation a plan starts from for a measured orientation `q`: `q` on a robot
/// whose laws control the orientation; on a 3-DOF robot (`control_dof = 3`) the path's
/// own, the identity: its laws leave the rotation open, a reference that adopted the
/// platform's tilt would be refused as a turning path (and would hide the tilt from the
/// rotation errors of the results).
pub fn plan_orientation(robot: &Robot, q: UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    if robot.control_dof == 6 {
        q
    } else {
        UnitQuaternion::identity()
    }
}

/// Goals kept until their tick (the launcher sends one at a time; a few is plenty).
const MAX_PENDING_GOALS: usize = 8;

/// What the planner takes: the pose (every tick) and the operator's goals.
#[derive(Debug, Clone, Copy)]
pub enum PlannerIn {
    Pose(Pose),
    Goal(PlannerGoal),
}

/// Where the plan is.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Not armed yet: hold the start.
    Waiting,
    /// Armed: the trajectory runs from tick `k0`.
    Armed { k0: u64 },
    /// A controlled stop from tick `k`, at trajectory time `t_s`.
    Stopped { k: u64, ramp: StopRamp, t_s: f64 },
}

/// The planner stage.
#[derive(Debug)]
pub struct PlannerStage {
    traj: Trajectory,
    robot: Robot,
    dt_s: f64,
    /// The workspace condition of every path it checks (`run.workspace_margin_n`).
    check: CheckSettings,
    /// The last valid measured position, m.
    last_pose: Option<Vector3<f64>>,
    /// The orientation of `last_pose`.
    last_q: UnitQuaternion<f64>,
    /// The newest finite measured position, valid or not (mocap keeps a latched loss
    /// Lost, with fresh positions, until the re-arm), m.
    seen_pose: Option<Vector3<f64>>,
    /// The orientation of `seen_pose`.
    seen_q: UnitQuaternion<f64>,
    end_ramp: StopRamp,
    phase: Phase,
    last_sent: Option<u64>,
    /// Started into an armed run: hold at the first measured pose.
    adopt: bool,
    /// Goals waiting for their tick, oldest tick first.
    goals: Vec<PlannerGoal>,
    /// The newest goal epoch taken.
    goal_epoch: u64,
}

impl PlannerStage {
    /// A planner for `traj` (already checked feasible on `robot`) at period `dt_s`.
    pub fn new(traj: Trajectory, robot: Robot, dt_s: f64) -> Self {
        let end_ramp = StopRamp::from(&traj.sample(traj.duration_s()), STOP_DECEL_MPS2);
        Self {
            traj,
            robot,
            dt_s,
            check: CheckSettings::default(),
            last_pose: None,
            last_q: UnitQuaternion::identity(),
            seen_pose: None,
            seen_q: UnitQuaternion::identity(),
            end_ramp,
            phase: Phase::Waiting,
            last_sent: None,
            adopt: false,
            goals: Vec::new(),
            goal_epoch: 0,
        }
    }

    /// The workspace condition its checks use (default: [`CheckSettings::default`]).
    pub fn with_check(mut self, check: CheckSettings) -> Self {
        self.check = check;
        self
    }

    /// The trajectory now planned.
    pub fn trajectory(&self) -> &Trajectory {
        &self.traj
    }

    fn set_trajectory(&mut self, t: Trajectory) {
        self.end_ramp = StopRamp::from(&t.sample(t.duration_s()), STOP_DECEL_MPS2);
        self.traj = t;
    }

    /// The reference for tick `k` in the current phase.
    pub fn reference(&self, k: u64) -> Reference {
        let dur = self.traj.duration_s();
        let (t, phase, p) = match self.phase {
            Phase::Stopped { k: ks, ramp, t_s } => {
                let tau = k.saturating_sub(ks) as f64 * self.dt_s;
                (t_s, PlanPhase::Stopped, ramp.sample(tau))
            }
            Phase::Armed { k0 } if k >= k0 => {
                let t = (k - k0) as f64 * self.dt_s;
                if t >= dur {
                    (dur, PlanPhase::Finished, self.end_ramp.sample(t - dur))
                } else {
                    (t, PlanPhase::Running, self.traj.sample(t))
                }
            }
            Phase::Waiting | Phase::Armed { .. } => {
                let s = self.traj.sample(0.0);
                (0.0, PlanPhase::Waiting, rest(s.position, s.orientation))
            }
        };
        let mut r = Reference {
            position_m: p.position.into(),
            velocity_mps: p.velocity.into(),
            acceleration_mps2: p.acceleration.into(),
            orientation_xyzw: to_xyzw(&p.orientation),
            angular_velocity_rps: p.angular_velocity.into(),
            angular_acceleration_rps2: p.angular_acceleration.into(),
            t_traj_s: t,
            duration_s: dur,
            phase: phase.wire(),
            ..Reference::default()
        };
        r.header.tick = k;
        r
    }

    fn point(&self, k: u64) -> (RefPoint, f64) {
        let r = self.reference(k);
        (
            RefPoint {
                position: r.position_m.into(),
                velocity: r.velocity_mps.into(),
                acceleration: r.acceleration_mps2.into(),
                orientation: from_xyzw_or_identity(&r.orientation_xyzw),
                angular_velocity: r.angular_velocity_rps.into(),
                angular_acceleration: r.angular_acceleration_rps2.into(),
            },
            r.t_traj_s,
        )
    }

    /// The orientation a plan starts from for a measured orientation `q`: `q` on a
    /// robot whose laws control the orientation; on a 3-DOF robot (`control_dof = 3`)
    /// the path's own, the identity: its laws leave the rotation open, a reference that
    /// adopted the platform's tilt would be refused as a turning path (and would hide
    /// the tilt from the rotation errors of the results).
    fn plan_orientation(&self, q: UnitQuaternion<f64>) -> UnitQuaternion<f64> {
        plan_orientation(&self.robot, q)
    }

    /// Brings the reference to rest from tick `k` (once; a stop in progress goes on).
    fn stop(&mut self, k: u64) {
        if !matches!(self.phase, Phase::Stopped { .. }) {
            let (p, t_s) = self.point(k);
            let ramp = StopRamp::from(&p, STOP_DECEL_MPS2);
            self.phase = Phase::Stopped { k, ramp, t_s };
        }
    }

    /// At the Arm: a platform away from the reference's start gets an approach from
    /// where it is (checked), else a latched fault and a hold where it is.
    fn approach_from_pose(&mut self, k: u64, cx: &mut Context<Reference>) {
        let Some(p) = self.last_pose else { return };
        let (q, start) = (self.last_q, self.traj.sample(0.0));
        if (p - start.position).norm() <= REPLAN_TOLERANCE_M
            && q.angle_to(&start.orientation) <= APPROACH_TOLERANCE_RAD
        {
            return;
        }
        let t = self.traj.clone().from_rest_at_pose(p, q);
        match check_feasible_with(&self.robot, &t, self.dt_s, &self.check) {
            Ok(()) => {
                eprintln!(
                    "planner: the platform is {:.1} mm from the path's start at the Arm: \
                     approaching it first ({:.1} s)",
                    (p - self.traj.sample(0.0).position).norm() * 1e3,
                    t.approach_s()
                );
                self.set_trajectory(t);
            }
            Err(e) => {
                eprintln!("planner: cannot approach the path's start from the platform: {e}");
                let ramp = StopRamp::from(&rest(p, q), STOP_DECEL_MPS2);
                self.phase = Phase::Stopped { k, ramp, t_s: 0.0 };
                cx.latch_fault(FaultKind::StageError, 0.0);
            }
        }
    }

    /// Takes a goal off `planner/goal` (a re-sent epoch is ignored).
    fn take_goal(&mut self, g: PlannerGoal) {
        if g.epoch <= self.goal_epoch {
            return;
        }
        self.goal_epoch = g.epoch;
        if self.goals.len() == MAX_PENDING_GOALS {
            eprintln!("planner: {MAX_PENDING_GOALS} goals wait already; the oldest is dropped");
            self.goals.remove(0);
        }
        let at = self.goals.partition_point(|q| q.at_tick <= g.at_tick);
        self.goals.insert(at, g);
    }

    /// Applies the goals due for the reference of tick `k`.
    fn apply_goals(&mut self, k: u64, cx: &mut Context<Reference>) {
        while self.goals.first().is_some_and(|g| g.at_tick <= k) {
            let g = self.goals.remove(0);
            match g.kind() {
                _ if self.phase == Phase::Waiting => {
                    eprintln!("planner: goal at tick {k} ignored: the set is not armed");
                }
                Ok(GoalKind::Hold) => self.stop(k),
                Ok(GoalKind::Go) => self.go(&g.trajectory_text(), k, cx),
                Err(e) => eprintln!("planner: goal at tick {k} ignored: {e}"),
            }
        }
    }

    /// `taut go`: the trajectory `arg` from where the reference rests, from tick `k`.
    fn go(&mut self, arg: &str, k: u64, cx: &mut Context<Reference>) {
        let here = self.reference(k);
        if here
            .velocity_mps
            .iter()
            .chain(&here.angular_velocity_rps)
            .any(|v| *v != 0.0)
        {
            eprintln!("planner: `go {arg}` at tick {k} ignored: the reference is moving");
            return;
        }
        let at: Vector3<f64> = here.position_m.into();
        let at_q = from_xyzw_or_identity(&here.orientation_xyzw);
        let last = self.last_pose.map(|p| (p, self.last_q));
        let planned = plan_go(&self.robot, arg, (at, at_q), last, self.dt_s, &self.check);
        match planned {
            Ok(t) => {
                eprintln!(
                    "planner: go `{arg}` from tick {k}: {:.1} s ({:.1} s of approach)",
                    t.duration_s(),
                    t.approach_s()
                );
                self.set_trajectory(t);
                self.phase = Phase::Armed { k0: k };
            }
            Err(e) => {
                eprintln!("planner: go `{arg}` refused at tick {k}: {e}; holding");
                let ramp = StopRamp::from(&rest(at, at_q), STOP_DECEL_MPS2);
                self.phase = Phase::Stopped { k, ramp, t_s: 0.0 };
                cx.latch_fault(FaultKind::StageError, 0.0);
            }
        }
    }

    fn on_pose(&mut self, p: Pose, cx: &mut Context<Reference>) {
        let k = p.header.tick;
        let q = self.plan_orientation(from_xyzw_or_identity(&p.orientation_xyzw));
        if self.adopt && self.last_sent.is_none() {
            let ramp = StopRamp::from(&rest(p.position_m.into(), q), STOP_DECEL_MPS2);
            self.phase = Phase::Stopped { k, ramp, t_s: 0.0 };
        }
        let pos: Vector3<f64> = p.position_m.into();
        let finite = pos.iter().all(|x| x.is_finite());
        if finite {
            self.seen_pose = Some(pos);
            self.seen_q = q;
        }
        if p.status() == Ok(PoseStatus::Lost) {
            self.stop(k + 1); // lost tracking: controlled stop (FAULTS 8)
        } else if p.status() == Ok(PoseStatus::Valid) && finite {
            self.last_pose = Some(pos);
            self.last_q = q;
        }
        let first = self.last_sent.map_or(k, |s| (s + 1).max(k));
        for tick in first..=k + 1 {
            self.apply_goals(tick, cx);
            let mut r = self.reference(tick);
            r.header.t_meas_ns = p.header.t_meas_ns;
            cx.publish(r);
            self.last_sent = Some(tick);
        }
        cx.count_tick();
        cx.set_state(match self.reference(k + 1).phase() {
            Ok(PlanPhase::Running) => NodeState::Running,
            _ => NodeState::Holding,
        });
    }

    /// At a re-arm: a held reference (at rest) farther than [`REPLAN_TOLERANCE_M`] from
    /// where the platform is now moves there, from tick `k` (FAULTS 26).
    fn reanchor(&mut self, k: u64) {
        let here = self.reference(k);
        let (Some(p), true) = (self.seen_pose, here.velocity_mps == [0.0; 3]) else {
            return;
        };
        let held: Vector3<f64> = here.position_m.into();
        let stopped = matches!(here.phase(), Ok(PlanPhase::Stopped | PlanPhase::Finished));
        if stopped && (p - held).norm() > REPLAN_TOLERANCE_M {
            eprintln!(
                "planner: re-armed with the platform {:.1} mm from the held reference: holding where it is",
                (p - held).norm() * 1e3
            );
            let ramp = StopRamp::from(&rest(p, self.seen_q), STOP_DECEL_MPS2);
            self.phase = Phase::Stopped {
                k,
                ramp,
                t_s: here.t_traj_s,
            };
        }
    }

    /// The first tick not yet published.
    fn next(&self) -> u64 {
        self.last_sent.map_or(0, |s| s + 1)
    }
}

impl Stage for PlannerStage {
    type In = PlannerIn;
    type Out = Reference;

    fn step(&mut self, input: PlannerIn, cx: &mut Context<Reference>) -> Result<(), StageError> {
        match input {
            PlannerIn::Pose(p) => self.on_pose(p, cx),
            PlannerIn::Goal(g) => self.take_goal(g),
        }
        Ok(())
    }

    fn on_command(&mut self, o: &Order, cx: &mut Context<Reference>) -> Result<(), StageError> {
        let next = self.next();
        match o.command {
            Command::Arm if o.history => self.adopt = true,
            // The start tick is the operator's (the sim moves from that tick on too); an
            // Arm that comes late starts at the next tick.
            Command::Arm if self.phase == Phase::Waiting => {
                let k0 = o.at_tick.max(next);
                self.phase = Phase::Armed { k0 };
                self.approach_from_pose(k0, cx);
            }
            // The operator's re-arm clears what latched here; the plan stays stopped
            // until a new trajectory is started (`taut go`).
            Command::Arm => {
                cx.clear_fault();
                self.reanchor(o.at_tick.max(next));
            }
            Command::Stop | Command::Fault => self.stop(o.at_tick.max(next)),
            _ => {}
        }
        Ok(())
    }

    fn next_tick(&self) -> Option<u64> {
        self.last_sent.map(|s| s + 1)
    }
}

#[cfg(test)]
mod tests;
