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

use crate::msg::{Command, NodeState, PlanPhase, Pose, PoseStatus, Reference};
use crate::stage::{Context, Order, Stage, StageError};
use crate::trajectory::{RefPoint, StopRamp, Trajectory, STOP_DECEL_MPS2};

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
    dt_s: f64,
    end_ramp: StopRamp,
    phase: Phase,
    last_sent: Option<u64>,
    /// Started into an armed run: hold at the first measured pose.
    adopt: bool,
}

impl PlannerStage {
    /// A planner for `traj` (already checked feasible) at period `dt_s`.
    pub fn new(traj: Trajectory, dt_s: f64) -> Self {
        let end_ramp = StopRamp::from(&traj.sample(traj.duration_s()), STOP_DECEL_MPS2);
        Self {
            traj,
            dt_s,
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

    fn on_command(&mut self, o: &Order, _cx: &mut Context<Reference>) -> Result<(), StageError> {
        let next = self.next();
        match o.command {
            Command::Arm if o.history => self.adopt = true,
            // The start tick is the operator's (the sim moves from that tick on too); an
            // Arm that comes late starts at the next tick.
            Command::Arm if self.phase == Phase::Waiting => {
                self.phase = Phase::Armed {
                    k0: o.at_tick.max(next),
                }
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
        Harness::new(PlannerStage::new(traj, 0.001))
    }

    fn pose(k: u64, status: PoseStatus) -> Pose {
        let mut p = Pose {
            status: status.wire(),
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
}
