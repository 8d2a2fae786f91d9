//! The launcher as a whole, through the real `taut` binary: `taut stop` through the
//! request channel, faults that end a run non-zero (FAULTS 21), the supervisor's crash
//! loop on the launcher's own `health`. Each test has its own prefix and log folder;
//! nothing here asserts a time (the waits are hang guards).

use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};
use taut::msg::{Command, DriveState, FaultKind, Health, NodeState, PlanPhase};
use taut::node::{NodeBuilder, Subscriber, TautNode};
use taut::runlog::RunLog;
use taut_tests::{run_taut, signal, spawn_taut, unique_prefix, up_args, Scratch, TautRun};

/// Real-time process sets take this lock: two 1 kHz sets on 2 cores starve each other.
fn heavy() -> MutexGuard<'static, ()> {
    static HEAVY: Mutex<()> = Mutex::new(());
    HEAVY.lock().unwrap_or_else(|e| e.into_inner())
}

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

/// Our own node on a run's prefix, reading every heartbeat.
struct Watch {
    _node: TautNode,
    health: Subscriber<Health>,
    beats: BTreeMap<String, Health>,
}

impl Watch {
    fn open(prefix: &str) -> Result<Self, String> {
        let node = NodeBuilder::new("launcher-test")
            .prefix(prefix)
            .handle_signals(false)
            .create()
            .map_err(|e| e.to_string())?;
        let health = node
            .subscriber_with_buffer(&taut::topics::HEALTH, 64)
            .map_err(|e| e.to_string())?;
        Ok(Self {
            _node: node,
            health,
            beats: BTreeMap::new(),
        })
    }

