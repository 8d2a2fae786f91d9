//! The process set through the launcher: `taut up` starts the real services,
//! arms, runs, stops in order and prints the summary from its MCAP log.
//!
//! Every run has its own topic prefix and its own log folder, so these tests
//! run in parallel with each other and with other test binaries. Nothing here
//! asserts a time: real-time runs on a busy machine may miss deadlines, so only
//! correctness is checked (the figures are printed for the record).
//!
//! The three lockstep runs (one per law) are made once and shared by the tests
//! that read them.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard, OnceLock};
use std::time::{Duration, Instant};
use taut::msg::PlanPhase;
use taut::robot::Robot;
use taut_tests::{
    axes, run_taut, spawn_taut, unique_prefix, up_args, wait_prefix_gone, LogScan, Scratch,
    TautRun, HANG_GUARD,
};

const LAWS: [&str; 3] = ["smc-ht", "pid", "olc"];

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/up")
        .join(name)
}

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

fn lab() -> Result<Robot, String> {
    Robot::lab_default().map_err(|e| e.to_string())
}

/// Held while a test runs process sets, so at most one such test (and at most
/// two sets) runs at a time on this 2-core machine: the logger is not part of the
/// lockstep chain, and with three sets at once it fell behind its 256-sample
/// buffer and dropped samples (see the seq test).
fn heavy() -> MutexGuard<'static, ()> {
    static HEAVY: Mutex<()> = Mutex::new(());
    HEAVY.lock().unwrap_or_else(|e| e.into_inner())
}

