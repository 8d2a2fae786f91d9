//! `taut report` and `taut-logger` on what is not a finished taut run, through the real
//! binaries: each refusal exits non-zero and says what the file is; an unfinished log
//! is summarised as unfinished; a missing attachment stops the logger before it writes.
//! None of these starts a process set.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;
use std::process::Command;
use taut::mcaplog::McapLog;
use taut::msg::{Pose, Reference, TensionSetpoint};
use taut::topics;
use taut_tests::{ensure_built, run_taut, Scratch, TautRun};

fn report(args: &[&str], dir: &Scratch) -> Result<TautRun, String> {
    let mut v = vec!["report".to_string()];
    v.extend(args.iter().map(|a| a.to_string()));
    run_taut(&v, &dir.dir)
}

fn text(e: impl std::fmt::Display) -> String {
    e.to_string()
}

fn refused(run: &TautRun, words: &[&str]) {
    assert!(!run.status.success(), "accepted:\n{run}");
    for w in words {
        assert!(run.stderr.contains(w), "`{w}` missing:\n{run}");
    }
    assert!(
        run.printed_only_a_refusal(),
        "printed a summary anyway:\n{run}"
    );
}

/// Writes an MCAP as another tool would: its own library name, one channel, one message.
fn other_mcap(path: &Path, topic: &str, schema: &str, data: &[u8]) -> Result<(), String> {
    let file = BufWriter::new(std::fs::File::create(path).map_err(text)?);
    let mut w = mcap::WriteOptions::new()
        .library("rosbag2 0.15")
        .create(file)
        .map_err(text)?;
    let sid = w.add_schema(schema, "jsonschema", b"{}").map_err(text)?;
    let cid = w
        .add_channel(sid, topic, "json", &BTreeMap::new())
        .map_err(text)?;
    let h = mcap::records::MessageHeader {
        channel_id: cid,
        sequence: 0,
        log_time: 1,
        publish_time: 1,
    };
    w.write_to_known_channel(&h, data).map_err(text)?;
    w.finish().map_err(text)?;
    Ok(())
}

/// Guarantee: `taut report` refuses a valid MCAP of another tool with one unrelated
/// channel, a file that is only the 8-byte MCAP magic, and a `pose` channel holding
/// other JSON: each exits non-zero, prints no summary, and its message names the file,
/// says what it is and why no summary can be made. A regression: an empty summary
/// and exit 0 for a file that is not a taut run.
#[test]
fn report_refuses_files_that_are_not_taut_runs_saying_what_they_are() {
    let dir = Scratch::new("report-refused").unwrap();
    let other = dir.path("chatter.mcap");
    other_mcap(
        &other,
        "/chatter",
        "std_msgs/String",
        br#"{"data": "hello"}"#,
    )
    .unwrap();
    let run = report(&[&other.display().to_string()], &dir).unwrap();
    refused(
        &run,
        &[
            "chatter.mcap",
            "written by `rosbag2 0.15`",
            "not a taut run",
            "`/chatter`",
            "no summary can be made",
        ],
    );
    let magic = dir.path("magic.mcap");
    std::fs::write(&magic, mcap::MAGIC).unwrap();
    let run = report(&[&magic.display().to_string()], &dir).unwrap();
    refused(
        &run,
        &[
            "magic.mcap",
            "only the 8-byte MCAP magic",
            "no summary can be made",
        ],
    );
    let wrong = dir.path("wrong-pose.mcap");
    other_mcap(
        &wrong,
        topics::POSE.name,
        "Pose",
        br#"{"x": 0.1, "y": 0.2}"#,
    )
    .unwrap();
    let run = report(&[&wrong.display().to_string(), "--json"], &dir).unwrap();
    refused(
        &run,
        &[
            "wrong-pose.mcap",
            "channel `pose`",
            "taut `Pose` samples",
            "header",
        ],
    );
    eprintln!("{}", run.stderr.trim());
}

/// Guarantee: `taut report` on a missing file exits non-zero and prints the OS error
/// once, with the path. A regression: the reason printed twice (an error and its
/// source both carrying it), or no path.
#[test]
fn report_on_a_missing_file_prints_the_os_error_once() {
    let dir = Scratch::new("report-missing").unwrap();
    let run = report(&["no-such-run.mcap"], &dir).unwrap();
    refused(&run, &["no-such-run.mcap"]);
    assert_eq!(
        run.stderr.matches("No such file or directory").count(),
        1,
        "{run}"
    );
}

/// A small taut log: 300 ticks of reference (Running), pose and setpoints, finished.
fn small_run(path: &Path) -> Result<(), String> {
    small_run_with(path, &[])
}

/// [`small_run`] with attachments (name, TOML text).
fn small_run_with(path: &Path, attach: &[(&str, &str)]) -> Result<(), String> {
    let mut log = McapLog::create(path, &[("robot", "lab-6c3d".into())]).map_err(text)?;
    for (name, body) in attach {
        log.attach(name, taut::mcaplog::TOML, body.as_bytes())
            .map_err(text)?;
    }
    let r = log.channel::<Reference>(topics::REFERENCE.name);
    let p = log.channel::<Pose>(topics::POSE.name);
    let t = log.channel::<TensionSetpoint>(topics::TENSION.name);
    let (r, p, t) = (r.map_err(text)?, p.map_err(text)?, t.map_err(text)?);
    for k in 0..300u64 {
        let mut rf = Reference {
            phase: taut::msg::PlanPhase::Running.wire(),
            ..Reference::default()
        };
        rf.header.seq = k;
        rf.header.tick = k;
        let mut pose = Pose {
            position_m: [0.001, 0.0, 0.0],
            ..Pose::default()
        };
        pose.header = rf.header;
        let mut sp = TensionSetpoint {
            n_cables: 6,
            tension_n: [10.0; 8],
            ..TensionSetpoint::default()
        };
        sp.header = rf.header;
        log.write(r, &rf, k).map_err(text)?;
        log.write(p, &pose, k).map_err(text)?;
        log.write(t, &sp, k).map_err(text)?;
    }
    log.finish().map_err(text)?;
    Ok(())
}

