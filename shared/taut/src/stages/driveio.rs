//! The driveio stage: the last, independent check before the drives.
//!
//! Every setpoint is clamped to [f_min, f_max], rate-limited and checked for NaN by
//! [`DriveLimiter`] without trusting upstream (FAULTS 10, 12); a setpoint published
//! more than one period after its measurement counts as a deadline miss. The drives sit
//! behind a [`DriveBackend`]: the simulator's topics ([`SimTopics`], the default: the
//! `drive/command` topic *is* the drives and `sim/sensors` their sensors) or a PLC over
//! ADS. Whatever the backend, every command handed to it is published on
//! `drive/command` as the record of what the drives were told (a command the link could
//! not deliver is recorded in the Fault state it left the drives in).
//!
//! - **Each tick** (a setpoint): the backend's feedback first (ADS: one sum-read, the
//!   measurement of this tick: in lockstep the sim cannot have stepped yet, so it is
//!   deterministic), its limits checked, then the command (ADS: one sum-write), then
//!   `drive/feedback` with the link's figures (round trips, overruns, the PLC's
//!   heartbeat and status).
//! - **Arming** happens at the operator's Arm tick, with the first setpoint of that
//!   tick; a backend with a latched fault must [`DriveBackend::recover`] first (ADS:
//!   reconnect and check every symbol again), else the Arm is refused and the fault
//!   stays. A driveio that starts while the set is armed (a restart: the Arm is
//!   history) stays safe until an operator re-arms (FAULTS 2).
//! - **Watchdog**: no setpoint within the watchdog while armed → the safe state (hold
//!   the last output) and a latched `DriveWatchdog` fault, at the deadline itself, not
//!   at the next setpoint (FAULTS 2, 5).
//! - **The drive link** (FAULTS 24): a backend error latches `DriveLink` (value: what
//!   happened, [`BackendError::link_fault`]) and the safe state; the backend has written
//!   `enable := FALSE` already. driveio keeps running, safe, until an operator re-arms.
//! - **Measured tensions** outside [f_min, f_max] for [`LIMIT_TICKS`] sensor frames in a
//!   row while armed latch a `TensionLimit` fault and the safe state.
//! - Stop, Standby, shutdown and every latched fault go safe, holding the current
//!   output, and disable the drives ([`DriveBackend::disable`]; ADS: `enable := FALSE`).
//!
//! A link fault's full reason goes to stderr (the process's log), once per fault.

use taut_core::msg::{
    Command, DriveCommand, DriveFeedback, DriveLinkKind, DriveState, FaultKind, Header, NodeState,
    SensorFrame, TensionSetpoint,
};
use taut_core::timing::HOLD_TICKS;
use taut_domain::kinematics::PlatformPose;
use taut_domain::limiter::{DriveLimiter, DriveSettings};
use taut_domain::robot::Robot;
use taut_domain::tension::{TensionSettings, TensionSolver};
use taut_io::drive::{BackendError, DriveBackend, SimTopics};
use taut_runtime::stage::{Context, Order, Stage, StageError};

/// Sensor frames in a row with a measured tension out of its limits that latch a fault.
pub const LIMIT_TICKS: u64 = HOLD_TICKS;

/// driveio's limiter for `robot` with `settings`, holding gravity at home (with the
/// model's mass) until armed: what a driveio starts with, in a process or in `taut sim`.
pub fn home_limiter(robot: &Robot, settings: DriveSettings) -> Result<DriveLimiter, StageError> {
    let n = robot.n_drives();
    // On the robot's own rows: a 6-DOF robot holds its weight without a moment too.
    let mut solver =
        TensionSolver::for_rows(n, robot.control_dof, TensionSettings::from_robot(robot))
            .map_err(|e| StageError::Failed(format!("tension solver: {e}")))?;
    let g = robot.gravity_load();
    let hold = solver.solve_pose(
        robot,
        &PlatformPose::translation(robot.home_m),
        &[g.x, g.y, g.z, 0.0, 0.0, 0.0],
    );
    Ok(DriveLimiter::new(settings, &hold.tension_n[..n]))
}

/// What the driveio stage takes.
#[derive(Debug, Clone, Copy)]
pub enum DriveIn {
    /// A tension setpoint.
    Setpoint(TensionSetpoint),
    /// What the drives measured (the simulator's `sim/sensors`).
    Sensors(SensorFrame),
}

/// What the driveio stage publishes.
#[derive(Debug, Clone, Copy)]
pub enum DriveOut {
    /// To the drives (`drive/command`): the record of what the backend was handed.
    Command(DriveCommand),
    /// Its report of the drive side (`drive/feedback`).
    Feedback(DriveFeedback),
}

