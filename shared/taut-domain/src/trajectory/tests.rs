//! Unit tests of the reference trajectories and their feasibility check.
use super::*;
use crate::kinematics::structure_matrix;
use crate::so3::{from_zyx, log};
use crate::tension::{TensionSettings, TensionSolver};
use taut_core::msg::TensionStatus;

fn robot() -> Robot {
    Robot::lab_default().unwrap_or_else(|e| panic!("{e}"))
}

/// Central differences of position and velocity must match the analytic
/// velocity and acceleration.
fn assert_derivatives_consistent(tr: &Trajectory) {
    let h = 1e-5;
    let n = 400;
    for k in 1..n {
        let t = tr.duration_s() * k as f64 / n as f64;
        let (a, b, c) = (tr.sample(t - h), tr.sample(t), tr.sample(t + h));
        let v_fd = (c.position - a.position) / (2.0 * h);
        let a_fd = (c.velocity - a.velocity) / (2.0 * h);
        assert!(
            (v_fd - b.velocity).norm() < 1e-6,
            "{} t={t}: v {v_fd} vs {}",
            tr.name(),
            b.velocity
        );
        assert!(
            (a_fd - b.acceleration).norm() < 1e-4,
            "{} t={t}: a {a_fd} vs {}",
            tr.name(),
            b.acceleration
        );
    }
}

#[test]
fn spiral_sim_follows_eq_32() {
    let r = robot();
    let tr = Trajectory::preset("spiral-sim", &r).unwrap_or_else(|e| panic!("{e}"));
    let p = tr.sample(2.5).position - r.home_m;
    // x = 10·2.5·cos(2.5π) = 0, y = 25 mm, z = 50 mm.
    assert!((p - Vector3::new(0.0, 0.025, 0.05)).norm() < 1e-12, "{p}");
    assert_eq!(tr.duration_s(), 10.0);
    assert_derivatives_consistent(&tr);
}

#[test]
fn spiral_exp_follows_eq_35() {
    let r = robot();
    let tr = Trajectory::preset("spiral-exp", &r).unwrap_or_else(|e| panic!("{e}"));
    let p = tr.sample(40.0).position - r.home_m;
    // x = 0.5·40·cos(2π) = 20 mm, y = 0, z = 40 mm.
    assert!((p - Vector3::new(0.020, 0.0, 0.040)).norm() < 1e-12, "{p}");
    assert_eq!(tr.duration_s(), 200.0);
    assert_derivatives_consistent(&tr);
}

#[test]
fn triangle_visits_the_vertices_at_rest_with_peak_speed_10_mm_s() {
    let r = robot();
    let tr = Trajectory::preset("triangle", &r).unwrap_or_else(|e| panic!("{e}"));
    assert_derivatives_consistent(&tr);
    let Path3::Legs(legs) = tr.path() else {
        panic!("triangle is legs")
    };
    let verts = [
        [0.0, 0.0, 0.0],
        [-0.140, -0.080, 0.300],
        [0.100, 0.150, 0.100],
        [0.0, 0.0, 0.0],
    ];
    for (i, g) in legs.legs.iter().enumerate() {
        let end = tr.sample(g.t0 + g.duration);
        assert!((end.position - r.home_m - Vector3::from(verts[i + 1])).norm() < 1e-9);
        assert!(end.velocity.norm() < 1e-12);
        let mid = tr.sample(g.t0 + g.duration / 2.0);
        assert!((mid.velocity.norm() - 0.010).abs() < 1e-12);
    }
    let mut vmax: f64 = 0.0;
    let mut t = 0.0;
    while t < tr.duration_s() {
        vmax = vmax.max(tr.sample(t).velocity.norm());
        t += 0.01;
    }
    assert!(vmax <= 0.010 + 1e-12);
}

#[test]
fn hold_stays_at_home() {
    let r = robot();
    let tr = Trajectory::preset("hold", &r).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(tr.sample(3.0), RefPoint::rest(r.home_m));
}

#[test]
fn short_leg_lowers_peak_speed_and_keeps_profile_smooth() {
    let l = Legs::new(
        vec![Vector3::zeros(), Vector3::new(0.005, 0.0, 0.0)],
        0.010,
        2.0,
    );
    let g = l.legs[0];
    assert!((g.v_peak - 0.0025).abs() < 1e-12 && (g.duration - 4.0).abs() < 1e-12);
    let end = l.sample(4.0);
    assert!((end.position.x - 0.005).abs() < 1e-12);
}

