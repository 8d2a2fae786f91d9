//! `taut bench`: the control loop's latency per hop and end to end, against baselines
//! measured in the same run.
//!
//! For each wake mode asked for it runs the real process set (`taut up`, the same
//! binary, the same launch file, `--wake MODE`) in real time on the simulated robot
//! with the logger, samples every process's CPU time and scheduling from `/proc` while
//! it runs, and reads the latencies from the run's MCAP log afterwards (the summary of
//! `taut report`: `taut::runlog` and `taut::stats`, the one percentile
//! implementation). Then, one after the other, the baseline chains of [`chain`] with
//! the same hop count, rate and payloads: the floor of the mode (bare iceoryx2 woken
//! the same way), UDP sockets, and a busy-polling chain. It prints a summary table
//! and the ratios, or one JSON object (`--json`), and can append the result as one
//! JSON line to a file (`--out`). It never fails on a figure.

mod baseline;
pub mod chain;
mod logview;
mod plot;
mod procstat;
mod report;
mod set;
mod solver;

use anyhow::{anyhow, bail, Context, Result};
use clap::{Args, ValueEnum};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::Command;
use taut::stats::Percentiles;

/// What `taut bench --help` says after the flags.
pub const AFTER_HELP: &str = "\
What it reports, per mode (and in --json):
  e2e_us, hops          latency camera -> drive command and per hop, µs (min, p50, p90,
                        p99, p99.9, max), from the run's MCAP log
  compute_us            per node, the compute time of its stage step (each step that
                        published: the controller's law, the tension solve, driveio's
                        limiter with its backend write), since the node was first
                        Running, µs (n, p50, p99, max); timed by the driver around the
                        step, carried in its health beats (`taut status` shows the
                        last second's p99)
  tension_status        the status of each Running tick's setpoint, counted
  ticks, ticks_running, achieved_rate_hz, deadline_misses, cpu_pct, realtime (applied)
  baselines, ratios     floor (bare iceoryx2 woken the same way), sockets (UDP),
                        busy-poll, run one after the other; taut / each at p50 and p99
With --group STAGES (e.g. controller,tension,driveio), per mode:
  separate, grouped     each the object above: the set as one process per stage, then
                        with STAGES in one process (`taut up --group`), in this run
  group_ratio           grouped / separate end to end, at p50 and p99
  steal_pct             host steal while each set ran (vmstat's st): on a shared VM
                        a figure measured under steal is the neighbours' as much as ours
Rate: one per run, 1 kHz by default; --rate takes 10 to 10000 Hz, the same range
as `taut up` (the set and every baseline chain run at that one rate).
The tension solver micro-benchmark: `taut bench --solver` from the source tree, or
`cargo bench -p taut-bench --bench tension`. docs/realtime.md has the figures.";

/// Whether the process set runs with its live view.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ViewArg {
    /// With the launch file's view (as `taut up` runs).
    On,
    /// Without a view (`taut up --view off`).
    Off,
    /// Twice, in one run: without the view, then with it; the result is the run with
    /// it, and `view_off` and the ratios on over off say what the view costs.
    Both,
}

/// Which wake modes to measure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModeArg {
    /// Every stage blocks on its inputs' events (the default of `taut up`).
    Event,
    /// Every stage sleeps until just before its input is due, then polls.
    LowLatency,
    /// Both, one after the other, in one run.
    Both,
}

/// `taut bench`: measure the control loop's latency against its baselines.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Wake mode of the process set: event, low-latency or both.
    #[arg(long, value_enum, default_value = "event")]
    pub mode: ModeArg,
    /// Control rate, Hz (10 ..= 10000).
    #[arg(long, default_value_t = 1000.0)]
    pub rate: f64,
    /// How long each measurement runs, s (the process set counts from its Arm; each
    /// baseline chain runs as long).
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Launch file for the process set (default: as `taut up`).
    #[arg(long)]
    pub launch_file: Option<PathBuf>,
    /// Scheduling policy of every process, set and baselines alike: other, fifo:PRIO,
    /// rr:PRIO (refused settings warn and run on; the result says what applied).
    #[arg(long)]
    pub sched: Option<String>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Append the result as one JSON line (with the commit and the machine) to FILE.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write SVG figures of each mode into DIR: `MODE_latency_cdf.svg` (end to end and
    /// the three baselines: CDF on a log axis, and the tail), `MODE_hops_cdf.svg` (one
    /// curve per hop), `MODE_latency_over_time.svg` (so that stalls show).
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// Instead of the process set: the tension solver micro-benchmark, the same code as
    /// `cargo bench -p taut-bench --bench tension` (which this runs, from the taut source
    /// tree this is started in or under): pseudoinverse, clarabel built fresh, clarabel
    /// kept alive and the production path over the same 20 000 ticks.
    #[arg(long)]
    pub solver: bool,
    /// Keep the run's logs (MCAP and per-process output) in DIR.
    #[arg(long)]
    pub keep: Option<PathBuf>,
    /// Also run these stages as one process (`taut up --group STAGES`, e.g.
    /// `controller,tension,driveio`) and report both sets side by side, measured in this
    /// one invocation: the separate set first, then the grouped one, then the baselines
    /// once for both. With --json: {"separate": {...}, "grouped": {...}, "group_ratio":
    /// {"p50", "p99"}} (grouped ÷ separate, end to end), per mode.
    #[arg(long, value_name = "STAGES")]
    pub group: Option<String>,
    /// The live view: on (as `taut up` runs), off, or both (the set without it, then
    /// with it, in one run: the view's cost on the control path).
    #[arg(long, value_enum, default_value = "on")]
    pub view: ViewArg,
}