/// The driveio stage.
#[derive(Debug)]
pub struct DriveioStage {
    limiter: DriveLimiter,
    backend: Box<dyn DriveBackend>,
    f_min_n: f64,
    f_max_n: f64,
    last_header: Header,
    out_of_limits: u64,
    /// Whether this tick's command reached the backend (for its round trip).
    wrote: bool,
}

impl DriveioStage {
    /// A stage around `limiter` on the simulator's topics, checking measured tensions
    /// against [f_min, f_max].
    pub fn new(limiter: DriveLimiter, f_min_n: f64, f_max_n: f64) -> Self {
        Self::with_backend(limiter, Box::new(SimTopics), f_min_n, f_max_n)
    }

    /// A stage around `limiter` driving `backend`.
    pub fn with_backend(
        limiter: DriveLimiter,
        backend: Box<dyn DriveBackend>,
        f_min_n: f64,
        f_max_n: f64,
    ) -> Self {
        Self {
            limiter,
            backend,
            f_min_n,
            f_max_n,
            last_header: Header::default(),
            out_of_limits: 0,
            wrote: false,
        }
    }

    /// Hands the limiter's command to the backend and publishes the record of it.
    fn command(&mut self, cx: &mut Context<DriveOut>) {
        let cmd = self.limiter.command(self.last_header);
        self.wrote = match self.backend.command(&cmd) {
            Ok(()) => true,
            Err(e) => {
                self.link_fault(e, cx);
                false
            }
        };
        cx.publish(DriveOut::Command(self.limiter.command(self.last_header)));
    }

    /// Disables the drives (a stop path); a failure is a link fault.
    fn disable(&mut self, cx: &mut Context<DriveOut>) {
        if let Err(e) = self.backend.disable() {
            self.link_fault(e, cx);
        }
    }

    /// Latches a drive-link fault: the safe state, `DriveLink` with what happened
    /// packed into its value ([`BackendError::link_fault`]), so the fault reads in words
    /// wherever it is shown.
    fn link_fault(&mut self, e: BackendError, cx: &mut Context<DriveOut>) {
        let already = matches!(e, BackendError::Latched(_));
        if already && self.limiter.state() == DriveState::Fault {
            return; // latched and reported when it happened
        }
        self.limiter.latch_fault();
        cx.latch_fault(FaultKind::DriveLink, e.link_fault().value());
        eprintln!(
            "driveio: drive link fault at tick {}: {e}; the drives are safe until an operator re-arms",
            cx.tick(),
        );
    }

    /// The backend's measurement for the setpoint of `header` (ADS: one sum-read).
    fn read_feedback(&mut self, header: Header, cx: &mut Context<DriveOut>) -> Option<SensorFrame> {
        match self.backend.feedback() {
            Ok(Some(mut f)) => {
                f.header = Header {
                    tick: header.tick,
                    ..f.header
                };
                Some(f)
            }
            Ok(None) => None,
            Err(e) => {
                self.link_fault(e, cx);
                None
            }
        }
    }

    fn publish_feedback(&self, f: &SensorFrame, cx: &mut Context<DriveOut>) {
        let mut fb = DriveFeedback {
            header: f.header.downstream(),
            n_cables: f.n_cables,
            state: self.limiter.state().wire(),
            tension_n: f.tension_n,
            cable_length_m: f.cable_length_m,
            clamped_total: self.limiter.clamped(),
            deadline_misses: cx.health().deadline_misses,
            ..DriveFeedback::default()
        };
        if let Some(ls) = self.backend.link_stats() {
            fb.link = DriveLinkKind::Ads.wire();
            fb.plc_status = ls.plc_status;
            fb.plc_heartbeat = ls.plc_heartbeat;
            fb.read_rtt_us = ls.last_read_rtt_ns as f64 * 1e-3;
            if self.wrote {
                fb.write_rtt_us = ls.last_write_rtt_ns as f64 * 1e-3;
            }
            fb.link_overruns = ls.overruns;
        }
        cx.publish(DriveOut::Feedback(fb));
    }

    fn settle(&self, cx: &mut Context<DriveOut>) {
        cx.set_state(match self.limiter.state() {
            DriveState::Armed => NodeState::Running,
            DriveState::Safe => NodeState::Ready,
            DriveState::Fault => NodeState::Fault,
        });
        if let Some(t) = self.limiter.watchdog_due_ns() {
            cx.wake_at(t + 1);
        } else if self.limiter.state() == DriveState::Armed {
            // Armed with no setpoint yet: the first look starts the watchdog.
            cx.wake_at(cx.now_ns());
        } else {
            cx.clear_wake();
        }
    }

