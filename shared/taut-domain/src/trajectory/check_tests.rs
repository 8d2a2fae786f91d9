//! Unit tests of the pre-check's workspace condition (the code of `taut workspace`).
use super::*;
use crate::robot::BUILTIN_ROBOTS;
use crate::workspace::{Analyzer, Limit, Settings};

fn builtin(name: &str) -> Robot {
    Robot::builtin(name).unwrap_or_else(|e| panic!("{e}"))
}

fn with_margin(m: f64) -> CheckSettings {
    CheckSettings::with_margin(m).unwrap_or_else(|e| panic!("{e}"))
}

fn waypoints(tag: &str, body: &str, r: &Robot) -> Trajectory {
    let dir = std::env::temp_dir().join(format!("taut-ck-{}-{tag}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let f = dir.join(format!("{tag}.toml"));
    let _ = std::fs::write(&f, body);
    Trajectory::load(&f, r).unwrap_or_else(|e| panic!("{e}"))
}

/// Contract: every built-in preset on every built-in robot that can run it passes the
/// check with the default margin, and the paper's three paths on lab-6c3d keep more
/// than 100 N of capacity margin (their least: 114 N, the triangle's corner C). A
/// regression: a workspace condition that refuses a shipped path (tests/results.rs and
/// tests/paper.rs run them all).
#[test]
fn every_built_in_preset_lies_inside_the_workspace_of_every_built_in_robot() {
    for (name, _, _) in BUILTIN_ROBOTS {
        let r = builtin(name);
        for preset in PRESETS {
            let tr = Trajectory::preset(preset, &r).unwrap_or_else(|e| panic!("{e}"));
            if r.control_dof == 3 && tr.has_rotation() {
                continue; // refused as a turning path, before the workspace
            }
            let res = check_feasible(&r, &tr, 0.01);
            assert_eq!(res, Ok(()), "{name} {preset}");
        }
    }
    let r = builtin("lab-6c3d");
    for preset in ["spiral-sim", "spiral-exp", "triangle"] {
        let tr = Trajectory::preset(preset, &r).unwrap_or_else(|e| panic!("{e}"));
        let res = check_feasible_with(&r, &tr, 0.01, &with_margin(100.0));
        assert_eq!(res, Ok(()), "{preset}");
        let e = check_feasible_with(&r, &tr, 0.01, &with_margin(200.0))
            .err()
            .unwrap_or_else(|| panic!("{preset}: 200 N kept"));
        assert!(e.reason.contains("below workspace_margin_n = 200 N"), "{e}");
    }
}

/// Contract: a path through a point the workspace's analyzer calls wrench-infeasible is
/// refused at the first sample outside, which lies on the way there and is itself
/// outside by the analyzer's own margin; the refusal names the time, the point and a
/// cable with whether it goes slack or over its limit. A regression: the pre-check and
/// `taut workspace` disagreeing about where the region ends.
#[test]
fn a_path_through_an_infeasible_point_is_refused_where_the_workspace_ends() {
    let r = builtin("lab-6c3d");
    let mut an = Analyzer::new(&r, Settings::default());
    let outside = Vector3::new(0.3, 0.3, 0.8);
    let v = an.evaluate(&an.pose(outside));
    assert_eq!((v.feasible, v.limit), (false, Limit::Wrench), "{v:?}");
    let tr = waypoints(
        "through",
        "waypoints_mm = [[0,0,0],[300,300,350],[0,0,0]]\nspeed_mm_s = 50\nramp_s = 1\n",
        &r,
    );
    let e = check_feasible(&r, &tr, 0.01)
        .err()
        .unwrap_or_else(|| panic!("a path through an infeasible point accepted"));
    let p = Vector3::from(e.point_m);
    // On the leg from home to the point, before it.
    let along = (p - r.home_m).dot(&(outside - r.home_m)) / (outside - r.home_m).norm_squared();
    assert!(along > 0.1 && along <= 1.0 + 1e-9, "{e}");
    assert!(
        (p - r.home_m - along * (outside - r.home_m)).norm() < 1e-6,
        "{e}"
    );
    // At constant speed the path's wrench is the weight: the analyzer agrees it is out.
    assert!(an.evaluate(&an.pose(p)).margin_n < 0.0, "{e}");
    let text = e.to_string();
    let cable = r
        .cable_names
        .iter()
        .any(|c| text.contains(&format!("cable `{c}`")));
    let how = text.contains("goes slack") || text.contains("goes over its limit");
    assert!(
        cable && how && text.contains("t = ") && e.t_s > 0.0,
        "{text}"
    );
}

/// Contract: the margin is bounded (finite, |m| ≤ 1000 N) and a negative one admits
/// what the default refuses, while the plain tension check still refuses a path whose
/// own wrench has no tensions. A regression: a NaN margin that accepts everything.
#[test]
fn the_workspace_margin_is_bounded_and_a_negative_one_relaxes_only_the_box() {
    for bad in [f64::NAN, f64::INFINITY, 1000.5, -2000.0] {
        let e = CheckSettings::with_margin(bad).err().unwrap_or_default();
        assert!(e.contains("from -1000 to 1000"), "{bad}: {e}");
    }
    let r = builtin("lab-8c6d");
    let roll = waypoints(
        "roll",
        "waypoints_mm = [[0,0,0],[0,0,0]]\norientations_deg = [[0,0,0],[80,0,0]]\n",
        &r,
    );
    let e = check_feasible(&r, &roll, 0.01)
        .err()
        .unwrap_or_else(|| panic!("accepted"));
    assert!(e.reason.contains("outside the workspace"), "{e}");
    let e = check_feasible_with(&r, &roll, 0.01, &with_margin(-1000.0))
        .err()
        .unwrap_or_else(|| panic!("accepted"));
    assert!(e.reason.contains("no drive tensions") && e.t_s > 0.0, "{e}");
}