/// The wake modes of a mode argument.
fn modes(m: ModeArg) -> Vec<&'static str> {
    match m {
        ModeArg::Event => vec!["event"],
        ModeArg::LowLatency => vec!["low-latency"],
        ModeArg::Both => vec!["event", "low-latency"],
    }
}

/// Figures of one latency distribution, µs, as the JSON carries them.
fn pct_json(p: Option<&Percentiles>) -> Value {
    match p {
        Some(p) => json!({
            "n": p.n, "min": p.min, "p50": p.p50, "p90": p.p90, "p99": p.p99,
            "p999": p.p999, "max": p.max,
        }),
        None => json!({"n": 0}),
    }
}

pub fn run_bench(a: BenchArgs) -> Result<()> {
    if a.solver {
        return solver::solver_bench();
    }
    taut::service::check_rate(a.rate).map_err(|why| anyhow!("--rate: {why}"))?;
    if !(a.seconds.is_finite() && a.seconds >= 1.0 && a.seconds <= 600.0) {
        bail!("--seconds: must be from 1 to 600 s");
    }
    if let Some(s) = &a.sched {
        taut::realtime::Policy::parse(s).map_err(|why| anyhow!("--sched: {why}"))?;
    }
    let exe = std::env::current_exe().context("taut bench: cannot find its own binary")?;
    let dir = match &a.keep {
        Some(d) => d.clone(),
        None => std::env::temp_dir().join(format!("taut-bench-{}", std::process::id())),
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("{}", dir.display()))?;
    let mut results = serde_json::Map::new();
    for mode in modes(a.mode) {
        let r = bench_mode(&a, &exe, &dir, mode);
        let v = match r {
            Ok(v) => v,
            Err(e) => {
                let _ = cleanup(&a, &dir);
                return Err(e.context(format!("taut bench ({mode})")));
            }
        };
        results.insert(mode.to_string(), v);
    }
    cleanup(&a, &dir)?;
    let out = if results.len() == 1 {
        results
            .into_iter()
            .next()
            .map(|(_, v)| v)
            .unwrap_or(Value::Null)
    } else {
        Value::Object(results)
    };
    if a.json {
        crate::out::json_pretty(&out)?;
    } else {
        report::print(&out);
    }
    if let Some(f) = &a.out {
        append_line(f, &out)?;
    }
    Ok(())
}

fn cleanup(a: &BenchArgs, dir: &Path) -> Result<()> {
    if a.keep.is_none() {
        std::fs::remove_dir_all(dir).with_context(|| format!("removing {}", dir.display()))?;
    }
    Ok(())
}