/// Prints a test's wall time (for the record; never asserted).
struct Clock(&'static str, Instant);
impl Clock {
    fn start(name: &'static str) -> Self {
        Self(name, Instant::now())
    }
}
impl Drop for Clock {
    fn drop(&mut self) {
        eprintln!("[wall] {}: {:.2} s", self.0, self.1.elapsed().as_secs_f64());
    }
}

/// One finished `taut up --lockstep` run on spiral-sim, with its log read back,
/// and `taut sim` (the core library in one process) for the same law.
struct LockstepRun {
    law: &'static str,
    json: Value,
    log: PathBuf,
    scan: LogScan,
    sim: Value,
}

fn run_lockstep(law: &'static str) -> Result<LockstepRun, String> {
    let _heavy = heavy();
    let dir = Scratch::kept(&format!("up-lockstep-{law}"))?;
    let log = dir.path("run.mcap");
    let prefix = unique_prefix("ls");
    let args = up_args(
        &prefix,
        &log,
        &["--lockstep", "--law", law, "--trajectory", "spiral-sim"],
    );
    let up = run_taut(&args, &dir.dir)?;
    if !up.status.success() {
        return Err(format!("lockstep run failed:\n{up}"));
    }
    let json = up.json()?;
    let scan = LogScan::read(&log)?;
    let sim = run_taut(&s(&["sim", "--law", law, "--json"]), &dir.dir)?;
    if !sim.status.success() {
        return Err(format!("taut sim failed:\n{sim}"));
    }
    Ok(LockstepRun {
        law,
        json,
        log,
        scan,
        sim: sim.json()?,
    })
}

/// The shared lockstep run of `law` (made on first use).
fn lockstep(law: &'static str) -> Result<&'static LockstepRun, String> {
    static RUNS: [OnceLock<Result<LockstepRun, String>>; 3] = [const { OnceLock::new() }; 3];
    let i = LAWS
        .iter()
        .position(|l| *l == law)
        .ok_or(format!("no law {law}"))?;
    RUNS[i]
        .get_or_init(|| run_lockstep(LAWS[i]))
        .as_ref()
        .map_err(Clone::clone)
}

fn rmse(v: &Value, key: &str) -> Result<[f64; 3], String> {
    axes(&v[key]).ok_or(format!("no `{key}` in {v}"))
}

/// Contract: in lockstep the process set reproduces the paper's ranking on
/// spiral-sim: per axis SMC-HT < PID < OLC, and SMC-HT at least 50 % below PID
/// (the core library's closed_loop tests assert the same in one process).
/// A regression: a service that mis-wires the law, the gains or the tension
/// solver, so the process set no longer tracks like the library.
#[test]
fn lockstep_laws_rank_smc_ht_then_pid_then_olc_with_smc_ht_half_of_pid() -> Result<(), String> {
    let _c = Clock::start("lockstep ranking (3 runs)");
    let [smc, pid, olc] = [
        rmse(&lockstep("smc-ht")?.json, "rmse_mm")?,
        rmse(&lockstep("pid")?.json, "rmse_mm")?,
        rmse(&lockstep("olc")?.json, "rmse_mm")?,
    ];
    eprintln!("rmse mm: smc-ht {smc:.3?}  pid {pid:.3?}  olc {olc:.3?}");
    for i in 0..3 {
        assert!(
            smc[i] < pid[i] && pid[i] < olc[i],
            "axis {i}: smc-ht {} pid {} olc {}",
            smc[i],
            pid[i],
            olc[i]
        );
        let gain = 1.0 - smc[i] / pid[i];
        assert!(
            gain >= 0.5,
            "axis {i}: SMC-HT improves on PID by only {:.0} %",
            gain * 100.0
        );
    }
    Ok(())
}

/// How far the process set's lockstep RMSE may be from `taut sim`'s, mm.
///
/// Both run the same library steps in the same order from t = 0: the Arm
/// carries the tick it takes effect on (`SystemCommand::at_tick`), and the sim
/// starts moving and the planner starts the trajectory on that same tick. The
/// only difference left is floating-point summation order (measured: equal to
/// 9 digits). A regression (a tick lost, doubled or shifted) moves the RMSE by
/// far more than this.
const SIM_TOLERANCE_MM: f64 = 1e-6;

/// Contract: the process set in lockstep runs the core library's steps, so its
/// tracking error equals `taut sim`'s: (a) the summary's RMSE is exactly the
/// RMSE recomputed here from the MCAP over the ticks whose reference is Running
/// (t < T); (b) over the same ticks as `taut sim` (t = 0..=T: the Running ticks
/// plus the first Finished one) the measured and true RMSE are within
/// [`SIM_TOLERANCE_MM`] of `taut sim`'s (run-to-run the process set is exact:
/// see the parallel test).
/// A regression: a lost, doubled or reordered tick anywhere in the chain, a
/// service configured differently from the library, a report that pairs pose
/// and reference of different ticks.
#[test]
fn lockstep_process_set_tracks_like_taut_sim() -> Result<(), String> {
    let _c = Clock::start("lockstep equals taut sim");
    for law in LAWS {
        let r = lockstep(law)?;
        let running = r.scan.ticks_in_phase(PlanPhase::Running);
        let last = *running.last().ok_or(format!("{law}: no Running tick"))?;
        let first_finished = r
            .scan
            .ticks_in_phase(PlanPhase::Finished)
            .into_iter()
            .find(|&k| k > last)
            .ok_or(format!("{law}: the reference never said Finished"))?;
        assert_eq!(
            first_finished,
            last + 1,
            "{law}: a tick between Running and Finished"
        );
        let mut through_end = running.clone();
        through_end.push(first_finished);
        let sim_ticks = r.sim["ticks"].as_u64().ok_or("taut sim: no ticks")?;
        assert_eq!(through_end.len() as u64, sim_ticks, "{law}: tick count");
        let pairs = [
            ("rmse_mm", &r.scan.poses, "rmse_mm"),
            ("rmse_truth_mm", &r.scan.truth, "rmse_truth_mm"),
        ];
        for (key, actual, sim_key) in pairs {
            let summary = rmse(&r.json, key)?;
            let mine = r.scan.rmse_mm(&running, actual).ok_or("no running pair")?;
            let whole = r.scan.rmse_mm(&through_end, actual).ok_or("no pair")?;
            let lib = rmse(&r.sim, sim_key)?;
            eprintln!("{law} {key}: up {summary:.6?}  through T {whole:.9?}  sim {lib:.9?}");
            for i in 0..3 {
                assert!(
                    (summary[i] - mine[i]).abs() <= 1e-9,
                    "{law} {key} axis {i}: summary {} vs log {}",
                    summary[i],
                    mine[i]
                );
                assert!(
                    (whole[i] - lib[i]).abs() <= SIM_TOLERANCE_MM,
                    "{law} {key} axis {i}: process set {} vs taut sim {}",
                    whole[i],
                    lib[i]
                );
            }
        }
    }
    Ok(())
}

/// Contract: every tension setpoint the tension service published in the run
/// (all of `tension_n[..n_cables]`, whole log) lies in [f_min, f_max] of the
/// robot, and every measured tension on `drive/feedback` stays above zero (no
/// cable ever went slack). A regression: the QP, its fallback or the hold path
/// emitting an out-of-range setpoint; a law that lets a cable go slack.
#[test]
fn lockstep_tensions_stay_inside_the_limits_and_no_cable_goes_slack() -> Result<(), String> {
    let _c = Clock::start("lockstep tensions");
    let robot = lab()?;
    for law in LAWS {
        let r = lockstep(law)?;
        assert_eq!(
            r.scan.metadata.get("f_min_n"),
            Some(&format!("{}", robot.f_min_n))
        );
        assert!(
            r.scan.setpoints.len() > 10_000,
            "{law}: only {} setpoints",
            r.scan.setpoints.len()
        );
        assert!(
            r.scan.measured.len() > 1_000,
            "{law}: only {} feedbacks",
            r.scan.measured.len()
        );
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for t in &r.scan.setpoints {
            assert_eq!(
                t.tension_n.len(),
                robot.n_cables(),
                "{law}: tick {}",
                t.tick
            );
            for &f in &t.tension_n {
                assert!(
                    f >= robot.f_min_n && f <= robot.f_max_n,
                    "{law}: setpoint {f} N at tick {} (status {:?}) outside [{}, {}]",
                    t.tick,
                    t.status,
                    robot.f_min_n,
                    robot.f_max_n
                );
                (lo, hi) = (lo.min(f), hi.max(f));
            }
        }
        let mut measured_lo = f64::INFINITY;
        for t in &r.scan.measured {
            assert_eq!(
                t.tension_n.len(),
                robot.n_cables(),
                "{law}: tick {}",
                t.tick
            );
            for &f in &t.tension_n {
                assert!(
                    f > 0.0,
                    "{law}: measured {f} N at tick {}: slack cable",
                    t.tick
                );
                measured_lo = measured_lo.min(f);
            }
        }
        eprintln!("{law}: setpoints {lo:.2}..{hi:.2} N, lowest measured {measured_lo:.2} N");
    }
    Ok(())
}

/// Contract: in lockstep the logger records every sample: on every topic, for
/// every publisher (health per node, wrench per controller), `header.seq` goes up
/// by exactly 1 from one logged sample to the next, and the summary's `seq_gaps`
/// are all 0. A regression: a publisher skipping or repeating a seq, the logger
/// dropping samples (buffer too shallow, writer blocking its reader), the report
/// mis-counting gaps.
#[test]
fn lockstep_log_has_every_sequence_number_on_every_topic() -> Result<(), String> {
    let _c = Clock::start("lockstep seq");
    for law in LAWS {
        let r = lockstep(law)?;
        assert!(
            r.scan.truncated.is_none(),
            "{law}: log unfinished: {:?}",
            r.scan.truncated
        );
        assert_eq!(r.scan.undecodable, 0, "{law}: undecodable samples");
        let first: Vec<&String> = r.scan.seq_breaks.iter().take(10).collect();
        assert!(
            r.scan.seq_breaks.is_empty(),
            "{law}: {} seq breaks, first {first:?}",
            r.scan.seq_breaks.len()
        );
        let gaps = r.json["seq_gaps"].as_object().ok_or("no seq_gaps")?;
        for topic in [
            "camera",
            "pose",
            "reference",
            "wrench/a",
            "tension",
            "drive/command",
        ] {
            assert!(gaps.contains_key(topic), "{law}: seq_gaps lacks {topic}");
        }
        for (topic, n) in gaps {
            assert_eq!(
                n.as_u64(),
                Some(0),
                "{law}: summary says {n} missing on {topic}"
            );
        }
        let nodes = r
            .scan
            .publishers
            .get("health")
            .map(|s| s.len())
            .unwrap_or(0);
        assert_eq!(
            nodes,
            7,
            "{law}: health publishers {:?}",
            r.scan.publishers.get("health")
        );
    }
    Ok(())
}

/// Contract: at 1 kHz in real time for a few seconds the loop closes: the
/// reference reaches Running, thousands of drive commands are logged, the RMSE
/// is finite and within a loose 100 mm (it catches a platform that falls or runs
/// away; tracking quality in real time depends on the machine's load: up to
/// 27 mm x / 74 mm z was seen at load average ~4 on 2 cores), and the summary carries
/// `deadline_misses` and `latency_us {p50, p99, max, n}` as finite numbers.
/// No figure of time is asserted (the machine may be busy). A regression: a
/// real-time path that never arms, stalls, or a summary that drops its timing keys.
#[test]
fn real_time_run_closes_the_loop_and_reports_deadlines_and_latency() -> Result<(), String> {
    let _heavy = heavy();
    let _c = Clock::start("real time 3 s");
    let dir = Scratch::new("up-realtime")?;
    let log = dir.path("rt.mcap");
    let prefix = unique_prefix("rt");
    let args = up_args(
        &prefix,
        &log,
        &["--duration", "3", "--trajectory", "spiral-sim"],
    );
    let run = run_taut(&args, &dir.dir)?;
    assert!(run.status.success(), "{run}");
    let v = run.json()?;
    assert_eq!(v["failures"].as_array().map(Vec::len), Some(0), "{run}");
    assert_eq!(v["lockstep"], Value::Bool(false));
    let scan = LogScan::read(&log)?;
    let running = scan.ticks_in_phase(PlanPhase::Running);
    let commands = scan.counts.get("drive/command").copied().unwrap_or(0);
    assert!(
        running.len() >= 1000,
        "only {} Running ticks",
        running.len()
    );
    assert!(commands >= 1000, "only {commands} drive commands logged");
    let e = rmse(&v, "rmse_mm")?;
    assert!(
        e.iter().all(|x| x.is_finite() && *x < 20.0),
        "rmse {e:?} mm"
    );
    let misses = v["deadline_misses"]
        .as_u64()
        .ok_or(format!("deadline_misses: {v}"))?;
    let lat = &v["latency_us"];
    let p: Vec<f64> = ["p50", "p99", "max"]
        .iter()
        .filter_map(|k| lat[*k].as_f64())
        .collect();
    assert!(
        p.len() == 3 && p.iter().all(|x| x.is_finite()),
        "latency_us: {lat}"
    );
    assert!(
        lat["n"].as_u64().is_some_and(|n| n > 0),
        "latency_us: {lat}"
    );
    eprintln!(
        "real time: {} running ticks, {commands} commands, rmse {e:.3?} mm, misses {misses}, \
         latency p50 {:.0} p99 {:.0} max {:.0} µs",
        running.len(),
        p[0],
        p[1],
        p[2]
    );
    Ok(())
}

/// Runs `taut up` expecting a refusal: non-zero exit, every `expect` in stderr,
/// and nothing started (no per-process output file, no process on the prefix,
/// no MCAP log).
fn assert_refused(tag: &str, extra: &[&str], expect: &[&str]) -> Result<(), String> {
    let dir = Scratch::new(&format!("up-refused-{tag}"))?;
    let log = dir.path("run.mcap");
    let prefix = unique_prefix(tag);
    let mut args = up_args(&prefix, &log, &[]);
    args.extend(extra.iter().map(|x| x.to_string()));
    let run = run_taut(&args, &dir.dir)?;
    assert!(!run.status.success(), "{tag}: accepted:\n{run}");
    for e in expect {
        assert!(run.stderr.contains(e), "{tag}: stderr lacks `{e}`:\n{run}");
    }
    assert_eq!(
        dir.process_logs("run"),
        Vec::<String>::new(),
        "{tag}: processes were started"
    );
    assert!(!log.exists(), "{tag}: a log was written");
    let left = wait_prefix_gone(&prefix, Duration::from_secs(5));
    assert!(
        left.is_empty(),
        "{tag}: processes left on the prefix: {left:?}"
    );
    eprintln!("{tag}: {}", run.stderr.trim());
    Ok(())
}

/// Contract: a bad launch file is refused with a message that names the problem
/// and starts nothing: an unknown key (file and key named), an unknown
/// placeholder, a missing binary (process and binary named; every binary is
/// resolved before the first start), a zero rate in the file or on the command
/// line. Exit code non-zero. A regression: a typo silently ignored, a process
/// set half started before the error, an error that does not say where.
#[test]
fn bad_launch_files_are_refused_with_a_clear_error_and_start_nothing() -> Result<(), String> {
    let _c = Clock::start("bad launch files");
    let f = |n: &str| fixture(n).display().to_string();
    let unknown_key = f("unknown_key.toml");
    assert_refused("badkey", &[&unknown_key], &["unknown_key.toml", "restat"])?;
    let ph = f("unknown_placeholder.toml");
    assert_refused(
        "badph",
        &[&ph],
        &["unknown_placeholder.toml", "process[2].args", "{rat}"],
    )?;
    let missing = f("missing_binary.toml");
    assert_refused(
        "nobin",
        &[&missing],
        &["process `driveio`", "taut-driveio-missing"],
    )?;
    let zero = f("zero_rate.toml");
    assert_refused("zerorate", &[&zero], &["zero_rate.toml", "run.rate_hz"])?;
    assert_refused("zeroflag", &["--rate", "0"], &["--rate"])?;
    Ok(())
}

/// Contract: bad run arguments are refused before any motion, naming the cause:
/// an unknown law; a trajectory whose waypoints leave the frame (the message
/// names the first offending point and its time); a gains file with a negative
/// gain (file and key named). Nothing starts. A regression: a bad law falling
/// back to a default, a path checked only once the robot moves, a negative gain
/// accepted.
#[test]
fn bad_run_arguments_are_refused_before_any_motion() -> Result<(), String> {
    let _c = Clock::start("bad run arguments");
    assert_refused("badlaw", &["--law", "smc-xt"], &["--law", "smc-xt"])?;
    // First waypoint 900 mm above home: the very first point is out, at t = 0.
    let robot = lab()?;
    let h = robot.home_m * 1e3;
    let point = format!(
        "t = 0.000 s, point ({:.1}, {:.1}, {:.1}) mm",
        h.x,
        h.y,
        h.z + 900.0
    );
    let start = fixture("out_of_frame_start.toml").display().to_string();
    assert_refused(
        "trajstart",
        &["--trajectory", &start],
        &[
            "refusing to start",
            "infeasible",
            &point,
            "outside the frame",
        ],
    )?;
    // Climbing out of the frame part-way along the leg: refused, at a later time.
    let leg = fixture("out_of_frame_leg.toml").display().to_string();
    assert_refused(
        "trajleg",
        &["--trajectory", &leg],
        &["refusing to start", "infeasible at t = "],
    )?;
    let gains = fixture("negative_gain.toml").display().to_string();
    assert_refused(
        "neggain",
        &["--gains", &gains],
        &["negative_gain.toml", "pid.kp_n_per_m", "-150"],
    )?;
    Ok(())
}

fn finished_ok(run: &TautRun) -> Result<Value, String> {
    assert!(run.status.success(), "{run}");
    let v = run.json()?;
    assert_eq!(v["failures"].as_array().map(Vec::len), Some(0), "{run}");
    for (topic, n) in v["seq_gaps"].as_object().ok_or("no seq_gaps")? {
        assert_eq!(n.as_u64(), Some(0), "{} missing on {topic}:\n{run}", n);
    }
    Ok(v)
}

/// Contract: two `taut up --lockstep` runs at the same time on different
/// prefixes never touch each other: both finish, with no seq gap, and (lockstep
/// being reproducible) with bit-identical tracking error and tensions, equal to
/// those of a run made alone. A regression: cross-talk between prefixes, or
/// lockstep depending on timing (idle frames before Arm drawing camera noise or
/// feeding the law's state did, before the sim and controller fixes).
#[test]
fn parallel_lockstep_runs_on_different_prefixes_are_isolated() -> Result<(), String> {
    let alone = &lockstep("smc-ht")?.json;
    let _heavy = heavy();
    let _c = Clock::start("two parallel lockstep runs");
    let dir = Scratch::new("up-parallel")?;
    let lockstep_args = [
        "--lockstep",
        "--law",
        "smc-ht",
        "--trajectory",
        "spiral-sim",
    ];
    let (pa, pb) = (unique_prefix("para"), unique_prefix("parb"));
    let a = spawn_taut(&up_args(&pa, &dir.path("a.mcap"), &lockstep_args), &dir.dir)?;
    let b = spawn_taut(&up_args(&pb, &dir.path("b.mcap"), &lockstep_args), &dir.dir)?;
    let (ra, rb) = (a.finish()?, b.finish()?);
    let (va, vb) = (finished_ok(&ra)?, finished_ok(&rb)?);
    for key in ["rmse_mm", "rmse_truth_mm"] {
        let (x, y, z) = (rmse(&va, key)?, rmse(&vb, key)?, rmse(alone, key)?);
        eprintln!("{key}: a {x:.6?} b {y:.6?} alone {z:.6?}");
        assert_eq!(x, y, "{key}: the two parallel runs differ");
        assert_eq!(x, z, "{key}: a parallel run differs from a run alone");
    }
    assert_eq!(va["tension_n"], alone["tension_n"]);
    Ok(())
}

/// Contract: while a `taut up` runs on a prefix, a second `taut up` on the
/// same prefix is refused (its system/command publisher is refused: that topic
/// allows one publisher) with a message naming the prefix, starts nothing, and
/// leaves the first run untouched (it finishes with the same result as alone).
/// A regression: two launchers commanding one robot, or the second one's
/// failed start tearing down the first one's services.
#[test]
fn second_launcher_on_a_busy_prefix_is_refused_and_the_first_run_is_untouched() -> Result<(), String>
{
    let alone = &lockstep("smc-ht")?.json;
    let _heavy = heavy();
    let _c = Clock::start("busy prefix refused");
    let dir = Scratch::new("up-busy")?;
    let prefix = unique_prefix("busy");
    let first_args = up_args(
        &prefix,
        &dir.path("first.mcap"),
        &[
            "--lockstep",
            "--law",
            "smc-ht",
            "--trajectory",
            "spiral-sim",
        ],
    );
    let mut first = spawn_taut(&first_args, &dir.dir)?;
    // The launcher opens its ports before it starts the first process (whose
    // output file then appears): from then on the prefix is taken.
    let t0 = Instant::now();
    while dir.process_logs("first").is_empty() {
        assert!(
            first.running(),
            "the first run ended before it started a process"
        );
        assert!(
            t0.elapsed() < HANG_GUARD,
            "the first run never started a process"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let second = run_taut(&up_args(&prefix, &dir.path("second.mcap"), &[]), &dir.dir)?;
    let still_running = first.running();
    let v = finished_ok(&first.finish()?)?;
    assert!(
        still_running,
        "the first run ended before the second was refused"
    );
    assert!(
        !second.status.success(),
        "second launcher accepted:\n{second}"
    );
    let msg = format!("another `taut up` is already running on prefix `{prefix}`");
    assert!(second.stderr.contains(&msg), "unclear refusal:\n{second}");
    assert_eq!(dir.process_logs("second"), Vec::<String>::new());
    assert!(!dir.path("second.mcap").exists());
    assert_eq!(
        rmse(&v, "rmse_mm")?,
        rmse(alone, "rmse_mm")?,
        "first run disturbed"
    );
    Ok(())
}

/// Contract: `taut report LOG --json` on a lockstep log recomputes exactly the
/// summary `taut up --json` printed at the end of that run (RMSE, tensions,
/// latency, seq, everything but the launcher's own `failures`, `lockstep`, `ended_by`
/// and `fault`), and
/// `--plot DIR` writes the three SVGs. A regression: the launcher summarising
/// before the logger flushed, or report and launcher drifting apart.
#[test]
fn report_of_a_lockstep_log_reproduces_the_up_summary_and_plots_three_svgs() -> Result<(), String> {
    let _c = Clock::start("report reproduces up");
    let r = lockstep("smc-ht")?;
    let dir = Scratch::new("up-report")?;
    let log = r.log.display().to_string();
    let rep = run_taut(&s(&["report", &log, "--json"]), &dir.dir)?;
    assert!(rep.status.success(), "{rep}");
    let mut report = rep.json()?;
    let mut up = r.json.clone();
    for v in [&mut up, &mut report] {
        if let Some(o) = v.as_object_mut() {
            o.remove("failures");
            o.remove("lockstep");
            o.remove("ended_by");
            o.remove("fault");
        }
    }
    for key in [
        "rmse_mm",
        "rmse_truth_mm",
        "tension_n",
        "latency_us",
        "seq_gaps",
        "log",
    ] {
        assert_eq!(up[key], report[key], "{}: `{key}` differs", r.law);
    }
    assert_eq!(up, report, "the rest of the summary differs");
    let plots = dir.path("plots");
    let p = plots.display().to_string();
    let rep = run_taut(&s(&["report", &log, "--plot", &p]), &dir.dir)?;
    assert!(rep.status.success(), "{rep}");
    for f in ["tracking_error.svg", "path.svg", "tensions.svg"] {
        let text = std::fs::read_to_string(plots.join(f)).map_err(|e| format!("{f}: {e}"))?;
        assert!(
            text.contains("<svg") && text.contains("</svg>"),
            "{f} is no SVG"
        );
        assert!(
            text.contains("<polyline") || text.contains("<path"),
            "{f} draws nothing"
        );
    }
    Ok(())
}
