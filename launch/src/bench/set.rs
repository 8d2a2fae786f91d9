//! The process set under measurement: `taut up --wake MODE` for `--seconds`, its
//! process tree sampled from `/proc` while it runs, and its log read afterwards.

use super::{logview, procstat, progress, BenchArgs};
use anyhow::{bail, Context, Result};
use serde_json::Value;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// What one run of the process set gave.
pub struct SetRun {
    pub summary: crate::report::Summary,
    /// Per node, the stage step's compute time (see [`logview::compute_us`]).
    pub compute_us: Value,
    /// Status counts of the Running ticks' setpoints.
    pub tension_status: Value,
    /// Ticks whose reference is Running.
    pub ticks_running: u64,
    /// The raw latencies, for the plots.
    pub raw: logview::Raw,
    pub cpu_pct: std::collections::BTreeMap<String, f64>,
    pub applied: std::collections::BTreeMap<String, procstat::Applied>,
    pub ended_by: Value,
    pub failures: Value,
    /// `--group`'s stages when this was the grouped set.
    pub group: Option<String>,
    /// Host steal while it ran, % of the CPU time (vmstat's `st`).
    pub steal_pct: Option<f64>,
    /// The 1-minute load average before and after it.
    pub load_1min: (Option<f64>, Option<f64>),
}

/// Runs `taut up --wake MODE` (with `--group STAGES` when `group`; with its live view,
/// or `--view off` when not `view`) for `--seconds` and reads its log.
pub fn run_set(
    a: &BenchArgs,
    exe: &Path,
    dir: &Path,
    mode: &str,
    group: Option<&str>,
    view: bool,
) -> Result<SetRun> {
    let (grouped, tag) = match group {
        Some(_) => ("-grouped", "g"),
        None => ("", ""),
    };
    let name = format!("{mode}{grouped}{}", if view { "" } else { ".view-off" });
    let log = dir.join(format!("{name}.mcap"));
    let prefix = format!(
        "bench{}{}{tag}{}",
        std::process::id(),
        &mode[..2],
        u8::from(view)
    );
    let mut cmd = Command::new(exe);
    cmd.arg("up");
    if let Some(f) = &a.launch_file {
        cmd.arg(f);
    }
    cmd.args([
        "--quiet",
        "--json",
        "--wake",
        mode,
        "--trajectory",
        "spiral-exp",
    ])
    .args([
        "--rate",
        &a.rate.to_string(),
        "--duration",
        &a.seconds.to_string(),
    ])
    .args(["--prefix", &prefix, "--log"])
    .arg(&log)
    // The bench reports the rate the set achieved; it does not fail on it.
    .args(["--min-on-time", "0"]);
    if let Some(s) = &a.sched {
        cmd.args(["--sched", s]);
    }
    if let Some(g) = group {
        cmd.args(["--group", g]);
    }
    if !view {
        cmd.args(["--view", "off"]);
    }
    let out_path = dir.join(format!("{name}.up.json"));
    let err_path = dir.join(format!("{name}.up.err"));
    let child = cmd
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out_path)?)
        .stderr(std::fs::File::create(&err_path)?)
        .spawn()
        .context("cannot start `taut up`")?;
    let grouped = group.map_or(String::new(), |g| format!(" --group {g}"))
        + if view { "" } else { " --view off" };
    progress(
        a,
        &format!(
            "{mode}: taut up --wake {mode}{grouped} for {} s after the Arm",
            a.seconds
        ),
    );
    let (ticks0, load0) = (procstat::cpu_ticks(), procstat::load_1min());
    let (status, watch) = watch_child(a, child)?;
    let steal_pct = procstat::steal_pct(ticks0, procstat::cpu_ticks());
    let stdout = std::fs::read_to_string(&out_path).unwrap_or_default();
    let err = std::fs::read_to_string(&err_path).unwrap_or_default();
    // A run that latched a fault (a stall on a loaded machine trips the drive watchdog)
    // still has figures up to its end: reported, with the failure beside them.
    let Ok(up) = serde_json::from_str::<Value>(&stdout) else {
        bail!(
            "`taut up` failed ({status}) and printed no summary: {}",
            err.trim()
        );
    };
    if !status.success() {
        progress(
            a,
            &format!(
                "{mode}: `taut up` ended with a failure (reported): {}",
                err.trim()
            ),
        );
    }
    let runlog = taut::runlog::RunLog::read(&log)?;
    let summary = crate::report::summarize_log(&runlog)?;
    let (tension_status, ticks_running) = logview::tension_status(&runlog);
    Ok(SetRun {
        summary,
        compute_us: logview::compute_us(&runlog),
        tension_status,
        ticks_running,
        raw: logview::raw(&runlog),
        cpu_pct: watch.cpu_pct(a.seconds * 0.6),
        applied: watch.applied(),
        ended_by: up["ended_by"].clone(),
        failures: up["failures"].clone(),
        group: group.map(str::to_string),
        steal_pct,
        load_1min: (load0, procstat::load_1min()),
    })
}

/// Samples the child's process tree every 200 ms until it exits; a progress line.
fn watch_child(
    a: &BenchArgs,
    mut child: Child,
) -> Result<(std::process::ExitStatus, procstat::Watch)> {
    let mut watch = procstat::Watch::new(child.id());
    let start = Instant::now();
    let bound = Duration::from_secs_f64(a.seconds + 120.0);
    // On a terminal the line is rewritten in place; elsewhere a plain line every 10 s.
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let mut next_plain = 10.0;
    loop {
        if let Some(st) = child.try_wait()? {
            if !a.json && tty {
                eprintln!();
            }
            return Ok((st, watch));
        }
        watch.sample();
        let t = start.elapsed().as_secs_f64();
        if !a.json && tty {
            eprint!("\r  running {t:5.1} s");
        } else if !a.json && t >= next_plain {
            eprintln!("  running {t:5.1} s");
            next_plain += 10.0;
        }
        if start.elapsed() > bound {
            let _ = child.kill();
            let _ = child.wait();
            bail!("`taut up` did not end within {} s", bound.as_secs());
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}
