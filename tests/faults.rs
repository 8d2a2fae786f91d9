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
/// The last drive command is Safe, or Fault if the drive watchdog latched one first:
/// both hold, neither drives.
fn assert_drives_not_armed_at_the_end(data: &taut::mcaplog::LogData) {
    let last = topic(data, "drive/command")
        .last()
        .map(|m| u(&m.value, &["state"]));
    assert!(
        matches!(last, Some(s) if s != DriveState::Armed as u64),
        "drives armed at the end"
    );
}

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

/// Messages of `name` published after `t_ns` (monotonic, same clock as the nodes).
fn published_after<'a>(
    data: &'a taut::mcaplog::LogData,
    name: &str,
    t_ns: u64,
) -> Vec<&'a taut::mcaplog::LoggedMessage> {
    topic(data, name)
        .into_iter()
        .filter(|m| m.publish_time_ns > t_ns)
        .collect()
}

fn fixture(name: &str) -> String {
    harness::repo_file(&format!("fixtures/faults/{name}"))
        .display()
        .to_string()
}

/// FAULTS 2. Contract: when driveio is killed (`kill -9`) mid-run, the drive side holds
/// its tensions on its own (the sim keeps its last setpoints; every measured tension
/// stays in [f_min, f_max] and the sim keeps ticking), and a restarted driveio (here
/// restart = on-failure) comes back Safe and stays Safe/Fault: nothing re-arms without a
/// new Arm epoch, which nobody sends. A regression looks like: a restarted driveio that
/// reports Armed from the Arm it finds in `system/command`'s history, or a sim that
/// stops or lets a cable go slack when its commands stop.
#[test]
fn killed_driveio_leaves_drives_holding_and_a_restarted_driveio_never_rearms_by_itself(
) -> Result<(), String> {
    let _g = heavy();
    let dir = scratch("r2")?;
    let launch = harness::launch_file(&dir, &[("driveio", "restart", "\"on-failure\"")], "")?;
    let launch = launch.display().to_string();
    let run = Run::start("r2", &dir, &[&launch, "--duration", "4"])?;
    let mut obs = Observer::open(&run.prefix)?;
    let pid = obs.armed_pid("driveio")?;
    sleep_s(1.0);
    signal(pid, libc::SIGKILL);
    let killed_at = now_ns();
    obs.wait_for("driveio to be restarted", Duration::from_secs(15), |o| {
        o.pid("driveio").is_some_and(|p| p != pid)
    })?;
    // For a while the restarted driveio reports its state: never Running (armed).
    for _ in 0..25 {
        obs.pump();
        assert_ne!(
            obs.state("driveio"),
            Some(NodeState::Running),
            "driveio re-armed by itself"
        );
        sleep_s(0.04);
    }
    let out = run.wait(RUN_TIMEOUT)?;
    assert!(
        out.status.success(),
        "taut up failed: {}\n{}",
        out.status,
        out.stderr
    );
    let data = log(&out.log)?;
    let cmds = published_after(&data, "drive/command", killed_at);
    assert!(
        !cmds.is_empty(),
        "the restarted driveio never commanded the drives"
    );
    for m in &cmds {
        assert_ne!(
            u(&m.value, &["state"]),
            DriveState::Armed as u64,
            "re-armed: {}",
            m.value
        );
    }
    let sensors = published_after(&data, "sim/sensors", killed_at);
    let ticks: Vec<u64> = sensors
        .iter()
        .map(|m| u(&m.value, &["header", "tick"]))
        .collect();
    assert!(
        ticks.windows(2).all(|w| w[1] > w[0]) && ticks.len() > 100,
        "sim stopped ticking"
    );
    assert_tensions_in_bounds(&data, "sim/sensors")?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// FAULTS 3 (logger). Contract: killing the logger (`kill -9`) does not disturb control:
/// drive commands keep flowing, armed, with advancing ticks while it is gone; the
/// supervisor restarts it (restart = on-failure, not critical) and the run ends
/// normally with a summary; what the first logger wrote is kept (`run.1.mcap`) and stays
/// readable. A regression looks like: the run failing, or drive
/// commands stalling while the logger is away.
#[test]
fn killed_logger_leaves_control_running_and_the_run_ends_normally() -> Result<(), String> {
    let _g = heavy();
    let dir = scratch("r3l")?;
    // A lenient drive watchdog (100 periods): this test is about the logger, and a 10 ms
    // scheduling stall on a loaded 2-core machine would otherwise latch a drive fault.
    let args =
        "[\"--robot\", \"{robot}\", \"--rate\", \"{rate}\", \"--watchdog-periods\", \"100\"]";
    let launch = harness::launch_file(&dir, &[("driveio", "args", args)], "")?;
    let launch = launch.display().to_string();
    let run = Run::start("r3l", &dir, &[&launch, "--duration", "3"])?;
    let mut obs = Observer::open(&run.prefix)?;
    let drive = obs
        .node
        .subscriber_with_buffer(&taut::topics::DRIVE_COMMAND, 256)
        .map_err(|e| e.to_string())?;
    let pid = obs.armed_pid("logger")?;
    sleep_s(0.5);
    let _ = drive.latest();
    signal(pid, libc::SIGKILL);
    let mut seen = Vec::new();
    obs.wait_for("the logger to be restarted", Duration::from_secs(15), |o| {
        while let Ok(Some(c)) = drive.receive() {
            seen.push((c.header.tick, c.state));
        }
        o.pid("logger").is_some_and(|p| p != pid)
    })?;
    eprintln!("{} drive commands while the logger was gone", seen.len());
    assert!(
        seen.len() > 10,
        "drive commands stalled while the logger was gone"
    );
    // Non-decreasing: a tick held by tension and then followed again is sent twice.
    assert!(
        seen.windows(2).all(|w| w[1].0 >= w[0].0),
        "ticks going back"
    );
    let span = seen.last().map_or(0, |l| l.0) - seen.first().map_or(0, |f| f.0);
    assert!(span > 10, "ticks did not advance while the logger was gone");
    let left = seen.iter().position(|s| s.1 != DriveState::Armed as u32);
    let ctx = left.map(|i| &seen[i.saturating_sub(3)..(i + 3).min(seen.len())]);
    assert_eq!(
        ctx, None,
        "drives left Armed (tick, state) while the logger was gone"
    );
    let out = run.wait(RUN_TIMEOUT)?;
    assert!(
        out.status.success(),
        "taut up failed: {}\n{}",
        out.status,
        out.stderr
    );
    assert!(out.json["rmse_mm"].is_object(), "no summary: {}", out.json);
    // The part logged before the kill is kept beside the log, readable, not overwritten.
    let before = log(&dir.join("run.1.mcap"))?;
    assert!(
        !topic(&before, "drive/command").is_empty(),
        "the first part of the log is lost"
    );
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// FAULTS 21: a run whose drives latched a fault ends non-zero, and its first failure
/// (the summary's top line) names driveio's latched fault.
fn assert_failed_on_drive_fault(out: &harness::Outcome) {
    assert!(
        !out.status.success(),
        "a latched drive fault did not fail the run:\n{}",
        out.stderr
    );
    let first = out.failures().first().cloned().unwrap_or_default();
    assert!(
        first.contains("`driveio` latched a fault"),
        "first failure: {first}\n{}",
        out.stderr
    );
}

/// FAULTS 3 (mocap). Contract: when mocap is killed (`kill -9`), the stages downstream
/// notice: the controller stops commanding (no pose), driveio's watchdog (a deadline)
/// latches Fault and holds; when the restarted mocap delivers fresh poses again, the
/// drives stay Fault (fresh data does not resume motion without re-arm); the run ends
/// non-zero naming the drive fault (FAULTS 21). A regression looks like: drives that
/// stay Armed with no pose, re-arm when poses return, or a faulted run that exits 0.
#[test]
fn killed_mocap_trips_the_drive_watchdog_and_fresh_poses_do_not_resume_motion() -> Result<(), String>
{
    let _g = heavy();
    let dir = scratch("r3m")?;
    let run = Run::start("r3m", &dir, &[&shipped_launch(), "--duration", "4"])?;
    let mut obs = Observer::open(&run.prefix)?;
    let pid = obs.armed_pid("mocap")?;
    sleep_s(1.0);
    signal(pid, libc::SIGKILL);
    let killed_at = now_ns();
    obs.wait_for("mocap to be restarted", Duration::from_secs(15), |o| {
        o.pid("mocap").is_some_and(|p| p != pid) && o.state("driveio") == Some(NodeState::Fault)
    })?;
    let out = run.wait(RUN_TIMEOUT)?;
    assert_failed_on_drive_fault(&out);
    let data = log(&out.log)?;
    let cmds = published_after(&data, "drive/command", killed_at);
    let first_fault = cmds
        .iter()
        .position(|m| u(&m.value, &["state"]) == DriveState::Fault as u64)
        .ok_or("driveio never latched a fault")?;
    for m in &cmds[first_fault..] {
        assert_ne!(
            u(&m.value, &["state"]),
            DriveState::Armed as u64,
            "re-armed: {}",
            m.value
        );
    }
    let poses_back = published_after(&data, "pose", killed_at).len();
    assert!(
        poses_back > 100,
        "the restarted mocap published only {poses_back} poses"
    );
    assert_tensions_in_bounds(&data, "drive/command")?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// FAULTS 8. Contract: when the camera loses the platform (frames report tracked = 0;
/// the sim injects a 0.5 s loss 1 s after Arm), the pose goes stale, the controller
/// stops commanding and tension holds gravity from the 3rd stale tick; once the loss
/// lasts 100 ms it is latched: the planner makes a controlled stop, and tension keeps
/// holding after fresh frames return, until an operator re-arms. A regression looks
/// like: commands computed on a frozen pose, a late hold, or motion resuming by itself
/// when tracking comes back.
#[test]
fn lost_tracking_holds_then_stops_and_fresh_frames_do_not_resume_motion() -> Result<(), String> {
    let _g = heavy();
    let dir = scratch("r8")?;
    let sim_args = "[\"--robot\", \"{robot}\", \"--rate\", \"{rate}\", \"{lockstep}\", \
                    \"--lose-tracking-at\", \"1.0\", \"--lose-tracking-for\", \"0.5\"]";
    let launch = harness::launch_file(&dir, &[("sim", "args", sim_args)], "")?
        .display()
        .to_string();
    let run = Run::start("r8", &dir, &[&launch, "--duration", "3"])?;
    let out = run.wait(RUN_TIMEOUT)?;
    assert!(
        out.status.success(),
        "taut up failed: {}\n{}",
        out.status,
        out.stderr
    );
    let data = log(&out.log)?;
    let blind: Vec<u64> = topic(&data, "camera")
        .iter()
        .filter(|m| u(&m.value, &["tracked"]) == 0)
        .map(|m| u(&m.value, &["header", "tick"]))
        .collect();
    let (Some(&k0), Some(&k1)) = (blind.first(), blind.last()) else {
        return Err("the sim never lost tracking".into());
    };
    let setpoints: Vec<(u64, u64)> = topic(&data, "tension")
        .iter()
        .map(|m| (u(&m.value, &["header", "tick"]), u(&m.value, &["status"])))
        .collect();
    let hold = TensionStatus::Hold as u64;
    let first_hold = setpoints
        .iter()
        .find(|(k, s)| *k >= k0 && *s == hold)
        .map(|(k, _)| *k)
        .ok_or("tension never held after tracking was lost")?;
    assert!(
        first_hold <= k0 + 3,
        "first hold at tick {first_hold}, tracking lost at {k0}"
    );
    let latched = k0 + 100;
    let after: Vec<&(u64, u64)> = setpoints.iter().filter(|(k, _)| *k >= latched).collect();
    assert!(
        after.iter().any(|(k, _)| *k > k1 + 100),
        "no setpoints after tracking came back"
    );
    assert!(
        after.iter().all(|(_, s)| *s == hold),
        "motion resumed after the latch"
    );
    let stopped = topic(&data, "reference")
        .iter()
        .any(|m| u(&m.value, &["phase"]) == taut::msg::PlanPhase::Stopped as u64);
    assert!(stopped, "the planner did not stop");
    assert_tensions_in_bounds(&data, "drive/command")?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// FAULTS 5. Contract: mocap frozen with SIGSTOP for ~300 ms, then SIGCONT: the freeze is
/// caught by deadlines (driveio's watchdog latches Fault), not by dead-node detection
/// (mocap is not restarted, its pid is unchanged); after SIGCONT
/// no tension setpoint or drive command carries a measurement from before the freeze
/// (old samples are refused by tick/age), and the drives do not re-arm; the run ends
/// non-zero naming the drive fault (FAULTS 21). A regression looks like: a supervisor
/// restart of a merely frozen process, pre-freeze data reaching the drives after it, or
/// a faulted run that exits 0.
#[test]
fn frozen_mocap_is_caught_by_deadlines_and_old_samples_are_refused_after_sigcont(
) -> Result<(), String> {
    let _g = heavy();
    let dir = scratch("r5")?;
    let run = Run::start("r5", &dir, &[&shipped_launch(), "--duration", "4"])?;
    let mut obs = Observer::open(&run.prefix)?;
    let pid = obs.armed_pid("mocap")?;
    sleep_s(1.0);
    let stopped_at = now_ns();
    signal(pid, libc::SIGSTOP);
    sleep_s(0.3);
    signal(pid, libc::SIGCONT);
    let cont_at = now_ns();
    obs.wait_for(
        "driveio to report the fault",
        Duration::from_secs(10),
        |o| o.state("driveio") == Some(NodeState::Fault),
    )?;
    sleep_s(0.5);
    obs.pump();
    assert_eq!(obs.pid("mocap"), Some(pid), "a frozen mocap was replaced");
    let out = run.wait(RUN_TIMEOUT)?;
    assert_failed_on_drive_fault(&out);
    assert!(!out.stderr.contains("`mocap` exited"), "{}", out.stderr);
    let data = log(&out.log)?;
    for name in ["wrench/a", "tension", "drive/command"] {
        for m in published_after(&data, name, cont_at) {
            let t_meas = u(&m.value, &["header", "t_meas_ns"]);
            assert!(
                t_meas >= stopped_at,
                "{name} after SIGCONT from before the freeze: {}",
                m.value
            );
        }
    }
    let cmds = published_after(&data, "drive/command", stopped_at);
    let first_fault = cmds
        .iter()
        .position(|m| u(&m.value, &["state"]) == DriveState::Fault as u64)
        .ok_or("the freeze was not caught by driveio's watchdog")?;
    assert!(cmds[first_fault..]
        .iter()
        .all(|m| u(&m.value, &["state"]) != DriveState::Armed as u64));
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// FAULTS 6. Contract: a process that always exits 1 with restart = always is restarted
/// with exponential backoff (0.1, 0.2, 0.4 s) until its budget (3) is used up; then
/// `taut up` stops the set in order (the drives end Safe, or Fault if latched) and exits non-zero naming the
/// process. A regression looks like: endless restarts, no backoff, a zero exit, or
/// drives left Armed.
#[test]
fn crash_loop_backs_off_stops_after_the_budget_and_fails_naming_the_process() -> Result<(), String>
{
    let _g = heavy();
    let dir = scratch("r6")?;
    let extra = format!(
        "[[process]]\nname = \"crasher\"\nbinary = \"/bin/sh\"\nargs = [\"{}\", \"5\"]\n\
         restart = \"always\"\nrestart_args = [\"--again\"]\nmax_restarts = 3\n\
         backoff_s = 0.1\nwait_ready = false\n",
        fixture("crash-loop.sh")
    );
    let launch = harness::launch_file(&dir, &[], &extra)?
        .display()
        .to_string();
    let run = Run::start("r6", &dir, &[&launch, "--duration", "30"])?;
    let out = run.wait(RUN_TIMEOUT)?;
    assert!(
        !out.status.success(),
        "taut up succeeded despite the crash loop"
    );
    for delay in [
        "restarting in 0.1 s",
        "restarting in 0.2 s",
        "restarting in 0.4 s",
    ] {
        assert!(
            out.stderr.contains(delay),
            "no `{delay}` in:\n{}",
            out.stderr
        );
    }
    assert!(
        out.stderr.contains("`crasher` restarted (3)"),
        "{}",
        out.stderr
    );
    assert!(
        !out.stderr.contains("`crasher` restarted (4)"),
        "{}",
        out.stderr
    );
    let failure = out.failures().first().cloned().unwrap_or_default();
    assert!(
        failure.contains("crasher") && failure.contains("restart budget"),
        "{failure}"
    );
    let data = log(&out.log)?;
    assert_drives_not_armed_at_the_end(&data);
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// FAULTS 7. Contract: SIGTERM to `taut up` mid-run stops the set in order: the planner
/// reports Stopped, the drives end Safe, the logger flushes a complete, readable MCAP
/// (read back whole, not truncated, summary printed); a process that ignores SIGTERM
/// is killed after the grace period (1 s here) and reported in the failures. A
/// regression looks like: a truncated log, no summary, drives not Safe, or `taut up`
/// hanging on the stubborn process.
#[test]
fn sigterm_to_taut_up_stops_in_order_with_a_readable_log_and_kills_a_stubborn_process(
) -> Result<(), String> {
    let _g = heavy();
    let dir = scratch("r7")?;
    let extra = format!(
        "[[process]]\nname = \"stubborn\"\nbinary = \"/bin/sh\"\nargs = [\"{}\"]\n\
         critical = false\nwait_ready = false\n",
        fixture("ignores-sigterm.sh")
    );
    let edits = [("run", "stop_grace_s", "1.0")];
    let launch = harness::launch_file(&dir, &edits, &extra)?
        .display()
        .to_string();
    let run = Run::start("r7", &dir, &[&launch, "--duration", "30"])?;
    let mut obs = Observer::open(&run.prefix)?;
    obs.armed_pid("planner")?;
    sleep_s(1.0);
    signal(run.pid(), libc::SIGTERM);
    let out = run.wait(RUN_TIMEOUT)?;
    let failures = out.failures();
    assert!(
        failures
            .iter()
            .any(|f| f.contains("`stubborn`") && f.contains("ignored SIGTERM")),
        "stubborn process not reported: {failures:?}\n{}",
        out.stderr
    );
    assert!(
        failures.iter().all(|f| f.contains("`stubborn`")),
        "{failures:?}"
    );
    assert!(out.json["rmse_mm"].is_object(), "no summary: {}", out.json);
    let data = log(&out.log)?;
    assert_eq!(data.truncated, None, "the log is not complete");
    assert_eq!(data.undecodable, 0);
    let stopped = topic(&data, "reference")
        .iter()
        .any(|m| u(&m.value, &["phase"]) == taut::msg::PlanPhase::Stopped as u64);
    assert!(stopped, "the planner never reported Stopped");
    assert_drives_not_armed_at_the_end(&data);
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// FAULTS 4 and 19. Contract: when the launcher itself is killed (`kill -9`), every
/// child it started exits soon on its own (PR_SET_PDEATHSIG), so no orphan keeps
/// commanding motion; a new `taut up` on the same prefix then cleans the dead nodes'
/// shared memory (including the dead launcher's `system/command` publisher slot) and
/// runs to a normal end. A regression looks like: orphans still alive after 10 s, or
/// the second launch refused ("already running") or failing to open its ports.
#[test]
fn killed_launcher_takes_its_children_down_and_a_new_launch_on_the_prefix_starts_cleanly(
) -> Result<(), String> {
    let _g = heavy();
    let dir = scratch("r4")?;
    let run = Run::start("r4", &dir, &[&shipped_launch(), "--duration", "30"])?;
    let mut obs = Observer::open(&run.prefix)?;
    obs.armed_pid("sim")?;
    sleep_s(0.5);
    obs.pump();
    let me = std::process::id();
    let children: Vec<(String, u32)> = obs
        .beats
        .iter()
        .filter(|(n, h)| n.as_str() != "launcher" && h.pid != me)
        .map(|(n, h)| (n.clone(), h.pid))
        .collect();
    assert!(children.len() >= 7, "only {children:?} reported");
    signal(run.pid(), libc::SIGKILL);
    let t0 = std::time::Instant::now();
    while children.iter().any(|c| harness::alive(c.1)) && t0.elapsed() < Duration::from_secs(10) {
        sleep_s(0.05);
    }
    let orphans: Vec<_> = children.iter().filter(|c| harness::alive(c.1)).collect();
    assert!(
        orphans.is_empty(),
        "orphans still running 10 s after the launcher died: {orphans:?}"
    );
    let first = run.wait(RUN_TIMEOUT)?;
    assert!(!first.status.success());
    drop(obs);
    let dir2 = scratch("r4b")?;
    let again = Run::start("r4", &dir2, &[&shipped_launch(), "--duration", "1"])?;
    let out = again.wait(RUN_TIMEOUT)?;
    assert!(
        out.status.success(),
        "relaunch failed: {}\n{}",
        out.status,
        out.stderr
    );
    assert!(out.json["rmse_mm"].is_object(), "no summary: {}", out.json);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&dir2);
    Ok(())
}

/// Starts `taut up ARGS` with an observer subscribed to `camera` and `pose` first;
/// expects start-up to fail; returns its stderr after checking nothing was published.
fn refused_at_start(tag: &str, dir: &std::path::Path, args: &[&str]) -> Result<String, String> {
    let obs = Observer::open(&harness::prefix(tag))?;
    let camera = obs
        .node
        .subscriber(&taut::topics::CAMERA)
        .map_err(|e| e.to_string())?;
    let pose = obs
        .node
        .subscriber(&taut::topics::POSE)
        .map_err(|e| e.to_string())?;
    let out = Run::start(tag, dir, args)?.wait(RUN_TIMEOUT)?;
    assert!(!out.status.success(), "{args:?} started: {}", out.stderr);
    assert_eq!(
        camera.receive().map_err(|e| e.to_string())?,
        None,
        "camera published"
    );
    assert_eq!(
        pose.receive().map_err(|e| e.to_string())?,
        None,
        "pose published"
    );
    Ok(out.stderr)
}

/// The lab robot file with `key = value` replaced (or added when `key` is new).
fn robot_with(dir: &std::path::Path, name: &str, key: &str, value: &str) -> Result<String, String> {
    let text = taut::robot::LAB_6C3D;
    let line = format!("{key} = {value}");
    let body = match text
        .lines()
        .find(|l| l.split('=').next().map(str::trim) == Some(key))
    {
        Some(old) => text.replacen(old, &line, 1),
        None => text.replacen("[frame]", &format!("{line}\n\n[frame]"), 1),
    };
    let p = dir.join(name);
    std::fs::write(&p, body).map_err(|e| e.to_string())?;
    Ok(p.display().to_string())
}

/// The shipped sim gains with `key = value` replaced in the file.
fn gains_with(dir: &std::path::Path, name: &str, key: &str, value: &str) -> Result<String, String> {
    let text = taut::control::GAINS_SIM;
    let old = text
        .lines()
        .find(|l| l.split('=').next().map(str::trim) == Some(key))
        .ok_or(format!("no `{key}` in the gains"))?;
    let p = dir.join(name);
    let new = format!("{key} = {value}");
    std::fs::write(&p, text.replacen(old, &new, 1)).map_err(|e| e.to_string())?;
    Ok(p.display().to_string())
}

fn assert_names(stderr: &str, file: &str, key: &str, reason: &str) {
    for want in [file, key, reason] {
        assert!(
            stderr.contains(want),
            "`{want}` missing from the error:\n{stderr}"
        );
    }
}

/// FAULTS 16. Contract: a bad config refuses to start, with an error naming the file,
/// the field and the reason, and nothing is published on the prefix (no camera frame,
/// no pose): f_min ≥ f_max in a robot file, a zero rate (flag and launch file), a
/// negative gain, an unknown key. A regression looks like: a run that starts, or an
/// error that does not say where and why.
#[test]
fn bad_config_refuses_to_start_naming_file_field_and_reason_and_publishes_nothing(
) -> Result<(), String> {
    let dir = scratch("r16")?;
    let launch = shipped_launch();
    let bad = robot_with(&dir, "inverted.toml", "f_min_n", "200.0")?;
    let e = refused_at_start("r16a", &dir, &[&launch, "--robot", &bad])?;
    assert_names(&e, "inverted.toml", "f_min_n", "f_max");
    let e = refused_at_start("r16b", &dir, &[&launch, "--rate", "0"])?;
    assert_names(&e, "", "--rate", "positive");
    let zero = harness::launch_file(&dir, &[("run", "rate_hz", "0.0")], "")?;
    let e = refused_at_start("r16c", &dir, &[&zero.display().to_string()])?;
    assert_names(&e, "launch.toml", "run.rate_hz", "");
    let neg = gains_with(&dir, "neg.toml", "k_ns_per_m", "[30.0, -30.0, 30.0]")?;
    let e = refused_at_start("r16d", &dir, &[&launch, "--gains", &neg])?;
    assert_names(&e, "neg.toml", "smc_ht.k_ns_per_m", "");
    let typo = robot_with(&dir, "typo.toml", "f_mni_n", "1.0")?;
    let e = refused_at_start("r16e", &dir, &[&launch, "--robot", &typo])?;
    assert_names(&e, "typo.toml", "f_mni_n", "unknown field");
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// FAULTS 10. Contract: NaN in a robot file or a gains file is refused where it enters,
/// through `taut up`, before any process starts: the error names the file and the
/// field, and nothing is published. A regression looks like: a NaN mass or gain that
/// starts the set (and would reach a drive command).
#[test]
fn nan_in_robot_or_gains_file_is_refused_before_anything_runs() -> Result<(), String> {
    let dir = scratch("r10")?;
    let launch = shipped_launch();
    let robot = robot_with(&dir, "nan-mass.toml", "mass_kg", "nan")?;
    let e = refused_at_start("r10a", &dir, &[&launch, "--robot", &robot])?;
    assert_names(&e, "nan-mass.toml", "mass_kg", "");
    let gains = gains_with(&dir, "nan-gain.toml", "eta_n", "nan")?;
    let e = refused_at_start("r10b", &dir, &[&launch, "--gains", &gains])?;
    assert_names(&e, "nan-gain.toml", "smc_ht.eta_n", "");
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// FAULTS 17. Contract: a logger whose disk is full (its `--out` is /dev/full: every
/// write fails) reports it and counts drops in its heartbeat, while control keeps
/// running: the drives arm and the run completes with a zero exit. A regression looks
/// like: the logger stalling the set, a failed run, or silent drops.
#[test]
fn logger_on_a_full_disk_reports_and_counts_drops_while_the_run_completes() -> Result<(), String> {
    let _g = heavy();
    let dir = scratch("r17")?;
    let args = "[\"--out\", \"/dev/full\", \"--robot\", \"{robot}\"]";
    let launch = harness::launch_file(&dir, &[("logger", "args", args)], "")?;
    let launch = launch.display().to_string();
    let run = Run::start("r17", &dir, &[&launch, "--duration", "3"])?;
    let mut obs = Observer::open(&run.prefix)?;
    obs.armed_pid("logger")?;
    obs.wait_for("the logger to count drops", Duration::from_secs(20), |o| {
        o.beats.get("logger").is_some_and(|h| h.dropped > 0)
    })?;
    let out = run.wait(RUN_TIMEOUT)?;
    assert!(
        out.status.success(),
        "taut up failed: {}\n{}",
        out.status,
        out.stderr
    );
    let logger_log = std::fs::read_to_string(dir.join("run.logger.log")).unwrap_or_default();
    assert!(
        logger_log.contains("logger:"),
        "the logger did not report: {logger_log}"
    );
    eprintln!("logger said: {}", logger_log.lines().next().unwrap_or(""));
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// FAULTS 18 (and 7 for SIGINT). Contract: while the set runs, a stray process opening a
/// publisher on any command topic (`tension`, `drive/command`, `wrench/a`, `reference`,
/// `system/command`) is refused with `NodeError::PublisherRefused` (one publisher per
/// command topic); Ctrl-C (SIGINT) then ends the run normally. A regression looks like:
/// a second publisher accepted, i.e. a rogue process able to command the drives.
#[test]
fn second_publisher_on_a_command_topic_is_refused_while_the_set_runs() -> Result<(), String> {
    use taut::node::NodeError;
    let _g = heavy();
    let dir = scratch("r18")?;
    let run = Run::start("r18", &dir, &[&shipped_launch(), "--duration", "30"])?;
    let mut obs = Observer::open(&run.prefix)?;
    obs.armed_pid("tension")?;
    let n = &obs.node;
    let refused = |r: Result<(), NodeError>, topic: &str| {
        let want = Err(NodeError::PublisherRefused {
            topic: topic.to_string(),
            max: 1,
        });
        assert_eq!(r, want, "a second publisher on `{topic}` was not refused");
    };
    refused(n.publisher(&taut::topics::TENSION).map(|_| ()), "tension");
    refused(
        n.publisher(&taut::topics::DRIVE_COMMAND).map(|_| ()),
        "drive/command",
    );
    refused(n.publisher(&taut::topics::WRENCH_A).map(|_| ()), "wrench/a");
    refused(
        n.publisher(&taut::topics::REFERENCE).map(|_| ()),
        "reference",
    );
    refused(
        n.publisher(&taut::topics::SYSTEM_COMMAND).map(|_| ()),
        "system/command",
    );
    signal(run.pid(), libc::SIGINT);
    let out = run.wait(RUN_TIMEOUT)?;
    assert!(
        out.status.success(),
        "Ctrl-C did not end normally: {}\n{}",
        out.status,
        out.stderr
    );
    assert!(out.json["rmse_mm"].is_object(), "no summary: {}", out.json);
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
