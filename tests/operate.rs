//! Operating a running set (`taut up --idle`, `taut go`, `taut hold`, `taut arm`,
//! `docs/operate.md`) with real processes at 1 kHz in real time, checked from the MCAP
//! log as well as from what the commands answer. Nothing here asserts a time: the
//! waits are hang guards.

use std::time::{Duration, Instant};

use taut::msg::{
    ControllerMode, DriveState, GoalKind, NodeState, PlanPhase, PlannerGoal, TensionStatus,
};
use taut::runlog::RunLog;
use taut::topics;
use taut_tests::{launch_file, run_taut, run_to_end, signal, Live, Scratch, TautRun};

/// A reference at rest moves by at most this between two ticks, m (none at all: the
/// planner publishes the same point).
const STILL_M: f64 = 1e-12;
/// The platform "stays put" while nothing is commanded when its true position stays
/// within this of where it was, m: 1 mm is 5 times the camera's noise that the law
/// reacts to, and a tenth of the smallest path the tests run.
const PUT_M: f64 = 1e-3;

/// From tension's open-loop gravity hold back to the law, the platform settles by at
/// most this, m: the law holds a 5 % heavier payload about 1.1 mm below its reference
/// (0.49 N over SMC-HT's K·Λ = 450 N/m), so the handover moves it by that, plus the
/// camera noise; pulling it back to where the fault stopped it would be tens of mm.
const SETTLE_M: f64 = 2.5e-3;

fn sleep_s(s: f64) {
    std::thread::sleep(Duration::from_secs_f64(s));
}

/// `taut ARGS --prefix P` in the run's folder.
fn taut(live: &Live, args: &[&str]) -> Result<TautRun, String> {
    let mut v: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    v.extend(["--prefix".to_string(), live.prefix.to_string()]);
    run_taut(&v, live.dir)
}

/// `taut ARGS`, which must succeed.
fn ok(live: &Live, args: &[&str]) -> Result<TautRun, String> {
    let r = taut(live, args)?;
    match r.status.success() {
        true => Ok(r),
        false => Err(format!("expected success:\n{r}")),
    }
}

/// `taut ARGS`, which must be refused (non-zero) with every one of `says` in its answer.
fn refused(live: &Live, args: &[&str], says: &[&str]) -> Result<(), String> {
    let r = taut(live, args)?;
    match !r.status.success() && says.iter().all(|w| r.stdout.contains(w)) {
        true => Ok(()),
        false => Err(format!("expected a refusal saying {says:?}:\n{r}")),
    }
}

/// `taut arm` until it is carried out (it is refused while the cause is there); the
/// refusals seen before.
fn arm_when_possible(live: &Live, guard_s: f64) -> Result<Vec<String>, String> {
    let t0 = Instant::now();
    let mut refused = Vec::new();
    loop {
        let r = taut(live, &["arm"])?;
        if r.status.success() {
            return Ok(refused);
        }
        refused.push(r.stdout.clone());
        if t0.elapsed().as_secs_f64() > guard_s {
            return Err(format!("`taut arm` still refused after {guard_s} s:\n{r}"));
        }
        sleep_s(0.2);
    }
}

fn goals(log: &RunLog) -> Vec<PlannerGoal> {
    log.samples(&topics::PLANNER_GOAL)
        .iter()
        .map(|g| g.sample)
        .collect()
}

