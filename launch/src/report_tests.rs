//! Tests of [`super`]: kept beside it so the module stays short.

#![allow(clippy::expect_used)] // a failed expectation is a failed test

use super::*;
use taut::mcaplog::McapLog;
use taut::msg::{
    CameraFrame, DriveCommand, DriveFeedback, Header, Health, Pose, Reference, TensionSetpoint,
    Truth, WrenchCommand,
};

const TICKS: u64 = 200;
const RUN: std::ops::Range<u64> = 20..180;
const DROPPED_POSES: [u64; 2] = [50, 51];

fn hdr(seq: u64, tick: u64, pub_after_us: u64) -> Header {
    Header {
        seq,
        tick,
        t_meas_ns: tick * 1_000_000,
        t_pub_ns: tick * 1_000_000 + pub_after_us * 1000,
    }
}

fn x_d(tick: u64) -> [f64; 3] {
    let t = tick as f64 * 1e-3;
    [0.1 * t.sin(), 0.05 * t.cos(), 0.8 + 0.01 * t]
}

/// Pose = reference + 1 mm in x, ±2 mm in z while running; 50 mm off otherwise.
fn x_meas(tick: u64) -> [f64; 3] {
    let d = x_d(tick);
    if !RUN.contains(&tick) {
        return [d[0] + 0.05, d[1] + 0.05, d[2] + 0.05];
    }
    let z = if tick.is_multiple_of(2) {
        0.002
    } else {
        -0.002
    };
    [d[0] + 0.001, d[1], d[2] + z]
}

type Ch = taut::mcaplog::ChannelId;

fn write_tick(log: &mut McapLog, ch: &[Ch; 9], k: u64, pose_seq: &mut u64) {
    let now = k * 1_000_000 + 500_000;
    let running = RUN.contains(&k);
    let cam = CameraFrame {
        header: hdr(k, k, 10),
        ..Default::default()
    };
    log.write(ch[0], &cam, now).expect("camera");
    if !DROPPED_POSES.contains(&k) {
        let p = Pose {
            header: hdr(*pose_seq, k, 20),
            position_m: x_meas(k),
            ..Default::default()
        };
        log.write(ch[1], &p, now).expect("pose");
    }
    *pose_seq += 1;
    let phase = if running {
        1
    } else if k < RUN.start {
        0
    } else {
        2
    };
    let r = Reference {
        header: hdr(k, k, 0),
        position_m: x_d(k),
        t_traj_s: k as f64 * 1e-3,
        phase,
        ..Default::default()
    };
    log.write(ch[2], &r, now).expect("reference");
    // A controller restart at tick 100: new id, seq starts again at 0.
    let (id, seq) = if k < 100 { (7, k) } else { (8, k - 100) };
    let w = WrenchCommand {
        header: hdr(seq, k, 30),
        controller_id: id,
        mode: 1,
        ..Default::default()
    };
    log.write(ch[3], &w, now).expect("wrench");
    let mut t = TensionSetpoint {
        header: hdr(k, k, 40),
        n_cables: 6,
        ..Default::default()
    };
    t.status = if !running {
        4
    } else if k.is_multiple_of(10) {
        1
    } else {
        0
    };
    for (i, f) in t.tension_n.iter_mut().take(6).enumerate() {
        *f = if running {
            10.0 + 10.0 * i as f64
        } else {
            500.0
        };
    }
    log.write(ch[4], &t, now).expect("tension");
    let lat_us = k % 100 + 1;
    let d = DriveCommand {
        header: hdr(k, k, lat_us),
        n_cables: 6,
        ..Default::default()
    };
    log.write(ch[5], &d, now).expect("drive");
    let mut fb = DriveFeedback {
        header: hdr(k, k, 60),
        n_cables: 6,
        ..Default::default()
    };
    fb.tension_n = t.tension_n;
    fb.tension_n[0] = if running { 9.5 } else { 0.0 };
    fb.deadline_misses = k / 60;
    log.write(ch[6], &fb, now).expect("feedback");
    let mut truth = Truth {
        header: hdr(k, k, 5),
        position_m: x_d(k),
        ..Default::default()
    };
    truth.position_m[1] += 0.0005;
    log.write(ch[7], &truth, now).expect("truth");
    if k.is_multiple_of(10) {
        for (j, name) in ["controller", "driveio"].iter().enumerate() {
            let mut h = Health {
                header: hdr(k / 10, k, 1),
                deadline_misses: j as u64,
                ..Default::default()
            };
            h.set_name(name);
            log.write(ch[8], &h, now).expect("health");
        }
    }
}

