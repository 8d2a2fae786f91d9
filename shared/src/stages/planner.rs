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

use crate::msg::{
    Command, FaultKind, GoalKind, NodeState, PlanPhase, PlannerGoal, Pose, PoseStatus, Reference,
};
use crate::robot::Robot;
use crate::stage::{Context, Order, Stage, StageError};
use crate::trajectory::{check_feasible, RefPoint, StopRamp, Trajectory, STOP_DECEL_MPS2};
use nalgebra::Vector3;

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
    /// The last valid measured position, m.
    last_pose: Option<Vector3<f64>>,
    /// The newest finite measured position, valid or not (mocap keeps a latched loss
    /// Lost, with fresh positions, until the re-arm), m.
    seen_pose: Option<Vector3<f64>>,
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
            last_pose: None,
            seen_pose: None,
            end_ramp,
            phase: Phase::Waiting,
            last_sent: None,
            adopt: false,
            goals: Vec::new(),
            goal_epoch: 0,
        }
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
            Phase::Waiting | Phase::Armed { .. } => (
                0.0,
                PlanPhase::Waiting,
                RefPoint::rest(self.traj.sample(0.0).position),
            ),
        };
        let mut r = Reference {
            position_m: p.position.into(),
            velocity_mps: p.velocity.into(),
            acceleration_mps2: p.acceleration.into(),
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
            },
            r.t_traj_s,
        )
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
        if (p - self.traj.sample(0.0).position).norm() <= REPLAN_TOLERANCE_M {
            return;
        }
        let t = self.traj.clone().from_rest_at(p);
        match check_feasible(&self.robot, &t, self.dt_s) {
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
                let ramp = StopRamp::from(&RefPoint::rest(p), STOP_DECEL_MPS2);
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
        if here.velocity_mps.iter().any(|v| *v != 0.0) {
            eprintln!("planner: `go {arg}` at tick {k} ignored: the reference is moving");
            return;
        }
        let rest: Vector3<f64> = here.position_m.into();
        let from = match self.last_pose {
            Some(p) if (p - rest).norm() > REPLAN_TOLERANCE_M => p,
            _ => rest,
        };
        let planned = Trajectory::from_arg(arg, &self.robot)
            .map_err(|e| e.to_string())
            .map(|t| t.from_rest_at(from))
            .and_then(|t| {
                check_feasible(&self.robot, &t, check_dt_s(self.dt_s))
                    .map(|()| t)
                    .map_err(|e| e.to_string())
            });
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
                let ramp = StopRamp::from(&RefPoint::rest(rest), STOP_DECEL_MPS2);
                self.phase = Phase::Stopped { k, ramp, t_s: 0.0 };
                cx.latch_fault(FaultKind::StageError, 0.0);
            }
        }
    }

    fn on_pose(&mut self, p: Pose, cx: &mut Context<Reference>) {
        let k = p.header.tick;
        if self.adopt && self.last_sent.is_none() {
            let ramp = StopRamp::from(&RefPoint::rest(p.position_m.into()), STOP_DECEL_MPS2);
            self.phase = Phase::Stopped { k, ramp, t_s: 0.0 };
        }
        let pos: Vector3<f64> = p.position_m.into();
        let finite = pos.iter().all(|x| x.is_finite());
        if finite {
            self.seen_pose = Some(pos);
        }
        if p.status() == Ok(PoseStatus::Lost) {
            self.stop(k + 1); // lost tracking: controlled stop (FAULTS 8)
        } else if p.status() == Ok(PoseStatus::Valid) && finite {
            self.last_pose = Some(pos);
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
    /// where the platform is now moves there, from tick `k`.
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
            let ramp = StopRamp::from(&RefPoint::rest(p), STOP_DECEL_MPS2);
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
mod tests {
    use super::*;
    use crate::msg::Slot;
    use crate::robot::Robot;
    use crate::stage::testing::Harness;

    fn planner() -> Result<Harness<PlannerStage>, StageError> {
        let robot = Robot::lab_default().map_err(|e| StageError::Failed(e.to_string()))?;
        let traj = Trajectory::preset("spiral-sim", &robot)
            .map_err(|e| StageError::Failed(e.to_string()))?;
        Harness::new(PlannerStage::new(traj, robot, 0.001))
    }

    /// A pose of tick `k` at the lab robot's home (where the trajectories start).
    fn pose(k: u64, status: PoseStatus) -> Pose {
        let mut p = Pose {
            status: status.wire(),
            position_m: [0.0, 0.0, 0.45],
            ..Pose::default()
        };
        p.header.tick = k;
        p
    }

    fn run(
        h: &mut Harness<PlannerStage>,
        ticks: std::ops::Range<u64>,
    ) -> Result<Vec<Reference>, StageError> {
        let mut out = Vec::new();
        for k in ticks {
            out.extend(h.step(PlannerIn::Pose(pose(k, PoseStatus::Valid)), k, 0)?);
        }
        Ok(out)
    }

    #[test]
    fn references_run_one_tick_ahead_and_the_arm_tick_is_the_first_running_one(
    ) -> Result<(), StageError> {
        let mut h = planner()?;
        h.command(Command::Arm, Slot::A, 5);
        let out = run(&mut h, 0..8)?;
        let ticks: Vec<u64> = out.iter().map(|r| r.header.tick).collect();
        assert_eq!(ticks, (0..=8).collect::<Vec<_>>());
        let phases: Vec<_> = out.iter().filter_map(|r| r.phase().ok()).collect();
        assert_eq!(phases[4], PlanPhase::Waiting);
        assert_eq!(phases[5], PlanPhase::Running);
        assert_eq!(out[5].t_traj_s, 0.0);
        assert!((out[8].t_traj_s - 0.003).abs() < 1e-12);
        Ok(())
    }

    #[test]
    fn stop_is_a_controlled_stop_without_a_velocity_step() -> Result<(), StageError> {
        let mut h = planner()?;
        h.command(Command::Arm, Slot::A, 1);
        run(&mut h, 0..3000)?;
        h.command(Command::Stop, Slot::A, 0);
        let out = run(&mut h, 3000..3400)?;
        let speeds: Vec<f64> = out
            .iter()
            .map(|r| nalgebra::Vector3::from(r.velocity_mps).norm())
            .collect();
        assert!(speeds[0] > 0.05, "moving when stopped: {}", speeds[0]);
        for w in speeds.windows(2) {
            assert!((w[1] - w[0]).abs() < 0.01, "velocity step {w:?}");
        }
        assert_eq!(speeds.last().copied(), Some(0.0));
        assert_eq!(
            out.last().and_then(|r| r.phase().ok()),
            Some(PlanPhase::Stopped)
        );
        Ok(())
    }

    #[test]
    fn lost_tracking_stops_and_a_rearm_does_not_restart_the_path() -> Result<(), StageError> {
        let mut h = planner()?;
        h.command(Command::Arm, Slot::A, 1);
        run(&mut h, 0..1000)?;
        let out = h.step(PlannerIn::Pose(pose(1000, PoseStatus::Lost)), 1000, 0)?;
        assert_eq!(out[0].phase(), Ok(PlanPhase::Stopped));
        h.command(Command::Arm, Slot::A, 1500);
        let out = run(&mut h, 1001..2000)?;
        assert!(out.iter().all(|r| r.phase() == Ok(PlanPhase::Stopped)));
        Ok(())
    }

    #[test]
    fn a_planner_restarted_into_an_armed_run_holds_where_the_platform_is() -> Result<(), StageError>
    {
        let mut h = planner()?;
        h.history(Command::Arm, Slot::A);
        let mut p = pose(500, PoseStatus::Valid);
        p.position_m = [0.01, 0.02, 0.03];
        let out = h.step(PlannerIn::Pose(p), 500, 0)?;
        assert!(out.iter().all(|r| r.position_m == [0.01, 0.02, 0.03]
            && r.velocity_mps == [0.0; 3]
            && r.phase() == Ok(PlanPhase::Stopped)));
        Ok(())
    }

    #[test]
    fn a_relayed_fault_stops_the_trajectory() -> Result<(), StageError> {
        let mut h = planner()?;
        h.command(Command::Arm, Slot::A, 1);
        run(&mut h, 0..100)?;
        h.command(Command::Fault, Slot::A, 0);
        let out = run(&mut h, 100..101)?;
        assert_eq!(out[0].phase(), Ok(PlanPhase::Stopped));
        Ok(())
    }

    #[test]
    fn a_platform_away_from_the_start_at_the_arm_is_approached_without_a_step(
    ) -> Result<(), StageError> {
        let mut h = planner()?;
        let start: nalgebra::Vector3<f64> = h.stage.traj.sample(0.0).position;
        let away = start + nalgebra::Vector3::new(0.05, 0.0, 0.0);
        let mut p = pose(0, PoseStatus::Valid);
        p.position_m = away.into();
        h.step(PlannerIn::Pose(p), 0, 0)?;
        h.command(Command::Arm, Slot::A, 2);
        let mut out = Vec::new();
        for k in 1..4000 {
            let mut p = pose(k, PoseStatus::Valid);
            p.position_m = away.into();
            out.extend(h.step(PlannerIn::Pose(p), k, 0)?);
        }
        let ta = h.stage.traj.approach_s();
        let running: Vec<&Reference> = out
            .iter()
            .filter(|r| r.phase() == Ok(PlanPhase::Running) && r.t_traj_s <= ta)
            .collect();
        let first = running
            .first()
            .map(|r| nalgebra::Vector3::from(r.position_m));
        assert!(first.is_some_and(|f| (f - away).norm() < 1e-9), "{first:?}");
        for w in running.windows(2) {
            let d = (nalgebra::Vector3::from(w[1].position_m)
                - nalgebra::Vector3::from(w[0].position_m))
            .norm();
            assert!(
                d <= crate::trajectory::APPROACH_SPEED_MPS * 0.001 + 1e-12,
                "step {d}"
            );
        }
        assert!(ta > 2.0 && running.len() > 2000, "approach of {ta} s");
        Ok(())
    }

    #[test]
    fn a_platform_at_the_start_keeps_the_planned_trajectory() -> Result<(), StageError> {
        let mut h = planner()?;
        let before = h.stage.traj.clone();
        let mut p = pose(0, PoseStatus::Valid);
        p.position_m =
            (before.sample(0.0).position + nalgebra::Vector3::new(0.001, 0.0, 0.0)).into();
        h.step(PlannerIn::Pose(p), 0, 0)?;
        h.command(Command::Arm, Slot::A, 2);
        run(&mut h, 1..10)?;
        assert_eq!(h.stage.traj, before);
        Ok(())
    }

    fn goal(
        h: &mut Harness<PlannerStage>,
        kind: GoalKind,
        epoch: u64,
        at: u64,
        t: &str,
    ) -> Result<(), StageError> {
        let g =
            PlannerGoal::new(kind, epoch, at, t).map_err(|e| StageError::Failed(e.to_string()))?;
        let out = h.step(PlannerIn::Goal(g), 0, 0)?;
        assert!(out.is_empty(), "a goal publishes nothing by itself");
        Ok(())
    }

    fn hold_planner() -> Result<Harness<PlannerStage>, StageError> {
        let robot = Robot::lab_default().map_err(|e| StageError::Failed(e.to_string()))?;
        let traj =
            Trajectory::preset("hold", &robot).map_err(|e| StageError::Failed(e.to_string()))?;
        Harness::new(PlannerStage::new(traj, robot, 0.001))
    }

    fn speed(r: &Reference) -> f64 {
        nalgebra::Vector3::from(r.velocity_mps).norm()
    }

    #[test]
    fn a_go_starts_its_trajectory_at_its_tick_without_a_step() -> Result<(), StageError> {
        let mut h = hold_planner()?;
        h.command(Command::Arm, Slot::A, 1);
        let before = run(&mut h, 0..100)?;
        assert!(before.iter().all(|r| speed(r) == 0.0), "the hold moved");
        goal(&mut h, GoalKind::Go, 1, 200, "triangle")?;
        let out = run(&mut h, 100..3000)?;
        let at = |k: u64| out.iter().find(|r| r.header.tick == k);
        assert_eq!(at(199).map(speed), Some(0.0));
        let first = at(200).ok_or_else(|| StageError::Failed("no tick 200".into()))?;
        assert_eq!(
            (first.phase(), first.t_traj_s),
            (Ok(PlanPhase::Running), 0.0)
        );
        assert_eq!(h.stage.trajectory().name(), "triangle");
        assert!(
            out.iter().any(|r| speed(r) > 0.005),
            "the triangle never moved"
        );
        for w in out.windows(2) {
            let d = (nalgebra::Vector3::from(w[1].position_m)
                - nalgebra::Vector3::from(w[0].position_m))
            .norm();
            assert!(d < 1e-4, "step of {d} m at tick {}", w[1].header.tick);
        }
        Ok(())
    }

    #[test]
    fn a_hold_goal_stops_in_a_controlled_way_and_a_go_while_moving_is_ignored(
    ) -> Result<(), StageError> {
        let mut h = planner()?;
        h.command(Command::Arm, Slot::A, 1);
        run(&mut h, 0..2000)?;
        goal(&mut h, GoalKind::Go, 1, 2100, "triangle")?;
        goal(&mut h, GoalKind::Hold, 2, 2500, "")?;
        goal(&mut h, GoalKind::Hold, 2, 2600, "")?; // re-sent epoch: ignored
        let out = run(&mut h, 2000..3500)?;
        assert_eq!(
            h.stage.trajectory().name(),
            "spiral-sim",
            "a go while moving took effect"
        );
        let stopped: Vec<&Reference> = out.iter().filter(|r| r.header.tick >= 2500).collect();
        assert!(stopped.iter().all(|r| r.phase() == Ok(PlanPhase::Stopped)));
        assert!(speed(stopped[0]) > 0.01 && stopped.last().map(|r| speed(r)) == Some(0.0));
        for w in out.windows(2) {
            assert!(
                (speed(&w[1]) - speed(&w[0])).abs() < 0.01,
                "velocity step at {}",
                w[1].header.tick
            );
        }
        Ok(())
    }

    #[test]
    fn after_lost_tracking_and_a_rearm_only_a_go_moves_and_go_hold_holds_where_it_rests(
    ) -> Result<(), StageError> {
        let mut h = planner()?;
        h.command(Command::Arm, Slot::A, 1);
        run(&mut h, 0..1000)?;
        h.step(PlannerIn::Pose(pose(1000, PoseStatus::Lost)), 1000, 0)?;
        run(&mut h, 1001..1500)?;
        h.command(Command::Arm, Slot::A, 1600);
        let rearmed = run(&mut h, 1500..2000)?;
        let rest = rearmed.last().map(|r| r.position_m);
        assert!(rearmed
            .iter()
            .skip(400)
            .all(|r| speed(r) == 0.0 && Some(r.position_m) == rest));
        // The platform rests where the reference does.
        let at = rest.ok_or(StageError::Failed("no reference".into()))?;
        goal(&mut h, GoalKind::Go, 1, 2100, "hold")?;
        let mut held = Vec::new();
        for k in 2000..2500 {
            let mut p = pose(k, PoseStatus::Valid);
            p.position_m = at;
            held.extend(h.step(PlannerIn::Pose(p), k, 0)?);
        }
        assert!(held
            .iter()
            .all(|r| speed(r) == 0.0 && Some(r.position_m) == rest));
        assert_eq!(
            held.last().and_then(|r| r.phase().ok()),
            Some(PlanPhase::Running)
        );
        Ok(())
    }

    #[test]
    fn a_goal_before_the_arm_is_ignored_and_a_bad_trajectory_latches_and_holds(
    ) -> Result<(), StageError> {
        let mut h = hold_planner()?;
        goal(&mut h, GoalKind::Go, 1, 10, "triangle")?;
        let out = run(&mut h, 0..50)?;
        assert!(out.iter().all(|r| r.phase() == Ok(PlanPhase::Waiting)));
        h.command(Command::Arm, Slot::A, 60);
        goal(&mut h, GoalKind::Go, 2, 100, "no-such-trajectory")?;
        let out = run(&mut h, 50..300)?;
        assert!(out.iter().all(|r| speed(r) == 0.0));
        assert_eq!(
            out.last().and_then(|r| r.phase().ok()),
            Some(PlanPhase::Stopped)
        );
        assert_eq!(h.cx.fault().map(|f| f.kind), Some(FaultKind::StageError));
        h.command(Command::Arm, Slot::A, 400);
        run(&mut h, 300..500)?;
        assert_eq!(
            h.cx.fault(),
            None,
            "the re-arm did not clear the planner's fault"
        );
        Ok(())
    }

    #[test]
    fn a_rearm_holds_where_a_sagged_platform_is_without_pulling_it_back() -> Result<(), StageError>
    {
        let mut h = hold_planner()?;
        h.command(Command::Arm, Slot::A, 1);
        run(&mut h, 0..100)?;
        h.command(Command::Fault, Slot::A, 0);
        run(&mut h, 100..200)?;
        let mut sagged = pose(200, PoseStatus::Lost);
        sagged.position_m = [0.0, 0.0, 0.43];
        h.command(Command::Arm, Slot::A, 205);
        let mut out = Vec::new();
        for k in 200..300 {
            sagged.header.tick = k;
            out.extend(h.step(PlannerIn::Pose(sagged), k, 0)?);
        }
        let at = |k: u64| {
            out.iter()
                .find(|r| r.header.tick == k)
                .map(|r| r.position_m)
        };
        assert_eq!(at(204), Some([0.0, 0.0, 0.45]));
        assert_eq!(at(205), Some([0.0, 0.0, 0.43]));
        assert!(out
            .iter()
            .all(|r| speed(r) == 0.0 && r.phase() == Ok(PlanPhase::Stopped)));
        Ok(())
    }
}