#[test]
fn unknown_preset_names_the_choices() {
    let e = Trajectory::from_arg("spiral", &robot())
        .err()
        .map(|e| e.reason);
    assert!(e.map(|r| r.contains("spiral-sim")).unwrap_or(false));
}

#[test]
fn waypoint_file_errors_name_the_field() {
    let dir = std::env::temp_dir().join(format!("taut-wp-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let f = dir.join("bad.toml");
    let _ = std::fs::write(&f, "waypoints_mm = [[0,0,0],[10,0,nan]]\n");
    let e = Trajectory::load(&f, &robot()).err().map(|e| e.key);
    assert_eq!(e.as_deref(), Some("waypoints_mm[1]"));
    let _ = std::fs::write(&f, "waypoints_mm = [[0,0,0],[10,0,0]]\nspeed_mm_s = -1\n");
    let e = Trajectory::load(&f, &robot()).err().map(|e| e.key);
    assert_eq!(e.as_deref(), Some("speed_mm_s"));
    let _ = std::fs::write(&f, "waypoints_mm = [[0,0,0],[50,0,0]]\n");
    let ok = Trajectory::load(&f, &robot());
    assert!(ok
        .map(|t| (t.duration_s() - 7.0).abs() < 1e-9)
        .unwrap_or(false));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn stop_ramp_brings_the_spiral_end_to_rest_smoothly() {
    let r = robot();
    let tr = Trajectory::preset("spiral-sim", &r).unwrap_or_else(|e| panic!("{e}"));
    let end = tr.sample(tr.duration_s());
    let stop = StopRamp::from(&end, STOP_DECEL_MPS2);
    // Continuous position and velocity at the hand-over.
    let s0 = stop.sample(0.0);
    assert!((s0.position - end.position).norm() < 1e-12);
    assert!((s0.velocity - end.velocity).norm() < 1e-12);
    // T = π v / (2 a); distance v T / 2; peak deceleration a.
    let v = end.velocity.norm();
    assert!((stop.duration_s() - PI * v / 4.0).abs() < 1e-12);
    let fin = stop.sample(stop.duration_s() + 1.0);
    assert!(fin.velocity.norm() == 0.0 && fin.acceleration.norm() == 0.0);
    assert!(((fin.position - end.position).norm() - v * stop.duration_s() / 2.0).abs() < 1e-9);
    let mut peak: f64 = 0.0;
    let h = 1e-6;
    for i in 1..200 {
        let tau = stop.duration_s() * i as f64 / 200.0;
        let (a, b, c) = (stop.sample(tau - h), stop.sample(tau), stop.sample(tau + h));
        assert!(((c.position - a.position) / (2.0 * h) - b.velocity).norm() < 1e-6);
        assert!(((c.velocity - a.velocity) / (2.0 * h) - b.acceleration).norm() < 1e-4);
        peak = peak.max(b.acceleration.norm());
    }
    assert!(
        (peak - STOP_DECEL_MPS2).abs() < 0.01,
        "peak deceleration {peak}"
    );
}

#[test]
fn feasibility_covers_the_stop_after_a_path_that_ends_in_motion() {
    // A straight run along +x at a constant 0.5 m/s (a spiral with ω = 0) that ends
    // 50 mm short of the first statically infeasible point: the path fits, its
    // controlled stop (~98 mm) does not, and the refusal must come after the end.
    let r = robot();
    let mut solver = TensionSolver::new(r.n_drives(), TensionSettings::from_robot(&r))
        .unwrap_or_else(|e| panic!("{e}"));
    let limit_m = (0..700)
        .map(|mm| f64::from(mm) * 1e-3)
        .find(|x| {
            let p = r.home_m + Vector3::new(*x, 0.0, 0.0);
            let sol = solver.solve(&structure_matrix(&r, &p), &r.gravity_load());
            !r.inside_frame(&p) || sol.status != TensionStatus::Optimal
        })
        .unwrap_or(0.7);
    let speed = 0.5;
    let duration_s = (limit_m - 0.05) / speed;
    let tr = Trajectory {
        name: "run-out".into(),
        home: r.home_m,
        approach: None,
        path: Path3::Spiral(Spiral {
            a_mps: speed,
            omega_rps: 0.0,
            c_mps: 0.0,
            duration_s,
            tilt: None,
        }),
    };
    assert!(
        (tr.sample(duration_s).velocity.x - speed).abs() < 1e-12,
        "ends moving"
    );
    let e = check_feasible(&r, &tr, 0.001).err();
    let e = e.unwrap_or_else(|| panic!("the stop beyond the workspace must be refused"));
    assert!(e.t_s > duration_s, "{e}");
}

#[test]
fn stop_ramp_from_rest_is_an_immediate_hold() {
    let p = Vector3::new(0.1, 0.2, 0.3);
    let s = StopRamp::from(&RefPoint::rest(p), STOP_DECEL_MPS2);
    assert_eq!(s.duration_s(), 0.0);
    assert_eq!(s.sample(0.5), RefPoint::rest(p));
}

#[test]
fn paper_paths_are_feasible() {
    let r = robot();
    for name in ["spiral-sim", "spiral-exp", "triangle", "hold"] {
        let tr = Trajectory::preset(name, &r).unwrap_or_else(|e| panic!("{e}"));
        let res = check_feasible(&r, &tr, 0.01);
        assert!(res.is_ok(), "{name}: {res:?}");
    }
}

#[test]
fn path_leaving_the_frame_is_refused_with_the_first_offending_point() {
    let r = robot();
    let tr = Trajectory {
        name: "too-high".into(),
        home: r.home_m,
        approach: None,
        path: Path3::Legs(Legs::new(
            vec![Vector3::zeros(), Vector3::new(0.0, 0.0, 0.9)],
            0.1,
            1.0,
        )),
    };
    let e = check_feasible(&r, &tr, 0.01).err();
    let e = e.unwrap_or_else(|| panic!("must be refused"));
    // The frame top is at 1200 mm, home at 450 mm: the first point out is near 750 mm up,
    // or earlier if the tensions run out first.
    assert!(e.point_m[2] <= 1.2 + 1e-9 && e.point_m[2] > 0.9, "{e}");
    assert!(e.to_string().contains("too-high"));
}

fn waypoint_file(tag: &str, body: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("taut-wp-{}-{tag}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let f = dir.join(format!("{tag}.toml"));
    let _ = std::fs::write(&f, body);
    f
}

#[test]
fn every_waypoint_number_is_bounded_and_the_error_gives_the_limit() {
    let r = robot();
    let cases = [
        ("ramp", "ramp_s = 1e6\n", "ramp_s", "from 0.01 to 600 s"),
        ("ramp0", "ramp_s = 1e-9\n", "ramp_s", "acceleration step"),
        (
            "slow",
            "speed_mm_s = 1e-6\n",
            "speed_mm_s",
            "from 0.1 to 500 mm/s",
        ),
        ("fast", "speed_mm_s = 1e308\n", "speed_mm_s", "got 1e308"),
        (
            "far",
            "",
            "waypoints_mm[2]",
            "farther from home than the frame is wide",
        ),
        (
            "long",
            "speed_mm_s = 0.1\n",
            "waypoints_mm",
            "at most 3600 s",
        ),
    ];
    for (tag, extra, key, words) in cases {
        let pts = match tag {
            "far" => "[[0,0,0],[10,0,0],[0,0,1e308]]",
            "long" => "[[0,0,0],[100,0,0],[0,0,0],[100,0,0],[0,0,0]]",
            _ => "[[0,0,0],[50,0,0]]",
        };
        let f = waypoint_file(tag, &format!("waypoints_mm = {pts}\n{extra}"));
        let e = Trajectory::load(&f, &r)
            .err()
            .unwrap_or_else(|| panic!("{tag}: accepted"));
        assert_eq!(e.key, key, "{tag}: {e}");
        assert!(e.reason.contains(words), "{tag}: {e}");
        assert!(
            e.to_string().len() < 300,
            "{tag}: a number not for people: {e}"
        );
    }
    let many: Vec<String> = (0..=MAX_WAYPOINTS)
        .map(|i| format!("[{},0,0]", i % 2))
        .collect();
    let f = waypoint_file("many", &format!("waypoints_mm = [{}]\n", many.join(",")));
    let e = Trajectory::load(&f, &r).err().map(|e| e.reason);
    assert!(e.is_some_and(|e| e.contains("at most 1000")));
}

#[test]
fn a_path_that_starts_away_from_home_is_approached_smoothly_at_the_safe_speed() {
    let r = robot();
    let f = waypoint_file("away", "waypoints_mm = [[300,0,0],[300,0,50]]\n");
    let tr = Trajectory::load(&f, &r).unwrap_or_else(|e| panic!("{e}"));
    // Starts at rest at home: no step.
    assert_eq!(tr.sample(0.0), RefPoint::rest(r.home_m));
    // 300 mm at 20 mm/s with 1 s ramps: 1 + 15 s, then the path's own 7 s.
    let ta = tr.approach_s();
    assert!(
        (ta - (APPROACH_RAMP_S + 0.3 / APPROACH_SPEED_MPS)).abs() < 1e-9,
        "{ta}"
    );
    assert!((tr.duration_s() - ta - 7.0).abs() < 1e-9);
    let at_first = tr.sample(ta);
    assert!((at_first.position - r.home_m - Vector3::new(0.3, 0.0, 0.0)).norm() < 1e-12);
    assert!(at_first.velocity.norm() < 1e-12);
    assert_derivatives_consistent(&tr);
    let mut vmax: f64 = 0.0;
    let n = 2000;
    for k in 0..n {
        let t = ta * k as f64 / n as f64;
        vmax = vmax.max(tr.sample(t).velocity.norm());
    }
    assert!(vmax <= APPROACH_SPEED_MPS + 1e-12 && vmax > 0.99 * APPROACH_SPEED_MPS);
    // Starting where it starts: no approach; again from home: the same trajectory.
    let at_home = Trajectory::load(
        &waypoint_file("home", "waypoints_mm = [[1,0,0],[300,0,50]]\n"),
        &r,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(at_home.approach_s(), 0.0, "1 mm is within the tolerance");
    assert_eq!(tr.clone().starting_at(r.home_m), tr);
}

#[test]
fn the_check_refuses_an_approach_that_leaves_the_workspace_and_says_so() {
    let r = robot();
    // The first point is reachable only through the floor (home is 450 mm up):
    // a waypoint under the frame is refused on the way there.
    let f = waypoint_file("under", "waypoints_mm = [[0,0,-500],[0,0,-400]]\n");
    let tr = Trajectory::load(&f, &r).unwrap_or_else(|e| panic!("{e}"));
    let e = check_feasible(&r, &tr, 0.001)
        .err()
        .unwrap_or_else(|| panic!("accepted"));
    assert!(e.approach && e.t_s > 0.0, "{e}");
    assert!(e.to_string().contains("on the approach"), "{e}");
}

#[test]
fn the_check_cost_is_bounded_by_the_legs_not_the_duration() {
    // An hour-long hold and a leg crawling at the slowest speed take no more samples
    // than a short path: at most CHECK_SAMPLES_PER_PIECE per piece plus its marks.
    let times = check::sample_times(0.0, 3600.0, 1e-4, &[1.0, 2.0, 5000.0]);
    assert_eq!(times.len(), CHECK_SAMPLES_PER_PIECE + 1 + 2);
    assert!(times.windows(2).all(|w| w[0] <= w[1]));
    assert_eq!(times.first().copied(), Some(0.0));
    assert_eq!(times.last().copied(), Some(3600.0));
    let short = check::sample_times(0.0, 0.01, 1e-3, &[]);
    assert_eq!(short.len(), 11, "a short piece is sampled every period");
}

fn builtin(name: &str) -> Robot {
    Robot::builtin(name).unwrap_or_else(|e| panic!("{e}"))
}

/// Central differences of the orientation and the angular velocity must match the
/// analytic ω and α (world frame).
fn assert_rotation_derivatives_consistent(tr: &Trajectory, times: &[f64]) {
    let h = 1e-6;
    for &t in times {
        let (m, c, p) = (tr.sample(t - h), tr.sample(t), tr.sample(t + h));
        let w_fd = log(&(p.orientation * m.orientation.inverse())) / (2.0 * h);
        let al_fd = (p.angular_velocity - m.angular_velocity) / (2.0 * h);
        assert!(
            (w_fd - c.angular_velocity).norm() < 1e-6,
            "{} ω at {t}: {w_fd} vs {}",
            tr.name(),
            c.angular_velocity
        );
        assert!(
            (al_fd - c.angular_acceleration).norm() < 1e-5,
            "{} α at {t}: {al_fd} vs {}",
            tr.name(),
            c.angular_acceleration
        );
    }
}

/// Contract: `spiral-6d` is eq. 32 with α = A(t) sin πt, β = A(t) sin(πt − π/2), A
/// raised to 10° over the first second; it starts at rest at the identity, and its ω_d
/// and α_d are the derivatives of q_d. A regression: ω from the angle rates without
/// eq. 7's E, or the ramp's rate left out of α.
#[test]
fn spiral_6d_is_the_papers_spiral_tilting_plus_minus_10_degrees_phase_shifted() {
    let r = builtin("lab-8c6d");
    let tr = Trajectory::preset("spiral-6d", &r).unwrap_or_else(|e| panic!("{e}"));
    let plain = Trajectory::preset("spiral-sim", &r).unwrap_or_else(|e| panic!("{e}"));
    for k in 0..100 {
        let t = k as f64 * 0.1;
        assert_eq!(tr.sample(t).position, plain.sample(t).position);
    }
    let r0 = tr.sample(0.0);
    assert!(r0.orientation.angle() < 1e-12 && r0.angular_velocity.norm() < 1e-12);
    // At t = 2.5 s: α = 10° sin(2.5π) = 10°, β = 10° sin(2π) = 0.
    let a = crate::so3::zyx(&tr.sample(2.5).orientation);
    assert!(
        (a - Vector3::new(10f64.to_radians(), 0.0, 0.0)).norm() < 1e-12,
        "{a}"
    );
    let b = crate::so3::zyx(&tr.sample(3.0).orientation);
    assert!((b.y - 10f64.to_radians()).abs() < 1e-12, "{b}");
    assert_rotation_derivatives_consistent(&tr, &[0.3, 0.77, 1.0, 1.5, 3.3, 6.1, 9.9]);
    assert_derivatives_consistent(&tr);
}

/// Contract: pose waypoints are slerped with the leg's one speed profile: the leg
/// takes as long as the slower of its translation and its rotation, ω and α are the
/// derivatives of q and vanish at every waypoint, and the last sample is the last
/// waypoint's pose. A regression: a rotation timed apart from the translation, or an
/// angular velocity in the body frame.
#[test]
fn pose_waypoints_are_slerped_smoothly_with_one_profile_per_leg() {
    let wp = |a: f64, b: f64, g: f64| from_zyx(a.to_radians(), b.to_radians(), g.to_radians());
    let pts = vec![
        Vector3::zeros(),
        Vector3::new(0.05, 0.0, 0.0),
        Vector3::new(0.05, 0.0, 0.0),
        Vector3::zeros(),
    ];
    let qs = vec![
        wp(0.0, 0.0, 0.0),
        wp(10.0, -5.0, 20.0),
        wp(-10.0, 5.0, 0.0),
        wp(0.0, 0.0, 0.0),
    ];
    let l = Legs::with_orientations(pts.clone(), qs.clone(), 0.02, 0.2, 1.0);
    // Leg 1: 50 mm at 20 mm/s → 3.5 s; its rotation (~23°) at 0.2 rad/s → ~3 s.
    let phi = log(&(qs[0].inverse() * qs[1])).norm();
    assert!((l.legs[0].duration - (1.0f64 + 0.05 / 0.02).max(1.0 + phi / 0.2)).abs() < 1e-12);
    // Leg 2 does not move: its rotation alone sets its time.
    let phi2 = log(&(qs[1].inverse() * qs[2])).norm();
    assert!((l.legs[1].duration - (1.0 + phi2 / 0.2)).abs() < 1e-12);
    let r = builtin("lab-8c6d");
    let tr = Trajectory::of_path("poses".into(), &r, Path3::Legs(l.clone()));
    let d = tr.duration_s();
    let ts: Vec<f64> = (1..80).map(|k| d * k as f64 / 80.0).collect();
    assert_rotation_derivatives_consistent(&tr, &ts);
    assert_derivatives_consistent(&tr);
    for g in &l.legs {
        let e = g.t0 + g.duration;
        let (a, b) = (tr.sample(e - 1e-9), tr.sample(e + 1e-9));
        assert!((a.angular_velocity - b.angular_velocity).norm() < 1e-6);
        assert!(a.angular_velocity.norm() < 1e-6);
    }
    assert!(tr.sample(d).orientation.angle_to(&qs[3]) < 1e-9);
    assert!(tr.sample(l.legs[0].duration).orientation.angle_to(&qs[1]) < 1e-9);
}

/// Contract: a waypoint file may give the orientations as eq. 2's angles in degrees or
/// as quaternions, one per waypoint, and a bad one is refused naming the key. A
/// regression: angles read as radians, or a non-unit quaternion normalised silently.
#[test]
fn waypoint_orientations_are_degrees_or_unit_quaternions_one_per_waypoint() {
    let r = builtin("lab-8c6d");
    let f = waypoint_file(
        "rpy",
        "waypoints_mm = [[0,0,0],[0,0,20]]\norientations_deg = [[0,0,0],[0,0,30]]\n",
    );
    let tr = Trajectory::load(&f, &r).unwrap_or_else(|e| panic!("{e}"));
    let end = tr.sample(tr.duration_s()).orientation;
    assert!((end.angle() - 30f64.to_radians()).abs() < 1e-12);
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let f = waypoint_file(
        "quat",
        &format!(
            "waypoints_mm = [[0,0,0],[0,0,20]]\norientations_xyzw = [[0,0,0,1],[0,0,{h},{h}]]\n"
        ),
    );
    let tr = Trajectory::load(&f, &r).unwrap_or_else(|e| panic!("{e}"));
    assert!((tr.sample(tr.duration_s()).orientation.angle() - PI / 2.0).abs() < 1e-9);
    for (tag, body, key, words) in [
        (
            "count",
            "orientations_deg = [[0,0,0]]",
            "orientations_deg",
            "one per waypoint",
        ),
        (
            "both",
            "orientations_deg = [[0,0,0],[0,0,0]]\norientations_xyzw = [[0,0,0,1],[0,0,0,1]]",
            "orientations_xyzw",
            "not both",
        ),
        (
            "norm",
            "orientations_xyzw = [[0,0,0,1],[0,0,0,2]]",
            "orientations_xyzw[1]",
            "unit quaternion",
        ),
        (
            "nan",
            "orientations_deg = [[0,0,0],[nan,0,0]]",
            "orientations_deg[1]",
            "finite",
        ),
        (
            "big",
            "orientations_deg = [[0,0,0],[0,200,0]]",
            "orientations_deg[1]",
            "±180",
        ),
        ("rate", "rate_deg_s = 1e6", "rate_deg_s", "from 0.1 to 360"),
    ] {
        let f = waypoint_file(tag, &format!("waypoints_mm = [[0,0,0],[0,0,20]]\n{body}\n"));
        let e = Trajectory::load(&f, &r)
            .err()
            .unwrap_or_else(|| panic!("{tag}: accepted"));
        assert_eq!(e.key, key, "{tag}: {e}");
        assert!(e.reason.contains(words), "{tag}: {e}");
    }
}

/// Contract: the pre-check covers the 6-D case: `spiral-6d` is feasible on lab-8c6d
/// (the moment included), a tilt its cables cannot hold (an 80° roll) is refused as
/// outside the wrench-feasible region, with the moment in the reason, and a rotating path on a 3-DOF robot is refused saying why. A
/// regression: a check that solves the force rows only.
#[test]
fn the_check_refuses_a_pose_outside_the_6d_wrench_feasible_region() {
    let r = builtin("lab-8c6d");
    let tr = Trajectory::preset("spiral-6d", &r).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(check_feasible(&r, &tr, 0.01), Ok(()));
    let f = waypoint_file(
        "tilt",
        "waypoints_mm = [[0,0,0],[0,0,0]]\norientations_deg = [[0,0,0],[80,0,0]]\n",
    );
    let tr = Trajectory::load(&f, &r).unwrap_or_else(|e| panic!("{e}"));
    let e = check_feasible(&r, &tr, 0.01)
        .err()
        .unwrap_or_else(|| panic!("an 80° roll accepted"));
    let wrench =
        e.reason.contains("outside the workspace") || e.reason.contains("no drive tensions");
    assert!(wrench && e.reason.contains("N·m"), "{e}");
    let pairs = robot();
    let tr = Trajectory::preset("spiral-6d", &pairs).unwrap_or_else(|e| panic!("{e}"));
    let e = check_feasible(&pairs, &tr, 0.01)
        .err()
        .unwrap_or_else(|| panic!("accepted"));
    assert!(e.reason.contains("control_dof = 3"), "{e}");
}