fn goal_ticks(log: &RunLog, kind: GoalKind) -> Vec<u64> {
    goals(log)
        .iter()
        .filter(|g| g.kind() == Ok(kind))
        .map(|g| g.at_tick)
        .collect()
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

/// The reference does not move over ticks `from..to` (every step ≤ [`STILL_M`], at rest).
fn reference_still(log: &RunLog, from: u64, to: u64) -> Result<(), String> {
    let refs: Vec<_> = log
        .samples(&topics::REFERENCE)
        .iter()
        .map(|r| r.sample)
        .filter(|r| (from..to).contains(&r.header.tick))
        .collect();
    if refs.len() < 10 {
        return Err(format!("only {} references in {from}..{to}", refs.len()));
    }
    for w in refs.windows(2) {
        let step = dist(&w[0].position_m, &w[1].position_m);
        if step > STILL_M || w[1].velocity_mps != [0.0; 3] {
            return Err(format!(
                "the reference moved at tick {}: step {step} m, velocity {:?}",
                w[1].header.tick, w[1].velocity_mps
            ));
        }
    }
    Ok(())
}

/// The largest distance of the true platform from its position at `from`, over
/// `from..to`, m.
fn platform_excursion(log: &RunLog, from: u64, to: u64) -> Result<f64, String> {
    let truth: Vec<_> = log
        .samples(&topics::SIM_TRUTH)
        .iter()
        .map(|t| t.sample)
        .filter(|t| (from..to).contains(&t.header.tick))
        .collect();
    let first = truth.first().ok_or(format!("no truth in {from}..{to}"))?;
    Ok(truth
        .iter()
        .map(|t| dist(&t.position_m, &first.position_m))
        .fold(0.0, f64::max))
}

/// The first tick of the log's references (the Arm's tick or just before).
fn first_armed_tick(log: &RunLog) -> Result<u64, String> {
    log.samples(&topics::REFERENCE)
        .iter()
        .find(|r| r.sample.phase() != Ok(PlanPhase::Waiting))
        .map(|r| r.sample.header.tick)
        .ok_or_else(|| "the planner never left Waiting".to_string())
}

/// Guarantee: the lab's working day. `taut up --idle` arms and holds: until the first
/// `taut go` the reference does not move and the platform stays put; a waypoint file
/// with a bad number is refused at once naming the file and the key, `taut arm` with
/// nothing latched changes nothing, a go while a trajectory runs is refused. `taut go FILE
/// --wait` runs a short waypoint path to its end (Finished, at rest); a second `taut
/// go`, then `taut hold`: a controlled stop (no velocity step, to rest) with the set
/// still armed (drives Armed, no fault latched); `taut stop` ends the run with exit 0.
/// A regression looks like: motion before the first go, a go that never finishes, a
/// hold that disarms or faults, or an idle run that ends on its own.
#[test]
fn the_working_day_idle_go_wait_hold_then_stop() {
    let dir = Scratch::new("operate-day").unwrap();
    let path = dir.path("short.toml");
    std::fs::write(
        &path,
        "waypoints_mm = [[0, 0, 0], [15, 0, 0]]\nspeed_mm_s = 10.0\nramp_s = 0.5\n",
    )
    .unwrap();
    let file = path.display().to_string();
    let bad = dir.path("bad.toml");
    std::fs::write(
        &bad,
        "waypoints_mm = [[0, 0, 0], [15, 0, 0]]\nspeed_mm_s = 0.0\nramp_s = 0.5\n",
    )
    .unwrap();
    let bad = bad.display().to_string();
    let end = run_to_end("op1", &["--idle"], |live| {
        live.obs.armed_pid("planner")?;
        sleep_s(1.5);
        refused(live, &["go", &bad], &["bad.toml", "speed_mm_s"])?;
        let r = ok(live, &["arm"])?;
        if !r.stdout.contains("nothing changed") {
            return Err(format!("`taut arm` with nothing latched:\n{r}"));
        }
        let st = ok(live, &["status", "--json"])?.json()?;
        if st["plan"]["at_rest"] != true || st["armed"] != true {
            return Err(format!("idle set not armed at rest: {st}"));
        }
        ok(live, &["go", &file, "--wait"])?;
        ok(live, &["go", "--trajectory", "spiral-sim"])?;
        // Past the approach back to the spiral's start (2 s), into the spiral.
        sleep_s(3.0);
        refused(live, &["go", "triangle"], &["`taut hold` stops it"])?;
        ok(live, &["hold"])?;
        let st = ok(live, &["status", "--json"])?.json()?;
        if st["plan"]["phase"] != "stopped" || st["plan"]["fault_latched"] != false {
            return Err(format!("after the hold: {st}"));
        }
        ok(live, &["stop"]).map(|_| ())
    })
    .unwrap();
    end.succeeded().unwrap();
    let log = end.log().unwrap();
    let go = goal_ticks(log, GoalKind::Go);
    let hold = goal_ticks(log, GoalKind::Hold);
    assert_eq!((go.len(), hold.len()), (2, 1), "{:?}", goals(log));
    let armed = first_armed_tick(log).unwrap();
    reference_still(log, armed, go[0]).unwrap();
    let sat = platform_excursion(log, armed + 200, go[0]).unwrap();
    eprintln!(
        "idle: the platform moved at most {:.3} mm before the first go",
        sat * 1e3
    );
    assert!(
        sat <= PUT_M,
        "the platform moved {sat} m before the first go"
    );
    let refs: Vec<_> = log
        .samples(&topics::REFERENCE)
        .iter()
        .map(|r| r.sample)
        .collect();
    let finished = refs
        .iter()
        .filter(|r| (go[0]..go[1]).contains(&r.header.tick))
        .any(|r| r.phase() == Ok(PlanPhase::Finished) && r.velocity_mps == [0.0; 3]);
    assert!(
        finished,
        "the first go never finished at rest before the second"
    );
    let moved = refs
        .iter()
        .filter(|r| (go[0]..go[1]).contains(&r.header.tick))
        .map(|r| dist(&r.position_m, &refs[0].position_m))
        .fold(0.0, f64::max);
    assert!(
        moved > 0.012,
        "the short path moved the reference only {moved} m"
    );
    // The summary covers both trajectories: the Running time of the first go (from its
    // start to its last Running reference) and the part of the second before the hold.
    let first_running = refs
        .iter()
        .filter(|r| (go[0]..go[1]).contains(&r.header.tick))
        .filter(|r| r.phase() == Ok(PlanPhase::Running))
        .map(|r| r.t_traj_s)
        .fold(0.0, f64::max);
    let covered = end.json["duration_s"].as_f64().unwrap_or(0.0);
    assert!(
        covered > first_running + 0.05,
        "the summary's {covered} s does not cover the second go beyond the first's {first_running} s"
    );
    let after_hold: Vec<_> = refs.iter().filter(|r| r.header.tick >= hold[0]).collect();
    assert!(after_hold
        .iter()
        .all(|r| r.phase() == Ok(PlanPhase::Stopped)));
    let speed = |r: &taut::msg::Reference| r.velocity_mps.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(
        speed(after_hold[0]) > 0.001,
        "the hold came when nothing moved"
    );
    for w in after_hold.windows(2) {
        assert!(
            (speed(w[1]) - speed(w[0])).abs() < 0.01,
            "velocity step at tick {}",
            w[1].header.tick
        );
    }
    assert!(
        after_hold.iter().any(|r| speed(r) == 0.0),
        "never at rest after the hold"
    );
    for h in log.samples(&topics::HEALTH) {
        assert_eq!(
            h.sample.latched_fault(),
            None,
            "{}: {:?}",
            h.sample.name_str(),
            h.sample
        );
    }
    // Every drive command from the first go until the Stop was sent is Armed (the
    // ordered stop makes them Safe at its end).
    let stop_sent = log
        .samples(&topics::SYSTEM_COMMAND)
        .iter()
        .find(|c| c.sample.command() == Ok(taut::msg::Command::Stop))
        .map(|c| c.publish_time_ns)
        .expect("no Stop");
    let disarmed = log
        .samples(&topics::DRIVE_COMMAND)
        .iter()
        .filter(|c| c.sample.header.tick >= go[0] && c.publish_time_ns < stop_sent)
        .find(|c| c.sample.state() != Ok(DriveState::Armed))
        .map(|c| (c.sample.header.tick, c.sample.state()));
    assert_eq!(disarmed, None, "the drives left Armed before the stop");
}

/// Guarantee: after lost tracking in an idle run the set holds and waits: `taut arm` is
/// refused while the camera still reports the body lost (nothing changes), is carried out
/// once tracking is back, and `taut go hold` then holds where the platform is. Nothing
/// is commanded from the fault to the arm (the reference stays put; the platform sags
/// only as far as tension's open-loop gravity hold lets it), and nothing moves from the
/// arm to after the go (the re-arm holds where the platform is, the go holds there),
/// and the run ends on `taut stop` with exit 0. A regression:
/// an arm accepted while blind, motion resuming by itself at the arm or when frames
/// return, or an idle run ended by the fault.
#[test]
fn lost_tracking_then_arm_then_go_hold_holds_and_nothing_moves_before_the_arm() {
    let dir = Scratch::new("operate-lost-launch").unwrap();
    let sim_args = "[\"--robot\", \"{robot}\", \"--rate\", \"{rate}\", \"{lockstep}\", \
                    \"--lose-tracking-at\", \"2.0\", \"--lose-tracking-for\", \"2.0\"]";
    let launch = launch_file(&dir.dir, &[("sim", "args", sim_args)], "").unwrap();
    let mut refusals = Vec::new();
    let end = run_to_end("op2", &[&launch, "--idle"], |live| {
        live.obs.armed_pid("mocap")?;
        live.obs
            .wait_for("mocap's lost tracking", Duration::from_secs(20), |o| {
                o.state("mocap") == Some(NodeState::Fault)
            })?;
        refusals = arm_when_possible(live, 20.0)?;
        sleep_s(1.0);
        ok(live, &["go", "hold"])?;
        sleep_s(1.0);
        ok(live, &["stop"]).map(|_| ())
    })
    .unwrap();
    end.succeeded().unwrap();
    assert!(
        refusals.iter().any(|r| r.contains("tracking is not back")),
        "`taut arm` was never refused while tracking was lost: {refusals:?}"
    );
    let cleared = end.json["faults_cleared"].as_array().map_or(0, Vec::len);
    assert_eq!(
        cleared, 1,
        "the summary lists {cleared} cleared faults: {}",
        end.json
    );
    let log = end.log().unwrap();
    let arm_tick = log
        .samples(&topics::SYSTEM_COMMAND)
        .iter()
        .filter(|c| c.sample.command() == Ok(taut::msg::Command::Arm))
        .map(|c| c.sample.at_tick)
        .nth(1)
        .expect("no second Arm in the log");
    let go = goal_ticks(log, GoalKind::Go);
    assert_eq!(go.len(), 1);
    let fault_tick = log
        .samples(&topics::HEALTH)
        .iter()
        .find(|h| h.sample.name_str() == "mocap" && h.sample.latched_fault().is_some())
        .map(|h| h.sample.fault_tick)
        .expect("mocap never latched");
    assert!(fault_tick < arm_tick && arm_tick < go[0]);
    let armed = first_armed_tick(log).unwrap();
    // Held until the re-arm; then held where the platform is (it sagged under the
    // open-loop gravity hold), through the go.
    reference_still(log, armed, arm_tick).unwrap();
    reference_still(log, arm_tick, go[0] + 900).unwrap();
    let sag = platform_excursion(log, fault_tick, arm_tick).unwrap();
    let moved = platform_excursion(log, arm_tick, go[0] + 900).unwrap();
    eprintln!(
        "lost: the platform sagged {:.3} mm under the gravity hold, then moved at most {:.3} mm from the arm to after the go",
        sag * 1e3,
        moved * 1e3
    );
    assert!(
        moved <= SETTLE_M,
        "the platform moved {moved} m after the arm"
    );
    let holds_after_arm = log
        .samples(&topics::TENSION)
        .iter()
        .filter(|t| t.sample.header.tick > arm_tick + 50)
        .filter(|t| t.sample.status() == Ok(TensionStatus::Hold))
        .count();
    eprintln!("lost: {holds_after_arm} held setpoints after the arm");
    let followed = log
        .samples(&topics::TENSION)
        .iter()
        .any(|t| t.sample.header.tick > arm_tick && t.sample.status() != Ok(TensionStatus::Hold));
    assert!(
        followed,
        "tension never followed the controller again after the arm"
    );
}

/// Guarantee: `kill -9` of the new controller right after `taut swap controller --law
/// pid` in an idle run: tension holds gravity within 3 ticks of the last command it
/// followed, the run waits (the fault does not end it), the supervisor brings the
/// controller back in standby; `taut arm` makes the live controller (the restarted one,
/// slot b: the old one is retired) the active one, and `taut go` resumes motion: Active
/// commands of the restarted controller, followed by tension, then a moving reference.
/// A regression: no hold, an arm that activates the retired slot or none, or no motion.
#[test]
fn killed_controller_after_a_swap_holds_then_arm_and_go_resume_motion() {
    let mut new_pid = 0;
    let end = run_to_end("op3", &["--idle"], |live| {
        live.obs.armed_pid("controller-a")?;
        ok(live, &["go", "spiral-sim"])?;
        sleep_s(1.0);
        let swap = ok(live, &["swap", "controller", "--law", "pid", "--json"])?.json()?;
        new_pid = swap["new"]["pid"]
            .as_u64()
            .ok_or(format!("no new pid: {swap}"))? as u32;
        signal(new_pid, libc::SIGKILL);
        live.obs
            .wait_for("the restart", Duration::from_secs(20), |o| {
                o.pid("controller-b").is_some_and(|p| p != new_pid)
                    && o.state("controller-b") == Some(NodeState::Holding)
            })?;
        sleep_s(0.5);
        arm_when_possible(live, 20.0)?;
        ok(live, &["go", "spiral-sim"])?;
        sleep_s(3.0);
        ok(live, &["stop"]).map(|_| ())
    })
    .unwrap();
    end.succeeded().unwrap();
    let log = end.log().unwrap();
    let b = log.samples(&topics::WRENCH_B);
    let killed_id = b
        .iter()
        .find(|c| c.sample.mode() == Ok(ControllerMode::Active))
        .map(|c| c.sample.controller_id)
        .expect("slot b never drove");
    let tension = log.samples(&topics::TENSION);
    let last_followed = tension
        .iter()
        .filter(|t| t.sample.controller_id == killed_id)
        .map(|t| t.sample.header.tick)
        .max()
        .expect("tension never followed the new controller");
    let first_hold = tension
        .iter()
        .find(|t| {
            t.sample.header.tick > last_followed && t.sample.status() == Ok(TensionStatus::Hold)
        })
        .map(|t| t.sample.header.tick)
        .expect("no hold after the kill");
    eprintln!("kill: last followed {last_followed}, first hold {first_hold}");
    assert!(
        first_hold <= last_followed + 3,
        "hold at {first_hold}, last {last_followed}"
    );
    let arms: Vec<u64> = log
        .samples(&topics::SYSTEM_COMMAND)
        .iter()
        .filter(|c| c.sample.command() == Ok(taut::msg::Command::Arm))
        .map(|c| c.sample.at_tick)
        .collect();
    assert_eq!(arms.len(), 2, "{arms:?}");
    let rearm = log
        .samples(&topics::SYSTEM_COMMAND)
        .iter()
        .find(|c| c.sample.command() == Ok(taut::msg::Command::Arm) && c.sample.at_tick == arms[1])
        .map(|c| c.sample.active_slot());
    assert_eq!(
        rearm,
        Some(Ok(taut::msg::Slot::B)),
        "the re-arm chose the wrong slot"
    );
    let go = goal_ticks(log, GoalKind::Go);
    assert_eq!(go.len(), 2);
    assert!(arms[1] < go[1]);
    let restarted_active: Vec<_> = b
        .iter()
        .filter(|c| {
            c.sample.controller_id != killed_id && c.sample.mode() == Ok(ControllerMode::Active)
        })
        .collect();
    let first_active = restarted_active.first().map(|c| c.sample.header.tick);
    assert!(
        first_active.is_some_and(|k| k >= arms[1]),
        "the restarted controller was Active at {first_active:?}, re-arm at {}",
        arms[1]
    );
    let restarted_id = restarted_active[0].sample.controller_id;
    let followed_after_go = tension
        .iter()
        .filter(|t| t.sample.header.tick > go[1] && t.sample.controller_id == restarted_id)
        .count();
    assert!(
        followed_after_go > 1000,
        "tension followed the restarted controller {followed_after_go} ticks after the go"
    );
    reference_still(log, arms[1], go[1]).unwrap_or_else(|e| panic!("before the go: {e}"));
    let moving = log
        .samples(&topics::REFERENCE)
        .iter()
        .any(|r| r.sample.header.tick > go[1] && r.sample.velocity_mps != [0.0; 3]);
    assert!(moving, "no motion after the go");
    let moved = platform_excursion(log, go[1], u64::MAX).unwrap();
    assert!(
        moved > 0.005,
        "the platform moved only {moved} m after the go"
    );
}
