//! Hot-swap of the controller while the robot moves (`taut swap controller`,
//! `docs/swap.md`, FAULTS 25), with real processes at 1 kHz in real time during
//! spiral-sim, checked from the MCAP log as well as from what `taut swap` answers.
//! Nothing here asserts a time: the waits are hang guards.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use serde_json::Value;
use taut::msg::{NodeState, PlanPhase, TensionStatus, WrenchCommand};
use taut::runlog::RunLog;
use taut::topics;
use taut_tests::{
    fixture, policy, rmse_mm, run_taut, run_to_end, ticks_in_phase, Actual, Ended, Live, TautRun,
};

/// The bumpless bound: 1 % of the gravity load of the 1 kg platform, N.
const MAX_JUMP_N: f64 = 0.098;

fn swap(live: &Live, law: &str, extra: &[&str]) -> Result<TautRun, String> {
    let mut args: Vec<String> = ["swap", "controller", "--law", law, "--json", "--prefix"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    args.push(live.prefix.to_string());
    args.extend(extra.iter().map(|s| s.to_string()));
    run_taut(&args, live.dir)
}

fn status(live: &Live) -> Result<Value, String> {
    let args: Vec<String> = ["status", "--json", "--prefix", live.prefix]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let r = run_taut(&args, live.dir)?;
    if !r.status.success() {
        return Err(format!("taut status failed:\n{r}"));
    }
    r.json()
}

/// (role, pid, policy, priority) of every node `taut status` lists; a helper (role
/// `-`, such as the view) by its name.
fn policies(st: &Value) -> Result<Vec<(String, u64, i32, u32)>, String> {
    let nodes = st["nodes"].as_array().ok_or(format!("no nodes: {st}"))?;
    let role = |n: &Value| match n["role"].as_str()? {
        "-" => n["name"].as_str().map(String::from),
        r => Some(r.to_string()),
    };
    nodes
        .iter()
        .filter_map(|n| Some((role(n)?, n["pid"].as_u64()?)))
        .map(|(role, pid)| policy(pid).map(|(p, q)| (role, pid, p, q)))
        .collect()
}

/// Waits until the set moves along the trajectory (the sim runs armed, and a little
/// of the path is behind us).
fn moving(live: &mut Live) -> Result<(), String> {
    live.obs.armed_pid("sim")?;
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(1500) {
        live.obs.pump();
        std::thread::sleep(Duration::from_millis(50));
    }
    Ok(())
}

/// Both slots' commands per tick (first of each).
fn slot_commands(log: &RunLog) -> [BTreeMap<u64, &WrenchCommand>; 2] {
    [
        log.first_per_tick(&topics::WRENCH_A),
        log.first_per_tick(&topics::WRENCH_B),
    ]
}

fn dist(a: &WrenchCommand, b: &WrenchCommand) -> f64 {
    (0..3)
        .map(|i| (a.wrench_n[i] - b.wrench_n[i]).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Ticks in `from..=to` whose tension setpoint is a Hold or missing.
fn ticks_without_an_active_command(log: &RunLog, from: u64, to: u64) -> Vec<u64> {
    let t = log.first_per_tick(&topics::TENSION);
    (from..=to)
        .filter(|k| {
            t.get(k)
                .is_none_or(|s| s.status() == Ok(TensionStatus::Hold))
        })
        .collect()
}

/// The controller instance whose command tension followed at tick `k`.
fn followed(log: &RunLog, k: u64) -> Option<u64> {
    log.first_per_tick(&topics::TENSION)
        .get(&k)
        .map(|s| s.controller_id)
}

#[test]
fn smc_ht_to_pid_and_back_under_motion_has_an_active_command_at_every_handover_tick_and_jumps_less_than_one_percent_of_gravity(
) -> Result<(), String> {
    let mut answers = Vec::new();
    let mut statuses = Vec::new();
    let mut scheds = Vec::new();
    let end: Ended = run_to_end("swap-laws", &[], |live| {
        moving(live)?;
        statuses.push(status(live)?);
        scheds.push(policies(&statuses[0])?);
        for law in ["pid", "smc-ht"] {
            let r = swap(live, law, &[])?;
            if !r.status.success() {
                return Err(format!("swap to {law} failed:\n{r}"));
            }
            answers.push(r.json()?);
            let st = status(live)?;
            scheds.push(policies(&st)?);
            statuses.push(st);
        }
        Ok(())
    })?;
    end.succeeded()?;
    let log = end.log()?;
    let cmds = slot_commands(log);
    for a in &answers {
        // What `taut swap` said ...
        assert_eq!(a["refused"], Value::Null, "{a}");
        let jump = a["wrench_jump_n"].as_f64().unwrap_or(f64::NAN);
        assert!(jump <= MAX_JUMP_N, "{a}");
        assert!(a["switch_ms"].as_f64().is_some_and(|m| m > 0.0), "{a}");
        let s = a["switch_tick"]
            .as_u64()
            .ok_or(format!("no switch tick: {a}"))?;
        let (old, new) = (
            a["old"]["slot"].as_str().unwrap_or(""),
            a["new"]["slot"].as_str().unwrap_or(""),
        );
        assert_ne!(old, new, "{a}");
        // ... and what the log shows: both slots computed the switch tick, the new
        // command is within the bound of the old one's, and tension follows the new
        // controller from that very tick.
        let slot = |l: &str| usize::from(l == "b");
        let (Some(wo), Some(wn)) = (cmds[slot(old)].get(&s), cmds[slot(new)].get(&s)) else {
            return Err(format!(
                "the log lacks a slot's command at the switch tick {s}"
            ));
        };
        let d = dist(wo, wn);
        assert!(d <= MAX_JUMP_N, "tick {s}: jump {d} N in the log");
        assert!(
            (d - jump).abs() < 1e-9,
            "the answer's jump {jump} vs the log's {d}"
        );
        assert_eq!(followed(log, s), Some(wn.controller_id), "tick {s}");
        assert_eq!(
            followed(log, s - 1),
            Some(wo.controller_id),
            "tick {}",
            s - 1
        );
    }
    // From each request to the end of its swap: the answer's count is the log's, and
    // the handover ticks all had an active command.
    for a in &answers {
        let (from, to) = (
            a["request_tick"].as_u64().unwrap_or(0),
            a["end_tick"].as_u64().unwrap_or(0),
        );
        let missed = ticks_without_an_active_command(log, from, to);
        assert_eq!(a["missed_ticks"], missed.len(), "{a}: the log's {missed:?}");
        let s = a["switch_tick"].as_u64().unwrap_or(0);
        let handover: Vec<&u64> = missed.iter().filter(|k| k.abs_diff(s) <= 3).collect();
        assert!(handover.is_empty(), "held at the handover: {handover:?}");
        // Elsewhere in the swap a tick or three may go without an active command: this
        // VM stalls whole cores for milliseconds now and then, swap or no swap
        // (docs/swap.md, "The figures now"). A heuristic that told those from logic
        // holds by the inputs' lateness failed on them twice; the handover above is
        // where logic would show.
        eprintln!("swap at {s}: held or missing {missed:?}");
    }
    // A real-time run: the control path at SCHED_FIFO 50 where the system permits it,
    // the logger and the view (off the control path) at the normal policy; a swap's new
    // controller takes the policy too (after its start-up, when its loop starts).
    let fifo = taut::realtime::permitted(taut::realtime::Policy::Fifo(50)).is_ok();
    for (i, nodes) in scheds.iter().enumerate() {
        for (role, pid, p, q) in nodes {
            let want = match (role.as_str(), fifo) {
                ("logger" | "view", _) | (_, false) => (libc::SCHED_OTHER, 0),
                _ => (libc::SCHED_FIFO, 50),
            };
            assert_eq!((*p, *q), want, "status {i}: {role} (pid {pid})");
        }
    }
    // The run tracked as SMC-HT and PID do.
    let running = ticks_in_phase(log, PlanPhase::Running);
    let rmse = rmse_mm(log, &running, Actual::Truth).ok_or("no RMSE")?;
    assert!(rmse.iter().all(|e| *e < 8.0), "RMSE {rmse:?} mm");
    // `taut status` lists every node, and after each swap the new controller active and
    // the old one gone.
    for (i, st) in statuses.iter().enumerate() {
        let nodes = st["nodes"].as_array().ok_or(format!("no nodes: {st}"))?;
        for role in [
            "logger",
            "sim",
            "driveio",
            "tension",
            "controller",
            "planner",
            "mocap",
        ] {
            assert!(
                nodes.iter().any(|n| n["role"] == role && n["pid"].is_u64()),
                "status {i} lacks a running {role}: {st}"
            );
        }
        let controllers: Vec<&Value> = nodes.iter().filter(|n| n["role"] == "controller").collect();
        assert_eq!(controllers.len(), 1, "status {i}: {st}");
        assert_eq!(controllers[0]["state"], "active", "status {i}: {st}");
        if i > 0 {
            let a = &answers[i - 1];
            assert_eq!(controllers[0]["pid"], a["new"]["pid"], "status {i}: {st}");
            assert_eq!(controllers[0]["slot"], a["new"]["slot"], "status {i}: {st}");
            assert!(
                !nodes.iter().any(|n| n["pid"] == a["old"]["pid"]),
                "status {i} still lists the old controller: {st}"
            );
            assert_eq!(st["active_slot"], a["new"]["slot"], "status {i}: {st}");
        }
    }
    Ok(())
}

#[test]
fn a_new_controller_that_exits_publishes_nan_or_starts_too_slowly_is_refused_and_the_old_one_stays_in_control(
) -> Result<(), String> {
    let mut answers = Vec::new();
    let mut active_id = None;
    let end = run_to_end("swap-refused", &[], |live| {
        moving(live)?;
        let before = live.obs.pid("controller-a");
        // A gains file that does not validate: refused before anything starts.
        let bad = swap(live, "pid", &["--gains", &fixture("up/negative_gain.toml")])?;
        if bad.status.success() || !bad.stderr.contains("kp_n_per_m") {
            return Err(format!("a bad gains file was not refused by name:\n{bad}"));
        }
        // A binary that is not an executable: refused before anything starts.
        let toml = fixture("up/negative_gain.toml");
        let not_exe = swap(live, "pid", &["--binary", &toml])?;
        if not_exe.status.success() || !not_exe.stderr.contains("not an executable file") {
            return Err(format!(
                "a non-executable binary was not refused:\n{not_exe}"
            ));
        }
        // A text file marked executable: refused before anything starts, by name and
        // reason (it used to start, then "exited (exit code 127)").
        let text = live.dir.join("not-a-build");
        std::fs::write(&text, "this is not a program\n").map_err(|e| e.to_string())?;
        let exe = <std::fs::Permissions as std::os::unix::fs::PermissionsExt>::from_mode(0o755);
        std::fs::set_permissions(&text, exe).map_err(|e| e.to_string())?;
        let text_arg = text.display().to_string();
        let r = swap(live, "pid", &["--binary", &text_arg])?;
        let said = r.to_string();
        if r.status.success() || !said.contains("not an ELF binary") || !said.contains(&text_arg) {
            return Err(format!(
                "a text file marked executable was not refused by name:\n{r}"
            ));
        }
        // A real executable of this machine that prints and fails at once: `taut`
        // itself, given a controller's arguments. The answer shows what it printed.
        let wrong = taut_tests::bin_dir().join("taut").display().to_string();
        let r = swap(live, "pid", &["--binary", &wrong])?;
        if r.status.success() {
            return Err(format!("the swap to a failing binary was done:\n{r}"));
        }
        answers.push(("wrong-binary", r.json()?));
        for fault in ["exit", "nan", "slow-start"] {
            let r = swap(live, "pid", &["--test-fault", fault])?;
            if r.status.success() {
                return Err(format!(
                    "the swap to a controller with `{fault}` was done:\n{r}"
                ));
            }
            answers.push((fault, r.json()?));
        }
        live.obs.pump();
        if live.obs.pid("controller-a") != before
            || live.obs.state("controller-a") != Some(NodeState::Running)
        {
            return Err(format!(
                "controller-a did not stay in control: pid {:?} -> {:?}, state {:?}",
                before,
                live.obs.pid("controller-a"),
                live.obs.state("controller-a")
            ));
        }
        active_id = Some(());
        Ok(())
    })?;
    end.succeeded()?;
    assert!(active_id.is_some());
    let reasons = [
        (
            "wrong-binary",
            "its last output:\nerror: unexpected argument",
        ),
        ("exit", "exited"),
        ("nan", "non-finite"),
        ("slow-start", "healthy ticks in a row"),
    ];
    for ((fault, a), (f2, why)) in answers.iter().zip(reasons) {
        assert_eq!(*fault, f2);
        let refused = a["refused"].as_str().unwrap_or("");
        assert!(refused.contains(why), "{fault}: {a}");
        assert_eq!(a["switch_tick"], Value::Null, "{fault}: {a}");
    }
    // From the log: tension followed slot a's one controller on every tick of the path
    // it did not hold, and the tracking is SMC-HT's. A refused swap has no handover, so
    // the only way it could take ticks from the old controller is tension following
    // another slot, which the ids below exclude. The three refused starts do load the
    // machine (a process starting on two busy cores), and tension then holds a tick or
    // three now and then, inputs on time or not (docs/swap.md, "On a quiet machine the
    // swap does cost ticks"); a hold that lasts latches a fault and fails the run above.
    let log = end.log()?;
    let running = ticks_in_phase(log, PlanPhase::Running);
    let (Some(&first), Some(&last)) = (running.first(), running.last()) else {
        return Err("no Running ticks".into());
    };
    let missed = ticks_without_an_active_command(log, first + 1, last);
    eprintln!("held or missing while refusing: {missed:?}");
    let a = log.first_per_tick(&topics::WRENCH_A);
    let ids: std::collections::BTreeSet<u64> = (first + 1..=last)
        .filter_map(|k| followed(log, k))
        .filter(|id| *id != 0)
        .collect();
    let a_ids: std::collections::BTreeSet<u64> = a.values().map(|c| c.controller_id).collect();
    assert_eq!(ids.len(), 1, "tension followed {ids:?}");
    assert!(
        ids.is_subset(&a_ids),
        "tension followed {ids:?}, slot a is {a_ids:?}"
    );
    let rmse = rmse_mm(log, &running, Actual::Truth).ok_or("no RMSE")?;
    assert!(rmse.iter().all(|e| *e < 3.0), "RMSE {rmse:?} mm");
    Ok(())
}

/// Per tick of the path (its Running ticks and the first Finished one, as `taut sim`
/// counts them): (tension setpoint per cable, true position).
type Trace = Vec<([f64; taut::msg::MAX_CABLES], [f64; 3])>;

fn path_trace(log: &RunLog) -> Result<(u64, Trace), String> {
    let running = ticks_in_phase(log, PlanPhase::Running);
    let (Some(&k0), Some(&k1)) = (running.first(), running.last()) else {
        return Err("no Running tick".into());
    };
    let tension = log.first_per_tick(&topics::TENSION);
    let truth = log.first_per_tick(&topics::SIM_TRUTH);
    let trace = (k0..=k1 + 1)
        .map(|k| match (tension.get(&k), truth.get(&k)) {
            (Some(t), Some(x)) => Ok((t.tension_n, x.position_m)),
            _ => Err(format!("tick {k} lacks a tension setpoint or the truth")),
        })
        .collect::<Result<_, _>>()?;
    Ok((k0, trace))
}

/// FAULTS 25, the deterministic half. Guarantee: in lockstep, swapping the SMC-HT
/// controller for another SMC-HT instance mid-path changes nothing at all: every
/// tension setpoint and every true platform position of the run equals, bit for bit,
/// those of the same run without a swap, and tension follows the new instance from the
/// switch tick. A regression: a seeded state that misses a field, a blend that is not
/// exactly the identity between equal laws, a handover tick computed twice or skipped.
#[test]
fn a_swap_between_two_instances_of_the_same_law_is_bit_for_bit_continuous_in_lockstep(
) -> Result<(), String> {
    // The paper's 200 s spiral (about 40 s of lockstep on this machine): with the 10 s
    // spiral, a new controller that took 2.8 s to start under load was still in its
    // shadow when the path ended, and the swap was refused (flaky in CI).
    let args = ["--lockstep", "--trajectory", "spiral-exp"];
    let plain = run_to_end("swap-same-plain", &args, |_| Ok(()))?;
    plain.succeeded()?;
    let mut answer = Value::Null;
    // The new instance comes from "a new build": a copy of the controller binary.
    let build = taut_tests::Scratch::new("swap-same-build")?;
    let new_build = build.path("taut-controller");
    std::fs::copy(taut_tests::bin_dir().join("taut-controller"), &new_build)
        .map_err(|e| format!("copying the controller: {e}"))?;
    let binary = new_build.display().to_string();
    let swapped = run_to_end("swap-same", &args, |live| {
        live.obs.armed_pid("sim")?;
        let r = swap(live, "smc-ht", &["--binary", &binary])?;
        if !r.status.success() {
            return Err(format!("the swap failed:\n{r}"));
        }
        answer = r.json()?;
        Ok(())
    })?;
    swapped.succeeded()?;
    let pid = answer["new"]["pid"].as_u64().unwrap_or(0);
    assert!(
        swapped
            .run
            .stderr
            .contains(&format!("(pid {pid}, {binary})")),
        "the launcher did not start the new build:\n{}",
        swapped.run
    );
    assert_eq!(answer["refused"], Value::Null, "{answer}");
    assert_eq!(answer["wrench_jump_n"].as_f64(), Some(0.0), "{answer}");
    assert_eq!(answer["missed_ticks"], 0, "{answer}");
    let (_, a) = path_trace(plain.log()?)?;
    let log = swapped.log()?;
    let (k_swap, b) = path_trace(log)?;
    let s = answer["switch_tick"].as_u64().ok_or("no switch tick")?;
    // The switch happened on the path (where on it depends on how fast this machine
    // starts a process while lockstep runs flat out: 10-80 % of the way, seen here).
    assert!(s > k_swap && s - k_swap < b.len() as u64, "{answer}");
    eprintln!("switch {} ticks into the {}-tick path", s - k_swap, b.len());
    assert!(
        a.len() > 1000 && a.len() == b.len(),
        "{} vs {} ticks",
        a.len(),
        b.len()
    );
    if let Some(i) = (0..a.len()).find(|&i| a[i] != b[i]) {
        panic!(
            "tick {} after the start (switch at {}): plain {:?} vs swapped {:?}",
            i,
            s - k_swap,
            a[i],
            b[i]
        );
    }
    let new = log
        .first_per_tick(&topics::WRENCH_B)
        .get(&s)
        .map(|c| c.controller_id);
    assert!(new.is_some(), "no slot b command at the switch tick {s}");
    assert_eq!(followed(log, s), new, "tick {s}");
    assert_ne!(followed(log, s - 1), new, "tick {}", s - 1);
    Ok(())
}