    /// Checks the measured tensions; true when this frame latched a `TensionLimit`.
    fn check_limits(&mut self, f: &SensorFrame, cx: &mut Context<DriveOut>) -> bool {
        let n = (f.n_cables as usize).min(f.tension_n.len());
        let worst = f.tension_n[..n]
            .iter()
            .copied()
            .find(|t| !(self.f_min_n..=self.f_max_n).contains(t));
        match worst {
            Some(t) if self.limiter.state() == DriveState::Armed => {
                self.out_of_limits += 1;
                if self.out_of_limits >= LIMIT_TICKS {
                    self.limiter.latch_fault();
                    cx.latch_fault(FaultKind::TensionLimit, t);
                    return true;
                }
            }
            _ => self.out_of_limits = 0,
        }
        false
    }

    /// The safe state at once: the command (safe or faulted) and `enable := FALSE`.
    fn go_safe(&mut self, cx: &mut Context<DriveOut>) {
        self.command(cx);
        self.disable(cx);
    }

    /// One tick: feedback, limits, command, the report.
    fn tick(&mut self, sp: &TensionSetpoint, cx: &mut Context<DriveOut>) {
        let now = cx.now_ns();
        if !cx.lockstep() && now.saturating_sub(sp.header.t_meas_ns) > cx.clock().period_ns() {
            cx.count_deadline_misses(1);
        }
        if self.limiter.on_setpoint(sp, now).is_err() {
            cx.count_rejected(1);
        }
        self.last_header = sp.header.downstream();
        let fb = self.read_feedback(sp.header, cx);
        let latched = fb.as_ref().is_some_and(|f| self.check_limits(f, cx));
        self.command(cx);
        if latched {
            self.disable(cx);
        }
        if let Some(f) = fb {
            self.publish_feedback(&f, cx);
        }
        cx.count_tick();
    }
}

impl Stage for DriveioStage {
    type In = DriveIn;
    type Out = DriveOut;

    fn start(&mut self, cx: &mut Context<DriveOut>) -> Result<(), StageError> {
        // The drives hold the safe tensions from the start, disabled.
        self.command(cx);
        Ok(())
    }

    fn step(&mut self, input: DriveIn, cx: &mut Context<DriveOut>) -> Result<(), StageError> {
        match input {
            DriveIn::Setpoint(sp) => self.tick(&sp, cx),
            DriveIn::Sensors(f) => {
                if self.check_limits(&f, cx) {
                    self.go_safe(cx);
                }
                self.publish_feedback(&f, cx);
            }
        }
        self.settle(cx);
        Ok(())
    }

    /// The watchdog: the safe state at once, not at the next setpoint.
    fn on_deadline(&mut self, cx: &mut Context<DriveOut>) -> Result<(), StageError> {
        let now = cx.now_ns();
        let since_ms = self.limiter.since_setpoint_ns(now) as f64 * 1e-6;
        if self.limiter.check_watchdog(now) {
            cx.latch_fault(FaultKind::DriveWatchdog, since_ms);
            self.go_safe(cx);
        }
        self.settle(cx);
        Ok(())
    }

    fn on_command(&mut self, o: &Order, cx: &mut Context<DriveOut>) -> Result<(), StageError> {
        match o.command {
            Command::Arm if !o.history => match self.backend.recover() {
                Ok(()) => {
                    self.limiter.arm();
                    self.out_of_limits = 0;
                    cx.clear_fault();
                }
                Err(e) => {
                    // The link is still broken: the Arm is refused, the drives stay safe.
                    self.link_fault(e, cx);
                    self.command(cx);
                }
            },
            Command::Arm => {
                // Started into an armed set: the drives went safe when the predecessor
                // died; that is a fault, and only an operator's re-arm clears it.
                self.limiter.latch_fault();
                cx.latch_fault(FaultKind::Restarted, 0.0);
                self.go_safe(cx);
            }
            Command::Stop | Command::Standby => {
                self.limiter.disarm();
                self.go_safe(cx);
            }
            // A relayed fault: the drives follow tension, which holds.
            _ => {}
        }
        self.settle(cx);
        Ok(())
    }

