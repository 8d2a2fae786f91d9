//! The controller stage: one control law on one slot (`wrench/a` or `wrench/b`).
//!
//! Each valid pose is paired with the reference of the same tick: in lockstep the pose
//! waits until its reference arrives; in real time the newest reference is used and a
//! missing one counts as a deadline miss. A stale or lost pose is no measurement: no
//! command for its tick, so tension holds gravity (FAULTS 8). The law runs as
//! [`Controller::step`] and the command carries the pose's tick and t_meas, this
//! instance's id, the law, the mode and the law's internal state.
//!
//! **Mode.** Every controller starts in Standby: it computes and publishes, but tension
//! follows only an Active command of the active slot. It becomes Active when a fresh
//! operator command (Arm or Select) makes its slot the active one, at that command's
//! tick ([`Stage::activate`]), and Standby again when the slot moves away. History, a
//! Stop or a relayed fault never activate it, so a restarted controller never takes
//! control by itself (FAULTS 1).
//!
//! **Time.** The law integrates over the real gap between the measurements it sees, in
//! ticks × period (deterministic in lockstep). After a gap of more than
//! [`MAX_GAP_TICKS`] (a long freeze) the velocity observer starts afresh instead of
//! taking one huge step. Until the trajectory starts (and at its first tick) the law
//! starts afresh every tick, as `closed_loop::run` does at t = 0, so the idle frames
//! before Arm leave no integral or filter state behind and lockstep runs reproduce.

use crate::control::{Controller, LawInput, LawKind};
use crate::msg::{
    ControllerMode, LawState, NodeState, PlanPhase, Pose, PoseStatus, Reference, Slot,
    WrenchCommand,
};
use crate::stage::{Context, Order, Stage, StageError};
use crate::timing::MAX_GAP_TICKS;
use crate::trajectory::RefPoint;

/// What the controller stage takes.
#[derive(Debug, Clone, Copy)]
pub enum ControllerIn {
    /// The reference of a tick.
    Reference(Reference),
    /// A measured pose.
    Pose(Pose),
}

/// References not yet used, newest last (a few ticks are plenty: the planner runs one
/// tick ahead).
const REF_QUEUE: usize = 8;

/// The controller stage.
#[derive(Debug)]
pub struct ControllerStage {
    law: Controller,
    kind: LawKind,
    slot: Slot,
    id: u64,
    active: bool,
    state: LawState,
    refs: [Option<Reference>; REF_QUEUE],
    last_ref: Option<Reference>,
    pending: Option<Pose>,
    started: bool,
    last_tick: Option<u64>,
}

impl ControllerStage {
    /// A controller running `law` on `slot`; `id` is unique per process start.
    pub fn new(law: Controller, slot: Slot, id: u64) -> Self {
        Self {
            kind: law.kind,
            law,
            slot,
            id,
            active: false,
            state: LawState::default(),
            refs: [None; REF_QUEUE],
            last_ref: None,
            pending: None,
            started: false,
            last_tick: None,
        }
    }

    /// The law's internal state after the last tick.
    pub fn law_state(&self) -> &LawState {
        &self.state
    }

    /// Seeds the law's internal state (a hot-swap takes over the active one's).
    pub fn seed(&mut self, state: LawState) {
        self.state = state;
        self.started = true;
    }

    fn keep_ref(&mut self, r: Reference) {
        let slot = (r.header.tick % REF_QUEUE as u64) as usize;
        self.refs[slot] = Some(r);
    }

    fn ref_for(&self, k: u64) -> Option<Reference> {
        self.refs[(k % REF_QUEUE as u64) as usize].filter(|r| r.header.tick == k)
    }

