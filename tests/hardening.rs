//! Bad input and broken sets through the real `taut` binary (issue 7, the launcher's
//! part): each test drives one class, asserts the exit status and the words of the
//! message, and that a refused run leaves nothing behind. Most are refused before
//! anything starts; the ones about hanging rely on the harness's hang guard (a limit,
//! not a timing assert).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Mutex, MutexGuard};
use taut_tests::{ensure_built, run_taut, unique_prefix, up_args, Scratch, TautRun};

fn heavy() -> MutexGuard<'static, ()> {
    static HEAVY: Mutex<()> = Mutex::new(());
    HEAVY.lock().unwrap_or_else(|e| e.into_inner())
}

fn shipped_launch() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../launch/sim.toml")
}

/// The shipped launch file with the `[[process]]` tables named in `drop` removed and
/// `extra` appended, written into the scratch folder.
fn launch_without(dir: &Scratch, name: &str, drop: &[&str], extra: &str) -> Result<String, String> {
    let text = std::fs::read_to_string(shipped_launch()).map_err(|e| e.to_string())?;
    let mut parts: Vec<&str> = text.split("[[process]]").collect();
    let head = parts.remove(0).to_string();
    let kept: Vec<&str> = parts
        .into_iter()
        .filter(|p| {
            !drop
                .iter()
                .any(|d| p.contains(&format!("name = \"{d}\"\n")))
        })
        .collect();
    let mut body = head;
    for p in kept {
        body.push_str("[[process]]");
        body.push_str(p);
    }
    body.push('\n');
    body.push_str(extra);
    let path = dir.path(name);
    std::fs::write(&path, body).map_err(|e| e.to_string())?;
    Ok(path.display().to_string())
}

