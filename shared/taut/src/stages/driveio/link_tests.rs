//! The driveio stage with a drive backend: what it hands the backend each tick, how a
//! link error latches the safe state, recovery on a re-arm, and `disable` on every stop
//! path. The backend here is a recording fake (the ADS backend itself is tested against
//! the fake PLC in `drive/ads/tests.rs`).

use super::tests::{limiter, setpoint, states as commands};
use super::*;
use std::cell::RefCell;
use std::rc::Rc;
use taut_core::msg::{DriveLinkFault, LinkCall, Slot};
use taut_io::drive::LinkStats;
use taut_runtime::stage::testing::Harness;

const MS: u64 = 1_000_000;

/// What the fake backend saw, and what it is told to do next.
#[derive(Debug, Default)]
struct Log {
    /// "feedback", "command(state)", "disable", "recover", in order.
    calls: Vec<String>,
    /// The next command fails with this.
    fail_command: Option<BackendError>,
    /// The next feedback fails with this.
    fail_feedback: Option<BackendError>,
    /// The next recovery fails with this.
    fail_recover: Option<BackendError>,
    /// The next disable fails with this.
    fail_disable: Option<BackendError>,
    /// A fault is latched (every call but disable and recover is refused).
    latched: bool,
    /// The tensions the feedback reports.
    tension_n: f64,
}

#[derive(Debug)]
struct Fake(Rc<RefCell<Log>>);

impl DriveBackend for Fake {
    fn command(&mut self, cmd: &DriveCommand) -> Result<(), BackendError> {
        let mut l = self.0.borrow_mut();
        l.calls.push(format!("command({:?})", cmd.state().ok()));
        if l.latched {
            return Err(BackendError::Latched("earlier".into()));
        }
        if let Some(e) = l.fail_command.take() {
            l.latched = true;
            return Err(e);
        }
        Ok(())
    }
    fn feedback(&mut self) -> Result<Option<SensorFrame>, BackendError> {
        let mut l = self.0.borrow_mut();
        l.calls.push("feedback".into());
        if l.latched {
            return Err(BackendError::Latched("earlier".into()));
        }
        if let Some(e) = l.fail_feedback.take() {
            l.latched = true;
            return Err(e);
        }
        let mut f = SensorFrame {
            n_cables: 2,
            ..SensorFrame::default()
        };
        f.header.tick = 999; // the stage stamps the tick of its setpoint
        f.tension_n[..2].fill(l.tension_n);
        Ok(Some(f))
    }
    fn disable(&mut self) -> Result<(), BackendError> {
        let mut l = self.0.borrow_mut();
        l.calls.push("disable".into());
        l.fail_disable.take().map_or(Ok(()), Err)
    }
    fn recover(&mut self) -> Result<(), BackendError> {
        let mut l = self.0.borrow_mut();
        l.calls.push("recover".into());
        if let Some(e) = l.fail_recover.take() {
            return Err(e);
        }
        l.latched = false;
        Ok(())
    }
    fn link_stats(&self) -> Option<LinkStats> {
        Some(LinkStats {
            last_read_rtt_ns: 21_000,
            last_write_rtt_ns: 34_000,
            overruns: 2,
            plc_heartbeat: 77,
            plc_status: 1,
            ..LinkStats::default()
        })
    }
}

fn stage() -> Result<(Harness<DriveioStage>, Rc<RefCell<Log>>), StageError> {
    let log = Rc::new(RefCell::new(Log {
        tension_n: 10.0,
        ..Log::default()
    }));
    let backend = Box::new(Fake(Rc::clone(&log)));
    let h = Harness::new(DriveioStage::with_backend(limiter(), backend, 1.0, 100.0))?;
    Ok((h, log))
}

fn feedback(out: &[DriveOut]) -> Vec<DriveFeedback> {
    out.iter()
        .filter_map(|o| match o {
            DriveOut::Feedback(f) => Some(*f),
            DriveOut::Command(_) => None,
        })
        .collect()
}

fn calls(log: &Rc<RefCell<Log>>) -> Vec<String> {
    std::mem::take(&mut log.borrow_mut().calls)
}