fn synthetic_log(path: &Path) {
    let meta = [
        ("robot", "lab".to_string()),
        ("f_min_n", "5".into()),
        ("f_max_n", "100".into()),
    ];
    let mut log = McapLog::create(path, &meta).expect("create");
    let ch = [
        log.channel::<CameraFrame>(T_CAMERA).expect("ch"),
        log.channel::<Pose>(T_POSE).expect("ch"),
        log.channel::<Reference>(T_REFERENCE).expect("ch"),
        log.channel::<WrenchCommand>(T_WRENCH[0]).expect("ch"),
        log.channel::<TensionSetpoint>(T_TENSION).expect("ch"),
        log.channel::<DriveCommand>(T_DRIVE_COMMAND).expect("ch"),
        log.channel::<DriveFeedback>(T_DRIVE_FEEDBACK).expect("ch"),
        log.channel::<Truth>(T_TRUTH).expect("ch"),
        log.channel::<Health>(T_HEALTH).expect("ch"),
    ];
    let mut pose_seq = 0;
    for k in 0..TICKS {
        write_tick(&mut log, &ch, k, &mut pose_seq);
    }
    log.finish().expect("finish");
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("taut-report-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-6
}

#[test]
fn rmse_is_the_constructed_error_over_running_ticks_only() {
    let dir = scratch("rmse");
    let path = dir.join("run.mcap");
    synthetic_log(&path);
    let s = summarize(&path).expect("summary");
    assert!(s.complete);
    assert_eq!(s.ticks_running, RUN.end - RUN.start);
    assert_eq!(s.ticks, RUN.end - RUN.start - DROPPED_POSES.len() as u64);
    let r = s.rmse_mm.expect("rmse");
    assert!(
        close(r.x, 1.0) && close(r.y, 0.0) && close(r.z, 2.0),
        "{r:?}"
    );
    let m = s.max_abs_error_mm.expect("max");
    assert!(close(m.x, 1.0) && close(m.z, 2.0), "{m:?}");
    let t = s.rmse_truth_mm.expect("truth");
    assert!(
        close(t.x, 0.0) && close(t.y, 0.5) && close(t.z, 0.0),
        "{t:?}"
    );
    assert!(close(s.duration_s, (RUN.end - RUN.start - 1) as f64 * 1e-3));
    assert_eq!(s.run["robot"], "lab");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn latency_percentiles_and_hops_come_out_as_constructed() {
    let dir = scratch("latency");
    let path = dir.join("run.mcap");
    synthetic_log(&path);
    let s = summarize(&path).expect("summary");
    // Drive-command latencies are 1..=100 µs, each twice.
    let l = s.latency_us.expect("latency");
    assert_eq!((l.p50, l.p99, l.max, l.n), (50.0, 99.0, 100.0, TICKS));
    for hop in ["camera->pose", "pose->wrench", "wrench->tension"] {
        let h = s.latency_hops_us[hop];
        assert_eq!((h.p50, h.max), (10.0, 10.0), "{hop}");
    }
    // Two poses were dropped, so that hop has two fewer ticks.
    assert_eq!(s.latency_hops_us["camera->pose"].n, TICKS - 2);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn gaps_are_counted_and_restarts_and_other_publishers_are_not_gaps() {
    let dir = scratch("gaps");
    let path = dir.join("run.mcap");
    synthetic_log(&path);
    let s = summarize(&path).expect("summary");
    assert_eq!(s.seq_gaps[T_POSE], 2);
    assert_eq!(s.seq[T_POSE].gaps, 1);
    assert_eq!(s.seq[T_POSE].samples, TICKS - 2);
    assert_eq!(s.seq_gaps[T_WRENCH[0]], 0);
    // The restarted controller has a new id: a second publisher, not a gap.
    assert_eq!(s.seq[T_WRENCH[0]].resets, 0);
    assert_eq!(s.seq[T_WRENCH[0]].publishers, 2);
    assert_eq!(s.seq[T_HEALTH].publishers, 2);
    assert_eq!(s.seq_gaps[T_HEALTH], 0);
    assert_eq!(s.seq_gaps[T_TENSION], 0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn tensions_statuses_and_deadline_misses_are_counted() {
    let dir = scratch("tension");
    let path = dir.join("run.mcap");
    synthetic_log(&path);
    let s = summarize(&path).expect("summary");
    // 500 N outside the run is excluded.
    assert_eq!(
        s.tension_n,
        Some(MinMax {
            min: 10.0,
            max: 60.0
        })
    );
    assert_eq!(
        s.tension_measured_n,
        Some(MinMax {
            min: 9.5,
            max: 60.0
        })
    );
    assert_eq!(s.tension_status.fallback, 16);
    assert_eq!(s.tension_status.hold, TICKS - (RUN.end - RUN.start));
    assert_eq!(s.tension_status.optimal, RUN.end - RUN.start - 16);
    assert_eq!(s.fallbacks, 16);
    assert_eq!(s.deadline_misses, (TICKS - 1) / 60);
    assert_eq!(s.deadline_misses_by_node["driveio"], 1);
    let json = serde_json::to_value(&s).expect("json");
    for key in [
        "rmse_mm",
        "rmse_truth_mm",
        "tension_n",
        "fallbacks",
        "deadline_misses",
        "latency_us",
        "log",
        "seq_gaps",
        "ticks",
    ] {
        assert!(!json[key].is_null(), "{key} missing in {json}");
    }
    assert!(json["rmse_mm"]["x"].is_number() && json["latency_us"]["p99"].is_number());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn plots_are_written_for_a_run() {
    let dir = scratch("plots");
    let path = dir.join("run.mcap");
    synthetic_log(&path);
    let data = collect(&path).expect("collect");
    let files = crate::plot::write_plots(&data, &dir.join("plots")).expect("plots");
    assert_eq!(files.len(), 3);
    for f in &files {
        let svg = std::fs::read_to_string(f).expect("svg");
        assert!(
            svg.starts_with("<svg") && svg.contains("<polyline"),
            "{}",
            f.display()
        );
    }
    let tensions = std::fs::read_to_string(&files[2]).expect("svg");
    assert!(tensions.contains("cable 6") && tensions.contains("f_max"));
    let _ = std::fs::remove_dir_all(&dir);
}