    /// Reads beats until `pred` holds (hang guard `limit`).
    fn until(
        &mut self,
        what: &str,
        limit: Duration,
        pred: impl Fn(&BTreeMap<String, Health>) -> bool,
    ) -> Result<(), String> {
        let t0 = Instant::now();
        loop {
            while let Ok(Some(h)) = self.health.receive() {
                self.beats.insert(h.name_str(), h);
            }
            if pred(&self.beats) {
                return Ok(());
            }
            if t0.elapsed() > limit {
                let states: Vec<_> = self.beats.iter().map(|(n, h)| (n, h.state)).collect();
                return Err(format!("no {what} within {limit:?}; beats {states:?}"));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits until the sim runs armed (the set moves).
    fn armed(&mut self) -> Result<(), String> {
        self.until("Arm", Duration::from_secs(60), |b| {
            b.get("sim").map(|h| h.state()) == Some(Ok(NodeState::Running))
        })
    }

    fn pid(&self, node: &str) -> Result<u32, String> {
        self.beats
            .get(node)
            .map(|h| h.pid)
            .ok_or(format!("no beat from `{node}`"))
    }
}

fn log(path: &Path) -> Result<RunLog, String> {
    RunLog::read(path).map_err(|e| format!("{}: {e}", path.display()))
}

/// The log of a run stopped in order: complete, the planner reported Stopped, the last
/// drive command is not Armed.
fn assert_stopped_in_order(log_path: &Path) -> Result<(), String> {
    let data = log(log_path)?;
    assert!(
        data.is_complete(),
        "the log is not complete: {:?}",
        data.unfinished
    );
    let stopped = data
        .samples(&taut::topics::REFERENCE)
        .iter()
        .any(|m| m.sample.phase() == Ok(PlanPhase::Stopped));
    assert!(stopped, "the planner never reported Stopped");
    let last = data
        .samples(&taut::topics::DRIVE_COMMAND)
        .last()
        .map(|m| m.sample.state());
    assert!(
        matches!(last, Some(Ok(s)) if s != DriveState::Armed),
        "drives left armed: {last:?}"
    );
    Ok(())
}

fn shipped_launch() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../launch/sim.toml")
}

/// Contract (FAULTS 7, issue 6): `taut stop --prefix P` asks the `taut up` running on
/// P, through its request channel, for the same ordered stop as Ctrl-C, and returns
/// once the stop is done: `taut stop` exits 0 and says so; `taut up` exits 0, ended by
/// `taut stop`, with a complete summary, and its log is complete, with the planner
/// Stopped and the drives not armed at the end. `--json` gives one object.
/// A regression: a request nobody answers, a stop that is not ordered, a summary or a
/// log cut short, or `taut stop` returning before the log is complete.
#[test]
fn taut_stop_stops_a_running_up_in_order_with_a_complete_summary_and_log() -> Result<(), String> {
    let _g = heavy();
    let dir = Scratch::new("launcher-stop")?;
    let prefix = unique_prefix("stop");
    let log_path = dir.path("run.mcap");
    let mut watch = Watch::open(&prefix)?;
    let launch = lenient_launch(&dir, "launch.toml", "")?;
    let up = spawn_taut(
        &up_args(&prefix, &log_path, &["--duration", "60", &launch]),
        &dir.dir,
    )?;
    watch.armed()?;
    std::thread::sleep(Duration::from_millis(500));
    let stop = run_taut(&s(&["stop", "--prefix", &prefix, "--json"]), &dir.dir)?;
    assert!(stop.status.success(), "{stop}");
    let answer = stop.json()?;
    assert_eq!(answer["status"], "done", "{stop}");
    assert_eq!(answer["exit_code"], 0, "{stop}");
    let text = answer["answer"].as_str().unwrap_or_default();
    assert!(
        text.contains("stopped in order after `taut stop`"),
        "{stop}"
    );
    // When `taut stop` returns, the log is complete: read it before `taut up` is reaped.
    assert_stopped_in_order(&log_path)?;
    let up = up.finish()?;
    assert!(up.status.success(), "{up}");
    let v = up.json()?;
    assert_eq!(v["ended_by"], "taut-stop", "{up}");
    assert_eq!(v["failures"].as_array().map(Vec::len), Some(0), "{up}");
    assert_eq!(v["fault"], Value::Null);
    assert!(v["rmse_mm"].is_object(), "no summary: {up}");
    assert!(
        up.stderr.contains("`taut stop` (pid"),
        "the launcher did not say who stopped it:\n{up}"
    );
    Ok(())
}

/// Contract: `taut stop` on a prefix where no `taut up` runs says so and exits non-zero
/// at once (no wait for an answer that cannot come); so does a prefix whose `taut up`
/// was killed with `kill -9` (its dead request server is cleaned, not waited on).
/// A regression: a `taut stop` that hangs, or that claims to have stopped something.
#[test]
fn taut_stop_without_a_running_up_says_so_and_fails() -> Result<(), String> {
    let dir = Scratch::new("launcher-nostop")?;
    let prefix = unique_prefix("nostop");
    let r = run_taut(&s(&["stop", "--prefix", &prefix]), &dir.dir)?;
    assert!(!r.status.success(), "{r}");
    let want = format!("no `taut up` is running on prefix `{prefix}`");
    assert!(r.stderr.contains(&want), "{r}");
    assert!(r.stdout.is_empty(), "{r}");
    Ok(())
}

/// Contract (FAULTS 4 with the request channel): after `kill -9` of `taut up`, its
/// request server is gone with it: `taut stop` on the prefix says no `taut up` is
/// running and exits non-zero, instead of waiting for a dead launcher's answer.
#[test]
fn taut_stop_after_the_launcher_was_killed_says_none_is_running() -> Result<(), String> {
    let _g = heavy();
    let dir = Scratch::new("launcher-killed")?;
    let prefix = unique_prefix("killed");
    let mut watch = Watch::open(&prefix)?;
    let mut up = spawn_taut(
        &up_args(&prefix, &dir.path("run.mcap"), &["--duration", "60"]),
        &dir.dir,
    )?;
    watch.armed()?;
    let pid = up.id().ok_or("no pid")?;
    signal(pid, libc::SIGKILL);
    let t0 = Instant::now();
    while up.running() && t0.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let r = run_taut(&s(&["stop", "--prefix", &prefix]), &dir.dir)?;
    assert!(!r.status.success(), "{r}");
    assert!(
        r.stderr.contains("no `taut up` is running on prefix"),
        "{r}"
    );
    Ok(())
}

/// The shipped launch file with a lenient drive watchdog (1 s instead of 50 ms) and
/// `extra` appended. For tests about something else than the drive watchdog: on a
/// loaded 2-core machine a 50 ms scheduling stall would latch a drive fault and end
/// the run before the class under test shows (that fault has its own test below).
fn lenient_launch(dir: &Scratch, name: &str, extra: &str) -> Result<String, String> {
    let text = std::fs::read_to_string(shipped_launch()).map_err(|e| e.to_string())?;
    let blocks: Vec<String> = text
        .split("[[process]]")
        .map(|b| {
            if b.contains("name = \"driveio\"\n") {
                b.replacen(
                    "\"{lockstep}\"]",
                    "\"{lockstep}\", \"--watchdog-periods\", \"1000\"]",
                    1,
                )
            } else {
                b.to_string()
            }
        })
        .collect();
    let body = blocks.join("[[process]]");
    if !body.contains("--watchdog-periods") {
        return Err("no driveio args in the shipped launch file".into());
    }
    let p = dir.path(name);
    std::fs::write(&p, format!("{body}\n{extra}")).map_err(|e| e.to_string())?;
    Ok(p.display().to_string())
}

fn fixture(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/faults")
        .join(name)
        .display()
        .to_string()
}

/// Runs a real-time `taut up` and freezes tension for ~300 ms (SIGSTOP, then SIGCONT)
/// once it is armed; returns the run.
fn run_with_frozen_tension(tag: &str) -> Result<(Scratch, TautRun), String> {
    let dir = Scratch::new(tag)?;
    let prefix = unique_prefix(tag);
    let mut watch = Watch::open(&prefix)?;
    let args = up_args(&prefix, &dir.path("run.mcap"), &["--duration", "20"]);
    let up = spawn_taut(&args, &dir.dir)?;
    watch.armed()?;
    std::thread::sleep(Duration::from_millis(1000));
    let pid = watch.pid("tension")?;
    signal(pid, libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(300));
    signal(pid, libc::SIGCONT);
    Ok((dir, up.finish()?))
}

/// Contract (FAULTS 21, FAULTS 5): tension frozen for ~300 ms in a real-time run makes
/// driveio's watchdog latch; the launcher sees the latched fault on `health`, relays it,
/// lets the controlled stop settle and ends the run long before `--duration`: `taut up`
/// exits non-zero, ended by the fault, the summary's first failure and its `fault`
/// name driveio, and the log is complete with the drives not armed at the end.
/// A regression: a faulted run that carries on and exits 0 (issue 7's first report).
#[test]
fn frozen_tension_latches_the_drive_watchdog_and_the_run_ends_non_zero() -> Result<(), String> {
    let _g = heavy();
    let (dir, up) = run_with_frozen_tension("frozen")?;
    assert!(!up.status.success(), "a faulted run exited 0:\n{up}");
    let v = up.json()?;
    assert_eq!(v["ended_by"], "fault", "{up}");
    assert_eq!(v["fault"]["node"], "driveio", "{up}");
    let first = v["failures"][0].as_str().unwrap_or_default();
    assert!(first.contains("`driveio` latched a fault"), "{up}");
    assert!(up.stderr.contains("taut up: FAULT: `driveio`"), "{up}");
    assert!(v["rmse_mm"].is_object(), "no summary: {up}");
    let data = log(&dir.path("run.mcap"))?;
    assert!(data.is_complete(), "{:?}", data.unfinished);
    let relayed = data
        .samples(&taut::topics::SYSTEM_COMMAND)
        .iter()
        .any(|m| m.sample.command() == Ok(Command::Fault));
    assert!(relayed, "the fault was not relayed on system/command");
    Ok(())
}

/// Contract (issue 7 §1): the summary of the frozen-tension run names the drive
/// watchdog and says why ("no setpoint for N ms"): driveio's beat carries the kind of
/// its latched fault (the stage runtime beats every node's latched fault at once).
#[test]
fn frozen_tension_summary_names_the_drive_watchdog() -> Result<(), String> {
    let _g = heavy();
    let (_dir, up) = run_with_frozen_tension("frozenkind")?;
    assert!(!up.status.success(), "{up}");
    let v = up.json()?;
    assert_eq!(v["fault"]["kind"], "drive-watchdog", "{up}");
    let first = v["failures"][0].as_str().unwrap_or_default();
    assert!(
        first.contains("drive watchdog: no setpoint for"),
        "{first}\n{up}"
    );
    Ok(())
}

/// Contract (FAULTS 6, 21): a process that crashes again and again is given up after
/// its budget; the launcher latches a crash-loop fault on its own `health` (so the log
/// has it, with the number of restarts), relays it, and the run ends non-zero with the
/// first failure naming the process, the budget and the crash loop.
/// A regression: a crash loop that only shows in stderr, not in the log; a zero exit.
#[test]
fn a_crash_loop_is_a_launcher_fault_in_the_log_and_fails_the_run() -> Result<(), String> {
    let _g = heavy();
    let dir = Scratch::new("launcher-crash")?;
    let prefix = unique_prefix("crash");
    let extra = format!(
        "[[process]]\nname = \"crasher\"\nbinary = \"/bin/sh\"\nargs = [\"{}\", \"5\"]\n\
         restart = \"always\"\nrestart_args = [\"--again\"]\nmax_restarts = 2\n\
         backoff_s = 0.1\nwait_ready = false\n",
        fixture("crash-loop.sh")
    );
    let launch = lenient_launch(&dir, "launch.toml", &extra)?;
    let mut args = up_args(&prefix, &dir.path("run.mcap"), &["--duration", "30"]);
    args.push(launch);
    let up = run_taut(&args, &dir.dir)?;
    assert!(!up.status.success(), "{up}");
    let v = up.json()?;
    assert_eq!(v["fault"]["node"], "launcher", "{up}");
    assert_eq!(v["fault"]["kind"], "crash-loop", "{up}");
    let first = v["failures"][0].as_str().unwrap_or_default();
    for want in ["crash loop", "`crasher`", "restart budget of 2"] {
        assert!(first.contains(want), "`{want}` not in {first}\n{up}");
    }
    let data = log(&dir.path("run.mcap"))?;
    let beat = data
        .samples(&taut::topics::HEALTH)
        .iter()
        .find(|m| m.sample.name_str() == "launcher")
        .ok_or("no launcher beat in the log")?;
    assert_eq!(beat.sample.fault(), Ok(FaultKind::CrashLoop));
    assert_eq!(beat.sample.fault_value, 2.0);
    Ok(())
}

/// The names in `/dev/shm` of one prefix's iceoryx2 files (`taut_<prefix>_…`).
fn shm_files(prefix: &str) -> Result<Vec<String>, String> {
    let head = format!("taut_{prefix}_");
    let dir = std::fs::read_dir("/dev/shm").map_err(|e| format!("/dev/shm: {e}"))?;
    Ok(dir
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&head))
        .collect())
}

