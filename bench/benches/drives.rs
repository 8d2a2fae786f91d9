//! The drive backends side by side in one run: `cargo bench -p taut-bench --bench drives`.
//!
//! Runs `taut up` on the simulated robot in real time at 1 kHz twice:
//! - `sim topics`: driveio's drives are the simulator's topics (the default);
//! - `ads`: driveio talks ADS on the loopback to the simulator serving its drives
//!   (`--drives ads:127.0.0.1:PORT/...`), one sum-read and one sum-write per tick.
//!
//! From each MCAP log (`taut::runlog`, as `taut report` reads it) it prints the
//! end-to-end latency camera measurement → drive command, p50/p99/max, with the
//! deadline misses, and for the ADS run the round trip of each tick's sum-read and
//! sum-write (`drive/feedback`) and the overruns. Loopback figures against the project's
//! own ADS server, never a TwinCAT runtime. It never fails on a time.
//!
//! `TAUT_BENCH_SECONDS` sets each run's duration (default 10 s).

use std::path::Path;
use std::process::Command;
use taut::msg::DriveLinkKind;
use taut::runlog::RunLog;
use taut::topics;
use taut_bench::{figures, Figures};

struct Run {
    name: &'static str,
    end_to_end: Figures,
    misses: u64,
    link: Option<(Figures, Figures, u64)>,
    /// The faults that ended the run early, if any (its figures cover the run up to then).
    faults: Option<String>,
}

fn run(bin: &Path, name: &'static str, extra: &[&str], dir: &Path) -> Result<Run, String> {
    let log = dir.join(format!("{}.mcap", name.replace(' ', "-")));
    let prefix = format!("drv{}{}", std::process::id(), &name[..2]);
    let out = Command::new(bin.join("taut"))
        .args(["up", "--quiet", "--json", "--prefix", &prefix, "--log"])
        .arg(&log)
        .args(extra)
        .output()
        .map_err(|e| format!("cannot run taut: {e}"))?;
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
    if !out.status.success() && !log.exists() {
        return Err(format!(
            "taut up ({name}) failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    // A loaded machine may stall a run into a fault: its log up to then still counts.
    let faults = (!out.status.success()).then(|| v["faults"].to_string());
    let misses = v["deadline_misses"].as_u64().unwrap_or(0);
    let log = RunLog::read(&log).map_err(|e| e.to_string())?;
    let end_to_end = figures(&log.chain_latency().end_to_end_us);
    let fb: Vec<_> = log
        .samples(&topics::DRIVE_FEEDBACK)
        .iter()
        .filter(|f| f.sample.link() == Ok(DriveLinkKind::Ads))
        .collect();
    let link = fb.last().map(|last| {
        let r: Vec<f64> = fb.iter().map(|f| f.sample.read_rtt_us).collect();
        let w: Vec<f64> = fb
            .iter()
            .map(|f| f.sample.write_rtt_us)
            .filter(|w| *w > 0.0)
            .collect();
        (figures(&r), figures(&w), last.sample.link_overruns)
    });
    Ok(Run {
        name,
        end_to_end,
        misses,
        link,
        faults,
    })
}

fn row(name: &str, f: &Figures) {
    let p = &f.p;
    println!(
        "  {name:<40} {:>8.1} {:>8.1} {:>9.1} {:>8}",
        p.p50, p.p99, p.max, p.n
    );
}

fn main() {
    let Some(taut_bench::ProcessBench {
        bin,
        dir,
        seconds: secs,
    }) = taut_bench::ProcessBench::setup("drives")
    else {
        return;
    };
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .unwrap_or(48898);
    let spec = format!("ads:127.0.0.1:{port}/5.80.201.232.1.1:851");
    let dur = format!("{secs}");
    println!("taut drive backends, real time 1 kHz, spiral-sim, smc-ht, {secs} s each");
    let results = [
        run(&bin, "sim topics", &["--duration", &dur], &dir),
        run(&bin, "ads", &["--duration", &dur, "--drives", &spec], &dir),
    ];
    println!(
        "\n  {:<40} {:>8} {:>8} {:>9} {:>8}",
        "µs", "p50", "p99", "max", "n"
    );
    for r in &results {
        match r {
            Ok(r) => {
                row(
                    &format!("{}: camera -> drive command", r.name),
                    &r.end_to_end,
                );
                if let Some((rd, wr, over)) = &r.link {
                    row(&format!("{}: sum-read per tick", r.name), rd);
                    row(&format!("{}: sum-write per tick", r.name), wr);
                    println!("  {}: overruns {over}", r.name);
                }
                println!("  {}: deadline misses {}", r.name, r.misses);
                if let Some(f) = &r.faults {
                    println!("  {}: ended early by a fault: {f}", r.name);
                }
            }
            Err(e) => println!("\n{e}"),
        }
    }
    if let [Ok(s), Ok(a)] = &results {
        println!(
            "\nads / sim topics, camera -> drive command: p50 {:.2}x, p99 {:.2}x",
            a.end_to_end.p.p50 / s.end_to_end.p.p50.max(1e-9),
            a.end_to_end.p.p99 / s.end_to_end.p.p99.max(1e-9)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