/// Files in the scratch folder, sorted.
fn files(dir: &Scratch) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(&dir.dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// `taut up ARGS` (own prefix and log) expecting a refusal before anything starts:
/// non-zero, every `want` in stderr, nothing on stdout (the error alone, no summary),
/// no file left but those given in `keep`.
fn refused(
    dir: &Scratch,
    tag: &str,
    extra: &[&str],
    want: &[&str],
    keep: &[&str],
) -> Result<TautRun, String> {
    let mut args = up_args(&unique_prefix(tag), &dir.path(&format!("{tag}.mcap")), &[]);
    args.extend(extra.iter().map(|x| x.to_string()));
    let r = run_taut(&args, &dir.dir)?;
    assert!(!r.status.success(), "{tag}: accepted:\n{r}");
    for w in want {
        assert!(r.stderr.contains(w), "{tag}: stderr lacks `{w}`:\n{r}");
    }
    assert!(
        r.printed_only_a_refusal(),
        "{tag}: printed more than the error:\n{r}"
    );
    let mut expected: Vec<String> = keep.iter().map(|k| k.to_string()).collect();
    expected.sort();
    assert_eq!(files(dir), expected, "{tag}: files left behind");
    eprintln!("{tag}: {}", r.stderr.trim());
    Ok(r)
}

/// Contract (issue 7 §2): a process set without one of the roles every run needs is
/// refused before anything starts, naming what is missing and why it matters: no
/// camera source (mocap), and no logger ("nothing is recorded and no summary can be
/// made"). A regression: a set without mocap that runs for ever with 0 ticks; a run
/// without a logger that exits 0 with no record.
#[test]
fn an_incomplete_process_set_is_refused_naming_what_is_missing() -> Result<(), String> {
    let dir = Scratch::new("hard-roles")?;
    let no_mocap = launch_without(&dir, "no-mocap.toml", &["mocap"], "")?;
    refused(
        &dir,
        "nomocap",
        &[&no_mocap],
        &[
            "the process set is incomplete",
            "no mocap (the camera source",
        ],
        &["no-mocap.toml"],
    )?;
    let no_logger = launch_without(&dir, "no-logger.toml", &["logger"], "")?;
    refused(
        &dir,
        "nologger",
        &[&no_logger],
        &[
            "no logger",
            "nothing is recorded and no summary can be made",
        ],
        &["no-mocap.toml", "no-logger.toml"],
    )?;
    // A process may say its role itself: a camera source under another name counts.
    let renamed = launch_without(
        &dir,
        "renamed.toml",
        &["mocap", "logger"],
        "[[process]]\nname = \"camera\"\nrole = \"mocap\"\nbinary = \"taut-mocap\"\n",
    )?;
    let r = refused(
        &dir,
        "renamed",
        &[&renamed],
        &["no logger"],
        &["no-mocap.toml", "no-logger.toml", "renamed.toml"],
    )?;
    assert!(!r.stderr.contains("no mocap"), "{r}");
    Ok(())
}

/// Contract (issue 7 §2): the control rate is bounded to 10 Hz ..= 10 kHz, on the
/// command line, in a launch file and in every service's own flags, and the refusal
/// says why. A regression: `--rate 1e9` accepted (it hung `taut up` for 20 s and then
/// blamed the planner), `--rate 1` accepted (333 mm of error).
#[test]
fn a_rate_outside_the_design_range_is_refused_with_the_reason() -> Result<(), String> {
    let dir = Scratch::new("hard-rate")?;
    for rate in ["1e9", "1", "0", "nan"] {
        refused(
            &dir,
            "rate",
            &["--rate", rate],
            &["--rate", "from 10 to 10000"],
            &[],
        )?;
    }
    let r = refused(
        &dir,
        "ratehigh",
        &["--rate", "1e9"],
        &["1e9", "period"],
        &[],
    )?;
    assert!(!r.stderr.contains("not ready"), "{r}");
    let file = dir.path("fast.toml");
    let text = std::fs::read_to_string(shipped_launch()).map_err(|e| e.to_string())?;
    let text = text.replacen("rate_hz = 1000.0", "rate_hz = 50000.0", 1);
    std::fs::write(&file, text).map_err(|e| e.to_string())?;
    refused(
        &dir,
        "ratefile",
        &[&file.display().to_string()],
        &["fast.toml", "run.rate_hz", "from 10 to 10000"],
        &["fast.toml"],
    )?;
    // A service started by hand refuses it the same way (its common flags).
    let bin = ensure_built()?.join("taut-planner");
    let out = Command::new(&bin)
        .args(["--rate", "1e9"])
        .env("TAUT_PREFIX", unique_prefix("planrate"))
        .output()
        .map_err(|e| format!("{}: {e}", bin.display()))?;
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "taut-planner --rate 1e9 ran: {err}");
    assert!(
        err.contains("--rate") && err.contains("from 10 to 10000"),
        "{err}"
    );
    Ok(())
}

