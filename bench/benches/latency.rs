//! Control-path latency of the real process set: `cargo bench -p taut-bench --bench latency`.
//!
//! Runs `taut up` on the simulated robot twice, side by side in one run:
//! - `real-time`: 1 kHz on absolute deadlines, every stage woken by its input
//!   (event mode): the lab's configuration;
//! - `lockstep`: the sim waits for each tick's command, so every hop is woken
//!   while the previous one has just run (hot caches, no idle wake-up).
//!
//! From the MCAP log it computes, per tick, the hop latencies
//! camera→pose→wrench→tension→drive and the end-to-end latency from the
//! camera measurement to the drive command, and prints p50/p90/p99/p99.9/max
//! and the ratio of the two modes. It never fails on a time.
//!
//! `TAUT_BENCH_SECONDS` sets the real-time duration (default 10 s).

use serde::Deserialize;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use taut::mcaplog::scan_log;
use taut_bench::{percentile, Summary};

#[derive(Deserialize)]
struct Hdr {
    tick: u64,
    t_meas_ns: u64,
    t_pub_ns: u64,
}

#[derive(Deserialize)]
struct AnySample {
    header: Hdr,
    #[serde(default)]
    mode: Option<u32>,
}

const STAGES: [&str; 5] = ["camera", "pose", "wrench/a", "tension", "drive/command"];

/// Publish times per stage, per tick.
fn stage_times(log: &Path) -> Result<(HashMap<u64, [u64; 5]>, HashMap<u64, u64>), String> {
    let mut times: HashMap<u64, [u64; 5]> = HashMap::new();
    let mut meas: HashMap<u64, u64> = HashMap::new();
    scan_log(log, |m| {
        let Some(i) = STAGES.iter().position(|s| *s == m.topic) else {
            return;
        };
        let Ok(s) = m.decode::<AnySample>() else {
            return;
        };
        // Only the active controller's commands are a stage of the chain.
        if m.topic == "wrench/a" && s.mode != Some(1) {
            return;
        }
        let e = times.entry(s.header.tick).or_insert([0; 5]);
        if e[i] == 0 {
            e[i] = s.header.t_pub_ns;
        }
        meas.entry(s.header.tick).or_insert(s.header.t_meas_ns);
    })
    .map_err(|e| e.to_string())?;
    Ok((times, meas))
}

fn summary(mut v: Vec<f64>) -> (Summary, f64, f64) {
    let s = taut_bench::summarize(&mut v);
    (s, percentile(&v, 0.9), percentile(&v, 0.999))
}

struct Run {
    name: &'static str,
    rows: Vec<(String, Summary, f64, f64)>,
    misses: u64,
}

fn run(bin: &Path, name: &'static str, extra: &[&str], dir: &Path) -> Result<Run, String> {
    let log = dir.join(format!("{name}.mcap"));
    let prefix = format!("lat{}{}", std::process::id(), &name[..2]);
    let out = Command::new(bin.join("taut"))
        .args([
            "up",
            "--quiet",
            "--json",
            "--trajectory",
            "spiral-sim",
            "--prefix",
            &prefix,
            "--log",
        ])
        .arg(&log)
        .args(extra)
        .output()
        .map_err(|e| format!("cannot run taut: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "taut up ({name}) failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let v: serde_json::Value =
        serde_json::from_slice(&out.stdout).map_err(|e| format!("taut up --json: {e}"))?;
    let misses = v["deadline_misses"].as_u64().unwrap_or(0);
    let (times, meas) = stage_times(&log)?;
    let mut rows = Vec::new();
    for h in 0..4 {
        let d: Vec<f64> = times
            .values()
            .filter(|t| t[h] > 0 && t[h + 1] >= t[h])
            .map(|t| (t[h + 1] - t[h]) as f64 / 1e3)
            .collect();
        let (s, p90, p999) = summary(d);
        rows.push((format!("{} -> {}", STAGES[h], STAGES[h + 1]), s, p90, p999));
    }
    let e2e: Vec<f64> = times
        .iter()
        .filter_map(|(k, t)| {
            meas.get(k)
                .filter(|m| t[4] >= **m)
                .map(|m| (t[4] - m) as f64 / 1e3)
        })
        .collect();
    let (s, p90, p999) = summary(e2e);
    rows.push(("camera measurement -> drive command".into(), s, p90, p999));
    Ok(Run { name, rows, misses })
}

fn print(r: &Run) {
    println!("\n{} (deadline misses reported: {})", r.name, r.misses);
    println!(
        "  {:<38} {:>8} {:>8} {:>8} {:>8} {:>9} {:>8}",
        "µs", "p50", "p90", "p99", "p99.9", "max", "n"
    );
    for (name, s, p90, p999) in &r.rows {
        println!(
            "  {:<38} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>9.1} {:>8}",
            name, s.p50, p90, s.p99, p999, s.max, s.count
        );
    }
}

fn main() {
    let secs = std::env::var("TAUT_BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .unwrap_or(10.0);
    let bin = match taut_tests::ensure_built() {
        Ok(b) => b,
        Err(e) => {
            eprintln!("latency bench: {e}");
            return;
        }
    };
    let dir: PathBuf = std::env::temp_dir().join(format!("taut-latency-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    println!("taut control-path latency: simulated robot, spiral-sim, smc-ht, event wake-up");
    let dur = format!("{secs}");
    let results = [
        run(&bin, "real-time 1 kHz", &["--duration", &dur], &dir),
        run(&bin, "lockstep", &[], &dir),
    ];
    for r in &results {
        match r {
            Ok(r) => print(r),
            Err(e) => println!("\n{e}"),
        }
    }
    if let [Ok(rt), Ok(ls)] = &results {
        println!("\nratio real-time / lockstep (p50, p99):");
        for ((name, a, _, _), (_, b, _, _)) in rt.rows.iter().zip(&ls.rows) {
            println!(
                "  {:<38} {:>6.2}x {:>6.2}x",
                name,
                a.p50 / b.p50.max(1e-9),
                a.p99 / b.p99.max(1e-9)
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
