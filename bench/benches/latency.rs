//! Control-path latency of the real process set: `cargo bench -p taut-bench --bench latency`.
//!
//! Runs `taut up` on the simulated robot twice, side by side in one run:
//! - `real-time`: 1 kHz on absolute deadlines, every stage woken by its input
//!   (event mode): the lab's configuration;
//! - `lockstep`: the sim waits for each tick's command, so every hop is woken
//!   while the previous one has just run (hot caches, no idle wake-up).
//!
//! From the MCAP log (read by `taut::runlog`, whose `chain_latency` `taut report` uses
//! too) it takes, per tick, the hop latencies camera→pose→wrench→tension→drive and the
//! end-to-end latency from the camera measurement to the drive command, and prints
//! p50/p90/p99/p99.9/max (`taut::stats`) and the ratio of the two modes. It never
//! fails on a time.
//!
//! `TAUT_BENCH_SECONDS` sets the real-time duration (default 10 s).

use std::path::Path;
use std::process::Command;
use taut::runlog::RunLog;
use taut_bench::{figures, Figures};

struct Run {
    name: &'static str,
    rows: Vec<(String, Figures)>,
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
    // The same hops and end-to-end latency `taut report` summarises, from the same reader.
    let chain = RunLog::read(&log)
        .map_err(|e| e.to_string())?
        .chain_latency();
    let mut rows: Vec<(String, Figures)> = chain
        .hops
        .iter()
        .map(|(hop, v)| (hop.replace("->", " -> "), figures(v)))
        .collect();
    rows.push((
        "camera measurement -> drive command".into(),
        figures(&chain.end_to_end_us),
    ));
    Ok(Run { name, rows, misses })
}

fn print(r: &Run) {
    println!("\n{} (deadline misses reported: {})", r.name, r.misses);
    println!(
        "  {:<38} {:>8} {:>8} {:>8} {:>8} {:>9} {:>8}",
        "µs", "p50", "p90", "p99", "p99.9", "max", "n"
    );
    for (name, f) in &r.rows {
        taut_bench::print_row(name, 38, f);
    }
}

fn main() {
    let Some(taut_bench::ProcessBench {
        bin,
        dir,
        seconds: secs,
    }) = taut_bench::ProcessBench::setup("latency")
    else {
        return;
    };
    println!("taut control-path latency: simulated robot, spiral-sim, smc-ht, event wake-up");
    let dur = format!("{secs}");
    let results = [
        run(&bin, "real-time 1 kHz", &["--duration", &dur], &dir),
        run(&bin, "lockstep", &["--lockstep"], &dir),
    ];
    for r in &results {
        match r {
            Ok(r) => print(r),
            Err(e) => println!("\n{e}"),
        }
    }
    if let [Ok(rt), Ok(ls)] = &results {
        println!("\nratio real-time / lockstep (p50, p99):");
        for ((name, a), (_, b)) in rt.rows.iter().zip(&ls.rows) {
            println!(
                "  {:<38} {:>6.2}x {:>6.2}x",
                name,
                a.p.p50 / b.p.p50.max(1e-9),
                a.p.p99 / b.p.p99.max(1e-9)
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