    /// Computes the command for the pending pose if its reference is there (or, in real
    /// time, with the newest reference, counted as late).
    fn try_compute(&mut self, cx: &mut Context<WrenchCommand>) {
        let Some(p) = self.pending else { return };
        let k = p.header.tick;
        let r = match self.ref_for(k) {
            Some(r) => r,
            None if cx.lockstep() => return, // wait for the reference
            None => match self.last_ref {
                Some(r) => {
                    cx.count_deadline_misses(1);
                    r
                }
                None => return,
            },
        };
        self.pending = None;
        if !self.started {
            self.state = LawState::default();
            self.started = r.phase() == Ok(PlanPhase::Running);
        }
        let gap = self.last_tick.map_or(1, |t| k.saturating_sub(t).max(1));
        self.last_tick = Some(k);
        if gap > MAX_GAP_TICKS {
            // A long freeze: the observer starts again from this measurement.
            self.state.initialized = 0;
        }
        let input = LawInput {
            measured_m: p.position_m.into(),
            reference: RefPoint {
                position: r.position_m.into(),
                velocity: r.velocity_mps.into(),
                acceleration: r.acceleration_mps2.into(),
            },
            dt_s: cx.clock().dt_s() * gap.min(MAX_GAP_TICKS) as f64,
            measured_velocity_mps: None,
        };
        let o = self.law.step(&mut self.state, &input);
        let mode = if self.active {
            ControllerMode::Active
        } else {
            ControllerMode::Standby
        };
        let mut cmd = WrenchCommand {
            controller_id: self.id,
            law: self.kind.id().wire(),
            mode: mode.wire(),
            jacobian_position_m: o.jacobian_position_m.into(),
            error_m: o.error_m.into(),
            velocity_est_mps: o.velocity_est_mps.into(),
            state: self.state,
            ..WrenchCommand::default()
        };
        cmd.wrench_n[..3].copy_from_slice(o.wrench_n.as_slice());
        cmd.header.tick = k;
        cmd.header.t_meas_ns = p.header.t_meas_ns;
        cx.publish(cmd);
        cx.count_tick();
        cx.set_state(if self.active {
            NodeState::Running
        } else {
            NodeState::Holding
        });
    }
}

impl Stage for ControllerStage {
    type In = ControllerIn;
    type Out = WrenchCommand;

    fn start(&mut self, cx: &mut Context<WrenchCommand>) -> Result<(), StageError> {
        cx.set_slot(self.slot);
        Ok(())
    }

    fn step(
        &mut self,
        input: ControllerIn,
        cx: &mut Context<WrenchCommand>,
    ) -> Result<(), StageError> {
        match input {
            ControllerIn::Reference(r) => {
                self.keep_ref(r);
                if self.last_ref.is_none_or(|l| r.header.tick >= l.header.tick) {
                    self.last_ref = Some(r);
                }
            }
            ControllerIn::Pose(p) => {
                if self.pending.is_some() && !cx.lockstep() {
                    // Its reference never came in time: this newer pose replaces it.
                    cx.count_deadline_misses(1);
                }
                self.pending = (p.status() == Ok(PoseStatus::Valid)).then_some(p);
            }
        }
        self.try_compute(cx);
        Ok(())
    }

    fn slot(&self) -> Option<Slot> {
        Some(self.slot)
    }

    fn activate(&mut self, _o: &Order, cx: &mut Context<WrenchCommand>) {
        self.active = true;
        cx.set_state(NodeState::Running);
    }