/// Contract: a command leaves nothing of its prefix in `/dev/shm` once the last user of
/// the prefix is gone: `taut status` and `taut stop` on an unused prefix, and a short
/// `taut up`. A regression: each left its 16-byte `…node.<version>.global_mgmt` file,
/// one per prefix ever used.
#[test]
fn no_command_leaves_a_file_of_its_prefix_in_dev_shm() -> Result<(), String> {
    let dir = Scratch::new("launcher-shm")?;
    for verb in ["status", "stop"] {
        let prefix = unique_prefix(&format!("shm{verb}"));
        let r = run_taut(&s(&[verb, "--prefix", &prefix]), &dir.dir)?;
        assert!(!r.status.success(), "nothing runs on {prefix}:\n{r}");
        let left = shm_files(&prefix)?;
        assert!(left.is_empty(), "`taut {verb}` left {left:?}");
    }
    let _g = heavy();
    let prefix = unique_prefix("shmup");
    let r = run_taut(
        &up_args(&prefix, &dir.path("run.mcap"), &["--duration", "1"]),
        &dir.dir,
    )?;
    assert!(r.status.success(), "{r}");
    let left = shm_files(&prefix)?;
    assert!(left.is_empty(), "`taut up` left {left:?}");
    Ok(())
}

/// Contract: the tidying never touches a prefix that is still in use: `taut status` on a
/// prefix where another node is alive leaves that node's files, and they go when it
/// does. A regression: removing another live set's management file under it.
#[test]
fn a_prefix_in_use_keeps_its_files_until_its_last_node_is_gone() -> Result<(), String> {
    let dir = Scratch::new("launcher-shm-live")?;
    let prefix = unique_prefix("shmlive");
    let node = NodeBuilder::new("shm-test")
        .prefix(&prefix)
        .handle_signals(false)
        .create()
        .map_err(|e| e.to_string())?;
    let before = shm_files(&prefix)?;
    assert!(
        before.iter().any(|n| n.ends_with(".global_mgmt")),
        "a live node has its management file: {before:?}"
    );
    let r = run_taut(&s(&["status", "--prefix", &prefix]), &dir.dir)?;
    assert!(!r.status.success(), "no `taut up` runs on {prefix}:\n{r}");
    let during = shm_files(&prefix)?;
    assert!(
        before.iter().all(|n| during.contains(n)),
        "`taut status` removed a live node's files: before {before:?}, after {during:?}"
    );
    drop(node);
    let left = shm_files(&prefix)?;
    assert!(left.is_empty(), "the last node gone, left {left:?}");
    Ok(())
}
