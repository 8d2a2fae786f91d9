//! The results' own tests: known errors by hand, order independence, the fault cut.

use super::*;
use taut_core::msg::Header;

fn reference(k: u64, phase: PlanPhase, x: f64) -> Reference {
    Reference {
        header: Header {
            tick: k,
            ..Header::default()
        },
        position_m: [x, 0.0, 0.5],
        t_traj_s: k as f64 * 0.001,
        phase: phase.wire(),
        ..Reference::default()
    }
}

fn pose(k: u64, x: f64) -> Pose {
    Pose {
        header: Header {
            tick: k,
            ..Header::default()
        },
        position_m: [x, 0.0, 0.5],
        ..Pose::default()
    }
}

fn setpoint(k: u64, f: f64, status: TensionStatus) -> TensionSetpoint {
    let mut s = TensionSetpoint {
        header: Header {
            tick: k,
            ..Header::default()
        },
        n_cables: 2,
        status: status.wire(),
        ..TensionSetpoint::default()
    };
    s.tension_n[..2].copy_from_slice(&[f, f + 1.0]);
    s
}

/// Samples of ticks 0..n: the pose 1 mm (even ticks) or 3 mm (odd) off the reference;
/// ticks 0 and 1 Waiting.
fn samples(n: u64) -> Vec<(u8, u64)> {
    let mut v = Vec::new();
    for k in 0..n {
        v.push((0, k));
        v.push((1, k));
        v.push((2, k));
    }
    v
}

fn feed(b: &mut ResultsBuilder, what: u8, k: u64) {
    let phase = if k < 2 {
        PlanPhase::Waiting
    } else {
        PlanPhase::Running
    };
    let off = if k % 2 == 0 { 0.001 } else { 0.003 };
    match what {
        0 => b.reference(&reference(k, phase, 0.1)),
        1 => b.pose(&pose(k, 0.1 - off)),
        _ => b.setpoint(&setpoint(k, 5.0 + (k % 3) as f64, TensionStatus::Optimal)),
    }
}

/// Contract: the RMSE and the max are those of the errors by hand, over Running ticks
/// only. A regression: Waiting ticks counted, or mm and m mixed up.
#[test]
fn the_errors_are_those_by_hand_over_running_ticks() {
    let mut b = ResultsBuilder::new();
    for (w, k) in samples(12) {
        feed(&mut b, w, k);
    }
    let r = b.finish();
    assert_eq!((r.ticks_running, r.ticks, r.rmse_ticks), (10, 10, 10));
    let rmse = r.rmse_mm.map(|a| a.x).unwrap_or(f64::NAN);
    assert!((rmse - (5.0f64).sqrt()).abs() < 1e-9, "rmse {rmse}"); // mean of 1 and 9 mm²
    assert!((r.max_abs_error_mm.map_or(0.0, |a| a.x) - 3.0).abs() < 1e-9);
    assert_eq!(r.tension_n, Some(MinMax { min: 5.0, max: 8.0 }));
    assert_eq!(r.status.optimal, 10);
    assert!((r.duration_s - 0.009).abs() < 1e-12);
}

/// Contract: the figures do not depend on how the topics interleave (file order in a
/// log, hand-over order in `taut sim`), to the last bit. A regression: `taut sim` and
/// `taut report` of the same run disagreeing in a digit.
#[test]
fn the_figures_are_the_same_whatever_the_order_of_the_topics() {
    let n = 3 * WINDOW_TICKS / 2;
    let mut a = ResultsBuilder::new();
    for (w, k) in samples(n) {
        feed(&mut a, w, k);
    }
    // All the poses of a stretch first, then their references, then setpoints: within
    // the window.
    let mut b = ResultsBuilder::new();
    let chunk = 500;
    for start in (0..n).step_by(chunk as usize) {
        for w in [1u8, 2, 0] {
            for k in start..(start + chunk).min(n) {
                feed(&mut b, w, k);
            }
        }
    }
    assert_eq!(a.finish(), b.finish());
}

