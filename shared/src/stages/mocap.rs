//! The mocap stage: camera frames in, validated poses out, lost tracking latched.
//!
//! Every frame goes through [`PoseValidator`]: a valid one becomes a `pose` with the
//! camera's tick and t_meas unchanged; a rejected one is counted, and for a bad
//! measurement of a new tick (non-finite, jump, lost tracking) a Stale pose at the
//! last valid position is published so the chain still gets that tick. Duplicate and
//! out-of-order frames publish nothing.
//!
//! **Lost tracking** (FAULTS 8) is latched here and nowhere else: once the pose has
//! been stale for [`crate::timing::LOST_TRACKING_S`], or once frames stop coming for
//! that long while armed, every pose goes out as [`PoseStatus::Lost`] (the planner
//! stops, tension holds) and a `LostTracking` fault is latched, until an operator's
//! re-arm. Fresh frames do not clear it.

use crate::mocap::{PoseValidator, TrackingWatch, ValidatorSettings};
use crate::msg::{CameraFrame, Command, FaultKind, NodeState, Pose, PoseStatus};
use crate::stage::{Context, Order, Stage, StageError};
use crate::timing::{LOCKSTEP_STALE_NS, LOST_TRACKING_S};

/// What the mocap stage takes.
#[derive(Debug, Clone, Copy)]
pub enum MocapIn {
    /// A camera frame (the sim's `camera` topic, or a camera link).
    Frame(CameraFrame),
}

/// The mocap stage.
#[derive(Debug)]
pub struct MocapStage {
    validator: PoseValidator,
    watch: TrackingWatch,
    armed: bool,
    /// Time and tick of the last frame while armed (for the silence watch).
    last_frame: Option<(u64, u64)>,
}

impl MocapStage {
    /// A stage validating with `settings` for a loop at `rate_hz`.
    pub fn new(settings: ValidatorSettings, rate_hz: f64) -> Self {
        Self {
            validator: PoseValidator::new(settings),
            watch: TrackingWatch::new(rate_hz),
            armed: false,
            last_frame: None,
        }
    }

    /// How long frames may stop while armed before the loss is latched, ns.
    fn silence_ns(cx: &Context<Pose>) -> u64 {
        if cx.lockstep() {
            LOCKSTEP_STALE_NS
        } else {
            (LOST_TRACKING_S * 1e9) as u64
        }
    }

    fn publish(&mut self, mut p: Pose, cx: &mut Context<Pose>) {
        let was = self.watch.latched();
        if self.watch.on_pose(&p) {
            if !was {
                let ms = self.watch.stale_ticks(p.header.tick) as f64 * cx.clock().dt_s() * 1e3;
                cx.latch_fault(FaultKind::LostTracking, ms);
            }
            p.status = PoseStatus::Lost.wire();
        }
        cx.publish(p);
    }
}

impl Stage for MocapStage {
    type In = MocapIn;
    type Out = Pose;

    fn step(&mut self, input: MocapIn, cx: &mut Context<Pose>) -> Result<(), StageError> {
        let MocapIn::Frame(frame) = input;
        cx.count_tick();
        if self.armed {
            self.last_frame = Some((cx.now_ns(), frame.header.tick));
            cx.wake_at(cx.now_ns() + Self::silence_ns(cx));
        }
        match self.validator.step(&frame, cx.now_ns()) {
            Ok(p) => self.publish(p, cx),
            Err(reject) => {
                cx.count_rejected(1);
                if reject.publishes_stale() {
                    if let Some(p) = self.validator.stale_pose(&frame) {
                        self.publish(p, cx);
                    }
                }
            }
        }
        cx.set_state(if self.watch.latched() {
            NodeState::Fault
        } else {
            NodeState::Running
        });
        Ok(())
    }

    /// Frames stopped while armed: the camera went silent (or froze).
    fn on_deadline(&mut self, cx: &mut Context<Pose>) -> Result<(), StageError> {
        if let Some((t, tick)) = self.last_frame {
            if self.armed && !self.watch.latched() && cx.now_ns() >= t + Self::silence_ns(cx) {
                let mut p = Pose {
                    status: PoseStatus::Lost.wire(),
                    ..Pose::default()
                };
                p.header.tick = tick;
                let _ = self.watch.on_pose(&p);
                cx.latch_fault(FaultKind::LostTracking, (cx.now_ns() - t) as f64 * 1e-6);
                cx.set_state(NodeState::Fault);
            }
        }
        Ok(())
    }

