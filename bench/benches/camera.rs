//! The camera hop, VRPN against the direct iceoryx2 path: `cargo bench -p taut-bench
//! --bench camera`.
//!
//! Runs `taut up` on the simulated robot twice, side by side in one run, real time at
//! 1 kHz:
//! - `vrpn` (the default, `--mocap sim`): the sim serves its camera through the
//!   project's VRPN server, mocap reads it with the lab's VRPN client (connect-back
//!   form: reports over UDP on the loopback);
//! - `iceoryx2` (`--mocap sim:topic`): the sim publishes each frame on the `camera`
//!   topic, mocap subscribes.
//!
//! The figure both share: for every tick, **sim frame → pose**, the pose's publish time
//! minus the time the sim made the frame (`sim/truth`'s `t_meas_ns` of the same tick,
//! the instant the camera frame was taken on both paths). Beside it, the end-to-end
//! latency `taut report` prints (drive command minus the pose's `t_meas`: on the VRPN
//! path that starts at mocap's receive time, so it leaves the link out) and the
//! deadline misses. p50/p99 (and p90, p99.9, max) from `taut::stats`; the ratio of the
//! two. It never fails on a time.
//!
//! `TAUT_BENCH_SECONDS` sets each run's duration (default 10 s).

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use taut::runlog::RunLog;
use taut::topics;
use taut_bench::{figures, Figures};

struct Run {
    name: &'static str,
    frame_to_pose: Figures,
    end_to_end: Figures,
    misses: u64,
    poses: usize,
    frames: usize,
}

fn run(bin: &Path, name: &'static str, mocap: &str, secs: &str, dir: &Path) -> Result<Run, String> {
    let log = dir.join(format!("{name}.mcap"));
    let prefix = format!("cam{}{}", std::process::id(), &name[..2]);
    let out = Command::new(bin.join("taut"))
        .args(["up", "--quiet", "--json", "--trajectory", "spiral-sim"])
        .args([
            "--mocap",
            mocap,
            "--duration",
            secs,
            "--prefix",
            &prefix,
            "--log",
        ])
        .arg(&log)
        .output()
        .map_err(|e| format!("cannot run taut: {e}"))?;
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).map_err(|e| {
        format!(
            "taut up ({name}): {e}: {}",
            String::from_utf8_lossy(&out.stderr)
        )
    })?;
    let misses = v["deadline_misses"].as_u64().unwrap_or(0);
    let scan = RunLog::read(&log).map_err(|e| e.to_string())?;
    let made: BTreeMap<u64, u64> = scan
        .samples(&topics::SIM_TRUTH)
        .iter()
        .map(|t| (t.sample.header.tick, t.sample.header.t_meas_ns))
        .collect();
    let poses = scan.samples(&topics::POSE);
    let hop: Vec<f64> = poses
        .iter()
        .filter_map(|p| {
            let t0 = *made.get(&p.sample.header.tick)?;
            let t1 = p.sample.header.t_pub_ns;
            (t1 >= t0).then(|| (t1 - t0) as f64 * 1e-3)
        })
        .collect();
    let chain = scan.chain_latency();
    Ok(Run {
        name,
        frame_to_pose: figures(&hop),
        end_to_end: figures(&chain.end_to_end_us),
        misses,
        poses: poses.len(),
        frames: made.len(),
    })
}

fn row(what: &str, f: &Figures) {
    taut_bench::print_row(what, 30, f);
}

fn main() {
    let Some(taut_bench::ProcessBench {
        bin,
        dir,
        seconds: secs,
    }) = taut_bench::ProcessBench::setup("camera")
    else {
        return;
    };
    println!(
        "taut camera hop: simulated robot, spiral-sim, smc-ht, real time 1 kHz, {secs} s each"
    );
    let dur = format!("{secs}");
    let results = [
        run(&bin, "vrpn", "sim", &dur, &dir),
        run(&bin, "iceoryx2", "sim:topic", &dur, &dir),
    ];
    for r in &results {
        match r {
            Ok(r) => {
                println!(
                    "\n{} ({} frames, {} poses, deadline misses {})",
                    r.name, r.frames, r.poses, r.misses
                );
                println!(
                    "  {:<30} {:>8} {:>8} {:>8} {:>8} {:>9} {:>8}",
                    "µs", "p50", "p90", "p99", "p99.9", "max", "n"
                );
                row("sim frame -> pose", &r.frame_to_pose);
                row("pose t_meas -> drive command", &r.end_to_end);
            }
            Err(e) => println!("\n{e}"),
        }
    }
    if let [Ok(v), Ok(i)] = &results {
        let ratio = |a: f64, b: f64| a / b.max(1e-9);
        println!("\nsim frame -> pose, vrpn vs iceoryx2:");
        println!(
            "  p50 {:.1} vs {:.1} µs ({:.2}x, +{:.1} µs)   p99 {:.1} vs {:.1} µs ({:.2}x)",
            v.frame_to_pose.p.p50,
            i.frame_to_pose.p.p50,
            ratio(v.frame_to_pose.p.p50, i.frame_to_pose.p.p50),
            v.frame_to_pose.p.p50 - i.frame_to_pose.p.p50,
            v.frame_to_pose.p.p99,
            i.frame_to_pose.p.p99,
            ratio(v.frame_to_pose.p.p99, i.frame_to_pose.p.p99),
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
