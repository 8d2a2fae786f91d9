//! Forward kinematics in the process set: mocap's camera vs cable-length cross-check
//! (`mocap/fk`, `fk_divergence_mm` in `taut report`) and the fault a cable-length error
//! latches (`fk-divergence`).
//!
//! The runs are lockstep: the divergence then depends on the seeded camera noise and
//! the lab world alone, not on the load of the machine (in real time the newest drive
//! lengths may be a few ticks older than the camera's pose under load).

use taut::msg::{FaultKind, PoseSource};
use taut::robot::Robot;
use taut::topics;
use taut_tests::{run_taut, run_to_end, Scratch};

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

/// Contract: `taut report` on a `taut up` log of the lab world shows the camera vs
/// cable-length divergence at most 0.5 mm RMS (the goal), the same figures in
/// `--json` (`fk_divergence_mm`: `rms`, `max`) as `taut up` printed, one `mocap/fk`
/// check per camera pose with the camera as the pose source, and no fault.
/// Tolerance: the lab camera's noise alone is 0.2 mm per axis (0.35 mm in 3-D); the
/// rest is the platform's motion between the camera's pose (2 ms late) and the
/// drives' newest lengths (1 tick late) and the small rotation a 3-DOF model ignores.
/// 0.5 mm is the goal; `taut sim` measures 0.42 mm on the same world. A regression: the
/// lengths of another tick or drive paired with the pose, a stretch added to lengths
/// that are geometric already (+0.1 mm per 10 N), or a solve seeded from home each
/// time that stops short.
#[test]
fn taut_report_shows_camera_vs_cable_length_divergence_within_half_a_millimetre_rms() {
    let end = run_to_end("fk-lab", &["--lockstep", "--duration", "6"], |_| Ok(()))
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(end.run.status.success(), "{}", end.run);
    let d = &end.json["fk_divergence_mm"];
    let (rms, max) = (d["rms"].as_f64(), d["max"].as_f64());
    let (Some(rms), Some(max)) = (rms, max) else {
        panic!("no fk_divergence_mm in the summary: {}", end.json);
    };
    eprintln!("lab world, lockstep: fk divergence rms {rms:.3} mm, max {max:.3} mm");
    assert!(rms <= 0.5, "divergence {rms:.3} mm RMS, goal 0.5 mm");
    assert!(
        max < 5.0,
        "a divergence of {max:.3} mm would have tripped the fault"
    );
    let log = end.log().unwrap_or_else(|e| panic!("{e}"));
    let checks = log.samples(&topics::MOCAP_FK);
    assert!(checks.len() > 1000, "{} fk checks", checks.len());
    assert!(checks
        .iter()
        .all(|c| c.sample.source() == Ok(PoseSource::Camera)));
    let solve: Vec<f64> = checks.iter().map(|c| c.sample.solve_us).collect();
    let mut sorted = solve.clone();
    sorted.sort_by(f64::total_cmp);
    eprintln!(
        "fk solve in mocap: p50 {:.1} µs, p99 {:.1} µs over {} (wall time, for the record)",
        sorted[sorted.len() / 2],
        sorted[sorted.len() * 99 / 100],
        sorted.len()
    );
    let l = end.log_path.display().to_string();
    let r = run_taut(&s(&["report", &l, "--json"]), &end.dir.dir).unwrap_or_else(|e| panic!("{e}"));
    let v: serde_json::Value =
        serde_json::from_str(&r.stdout).unwrap_or_else(|e| panic!("{e}: {r}"));
    assert_eq!(
        v["fk_divergence_mm"], *d,
        "taut report and taut up disagree"
    );
    let text = run_taut(&s(&["report", &l]), &end.dir.dir).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        text.stdout
            .contains(&format!("fk divergence  rms {rms:.3} mm")),
        "{text}"
    );
}

/// The built-in robot's text with cable 0's anchor moved by `dx_mm` along x (and the
/// frame grown so that it stays inside).
fn moved_anchor(dx_mm: f64) -> String {
    let name = "lab-6c3d-pairs";
    let robot = Robot::builtin(name).unwrap_or_else(|e| panic!("{e}"));
    let text = Robot::builtin_text(name).unwrap_or_else(|| panic!("no {name}"));
    let a = robot.anchors_m[0] * 1e3;
    let mut done = false;
    let mut out = String::new();
    for line in text.lines() {
        if line.trim_start().starts_with("anchor_mm") && !done {
            out += &format!("anchor_mm = [{:.4}, {:.4}, {:.4}]\n", a.x + dx_mm, a.y, a.z);
            done = true;
        } else if line.starts_with("min_mm") {
            out += "min_mm = [-800.0, -800.0, -25.0]\n";
        } else if line.starts_with("max_mm") {
            out += "max_mm = [800.0, 800.0, 1225.0]\n";
        } else {
            out += line;
            out += "\n";
        }
    }
    out
}

/// Contract: a cable-length error (the simulator's physical robot with one anchor
/// 40 mm off the model, `taut up --sim-robot`) makes the drives' lengths disagree with
/// the camera, and mocap latches `fk-divergence`, the run's first fault, its text
/// naming the divergence and the threshold. A regression: a divergence that is
/// logged but never latched, or a fault text that leaves out the threshold.
#[test]
fn a_cable_length_error_latches_the_fk_divergence_fault_naming_divergence_and_threshold() {
    let dir = Scratch::new("fk-moved").unwrap_or_else(|e| panic!("{e}"));
    let sim = dir.path("moved.toml");
    std::fs::write(&sim, moved_anchor(40.0)).unwrap_or_else(|e| panic!("{e}"));
    let sim_s = sim.display().to_string();
    let end = run_to_end(
        "fk-moved",
        &["--lockstep", "--duration", "4", "--sim-robot", &sim_s],
        |_| Ok(()),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    end.faulted("mocap", "fk divergence")
        .unwrap_or_else(|e| panic!("{e}"));
    let first = end.failures().into_iter().next().unwrap_or_default();
    assert!(first.contains("threshold of 5.00 mm"), "{first}");
    let log = end.log().unwrap_or_else(|e| panic!("{e}"));
    let f = log
        .faults()
        .iter()
        .find(|f| f.kind == FaultKind::FkDivergence)
        .copied();
    assert!(f.is_some(), "no fk-divergence fault in the log");
    eprintln!("moved anchor: {first}");
}
