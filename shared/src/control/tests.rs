use super::*;

fn robot() -> Robot {
    Robot::lab_default().unwrap_or_else(|e| panic!("{e}"))
}
fn gains() -> Gains {
    Gains::from_arg("sim").unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn presets_hold_the_papers_gains() {
    let g = gains();
    assert_eq!(g.smc_ht.lambda_per_s, [15.0; 3]);
    assert_eq!(g.smc_ht.k_ns_per_m, [30.0; 3]);
    assert_eq!((g.smc_ht.eta_n, g.smc_ht.epsilon_mps), (0.3, 0.1));
    assert_eq!(g.pid.kp_n_per_m, [150.0, 150.0, 100.0]);
    assert_eq!(g.pid.ki_n_per_ms, [2.0, 2.0, 0.1]);
    assert_eq!(g.pid.kd_ns_per_m, [10.0; 3]);
    let e = Gains::from_arg("exp").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(e.smc_ht.k_ns_per_m, [4.0; 3]);
    assert_eq!((e.smc_ht.eta_n, e.smc_ht.epsilon_mps), (0.1, 0.02));
    assert_eq!(e.pid.kp_n_per_m, [7.5, 7.5, 5.0]);
}

#[test]
fn negative_gain_is_refused_naming_the_key() {
    let t = GAINS_SIM.replace(
        "kd_ns_per_m = [10.0, 10.0, 10.0]",
        "kd_ns_per_m = [10.0, -1.0, 10.0]",
    );
    let e = Gains::from_toml("g.toml", &t).err();
    assert_eq!(e.as_ref().map(|e| e.key.as_str()), Some("pid.kd_ns_per_m"));
    assert!(e.map(|e| e.reason.contains(">= 0")).unwrap_or(false));
}

#[test]
fn epsilon_not_positive_is_refused() {
    for bad in ["0.0", "-0.1", "nan"] {
        let t = GAINS_SIM.replace("epsilon_mps = 0.1", &format!("epsilon_mps = {bad}"));
        let e = Gains::from_toml("g.toml", &t).err().map(|e| e.key);
        assert_eq!(e.as_deref(), Some("smc_ht.epsilon_mps"), "{bad}");
    }
}

#[test]
fn unknown_gain_key_is_refused() {
    let t = GAINS_SIM.replace("eta_n = 0.3", "eta_n = 0.3\nkappa = 1.0");
    let e = Gains::from_toml("g.toml", &t).err().map(|e| e.key);
    assert_eq!(e.as_deref(), Some("kappa"));
}

fn input(meas: Vector3<f64>, r: RefPoint) -> LawInput {
    LawInput {
        measured_m: meas,
        measured_velocity_mps: None,
        reference: r,
        dt_s: 1e-3,
    }
}

#[test]
fn every_law_commands_gravity_when_on_target_at_rest() {
    let rb = robot();
    for k in LawKind::ALL {
        let c = Controller::new(k, &gains(), &rb);
        let mut s = LawState::default();
        let out = c.step(&mut s, &input(rb.home_m, RefPoint::rest(rb.home_m)));
        assert!(
            (out.wrench_n - rb.gravity_load()).norm() < 1e-12,
            "{k}: {}",
            out.wrench_n
        );
    }
}

#[test]
fn smc_matches_eq_22_by_hand() {
    // Filter initialised at rest on the measurement: v̂ = 0. e = (1 mm, 0, −2 mm),
    // ẋ_d = (10 mm/s, 0, 0), ẍ_d = (0, 0, 0.1).
    let rb = robot();
    let c = Controller::new(LawKind::SmcHt, &gains(), &rb);
    let mut s = LawState::default();
    let x = rb.home_m;
    let r = RefPoint {
        position: x + Vector3::new(0.001, 0.0, -0.002),
        velocity: Vector3::new(0.010, 0.0, 0.0),
        acceleration: Vector3::new(0.0, 0.0, 0.1),
    };
    let out = c.step(&mut s, &input(x, r));
    let e = Vector3::new(0.001, 0.0, -0.002);
    let ed = Vector3::new(0.010, 0.0, 0.0);
    let sv = ed + e * 15.0;
    let expect = (r.acceleration + ed * 15.0) * 1.0
        + rb.gravity_load()
        + sv * 30.0
        + sv.map(|v| 0.3 * (v / 0.1).tanh());
    assert!(
        (out.wrench_n - expect).norm() < 1e-12,
        "{} vs {expect}",
        out.wrench_n
    );
}

#[test]
fn pid_integral_accumulates_and_is_clamped() {
    let rb = robot();
    let c = Controller::new(LawKind::Pid, &gains(), &rb);
    let mut s = LawState::default();
    let r = RefPoint::rest(rb.home_m + Vector3::new(0.01, 0.0, 0.0));
    for _ in 0..10 {
        c.step(&mut s, &input(rb.home_m, r));
    }
    assert!((s.integral_ms[0] - 0.01 * 10.0 * 1e-3).abs() < 1e-12);
    for _ in 0..1_000_000 {
        c.step(
            &mut s,
            &LawInput {
                dt_s: 1.0,
                ..input(rb.home_m, r)
            },
        );
        if s.integral_ms[0] >= 5.0 / 2.0 {
            break;
        }
    }
    assert!(
        (s.integral_ms[0] * 2.0 - 5.0).abs() < 1e-9,
        "clamped at 5 N / Ki"
    );
}

#[test]
fn olc_ignores_the_measurement_and_uses_the_desired_pose() {
    let rb = robot();
    let c = Controller::new(LawKind::Olc, &gains(), &rb);
    let r = RefPoint {
        position: rb.home_m,
        velocity: Vector3::zeros(),
        acceleration: Vector3::new(0.5, 0.0, 0.0),
    };
    let a = c.step(
        &mut LawState::default(),
        &input(rb.home_m + Vector3::new(0.1, 0.0, 0.0), r),
    );
    let b = c.step(&mut LawState::default(), &input(rb.home_m, r));
    assert_eq!(a.wrench_n, b.wrench_n);
    assert_eq!(a.jacobian_position_m, rb.home_m);
}

#[test]
fn velocity_filter_tracks_a_ramp_and_rejects_noise() {
    let rb = robot();
    let c = Controller::new(LawKind::SmcHt, &gains(), &rb);
    let mut s = LawState::default();
    let mut rng = 0x9E3779B97F4A7C15u64;
    let mut var = 0.0;
    let n = 4000;
    for k in 0..n {
        // Ramp at 0.1 m/s plus ±0.35 mm uniform noise (σ ≈ 0.2 mm).
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        let noise = ((rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.2e-3 * 12f64.sqrt();
        let x = rb.home_m + Vector3::new(0.1 * k as f64 * 1e-3 + noise, 0.0, 0.0);
        let out = c.step(&mut s, &input(x, RefPoint::rest(rb.home_m)));
        if k > n / 2 {
            var += (out.velocity_est_mps.x - 0.1).powi(2);
        }
    }
    let sd = (var / (n / 2) as f64).sqrt();
    // A raw difference would have σ ≈ 0.28 m/s; the filter must be at least 10× quieter.
    assert!(sd < 0.028, "velocity noise {sd} m/s");
}

#[test]
fn seeded_instance_continues_without_a_jump() {
    // Two instances: run A, copy its state into B, both step once more: same wrench.
    let rb = robot();
    let (a, b) = (
        Controller::new(LawKind::SmcHt, &gains(), &rb),
        Controller::new(LawKind::SmcHt, &gains(), &rb),
    );
    let mut sa = LawState::default();
    for k in 0..100 {
        let x = rb.home_m + Vector3::new(1e-4 * k as f64, 0.0, 0.0);
        a.step(&mut sa, &input(x, RefPoint::rest(rb.home_m)));
    }
    let mut sb = sa;
    let x = rb.home_m + Vector3::new(1e-2, 0.0, 0.0);
    let oa = a.step(&mut sa, &input(x, RefPoint::rest(rb.home_m)));
    let ob = b.step(&mut sb, &input(x, RefPoint::rest(rb.home_m)));
    assert_eq!(oa.wrench_n, ob.wrench_n);
    assert_eq!(sa, sb);
}
