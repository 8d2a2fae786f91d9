//! Bad input is refused before anything runs, through the real `taut up`: a bad robot,
//! gains or launch file, a bad flag, NaN, a trajectory out of the workspace. Each error
//! names the file, the field and the reason; nothing is started and nothing is
//! published. None of these starts a process set, so none takes the heavy lock.

use std::time::Duration;
use taut::topics;
use taut_tests::{
    launch_file, repo_file, run_taut, unique_prefix, up_args, wait_prefix_gone, Observer, Scratch,
};

fn shipped_launch() -> String {
    repo_file("launch/sim.toml").display().to_string()
}

fn fixture(name: &str) -> String {
    taut_tests::fixture(&format!("up/{name}"))
}

/// Starts `taut up ARGS` with an observer subscribed to `camera` and `pose` first;
/// expects start-up to fail; returns its stderr after checking nothing was published.
fn refused_at_start(tag: &str, dir: &Scratch, args: &[&str]) -> Result<String, String> {
    let prefix = unique_prefix(tag);
    let obs = Observer::open(&prefix)?;
    let camera = obs
        .node
        .subscriber(&topics::CAMERA)
        .map_err(|e| e.to_string())?;
    let pose = obs
        .node
        .subscriber(&topics::POSE)
        .map_err(|e| e.to_string())?;
    let log = dir.path(&format!("{tag}.mcap"));
    let run = run_taut(&up_args(&prefix, &log, args), &dir.dir)?;
    assert!(!run.status.success(), "{args:?} started:\n{run}");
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
    Ok(run.stderr)
}

/// The lab robot file with `key = value` replaced (or added when `key` is new).
fn robot_with(dir: &Scratch, name: &str, key: &str, value: &str) -> Result<String, String> {
    let text = taut::robot::LAB_6C3D;
    let line = format!("{key} = {value}");
    let body = match text
        .lines()
        .find(|l| l.split('=').next().map(str::trim) == Some(key))
    {
        Some(old) => text.replacen(old, &line, 1),
        None => text.replacen("[frame]", &format!("{line}\n\n[frame]"), 1),
    };
    let p = dir.path(name);
    std::fs::write(&p, body).map_err(|e| format!("{}: {e}", p.display()))?;
    Ok(p.display().to_string())
}

/// The shipped sim gains with `key = value` replaced in the file.
fn gains_with(dir: &Scratch, name: &str, key: &str, value: &str) -> Result<String, String> {
    let text = taut::control::GAINS_SIM;
    let old = text
        .lines()
        .find(|l| l.split('=').next().map(str::trim) == Some(key))
        .ok_or(format!("no `{key}` in the gains"))?;
    let p = dir.path(name);
    let body = text.replacen(old, &format!("{key} = {value}"), 1);
    std::fs::write(&p, body).map_err(|e| format!("{}: {e}", p.display()))?;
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

/// FAULTS 16. Guarantee: a bad config refuses to start, with an error naming the file,
/// the field and the reason, and nothing is published on the prefix (no camera frame,
/// no pose): f_min ≥ f_max in a robot file, a zero rate (flag and launch file), a
/// negative gain, an unknown key. A regression looks like: a run that starts, or an
/// error that does not say where and why.
#[test]
fn bad_config_refuses_to_start_naming_file_field_and_reason_and_publishes_nothing() {
    let dir = Scratch::new("faults-r16").unwrap();
    let launch = shipped_launch();
    let bad = robot_with(&dir, "inverted.toml", "f_min_n", "200.0").unwrap();
    let e = refused_at_start("r16a", &dir, &[&launch, "--robot", &bad]).unwrap();
    assert_names(&e, "inverted.toml", "f_min_n", "f_max");
    let e = refused_at_start("r16b", &dir, &[&launch, "--rate", "0"]).unwrap();
    assert_names(&e, "", "--rate", "positive");
    let zero = launch_file(&dir.dir, &[("run", "rate_hz", "0.0")], "").unwrap();
    let e = refused_at_start("r16c", &dir, &[&zero]).unwrap();
    assert_names(&e, "launch.toml", "run.rate_hz", "");
    let neg = gains_with(&dir, "neg.toml", "k_ns_per_m", "[30.0, -30.0, 30.0]").unwrap();
    let e = refused_at_start("r16d", &dir, &[&launch, "--gains", &neg]).unwrap();
    assert_names(&e, "neg.toml", "smc_ht.k_ns_per_m", "");
    let typo = robot_with(&dir, "typo.toml", "f_mni_n", "1.0").unwrap();
    let e = refused_at_start("r16e", &dir, &[&launch, "--robot", &typo]).unwrap();
    assert_names(&e, "typo.toml", "f_mni_n", "unknown field");
}

/// FAULTS 10. Guarantee: NaN in a robot file or a gains file is refused where it
/// enters, through `taut up`, before any process starts: the error names the file and
/// the field, and nothing is published. A regression looks like: a NaN mass or gain
/// that starts the set (and would reach a drive command).
#[test]
fn nan_in_robot_or_gains_file_is_refused_before_anything_runs() {
    let dir = Scratch::new("faults-r10").unwrap();
    let launch = shipped_launch();
    let robot = robot_with(&dir, "nan-mass.toml", "mass_kg", "nan").unwrap();
    let e = refused_at_start("r10a", &dir, &[&launch, "--robot", &robot]).unwrap();
    assert_names(&e, "nan-mass.toml", "mass_kg", "");
    let gains = gains_with(&dir, "nan-gain.toml", "eta_n", "nan").unwrap();
    let e = refused_at_start("r10b", &dir, &[&launch, "--gains", &gains]).unwrap();
    assert_names(&e, "nan-gain.toml", "smc_ht.eta_n", "");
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
    let f = fixture;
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
/// an unknown law; a trajectory whose waypoints leave the workspace (the message
/// names the first offending point and its time, and whether it is on the approach); a gains file with a negative
/// gain (file and key named). Nothing starts. A regression: a bad law falling
/// back to a default, a path checked only once the robot moves, a negative gain
/// accepted.
#[test]
fn bad_run_arguments_are_refused_before_any_motion() -> Result<(), String> {
    assert_refused("badlaw", &["--law", "smc-xt"], &["--law", "smc-xt"])?;
    // First waypoint 900 mm above home: the approach to it from home (FAULTS 23) leaves
    // the workspace on its way up, and the refusal says it is on the approach.
    let start = fixture("out_of_frame_start.toml");
    assert_refused(
        "trajstart",
        &["--trajectory", &start],
        &[
            "refusing to start",
            "infeasible at t = ",
            "on the approach from where the platform starts to the first waypoint",
        ],
    )?;
    // Climbing out of the frame part-way along the leg: refused, at a later time.
    let leg = fixture("out_of_frame_leg.toml");
    assert_refused(
        "trajleg",
        &["--trajectory", &leg],
        &["refusing to start", "infeasible at t = "],
    )?;
    let gains = fixture("negative_gain.toml");
    assert_refused(
        "neggain",
        &["--gains", &gains],
        &["negative_gain.toml", "pid.kp_n_per_m", "-150"],
    )?;
    Ok(())
}
