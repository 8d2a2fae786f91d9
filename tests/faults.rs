//! Fault injection (FAULTS.md): each test breaks the running system the way the lab
//! could, through `taut up` with its own `--prefix` and `--log`, and checks the
//! guarantee of one FAULTS row from what the processes published (live, through our
//! own node on the prefix) and from the run's MCAP afterwards. Ticks, not wall time,
//! are the measure; nothing here asserts a duration.
//!
//! The real-time runs take a lock ([`harness::heavy`]) so that two 1 kHz sets never
//! share the two cores at once.

#[path = "fixtures/faults/harness.rs"]
mod harness;

use harness::{heavy, log, scratch, signal, tensions, topic, u, Observer, Run};
use std::time::Duration;
use taut::msg::{ControllerMode, DriveState, NodeState, TensionStatus};
use taut::node::now_ns;
use taut::robot::Robot;

const RUN_TIMEOUT: Duration = Duration::from_secs(90);

fn sleep_s(s: f64) {
    std::thread::sleep(Duration::from_secs_f64(s));
}

fn shipped_launch() -> String {
    harness::repo_file("../launch/sim.toml")
        .display()
        .to_string()
}

/// Every tension sample of the log inside [f_min, f_max] of the lab robot.
fn assert_tensions_in_bounds(
    data: &taut::mcaplog::LogData,
    topic_name: &str,
) -> Result<(), String> {
    let r = Robot::lab_default().map_err(|e| e.to_string())?;
    for m in topic(data, topic_name) {
        let t = tensions(&m.value);
        let ok = t
            .iter()
            .all(|&f| f >= r.f_min_n - 1e-9 && f <= r.f_max_n + 1e-9);
        assert!(
            ok,
            "{topic_name} tick {}: {t:?} outside [{}, {}] N",
            u(&m.value, &["header", "tick"]),
            r.f_min_n,
            r.f_max_n
        );
    }
    Ok(())
}

/// FAULTS 1. Contract: when the controller is killed (`kill -9`) mid-run at 1 kHz, the
/// tension stage switches to Hold (gravity compensation at the current pose,
/// `TensionSetpoint.status == Hold`) within 3 ticks of the last tick it followed the
/// controller; the supervisor restarts the controller (its `wrench/a` publisher slot is
/// reclaimed) with `--standby`, the new instance publishes only Standby commands and
/// never drives; every tension stays inside [f_min, f_max]; the run ends normally.
/// A regression looks like: no Hold after the kill (tension waits for a command that
/// never comes and the drive watchdog trips instead), a Hold more than 3 ticks late, a
/// restarted controller that takes control by itself, or no restart at all.
#[test]
fn killed_controller_makes_tension_hold_within_3_ticks_and_restart_comes_back_in_standby(
) -> Result<(), String> {
    let _g = heavy();
    let dir = scratch("r1")?;
    let run = Run::start("r1", &dir, &[&shipped_launch(), "--duration", "4"])?;
    let mut obs = Observer::open(&run.prefix)?;
    let pid = obs.armed_pid("controller-a")?;
    sleep_s(1.0);
    signal(pid, libc::SIGKILL);
    obs.wait_for(
        "the controller to be restarted",
        Duration::from_secs(15),
        |o| {
            o.pid("controller-a").is_some_and(|p| p != pid)
                && o.state("controller-a") == Some(NodeState::Holding)
        },
    )?;
    let out = run.wait(RUN_TIMEOUT)?;
    assert!(
        out.status.success(),
        "taut up failed: {}\n{}",
        out.status,
        out.stderr
    );
    assert!(
        out.stderr.contains("`controller` restarted"),
        "{}",
        out.stderr
    );
    let data = log(&out.log)?;
    let wrench = topic(&data, "wrench/a");
    let old_id = wrench
        .first()
        .map(|m| u(&m.value, &["controller_id"]))
        .ok_or("no wrench/a")?;
    let new: Vec<_> = wrench
        .iter()
        .filter(|m| u(&m.value, &["controller_id"]) != old_id)
        .collect();
    assert!(
        !new.is_empty(),
        "no command from the restarted controller in the log"
    );
    for m in &new {
        assert_eq!(
            u(&m.value, &["mode"]),
            ControllerMode::Standby as u64,
            "restarted controller not in Standby"
        );
    }
    let tension = topic(&data, "tension");
    let last_followed = tension
        .iter()
        .filter(|m| u(&m.value, &["controller_id"]) == old_id)
        .map(|m| u(&m.value, &["header", "tick"]))
        .max()
        .ok_or("tension never followed the controller")?;
    let after: Vec<_> = tension
        .iter()
        .filter(|m| u(&m.value, &["header", "tick"]) > last_followed)
        .collect();
    let first_hold = after
        .iter()
        .filter(|m| u(&m.value, &["status"]) == TensionStatus::Hold as u64)
        .map(|m| u(&m.value, &["header", "tick"]))
        .min()
        .ok_or("no Hold after the controller died")?;
    eprintln!(
        "last followed tick {last_followed}, first Hold tick {first_hold}, {} setpoints after",
        after.len()
    );
    assert!(
        first_hold <= last_followed + 3,
        "Hold at tick {first_hold}, last command at {last_followed}"
    );
    for m in &after {
        assert_eq!(
            u(&m.value, &["status"]),
            TensionStatus::Hold as u64,
            "tension followed something after the kill: {}",
            m.value
        );
    }
    assert_tensions_in_bounds(&data, "tension")?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