    fn deactivate(&mut self, _o: &Order, cx: &mut Context<WrenchCommand>) {
        self.active = false;
        cx.set_state(NodeState::Holding);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::Gains;
    use crate::msg::Command;
    use crate::robot::Robot;
    use crate::stage::testing::Harness;
    use crate::stage::Clock;

    fn controller(slot: Slot, lockstep: bool) -> Result<Harness<ControllerStage>, StageError> {
        let fail = |e: crate::config::ConfigError| StageError::Failed(e.to_string());
        let robot = Robot::lab_default().map_err(fail)?;
        let gains = Gains::from_arg("sim").map_err(fail)?;
        let law = Controller::new(LawKind::SmcHt, &gains, &robot);
        Harness::with_clock(
            ControllerStage::new(law, slot, 7),
            Clock {
                rate_hz: 1000.0,
                lockstep,
                started_ns: 0,
            },
        )
    }

    fn reference(k: u64, phase: PlanPhase) -> ControllerIn {
        let mut r = Reference {
            phase: phase.wire(),
            ..Reference::default()
        };
        r.header.tick = k;
        ControllerIn::Reference(r)
    }

    fn pose(k: u64, status: PoseStatus) -> ControllerIn {
        let mut p = Pose {
            position_m: [0.001, 0.0, 0.0],
            status: status.wire(),
            ..Pose::default()
        };
        p.header.tick = k;
        ControllerIn::Pose(p)
    }

    fn modes(out: &[WrenchCommand]) -> Vec<ControllerMode> {
        out.iter().filter_map(|c| c.mode().ok()).collect()
    }

    #[test]
    fn a_controller_is_standby_until_a_fresh_command_selects_its_slot() -> Result<(), StageError> {
        let mut h = controller(Slot::A, false)?;
        h.command(Command::Arm, Slot::A, 3);
        let mut out = Vec::new();
        for k in 1..5 {
            h.step(reference(k, PlanPhase::Running), k, 0)?;
            out.extend(h.step(pose(k, PoseStatus::Valid), k, 0)?);
        }
        use ControllerMode::{Active, Standby};
        assert_eq!(modes(&out), [Standby, Standby, Active, Active]);
        assert_eq!(out[0].controller_id, 7);
        Ok(())
    }

    #[test]
    fn the_old_slot_goes_standby_and_the_new_one_active_at_the_same_tick() -> Result<(), StageError>
    {
        let mut a = controller(Slot::A, false)?;
        let mut b = controller(Slot::B, false)?;
        for h in [&mut a, &mut b] {
            h.command(Command::Arm, Slot::A, 1);
            h.command(Command::Select, Slot::B, 4);
        }
        let (mut oa, mut ob) = (Vec::new(), Vec::new());
        for k in 1..7 {
            for (h, out) in [(&mut a, &mut oa), (&mut b, &mut ob)] {
                h.step(reference(k, PlanPhase::Running), k, 0)?;
                out.extend(h.step(pose(k, PoseStatus::Valid), k, 0)?);
            }
        }
        use ControllerMode::{Active, Standby};
        assert_eq!(
            modes(&oa),
            [Active, Active, Active, Standby, Standby, Standby]
        );
        assert_eq!(
            modes(&ob),
            [Standby, Standby, Standby, Active, Active, Active]
        );
        Ok(())
    }

    #[test]
    fn a_stale_pose_gets_no_command_and_lockstep_waits_for_the_reference() -> Result<(), StageError>
    {
        let mut h = controller(Slot::A, true)?;
        h.step(reference(1, PlanPhase::Running), 1, 0)?;
        assert!(h.step(pose(1, PoseStatus::Stale), 1, 0)?.is_empty());
        assert!(h.step(pose(2, PoseStatus::Valid), 2, 0)?.is_empty());
        let out = h.step(reference(2, PlanPhase::Running), 2, 0)?;
        assert_eq!(out.iter().map(|c| c.header.tick).collect::<Vec<_>>(), [2]);
        Ok(())
    }

    #[test]
    fn in_real_time_a_missing_reference_is_replaced_by_the_newest_and_counted(
    ) -> Result<(), StageError> {
        let mut h = controller(Slot::A, false)?;
        h.step(reference(1, PlanPhase::Running), 1, 0)?;
        let out = h.step(pose(2, PoseStatus::Valid), 2, 0)?;
        assert_eq!(out.len(), 1);
        assert_eq!(h.cx.health().deadline_misses, 1);
        Ok(())
    }

    #[test]
    fn after_a_long_freeze_the_observer_starts_afresh_instead_of_one_huge_step(
    ) -> Result<(), StageError> {
        let mut h = controller(Slot::A, false)?;
        for k in 1..50 {
            h.step(reference(k, PlanPhase::Running), k, 0)?;
            h.step(pose(k, PoseStatus::Valid), k, 0)?;
        }
        assert_eq!(h.stage.law_state().initialized, 1);
        h.step(reference(450, PlanPhase::Running), 450, 0)?;
        let out = h.step(pose(450, PoseStatus::Valid), 450, 0)?;
        assert_eq!(out[0].velocity_est_mps, [0.0; 3]);
        Ok(())
    }
}