#[test]
fn each_tick_reads_the_feedback_then_commands_and_reports_the_link_figures(
) -> Result<(), StageError> {
    let (mut h, log) = stage()?;
    assert_eq!(
        calls(&log),
        ["command(Some(Safe))"],
        "start: safe, disabled"
    );
    h.command(Command::Arm, Slot::A, 1);
    let out = h.step(setpoint(1), 1, MS)?;
    assert_eq!(calls(&log), ["recover", "feedback", "command(Some(Armed))"]);
    assert_eq!(
        commands(&out),
        [DriveState::Armed],
        "the record of the command"
    );
    let fb = feedback(&out);
    assert_eq!(fb.len(), 1);
    assert_eq!(fb[0].header.tick, 1, "the feedback is this tick's");
    assert_eq!(fb[0].link(), Ok(DriveLinkKind::Ads));
    assert_eq!((fb[0].read_rtt_us, fb[0].write_rtt_us), (21.0, 34.0));
    assert_eq!((fb[0].plc_heartbeat, fb[0].plc_status), (77, 1));
    assert_eq!(fb[0].link_overruns, 2);
    assert_eq!(fb[0].tension_n[..2], [10.0, 10.0]);
    Ok(())
}

#[test]
fn a_link_error_latches_drive_link_with_what_happened_and_driveio_keeps_running_safe(
) -> Result<(), StageError> {
    let (mut h, log) = stage()?;
    h.command(Command::Arm, Slot::A, 1);
    h.step(setpoint(1), 1, MS)?;
    let late = DriveLinkFault::LateInARow {
        call: LinkCall::SumWrite,
        in_a_row: 5,
        timeout_ms: 10,
        last_late_us: Some(14_200),
    };
    log.borrow_mut().fail_command = Some(BackendError::Late {
        target: "ads:127.0.0.1:1/1.2.3.4.5.6:851".into(),
        fault: late,
    });
    let out = h.step(setpoint(2), 2, 2 * MS)?;
    let f = h.cx.fault().map(|f| (f.kind, f.value));
    assert_eq!(f, Some((FaultKind::DriveLink, late.value())));
    assert_eq!(
        FaultKind::DriveLink.describe(late.value()),
        "drive link: 5 answers over 10 ms in a row (last 14.2 ms, sum-write)",
        "the fault says what happened, in words"
    );
    assert_eq!(
        commands(&out),
        [DriveState::Fault],
        "the record says the drives are faulted"
    );
    assert_eq!(
        feedback(&out)[0].write_rtt_us,
        0.0,
        "no command went out this tick"
    );
    // It keeps running: later ticks are still handled, safe, without a new fault.
    for k in 3..6 {
        let out = h.step(setpoint(k), k, k * MS)?;
        assert_eq!(commands(&out), [DriveState::Fault]);
    }
    assert_eq!(
        h.cx.fault().map(|f| f.tick),
        Some(2),
        "the first fault stays"
    );
    assert_eq!(h.cx.health().state, NodeState::Fault);
    Ok(())
}

#[test]
fn a_failed_read_latches_before_the_command_so_this_ticks_command_is_already_safe(
) -> Result<(), StageError> {
    let (mut h, log) = stage()?;
    h.command(Command::Arm, Slot::A, 1);
    h.step(setpoint(1), 1, MS)?;
    log.borrow_mut().fail_feedback = Some(BackendError::Closed {
        call: LinkCall::SumRead,
        target: "ads:127.0.0.1:1/1.2.3.4.5.6:851".into(),
    });
    calls(&log);
    let out = h.step(setpoint(2), 2, 2 * MS)?;
    assert_eq!(
        h.cx.fault().map(|f| FaultKind::DriveLink.describe(f.value)),
        Some("drive link: the PLC closed the connection (sum-read)".to_string()),
    );
    assert_eq!(commands(&out), [DriveState::Fault]);
    assert!(feedback(&out).is_empty(), "no measurement this tick");
    assert_eq!(calls(&log), ["feedback", "command(Some(Fault))"]);
    Ok(())
}