/// Contract: tracking stops at the first fault's tick, wherever in the stream the fault
/// is reported within the window; the tensions still cover every running tick. A
/// regression: the hold after a fault counted as tracking.
#[test]
fn tracking_stops_at_the_first_fault() {
    let mut b = ResultsBuilder::new();
    for (w, k) in samples(20) {
        feed(&mut b, w, k);
        if k == 15 && w == 2 {
            b.fault_at(10);
        }
    }
    let r = b.finish();
    assert_eq!(r.before_tick, Some(10));
    assert_eq!(r.rmse_ticks, 8, "ticks 2..10");
    assert_eq!(r.ticks_running, 18);
}

/// Contract: a tick older than the window is dropped, never reopened; memory holds at
/// most the window. A regression: a late sample changing settled sums.
#[test]
fn a_sample_later_than_its_window_is_dropped() {
    let mut b = ResultsBuilder::new();
    for (w, k) in samples(WINDOW_TICKS + 100) {
        feed(&mut b, w, k);
    }
    assert!(b.pending.len() as u64 <= WINDOW_TICKS + 1);
    b.pose(&pose(3, 100.0));
    let r = b.finish();
    assert!(r.max_abs_error_mm.map_or(0.0, |a| a.x) < 3.0 + 1e-9);
}

/// Contract: the rotation error is the angles of R_dᵀ R against the tick's first pose
/// and true state, in degrees, and each given pair's RMS tension difference comes from
/// the true cable tensions. A regression: rotation columns that are zero, in radians, or
/// taken against the wrong orientation.
#[test]
fn rotation_errors_and_pair_differences_are_summed_per_tracked_tick() {
    let mut b = ResultsBuilder::new().with_pairs(vec![[0, 1]]);
    let tilt = 0.01_f64; // rad about x
    let q = [(tilt / 2.0).sin(), 0.0, 0.0, (tilt / 2.0).cos()];
    for k in 0..10 {
        b.reference(&reference(k, PlanPhase::Running, 0.0));
        let mut p = pose(k, 0.0);
        p.orientation_xyzw = q;
        b.pose(&p);
        let mut t = Truth {
            header: Header {
                tick: k,
                ..Header::default()
            },
            position_m: [0.0, 0.0, 0.5],
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            n_cables: 2,
            ..Truth::default()
        };
        t.cable_tension_n[..2].copy_from_slice(&[10.0, 10.0 + (k % 2) as f64 * 2.0]);
        b.truth(&t);
    }
    let r = b.finish();
    let rot = r.rmse_rot_deg.unwrap();
    assert!((rot.alpha - tilt.to_degrees()).abs() < 1e-9, "{rot:?}");
    assert!(rot.beta.abs() < 1e-9 && rot.gamma.abs() < 1e-9);
    assert_eq!(r.rmse_rot_truth_deg.map(|a| a.alpha), Some(0.0));
    // Half the ticks differ by 2 N: RMS √2.
    assert_eq!(r.pair_tension_diff_rms_n.len(), 1);
    assert!((r.pair_tension_diff_rms_n[0] - 2f64.sqrt()).abs() < 1e-12);
    assert!(r.lines().iter().any(|l| l.starts_with("RMSE deg")));
}

/// Contract: the fk divergence figures are the RMS and the largest of the compared
/// checks only (a check of a stale pose, `compared` 0, counts for nothing). A
/// regression: the encoder source's own solves (divergence 0) diluting the RMS.
#[test]
fn fk_divergence_is_over_the_compared_checks_only() {
    let mut b = ResultsBuilder::new();
    for (d, compared) in [(3.0, 1), (4.0, 1), (100.0, 0)] {
        b.fk_check(&FkCheck {
            divergence_mm: d,
            compared,
            ..FkCheck::default()
        });
    }
    let r = b.finish();
    let d = r.fk_divergence_mm.expect("two compared checks");
    assert_eq!(d.poses, 2);
    assert!((d.rms - (12.5f64).sqrt()).abs() < 1e-12, "{d:?}");
    assert_eq!(d.max, 4.0);
    assert!(r
        .lines()
        .iter()
        .any(|l| l.starts_with("fk divergence  rms 3.536 mm  max 4.000 mm over 2")));
    assert_eq!(ResultsBuilder::new().finish().fk_divergence_mm, None);
}