/// Guarantee: a log that lost its last bytes (a copy cut short, a disk that filled at
/// the end) is summarised from what could be read and reported as unfinished, in the
/// table and as `complete: false` in the JSON, and the exit is non-zero; the same log
/// whole is complete. A regression: a cut file reported as complete, or exit 0.
#[test]
fn report_of_a_log_missing_its_last_bytes_says_unfinished() {
    let dir = Scratch::new("report-cut").unwrap();
    let whole = dir.path("whole.mcap");
    small_run(&whole).unwrap();
    let v = report(&[&whole.display().to_string(), "--json"], &dir)
        .unwrap()
        .json()
        .unwrap();
    assert_eq!(v["complete"], true, "{v}");
    let bytes = std::fs::read(&whole).unwrap();
    for cut in [1usize, 8, 40] {
        let p = dir.path(&format!("cut{cut}.mcap"));
        std::fs::write(&p, &bytes[..bytes.len() - cut]).unwrap();
        let run = report(&[&p.display().to_string()], &dir).unwrap();
        assert!(!run.status.success(), "{run}");
        assert!(run.stderr.contains("the log is unfinished"), "{run}");
        assert!(run.stdout.contains("(unfinished: "), "cut {cut}: {run}");
        let v = report(&[&p.display().to_string(), "--json"], &dir)
            .unwrap()
            .json()
            .unwrap();
        assert_eq!(v["complete"], false, "cut {cut}: {v}");
        assert_eq!(v["ticks"], 300, "cut {cut}: the samples are all there");
    }
}

/// Guarantee: the logger refuses to start when a file it must attach is missing,
/// naming the file and the OS error, and writes no log. A regression: a run recorded
/// without the files it was made from, or a log file left behind.
#[test]
fn logger_refuses_a_missing_attachment_at_start_naming_it() {
    let dir = Scratch::new("logger-attach").unwrap();
    let out = dir.path("run.mcap");
    let missing = dir.path("no-robot.toml");
    let st = Command::new(ensure_built().unwrap().join("taut-logger"))
        .arg("--out")
        .arg(&out)
        .arg(format!("--attach=robot={}", missing.display()))
        .env(
            taut::node::PREFIX_ENV,
            taut_tests::unique_prefix("lgattach"),
        )
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(!st.status.success(), "{err}");
    let want = format!(
        "--attach robot={}: cannot read {}",
        missing.display(),
        missing.display()
    );
    assert!(err.contains(&want) && err.contains("No such file"), "{err}");
    assert!(!out.exists(), "a log was written");
}

/// Guarantee: `taut report LOG --extract DIR` refuses a log that holds no attachments,
/// saying it cannot be rerun from the log alone. A regression: an empty folder and a
/// rerun command that points at nothing.
#[test]
fn extract_from_a_log_without_attachments_is_refused() {
    let dir = Scratch::new("report-noattach").unwrap();
    let log = dir.path("run.mcap");
    small_run(&log).unwrap();
    let out = dir.path("files").display().to_string();
    let run = report(&[&log.display().to_string(), "--extract", &out], &dir).unwrap();
    refused(
        &run,
        &["holds no attachments", "cannot be rerun from the log alone"],
    );
}

/// Guarantee: `--extract DIR` never overwrites a file already in DIR without `--force`:
/// it refuses naming the file and writes nothing; with `--force` it writes. A
/// regression: a robot file in the folder overwritten without a word.
#[test]
fn extract_refuses_to_overwrite_without_force() {
    let dir = Scratch::new("report-extract-force").unwrap();
    let log = dir.path("run.mcap");
    small_run_with(&log, &[("robot", "name = \"from-the-log\"\n")]).unwrap();
    let out = dir.path("files");
    let args = |force: bool| {
        let mut v = vec![log.display().to_string(), "--extract".into()];
        v.push(out.display().to_string());
        if force {
            v.push("--force".into());
        }
        v
    };
    let first = run_taut(
        &[vec!["report".to_string()], args(false)].concat(),
        &dir.dir,
    )
    .unwrap();
    assert!(first.status.success(), "{first}");
    let written: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .collect();
    assert_eq!(written.len(), 1, "{written:?}");
    std::fs::write(&written[0], "mine\n").unwrap();
    let again = run_taut(
        &[vec!["report".to_string()], args(false)].concat(),
        &dir.dir,
    )
    .unwrap();
    refused(&again, &["already exists", "--force"]);
    assert_eq!(std::fs::read_to_string(&written[0]).unwrap(), "mine\n");
    let forced = run_taut(&[vec!["report".to_string()], args(true)].concat(), &dir.dir).unwrap();
    assert!(forced.status.success(), "{forced}");
    assert!(std::fs::read_to_string(&written[0])
        .unwrap()
        .contains("from-the-log"));
}