/// One JSON line: the result, the commit and the machine.
fn append_line(f: &Path, result: &Value) -> Result<()> {
    use std::io::Write as _;
    let commit = Command::new("git")
        .args(["rev-parse", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .ok();
    let line = json!({
        "commit": commit,
        "version": env!("CARGO_PKG_VERSION"),
        "machine": {"host": host, "cores": procstat::cores(), "kernel": procstat::kernel()},
        "result": result,
    });
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(f)
        .with_context(|| format!("--out {}", f.display()))?;
    writeln!(file, "{line}").with_context(|| format!("--out {}", f.display()))
}

/// The process set in `mode`, then the baselines; with `--group`, the separate set, the
/// grouped set, then the baselines once, and both objects side by side with their ratio.
fn bench_mode(a: &BenchArgs, exe: &Path, dir: &Path, mode: &str) -> Result<Value> {
    let view = a.view != ViewArg::Off;
    let Some(group) = &a.group else {
        let off = match a.view {
            ViewArg::Both => Some(set::run_set(a, exe, dir, mode, None, false)?),
            _ => None,
        };
        let set = set::run_set(a, exe, dir, mode, None, view)?;
        let b = baseline::run_baselines(a, exe, dir, mode)?;
        let mut v = set_json(a, mode, &set, &b, mode)?;
        v["view"] = json!(view);
        v["view_off"] = json!(off
            .as_ref()
            .map(|o| view_off_json(o, set.summary.latency_us.as_ref())));
        return Ok(v);
    };
    if a.view == ViewArg::Both {
        bail!("--group and --view both: each compares two sets; run them apart");
    }
    let separate = set::run_set(a, exe, dir, mode, None, view)?;
    let grouped = set::run_set(a, exe, dir, mode, Some(group), view)?;
    let b = baseline::run_baselines(a, exe, dir, mode)?;
    let sep = set_json(a, mode, &separate, &b, mode)?;
    let grp = set_json(a, mode, &grouped, &b, &format!("{mode}_grouped"))?;
    let ratio = |k: &str| match (sep["e2e_us"][k].as_f64(), grp["e2e_us"][k].as_f64()) {
        (Some(s), Some(g)) if s > 0.0 => json!(g / s),
        _ => Value::Null,
    };
    Ok(json!({
        "group": group,
        "group_ratio": {"p50": ratio("p50"), "p99": ratio("p99")},
        "separate": sep,
        "grouped": grp,
    }))
}

/// The usual bench object of one set's run, against the baselines `b`; `plot_as` names
/// its figures.
fn set_json(
    a: &BenchArgs,
    mode: &str,
    set: &set::SetRun,
    b: &baseline::Baselines,
    plot_as: &str,
) -> Result<Value> {
    let baseline::Baselines {
        json: baselines,
        p50_99,
        raw: raw_baselines,
    } = b;
    let plots = write_plots(a, plot_as, &set.raw, raw_baselines)?;
    let e2e = set.summary.latency_us.as_ref();
    let ratio = |key: &str| -> Value {
        match (e2e, p50_99.get(key)) {
            (Some(e), Some((b50, b99))) if *b50 > 0.0 && *b99 > 0.0 => {
                json!({"p50": e.p50 / b50, "p99": e.p99 / b99})
            }
            _ => Value::Null,
        }
    };
    let hops: serde_json::Map<String, Value> = set
        .summary
        .latency_hops_us
        .iter()
        .map(|(k, p)| (k.clone(), pct_json(Some(p))))
        .collect();
    Ok(json!({
        "mode": mode,
        "rate_hz": a.rate,
        "seconds": a.seconds,
        "cores": procstat::cores(),
        "kernel": procstat::kernel(),
        "load_1min": {"before": set.load_1min.0, "after": set.load_1min.1},
        "e2e_us": pct_json(e2e),
        "hops": hops,
        "deadline_misses": set.summary.deadline_misses,
        "deadline_misses_by_node": set.summary.deadline_misses_by_node,
        "ticks": set.summary.results.ticks,
        "ticks_running": set.ticks_running,
        "achieved_rate_hz": logview::achieved_rate_hz(&set.raw),
        "compute_us": set.compute_us,
        "tension_status": set.tension_status,
        "cpu_pct": set.cpu_pct,
        "realtime": set.applied,
        "sched_asked": a.sched,
        "group": set.group,
        "steal_pct": set.steal_pct,
        "baselines": baselines,
        "ratios": {"e2e_over_floor": ratio("floor_us"), "e2e_over_sockets": ratio("sockets_us"),
                   "e2e_over_busy_poll": ratio("busy_poll_us")},
        "plots": plots,
        "ended_by": set.ended_by,
        "failures": set.failures,
        "view": a.view != ViewArg::Off,
    }))
}

/// `--view both`: the run without the view, and the run with it over it.
fn view_off_json(off: &set::SetRun, on: Option<&Percentiles>) -> Value {
    let e2e = off.summary.latency_us.as_ref();
    let ratio = match (on, e2e) {
        (Some(n), Some(f)) if f.p50 > 0.0 && f.p99 > 0.0 => {
            json!({"p50": n.p50 / f.p50, "p99": n.p99 / f.p99})
        }
        _ => Value::Null,
    };
    json!({
        "e2e_us": pct_json(e2e),
        "deadline_misses": off.summary.deadline_misses,
        "ticks": off.summary.results.ticks,
        "cpu_pct": off.cpu_pct,
        "ended_by": off.ended_by,
        "failures": off.failures,
        "e2e_on_over_off": ratio,
    })
}

/// `--plot`: the figures of `mode` (none without it); their paths.
fn write_plots(
    a: &BenchArgs,
    mode: &str,
    raw: &logview::Raw,
    baselines: &[(String, Vec<f64>)],
) -> Result<Vec<String>> {
    let Some(d) = &a.plot else {
        return Ok(Vec::new());
    };
    let series: Vec<plot::Series<'_>> = baselines
        .iter()
        .map(|(label, us)| plot::Series {
            label: label.clone(),
            us,
        })
        .collect();
    let mut plots = Vec::new();
    for f in plot::write(d, mode, a.rate, raw, &series)? {
        progress(a, &format!("{mode}: plot {}", f.display()));
        plots.push(f.display().to_string());
    }
    Ok(plots)
}

fn progress(a: &BenchArgs, what: &str) {
    if !a.json {
        eprintln!("taut bench: {what}");
    }
}