    fn on_command(&mut self, o: &Order, cx: &mut Context<Pose>) -> Result<(), StageError> {
        match o.command {
            Command::Arm if !o.history => {
                // Only the operator clears a latched loss.
                self.watch.rearm();
                cx.clear_fault();
                self.armed = true;
                self.last_frame = None;
                cx.set_state(NodeState::Running);
            }
            Command::Arm => self.armed = true,
            Command::Stop | Command::Standby => {
                self.armed = false;
                self.last_frame = None;
            }
            _ => {}
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::Slot;
    use crate::stage::testing::Harness;

    const MS: u64 = 1_000_000;

    fn frame(tick: u64, x: f64, tracked: bool) -> MocapIn {
        let mut f = CameraFrame {
            position_m: [x, 0.0, 0.0],
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            tracked: u32::from(tracked),
            ..CameraFrame::default()
        };
        f.header.tick = tick;
        f.header.t_meas_ns = tick * MS;
        MocapIn::Frame(f)
    }

    fn stage() -> Result<Harness<MocapStage>, StageError> {
        Harness::new(MocapStage::new(ValidatorSettings::default(), 1000.0))
    }

    fn statuses(out: &[Pose]) -> Vec<PoseStatus> {
        out.iter().filter_map(|p| p.status().ok()).collect()
    }

    #[test]
    fn lost_tracking_latches_after_100_ms_and_fresh_frames_stay_lost_until_rearm(
    ) -> Result<(), StageError> {
        let mut h = stage()?;
        h.command(Command::Arm, Slot::A, 1);
        assert_eq!(
            statuses(&h.step(frame(1, 0.0, true), 1, MS)?),
            [PoseStatus::Valid]
        );
        for k in 2..101 {
            assert_eq!(
                statuses(&h.step(frame(k, 0.0, false), k, k * MS)?),
                [PoseStatus::Stale]
            );
        }
        assert_eq!(
            statuses(&h.step(frame(101, 0.0, false), 101, 101 * MS)?),
            [PoseStatus::Lost]
        );
        let f = h.cx.fault().map(|f| (f.kind, f.tick));
        assert_eq!(f, Some((FaultKind::LostTracking, 101)));
        assert_eq!(
            statuses(&h.step(frame(102, 0.0, true), 102, 102 * MS)?),
            [PoseStatus::Lost]
        );
        h.command(Command::Arm, Slot::A, 103);
        assert_eq!(
            statuses(&h.step(frame(103, 0.0, true), 103, 103 * MS)?),
            [PoseStatus::Valid]
        );
        assert_eq!(h.cx.fault(), None);
        Ok(())
    }

    #[test]
    fn a_camera_that_goes_silent_while_armed_latches_lost_tracking() -> Result<(), StageError> {
        let mut h = stage()?;
        h.command(Command::Arm, Slot::A, 1);
        h.step(frame(1, 0.0, true), 1, MS)?;
        let wake = h
            .wake()
            .ok_or(StageError::Failed("no silence deadline".into()))?;
        assert_eq!(wake, MS + 100 * MS);
        h.deadline(wake)?;
        assert_eq!(h.cx.fault().map(|f| f.kind), Some(FaultKind::LostTracking));
        assert_eq!(
            statuses(&h.step(frame(2, 0.0, true), 2, wake + MS)?),
            [PoseStatus::Lost]
        );
        Ok(())
    }

    #[test]
    fn before_arm_silence_is_no_fault_and_duplicates_publish_nothing() -> Result<(), StageError> {
        let mut h = stage()?;
        h.step(frame(1, 0.0, true), 1, MS)?;
        assert_eq!(h.wake(), None);
        assert!(h.step(frame(1, 0.0, true), 1, 2 * MS)?.is_empty());
        assert_eq!(h.cx.health().rejected, 1);
        assert_eq!(h.cx.fault(), None);
        Ok(())
    }
}