#[test]
fn a_re_arm_recovers_the_backend_first_and_a_failed_recovery_keeps_the_fault(
) -> Result<(), StageError> {
    let (mut h, log) = stage()?;
    h.command(Command::Arm, Slot::A, 1);
    h.step(setpoint(1), 1, MS)?;
    log.borrow_mut().fail_command = Some(BackendError::Link {
        call: LinkCall::SumWrite,
        target: "ads:127.0.0.1:1/1.2.3.4.5.6:851".into(),
        reason: "broken".into(),
    });
    h.step(setpoint(2), 2, 2 * MS)?;
    // A re-arm while the target is still gone: refused, the fault stays.
    log.borrow_mut().fail_recover = Some(BackendError::Unreachable {
        target: "ads:127.0.0.1:1/1.2.3.4.5.6:851".into(),
        reason: "connection refused".into(),
    });
    h.command(Command::Arm, Slot::A, 3);
    let out = h.step(setpoint(3), 3, 3 * MS)?;
    assert!(commands(&out).iter().all(|s| *s == DriveState::Fault));
    assert_eq!(h.cx.fault().map(|f| f.kind), Some(FaultKind::DriveLink));
    // Once the target is back, a re-arm recovers and the drives follow again.
    h.command(Command::Arm, Slot::A, 4);
    calls(&log);
    let out = h.step(setpoint(4), 4, 4 * MS)?;
    assert_eq!(calls(&log), ["recover", "feedback", "command(Some(Armed))"]);
    assert_eq!(commands(&out), [DriveState::Armed]);
    assert_eq!(h.cx.fault(), None);
    Ok(())
}

#[test]
fn every_stop_path_disables_the_drives() -> Result<(), StageError> {
    // Stop and Standby.
    for c in [Command::Stop, Command::Standby] {
        let (mut h, log) = stage()?;
        h.command(Command::Arm, Slot::A, 1);
        h.step(setpoint(1), 1, MS)?;
        h.command(c, Slot::A, 0);
        calls(&log);
        h.step(setpoint(2), 2, 2 * MS)?;
        let seen = calls(&log);
        assert_eq!(seen[..2], ["command(Some(Safe))", "disable"], "{c:?}");
    }
    // The watchdog.
    let (mut h, log) = stage()?;
    h.command(Command::Arm, Slot::A, 1);
    h.step(setpoint(1), 1, MS)?;
    calls(&log);
    let wake = h.wake().ok_or(StageError::Failed("no watchdog".into()))?;
    h.deadline(wake)?;
    assert_eq!(calls(&log), ["command(Some(Fault))", "disable"]);
    // A measured tension out of its limits.
    log.borrow_mut().tension_n = 0.1;
    h.command(Command::Arm, Slot::A, 2);
    for k in 2..2 + LIMIT_TICKS {
        h.step(setpoint(k), k, k * MS)?;
    }
    assert_eq!(h.cx.fault().map(|f| f.kind), Some(FaultKind::TensionLimit));
    assert_eq!(calls(&log).last().map(String::as_str), Some("disable"));
    // Shutdown (SIGTERM, Shutdown, the end of the run).
    h.stop();
    assert_eq!(calls(&log), ["command(Some(Fault))", "disable"]);
    // A restart into an armed set.
    let (mut h, log) = stage()?;
    h.history(Command::Arm, Slot::A);
    calls(&log);
    h.step(setpoint(9), 9, 9 * MS)?;
    assert_eq!(calls(&log)[..2], ["command(Some(Fault))", "disable"]);
    assert_eq!(h.cx.fault().map(|f| f.kind), Some(FaultKind::Restarted));
    Ok(())
}

/// Contract: at exit, a PLC that is already gone is a fault only if the drives were
/// still armed; after the Stop made them safe it is said, not latched. A regression: a
/// clean `taut up --drives ads:` run against the sim ended with "FAULT driveio ... the
/// PLC closed the connection", because the sim closed its server on the Shutdown first.
#[test]
fn a_closed_plc_at_exit_is_a_fault_only_while_armed() -> Result<(), StageError> {
    let closed = || BackendError::Closed {
        call: LinkCall::SumWrite,
        target: "ads:test".into(),
    };
    let (mut h, log) = stage()?;
    h.command(Command::Arm, Slot::A, 1);
    h.step(setpoint(1), 1, MS)?;
    h.command(Command::Stop, Slot::A, 0);
    h.step(setpoint(2), 2, 2 * MS)?;
    log.borrow_mut().fail_disable = Some(closed());
    h.stop();
    assert_eq!(h.cx.fault(), None, "safe already: no fault");
    let (mut h, log) = stage()?;
    h.command(Command::Arm, Slot::A, 1);
    h.step(setpoint(1), 1, MS)?;
    log.borrow_mut().fail_disable = Some(closed());
    h.stop();
    assert_eq!(h.cx.fault().map(|f| f.kind), Some(FaultKind::DriveLink));
    Ok(())
}
