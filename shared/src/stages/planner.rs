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
//!   re-arm keeps it there: nothing moves again until a new trajectory is started.
//! - A planner that starts while the set is already armed (a restart; the Arm is
//!   history) holds where the platform is: it never starts the path again from t = 0.
//! - The reference never steps (FAULTS 23). The trajectory already starts where the
//!   platform starts (home; [`Trajectory::starting_at`]). Should the platform be
//!   elsewhere at the Arm (more than [`REPLAN_TOLERANCE_M`] from the reference's
//!   start, by the last pose), the approach is planned again from that pose, at the same
//!   safe speed, and checked; an approach that is not feasible latches a fault and
//!   holds where the platform is.

use crate::msg::{Command, FaultKind, NodeState, PlanPhase, Pose, PoseStatus, Reference};
use crate::robot::Robot;
use crate::stage::{Context, Order, Stage, StageError};
use crate::trajectory::{check_feasible, RefPoint, StopRamp, Trajectory, STOP_DECEL_MPS2};
use nalgebra::Vector3;

/// A platform farther than this from the reference's start at the Arm gets a fresh
/// approach from where it is, m: 5 mm is 25 times the lab camera's noise, and more
/// than the platform moves while the set waits for the Arm.
pub const REPLAN_TOLERANCE_M: f64 = 0.005;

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
    end_ramp: StopRamp,
    phase: Phase,
    last_sent: Option<u64>,
    /// Started into an armed run: hold at the first measured pose.
    adopt: bool,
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
            end_ramp,
            phase: Phase::Waiting,
            last_sent: None,
            adopt: false,
        }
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
        let t = self.traj.clone().starting_at(p);
        match check_feasible(&self.robot, &t, self.dt_s) {
            Ok(()) => {
                eprintln!(
                    "planner: the platform is {:.1} mm from the path's start at the Arm: \
                     approaching it first ({:.1} s)",
                    (p - self.traj.sample(0.0).position).norm() * 1e3,
                    t.approach_s()
                );
                self.end_ramp = StopRamp::from(&t.sample(t.duration_s()), STOP_DECEL_MPS2);
                self.traj = t;
            }
            Err(e) => {
                eprintln!("planner: cannot approach the path's start from the platform: {e}");
                let ramp = StopRamp::from(&RefPoint::rest(p), STOP_DECEL_MPS2);
                self.phase = Phase::Stopped { k, ramp, t_s: 0.0 };
                cx.latch_fault(FaultKind::StageError, 0.0);
            }
        }
    }

    /// The first tick not yet published.
    fn next(&self) -> u64 {
        self.last_sent.map_or(0, |s| s + 1)
    }
}

impl Stage for PlannerStage {
    type In = Pose;
    type Out = Reference;

    fn step(&mut self, p: Pose, cx: &mut Context<Reference>) -> Result<(), StageError> {
        let k = p.header.tick;
        if self.adopt && self.last_sent.is_none() {
            let ramp = StopRamp::from(&RefPoint::rest(p.position_m.into()), STOP_DECEL_MPS2);
            self.phase = Phase::Stopped { k, ramp, t_s: 0.0 };
        }
        if p.status() == Ok(PoseStatus::Lost) {
            self.stop(k + 1); // lost tracking: controlled stop (FAULTS 8)
        } else if p.status() == Ok(PoseStatus::Valid) {
            let pos: Vector3<f64> = p.position_m.into();
            if pos.iter().all(|x| x.is_finite()) {
                self.last_pose = Some(pos);
            }
        }
        let first = self.last_sent.map_or(k, |s| (s + 1).max(k));
        for tick in first..=k + 1 {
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
            out.extend(h.step(pose(k, PoseStatus::Valid), k, 0)?);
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
        let out = h.step(pose(1000, PoseStatus::Lost), 1000, 0)?;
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
        let out = h.step(p, 500, 0)?;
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
        h.step(p, 0, 0)?;
        h.command(Command::Arm, Slot::A, 2);
        let mut out = Vec::new();
        for k in 1..4000 {
            let mut p = pose(k, PoseStatus::Valid);
            p.position_m = away.into();
            out.extend(h.step(p, k, 0)?);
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
        h.step(p, 0, 0)?;
        h.command(Command::Arm, Slot::A, 2);
        run(&mut h, 1..10)?;
        assert_eq!(h.stage.traj, before);
        Ok(())
    }
}