/// Contract (issue 7 §3): the log path is checked before anything starts, and the
/// refusal names the log path itself: a directory, a path under a regular file, a
/// place that cannot be written, an existing (or immutable) file (a run's log is never
/// overwritten). Nothing is left behind: no process output, no side copy of the robot.
/// A regression: `--log DIR` running a whole run that records nothing and exits 0.
#[test]
fn a_bad_log_path_is_refused_naming_it_and_nothing_is_left_behind() -> Result<(), String> {
    let dir = Scratch::new("hard-log")?;
    let sub = dir.path("adir");
    std::fs::create_dir_all(&sub).map_err(|e| e.to_string())?;
    let sub_s = sub.display().to_string();
    let run = |tag: &str, log: &str, want: &[&str], keep: &[&str]| -> Result<(), String> {
        let args = up_args(&unique_prefix(tag), Path::new(log), &[]);
        let r = run_taut(&args, &dir.dir)?;
        assert!(!r.status.success(), "{tag}: accepted:\n{r}");
        for w in want {
            assert!(r.stderr.contains(w), "{tag}: stderr lacks `{w}`:\n{r}");
        }
        assert!(r.printed_only_a_refusal(), "{tag}:\n{r}");
        let mut k: Vec<String> = keep.iter().map(|x| x.to_string()).collect();
        k.sort();
        assert_eq!(files(&dir), k, "{tag}: files left behind");
        eprintln!("{tag}: {}", r.stderr.trim());
        Ok(())
    };
    run("logdir", &sub_s, &[&sub_s, "is a directory"], &["adir"])?;
    let old = dir.path("old.mcap");
    std::fs::write(&old, b"an earlier run").map_err(|e| e.to_string())?;
    let old_s = old.display().to_string();
    run(
        "logold",
        &old_s,
        &[&old_s, "already exists"],
        &["adir", "old.mcap"],
    )?;
    let under = format!("{old_s}/run.mcap");
    run(
        "logunder",
        &under,
        &[&under, "not a directory"],
        &["adir", "old.mcap"],
    )?;
    run(
        "logproc",
        "/proc/taut-run.mcap",
        &["/proc/taut-run.mcap", "cannot be written"],
        &["adir", "old.mcap"],
    )?;
    assert_eq!(
        std::fs::read(&old).map_err(|e| e.to_string())?,
        b"an earlier run",
        "the earlier log was touched"
    );
    // An immutable file, where the file system and our rights allow making one.
    let frozen = dir.path("frozen.mcap");
    std::fs::write(&frozen, b"x").map_err(|e| e.to_string())?;
    let made = Command::new("chattr")
        .args(["+i", &frozen.display().to_string()])
        .status()
        .is_ok_and(|s| s.success());
    if made {
        // An immutable folder: nothing can be created in it.
        let fdir = dir.path("frozendir");
        std::fs::create_dir_all(&fdir).map_err(|e| e.to_string())?;
        let fd = fdir.display().to_string();
        let _ = Command::new("chattr").args(["+i", &fd]).status();
        let inside = format!("{fd}/run.mcap");
        let r = run(
            "logimmdir",
            &inside,
            &[&inside, "cannot be written"],
            &["adir", "frozen.mcap", "frozendir", "old.mcap"],
        );
        let _ = Command::new("chattr").args(["-i", &fd]).status();
        r?;
        let _ = std::fs::remove_dir(&fdir);
        let f = frozen.display().to_string();
        let r = run(
            "logimmutable",
            &f,
            &[&f, "already exists"],
            &["adir", "frozen.mcap", "old.mcap"],
        );
        let _ = Command::new("chattr").args(["-i", &f]).status();
        r?;
    } else {
        eprintln!("chattr +i not possible here: the immutable case is not exercised");
        let _ = std::fs::remove_file(&frozen);
    }
    Ok(())
}

/// Contract (issue 7 §5, §2): `--prefix` errors name the flag when it was given, and
/// `$TAUT_PREFIX` when it came from there; `--duration` must be a positive number of
/// seconds that a clock can hold; the `{standby}` placeholder (it always expanded to
/// nothing) is refused. Nothing starts.
#[test]
fn bad_arguments_are_refused_naming_their_source() -> Result<(), String> {
    let dir = Scratch::new("hard-args")?;
    let args = up_args("bad/one", &dir.path("prefix.mcap"), &[]);
    let r = run_taut(&args, &dir.dir)?;
    assert!(!r.status.success(), "{r}");
    assert!(
        r.stderr.contains("--prefix: prefix `bad/one` must be"),
        "{r}"
    );
    assert!(
        !r.stderr.contains("TAUT_PREFIX") && r.printed_only_a_refusal(),
        "{r}"
    );
    let bin = ensure_built()?.join("taut");
    let out = Command::new(&bin)
        .args(["up", "--log", &dir.path("env.mcap").display().to_string()])
        .env("TAUT_PREFIX", "bad/env")
        .current_dir(&dir.dir)
        .output()
        .map_err(|e| e.to_string())?;
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("$TAUT_PREFIX") && err.contains("bad/env"),
        "{err}"
    );
    let stop = run_taut(&["stop", "--prefix", "bad/one"].map(String::from), &dir.dir)?;
    assert!(
        !stop.status.success() && stop.stderr.contains("--prefix"),
        "{stop}"
    );
    for d in ["0", "-1", "nan", "1e308"] {
        let arg = format!("--duration={d}");
        refused(&dir, "duration", &[&arg], &["--duration"], &[])?;
    }
    let text = std::fs::read_to_string(shipped_launch()).map_err(|e| e.to_string())?;
    let file = dir.path("standby.toml");
    let text = text.replacen("\"--slot\", \"a\"]", "\"--slot\", \"a\", \"{standby}\"]", 1);
    std::fs::write(&file, text).map_err(|e| e.to_string())?;
    refused(
        &dir,
        "standby",
        &[&file.display().to_string()],
        &["standby.toml", "unknown placeholder `{standby}`"],
        &["standby.toml"],
    )?;
    Ok(())
}