    /// At exit the drives go safe once more. When they were safe already (the Stop took
    /// effect), a PLC that is gone by now (a sim serving the drives, shut down with the
    /// set) is said, not latched: nothing was armed, and the run's record stays clean.
    fn stop(&mut self, cx: &mut Context<DriveOut>) {
        let was_safe = self.limiter.state() == DriveState::Safe;
        self.limiter.disarm();
        self.command(cx);
        match self.backend.disable() {
            Ok(()) => {}
            Err(e) if was_safe => {
                eprintln!("driveio: at exit, with the drives already safe: {e}");
            }
            Err(e) => self.link_fault(e, cx),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use taut_core::msg::Slot;
    use taut_domain::limiter::DriveSettings;
    use taut_runtime::stage::testing::Harness;

    const MS: u64 = 1_000_000;

    /// Two cables, 1–100 N, 2000 N/s, 1 kHz, a 50 ms watchdog, holding 10 N each.
    pub(super) fn limiter() -> DriveLimiter {
        let s = DriveSettings {
            f_min_n: 1.0,
            f_max_n: 100.0,
            rate_limit_n_per_s: 2000.0,
            period_s: 0.001,
            watchdog_ns: 50 * MS,
        };
        DriveLimiter::new(s, &[10.0, 10.0])
    }

    fn stage() -> Result<Harness<DriveioStage>, StageError> {
        Harness::new(DriveioStage::new(limiter(), 1.0, 100.0))
    }

    /// A 2-cable setpoint of 11 N for tick `k`, measured at k ms.
    pub(super) fn setpoint(k: u64) -> DriveIn {
        let mut sp = TensionSetpoint {
            n_cables: 2,
            ..TensionSetpoint::default()
        };
        sp.tension_n[..2].copy_from_slice(&[11.0, 11.0]);
        sp.header.tick = k;
        sp.header.t_meas_ns = k * MS;
        DriveIn::Setpoint(sp)
    }

    /// The states of the drive commands in `out`.
    pub(super) fn states(out: &[DriveOut]) -> Vec<DriveState> {
        out.iter()
            .filter_map(|o| match o {
                DriveOut::Command(c) => c.state().ok(),
                DriveOut::Feedback(_) => None,
            })
            .collect()
    }

    #[test]
    fn arms_with_the_setpoint_of_the_arm_tick_and_the_watchdog_latches_at_its_deadline(
    ) -> Result<(), StageError> {
        let mut h = stage()?;
        h.command(Command::Arm, Slot::A, 5);
        let mut seen = Vec::new();
        for k in 3..7 {
            seen.extend(states(&h.step(setpoint(k), k, k * MS)?));
        }
        use DriveState::{Armed, Fault, Safe};
        assert_eq!(seen, [Safe, Safe, Armed, Armed]);
        let wake = h.wake().ok_or(StageError::Failed("no watchdog".into()))?;
        assert_eq!(wake, 6 * MS + 50 * MS + 1);
        assert_eq!(states(&h.deadline(wake)?), [Fault]);
        let f = h.cx.fault().map(|f| (f.kind, f.value.round()));
        assert_eq!(f, Some((FaultKind::DriveWatchdog, 50.0)));
        // Fresh setpoints do not re-arm; an operator's Arm does.
        assert_eq!(states(&h.step(setpoint(80,), 80, 80 * MS)?), [Fault]);
        h.command(Command::Arm, Slot::A, 81);
        assert_eq!(states(&h.step(setpoint(81), 81, 81 * MS)?), [Armed]);
        assert_eq!(h.cx.fault(), None);
        Ok(())
    }

    #[test]
    fn a_driveio_restarted_into_an_armed_set_latches_a_fault_and_never_arms_by_itself(
    ) -> Result<(), StageError> {
        let mut h = stage()?;
        h.history(Command::Arm, Slot::A);
        let seen = states(&h.step(setpoint(9), 9, 9 * MS)?);
        assert!(seen.iter().all(|s| *s == DriveState::Fault), "{seen:?}");
        assert_eq!(h.cx.fault().map(|f| f.kind), Some(FaultKind::Restarted));
        assert_eq!(h.wake(), None, "no watchdog while not armed");
        Ok(())
    }

    #[test]
    fn a_measured_tension_out_of_its_limits_latches_a_fault() -> Result<(), StageError> {
        let mut h = stage()?;
        h.command(Command::Arm, Slot::A, 1);
        h.step(setpoint(1), 1, MS)?;
        let mut f = SensorFrame {
            n_cables: 2,
            ..SensorFrame::default()
        };
        f.tension_n[..2].copy_from_slice(&[10.0, 0.2]);
        for k in 0..LIMIT_TICKS {
            h.step(DriveIn::Sensors(f), 2 + k, (2 + k) * MS)?;
        }
        assert_eq!(h.cx.fault().map(|f| f.kind), Some(FaultKind::TensionLimit));
        assert_eq!(h.stage.limiter.state(), DriveState::Fault);
        Ok(())
    }

    #[test]
    fn stop_and_shutdown_go_safe() -> Result<(), StageError> {
        let mut h = stage()?;
        h.command(Command::Arm, Slot::A, 1);
        h.step(setpoint(1), 1, MS)?;
        h.command(Command::Stop, Slot::A, 0);
        assert_eq!(
            states(&h.step(setpoint(2), 2, 2 * MS)?).last(),
            Some(&DriveState::Safe)
        );
        assert_eq!(states(&h.stop()), [DriveState::Safe]);
        Ok(())
    }
}

#[cfg(test)]
mod link_tests;