/// Contract (issue 7 §5): a start that fails prints the error alone: the process that
/// failed and its output, no summary (not with `--json` either), a non-zero exit.
/// A regression: an empty 30-line summary printed before the error.
#[test]
fn a_failed_start_prints_the_error_alone() -> Result<(), String> {
    let _g = heavy();
    let dir = Scratch::new("hard-start")?;
    let broken = launch_without(
        &dir,
        "broken.toml",
        &["planner"],
        "[[process]]\nname = \"planner\"\nbinary = \"/bin/sh\"\nargs = [\"-c\", \"echo no such trajectory >&2; exit 3\"]\n",
    )?;
    let mut args = up_args(&unique_prefix("start"), &dir.path("run.mcap"), &[]);
    args.push(broken);
    let r = run_taut(&args, &dir.dir)?;
    assert!(!r.status.success(), "{r}");
    for w in [
        "process `planner` failed to start",
        "exit code 3",
        "no such trajectory",
    ] {
        assert!(r.stderr.contains(w), "stderr lacks `{w}`:\n{r}");
    }
    assert!(r.printed_only_a_refusal(), "a summary was printed:\n{r}");
    for w in ["RMSE", "ticks ", "latency"] {
        assert!(!r.stderr.contains(w), "summary words in stderr:\n{r}");
    }
    Ok(())
}

/// Contract (issue 7 §2): a set that starts but never completes a control tick (here a
/// camera source that publishes nothing) fails the run a few seconds after the Arm,
/// saying which tick it waited for and how many ticks each node made since. Bounded by
/// the hang guard. A regression: a run that goes on for ever with 0 ticks.
#[test]
fn no_control_tick_after_the_arm_fails_the_run_with_the_reason() -> Result<(), String> {
    let _g = heavy();
    let dir = Scratch::new("hard-notick")?;
    // driveio's watchdog (50 ms) would catch the silent camera first, as it must;
    // here it is made lenient so the no-tick rule, the launcher's own backstop, shows.
    let silent = launch_without(
        &dir,
        "silent.toml",
        &["mocap", "driveio"],
        "[[process]]\nname = \"mocap\"\nrole = \"mocap\"\nbinary = \"/bin/sh\"\n\
         args = [\"-c\", \"exec sleep 120\"]\nwait_ready = false\n\
         [[process]]\nname = \"driveio\"\nrole = \"driveio\"\nbinary = \"taut-driveio\"\n\
         args = [\"--rate\", \"{rate}\", \"--watchdog-periods\", \"100000\"]\n",
    )?;
    let mut args = up_args(
        &unique_prefix("notick"),
        &dir.path("run.mcap"),
        &["--duration", "60"],
    );
    args.push(silent);
    let r = run_taut(&args, &dir.dir)?;
    assert!(!r.status.success(), "{r}");
    let v = r.json()?;
    assert_eq!(v["ended_by"], "failure", "{r}");
    let why = v["failures"][0].as_str().unwrap_or_default();
    // The silent process is the camera source itself: mocap records the frames the
    // chain runs on (`camera`), so the reason is that the camera never reached the tick.
    for w in [
        "no control tick within 5 s after Arm",
        "the camera never reached the Arm tick",
        "ticks since Arm",
        "driveio 0",
    ] {
        assert!(why.contains(w), "`{w}` not in {why}\n{r}");
    }
    Ok(())
}

/// Contract (issue 7 §2): a waypoint file with a silly number (a 1e6 s ramp, a crawling
/// or a supersonic speed, too many points) is refused at once by its bounds, by `taut
/// up` and `taut sim` alike, naming the key and the limit; nothing starts. `taut sim`
/// bounds the rate as `taut up` does. Bounded by the hang guard. A regression: `taut up
/// --duration 2` spinning at 100 % CPU for ever in the feasibility walk, `taut sim`
/// hanging on the same file or on `--rate 1e9`.
#[test]
fn a_trajectory_with_silly_numbers_is_refused_at_once_by_up_and_sim() -> Result<(), String> {
    let dir = Scratch::new("hard-ramp")?;
    let cases = [
        (
            "slow.toml",
            "speed_mm_s = 20.0\nramp_s = 1e6\n",
            "ramp_s",
            "from 0.01 to 600 s",
        ),
        (
            "crawl.toml",
            "speed_mm_s = 1e-9\n",
            "speed_mm_s",
            "from 0.1 to 500 mm/s",
        ),
        (
            "zoom.toml",
            "speed_mm_s = 1e308\n",
            "speed_mm_s",
            "got 1e308",
        ),
    ];
    let mut keep: Vec<&str> = Vec::new();
    for (name, extra, key, limit) in cases {
        let f = dir.path(name);
        std::fs::write(
            &f,
            format!("waypoints_mm = [[0.0, 0.0, 0.0], [50.0, 0.0, 0.0]]\n{extra}"),
        )
        .map_err(|e| e.to_string())?;
        let fs = f.display().to_string();
        keep.push(name);
        refused(
            &dir,
            "ramp",
            &["--duration", "2", "--trajectory", &fs],
            &[name, key, limit],
            &keep,
        )?;
        let r = run_taut(&["sim".into(), "--trajectory".into(), fs.clone()], &dir.dir)?;
        assert!(!r.status.success(), "taut sim ran {name}:\n{r}");
        assert!(r.stderr.contains(key) && r.stderr.contains(limit), "{r}");
    }
    for rate in ["1e9", "1", "nan"] {
        let r = run_taut(&["sim".into(), "--rate".into(), rate.into()], &dir.dir)?;
        assert!(!r.status.success(), "taut sim --rate {rate} ran:\n{r}");
        assert!(
            r.stderr.contains("--rate") && r.stderr.contains("from 10 to 10000"),
            "{r}"
        );
    }
    Ok(())
}

/// The lab robot file with `old` replaced by `new`, written into the scratch folder.
fn robot_edit(dir: &Scratch, name: &str, old: &str, new: &str) -> Result<String, String> {
    let text = taut::robot::LAB_6C3D;
    if !text.contains(old) {
        return Err(format!("`{old}` is not in the lab robot file"));
    }
    let p = dir.path(name);
    std::fs::write(&p, text.replacen(old, new, 1)).map_err(|e| e.to_string())?;
    Ok(p.display().to_string())
}

/// Contract (issue 7 §4, §5): a robot file whose geometry or numbers are nonsense is
/// refused by `taut up` (before anything starts) and `taut sim`, naming the file, the
/// key and the physical reason, every number written for people (no 310-digit 1e308):
/// an anchor outside the frame or at -1e308 mm, an attachment 5 m from the platform's
/// centre, a duplicate cable name, f_max = 1e308 N, a drive bandwidth of 1e9 Hz, a mass
/// of 1e308 kg, and a value of the wrong type (its key, not `<syntax>`). A regression:
/// any of them accepted (they ran into faults or passed silently).
#[test]
fn a_robot_file_with_nonsense_numbers_is_refused_naming_key_and_reason() -> Result<(), String> {
    let dir = Scratch::new("hard-robot")?;
    let cases = [
        (
            "anchor_mm = [562.9, 325.0, 0.0]",
            "anchor_mm = [900.0, 325.0, 0.0]",
            "cable[0].anchor_mm",
            "outside the frame",
        ),
        (
            "anchor_mm = [0.0, -650.0, 0.0]",
            "anchor_mm = [0.0, -1e308, 0.0]",
            "cable[2].anchor_mm",
            "-1e308 mm",
        ),
        (
            "attach_mm = [0.0, -60.0, -30.0]",
            "attach_mm = [0.0, -5000.0, -30.0]",
            "cable[2].attach_mm",
            "leaves no workspace",
        ),
        (
            "name = \"lower-2\"",
            "name = \"lower-1\"",
            "cable[1].name",
            "unique",
        ),
        (
            "f_max_n = 150.0 ",
            "f_max_n = 1e308 ",
            "f_max_n",
            "got 1e308",
        ),
        (
            "bandwidth_hz = 40.0 ",
            "bandwidth_hz = 1e9 ",
            "drive.bandwidth_hz",
            "from 0.1 to 1000 Hz",
        ),
        (
            "mass_kg = 1.0 ",
            "mass_kg = 1e308 ",
            "mass_kg",
            "from a gram to a tonne",
        ),
        (
            "mass_kg = 1.0 ",
            "mass_kg = \"heavy\" ",
            "`mass_kg`",
            "invalid type",
        ),
    ];
    let mut keep: Vec<String> = Vec::new();
    for (i, (old, new, key, why)) in cases.iter().enumerate() {
        let name = format!("robot-{i}.toml");
        let f = robot_edit(&dir, &name, old, new)?;
        keep.push(name.clone());
        let k: Vec<&str> = keep.iter().map(String::as_str).collect();
        let r = refused(&dir, "robot", &["--robot", &f], &[&name, key, why], &k)?;
        assert!(
            !r.stderr.contains("<syntax>") && r.stderr.len() < 400,
            "{r}"
        );
        let s = run_taut(&["sim".into(), "--robot".into(), f.clone()], &dir.dir)?;
        assert!(!s.status.success(), "taut sim ran {new}:\n{s}");
        assert!(s.stderr.contains(key) && s.stderr.contains(why), "{s}");
    }
    Ok(())
}

/// Contract (issue 7 §5): `--gains` with neither a preset nor a file says what the
/// presets are (`taut up` and `taut sim`). A regression: "cannot read file" alone.
#[test]
fn an_unknown_gains_name_hints_the_presets() -> Result<(), String> {
    let dir = Scratch::new("hard-gains")?;
    refused(
        &dir,
        "simm",
        &["--gains", "simm"],
        &["--gains", "`simm`", "`sim`", "`exp`"],
        &[],
    )?;
    let r = run_taut(&["sim".into(), "--gains".into(), "simm".into()], &dir.dir)?;
    assert!(!r.status.success(), "{r}");
    assert!(
        r.stderr.contains("`sim`") && r.stderr.contains("`exp`"),
        "{r}"
    );
    Ok(())
}

/// Contract (issue 7 §4): gains that saturate the tensions every tick (allowed past the
/// stability check on purpose) make `taut sim` latch what the process set latches
/// (tension's saturation rule: the sim runs the tension stage itself), stop there, flag it at the top of its table and exit
/// non-zero. A regression: 10 001 saturated ticks, 158 N measured, exit 0, no word.
#[test]
fn gains_that_saturate_every_tick_fault_taut_sim_and_exit_non_zero() -> Result<(), String> {
    let dir = Scratch::new("hard-sat")?;
    let text = taut::control::GAINS_SIM.replacen(
        "k_ns_per_m = [30.0, 30.0, 30.0]",
        "k_ns_per_m = [1e9, 1e9, 1e9]",
        1,
    );
    let f = dir.path("huge.toml");
    std::fs::write(&f, format!("allow_unstable = true\n{text}")).map_err(|e| e.to_string())?;
    let fs = f.display().to_string();
    // On the equivalent-cable robot (one cable per drive): on the pairs robot a pair's
    // cable can go slack, so driveio's measured-tension latch may come first.
    let on = ["--robot".to_string(), "lab-6c3d".to_string()];
    let r = run_taut(
        &[&["sim".into(), "--gains".into(), fs.clone()], &on[..]].concat(),
        &dir.dir,
    )?;
    assert!(!r.status.success(), "{r}");
    for w in ["FAULT", "`tension` latched a fault", "saturation"] {
        assert!(r.stdout.contains(w), "`{w}` not in the table:\n{r}");
    }
    assert!(r.stderr.contains("the run latched a fault"), "{r}");
    let j = run_taut(
        &[
            &["sim".into(), "--gains".into(), fs, "--json".into()],
            &on[..],
        ]
        .concat(),
        &dir.dir,
    )?;
    assert!(!j.status.success(), "{j}");
    let v = j.json()?;
    assert_eq!(v["fault"]["node"], "tension", "{j}");
    // The shipped gains: a clean run, no fault.
    let ok = run_taut(&["sim".into(), "--json".into()], &dir.dir)?;
    assert!(ok.status.success(), "{ok}");
    assert!(ok.json()?["fault"].is_null(), "{ok}");
    Ok(())
}

/// Contract (issue 7 §4, FAULTS 23): a waypoint path whose first point is 100 mm from
/// home is approached, not stepped to, and `taut up` (lockstep) and `taut sim` treat it
/// the same way: both run to the end and exit 0, with the same RMSE (well under a
/// millimetre; a stepped reference gave 100 mm errors) and setpoints far from f_max.
/// A regression: the reference stepping at t = 0 (109 N setpoints, a slack cable),
/// `taut sim` hiding it by starting the plant at the first waypoint.
#[test]
fn a_path_away_from_home_is_approached_the_same_way_by_up_and_sim() -> Result<(), String> {
    let _g = heavy();
    let dir = Scratch::new("hard-away")?;
    let f = dir.path("away.toml");
    std::fs::write(
        &f,
        "waypoints_mm = [[100.0, 0.0, 0.0], [100.0, 0.0, 50.0]]\n",
    )
    .map_err(|e| e.to_string())?;
    let fs = f.display().to_string();
    let args = up_args(
        &unique_prefix("away"),
        &dir.path("run.mcap"),
        &["--lockstep", "--trajectory", &fs],
    );
    let up = run_taut(&args, &dir.dir)?;
    assert!(up.status.success(), "{up}");
    let u = up.json()?;
    assert_eq!(u["ended_by"], "trajectory-end", "{up}");
    let sim = run_taut(
        &["sim".into(), "--trajectory".into(), fs, "--json".into()],
        &dir.dir,
    )?;
    assert!(sim.status.success(), "{sim}");
    let s = sim.json()?;
    for ax in ["x", "y", "z"] {
        let (a, b) = (
            u["rmse_mm"][ax].as_f64().unwrap_or(f64::NAN),
            s["rmse_mm"][ax].as_f64().unwrap_or(f64::NAN),
        );
        eprintln!("{ax}: up {a:.4} mm, sim {b:.4} mm");
        assert!(a < 3.0 && b < 3.0, "{ax}: up {a} sim {b}");
        assert!((a - b).abs() < 0.05, "{ax}: up {a} vs sim {b}");
    }
    let top = u["tension_n"]["max"].as_f64().unwrap_or(f64::NAN);
    assert!(top < 40.0, "setpoints up to {top} N");
    Ok(())
}
