//! The paper's three control laws as pure steps:
//! `step(&self, &mut state, &input) -> output`. Time comes in through the
//! input (`dt_s`); nothing here reads a clock, so the same code runs in real
//! time, in lockstep and in replay.
//!
//! - `smc-ht` (eqs. 17–22): e = x_d − x, s = ė + Λe, ẍ_r = ẍ_d + Λė,
//!   w = M ẍ_r + G + K s + η tanh(s/ε).
//! - `pid` (eq. 33): w = K_p e + K_d ė + K_i ∫e dt + G, with the integral
//!   term clamped per axis (anti-windup).
//! - `olc`: open-loop inverse dynamics w = M ẍ_d + G, with the structure
//!   matrix evaluated at the *desired* pose (no measurement is used at all).
//!
//! Velocity. The camera gives positions only, with σ ≈ 0.2 mm noise: a raw
//! finite difference at 1 kHz has σ ≈ 0.28 m/s. The laws use a tracking
//! observer instead: the steady-state form of a Kalman filter for a
//! constant-acceleration model (an α-β-γ filter) with a critically damped
//! triple pole at −ω:
//!   p̂' = v̂ + 3ω (x − p̂),  v̂' = â + 3ω² (x − p̂),  â' = ω³ (x − p̂).
//! Being a type-3 loop it follows a constant acceleration with no velocity
//! lag (a second-order low-pass lags by 2/ω, which at 1 m/s² and 25 Hz costs
//! ~13 mm/s of ė error). It is discretised exactly (zero-order hold on x,
//! matrix exponential), so it is stable at any period, including the paper's
//! 25 and 40 ms.
//!
//! The whole internal state lives in [`LawState`] (integral, previous error,
//! filter state), published with every command, so a second instance can be
//! seeded and take over without a jump.

use crate::config::{load_toml, parse_toml, Checker, ConfigError};
use crate::msg::{LawId, LawState};
use crate::robot::Robot;
use crate::trajectory::RefPoint;
use nalgebra::{Matrix3, Matrix4, Vector3};
use serde::Deserialize;
use std::cell::Cell;
use std::f64::consts::PI;
use std::path::Path;
use std::str::FromStr;

/// The control laws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LawKind {
    SmcHt,
    Pid,
    Olc,
}

impl LawKind {
    pub const ALL: [LawKind; 3] = [LawKind::SmcHt, LawKind::Pid, LawKind::Olc];

    pub fn id(&self) -> LawId {
        match self {
            LawKind::SmcHt => LawId::SmcHt,
            LawKind::Pid => LawId::Pid,
            LawKind::Olc => LawId::Olc,
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            LawKind::SmcHt => "smc-ht",
            LawKind::Pid => "pid",
            LawKind::Olc => "olc",
        }
    }
}

impl FromStr for LawKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "smc-ht" | "smc" => Ok(LawKind::SmcHt),
            "pid" => Ok(LawKind::Pid),
            "olc" | "open-loop" => Ok(LawKind::Olc),
            other => Err(format!("unknown law `{other}`: use smc-ht, pid or olc")),
        }
    }
}

impl std::fmt::Display for LawKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// SMC-HT gains (eqs. 18, 19, 22). SI.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SmcGains {
    /// Λ, sliding-surface slope per axis, 1/s (> 0).
    pub lambda_per_s: [f64; 3],
    /// K, gain on s per axis, N·s/m (> 0).
    pub k_ns_per_m: [f64; 3],
    /// η, switching gain, N (≥ 0; should bound the unknown disturbance).
    pub eta_n: f64,
    /// ε, tanh boundary-layer width, m/s (> 0).
    pub epsilon_mps: f64,
}

/// PID-with-gravity-compensation gains (eq. 33). SI.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidGains {
    /// K_p per axis, N/m (≥ 0).
    pub kp_n_per_m: [f64; 3],
    /// K_i per axis, N/(m·s) (≥ 0).
    pub ki_n_per_ms: [f64; 3],
    /// K_d per axis, N·s/m (≥ 0).
    pub kd_ns_per_m: [f64; 3],
    /// Anti-windup: largest |K_i ∫e dt| per axis, N (≥ 0).
    pub integral_limit_n: f64,
}

/// The velocity estimator.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FilterGains {
    /// Pole frequency ω/2π of the critically damped α-β-γ velocity observer, Hz (> 0).
    pub cutoff_hz: f64,
}

/// A full gain set: one file holds all three laws' gains and the estimator.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    pub smc_ht: SmcGains,
    pub pid: PidGains,
    pub velocity_filter: FilterGains,
}

/// The paper's section-4 gains, shipped as `shared/builtin/gains/sim.toml`.
pub const GAINS_SIM: &str = include_str!("../builtin/gains/sim.toml");
/// The paper's section-5.1 gains, shipped as `shared/builtin/gains/exp.toml`.
pub const GAINS_EXP: &str = include_str!("../builtin/gains/exp.toml");

impl Gains {
    /// `sim`, `exp`, or a path to a gains TOML file.
    pub fn from_arg(arg: &str) -> Result<Self, ConfigError> {
        match arg {
            "sim" => Self::from_toml("shared/builtin/gains/sim.toml", GAINS_SIM),
            "exp" => Self::from_toml("shared/builtin/gains/exp.toml", GAINS_EXP),
            path => Self::load(Path::new(path)),
        }
    }

    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let g: Gains = load_toml(path)?;
        g.validate(&path.display().to_string())
    }

    pub fn from_toml(file: &str, text: &str) -> Result<Self, ConfigError> {
        let g: Gains = parse_toml(file, text)?;
        g.validate(file)
    }

    /// Rejects negative or non-finite gains, Λ or K not positive, ε ≤ 0.
    pub fn validate(self, file: &str) -> Result<Self, ConfigError> {
        let c = Checker { file };
        let s = &self.smc_ht;
        c.positive_all("smc_ht.lambda_per_s", &s.lambda_per_s)?;
        c.positive_all("smc_ht.k_ns_per_m", &s.k_ns_per_m)?;
        c.non_negative("smc_ht.eta_n", s.eta_n)?;
        c.positive("smc_ht.epsilon_mps", s.epsilon_mps)?;
        let p = &self.pid;
        c.non_negative_all("pid.kp_n_per_m", &p.kp_n_per_m)?;
        c.non_negative_all("pid.ki_n_per_ms", &p.ki_n_per_ms)?;
        c.non_negative_all("pid.kd_ns_per_m", &p.kd_ns_per_m)?;
        c.non_negative("pid.integral_limit_n", p.integral_limit_n)?;
        c.positive("velocity_filter.cutoff_hz", self.velocity_filter.cutoff_hz)?;
        Ok(self)
    }
}

/// What a law sees each tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawInput {
    /// Measured platform position, m.
    pub measured_m: Vector3<f64>,
    /// The reference for this tick.
    pub reference: RefPoint,
    /// Time since the previous tick, s.
    pub dt_s: f64,
}

/// What a law commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawOutput {
    /// Wrench the cables must apply, N.
    pub wrench_n: Vector3<f64>,
    /// Where to evaluate the structure matrix, m.
    pub jacobian_position_m: Vector3<f64>,
    /// e = x_d − x, m.
    pub error_m: Vector3<f64>,
    /// Estimated velocity, m/s.
    pub velocity_est_mps: Vector3<f64>,
}

/// One control law bound to its gains and the controller's model of the robot.
#[derive(Debug, Clone, PartialEq)]
pub struct Controller {
    pub kind: LawKind,
    pub gains: Gains,
    /// Model mass M, kg.
    pub mass_kg: f64,
    /// Model gravity load G, N.
    pub gravity_n: Vector3<f64>,
    /// (dt, Φ, Γ) of the velocity observer for the last period seen.
    filter_cache: Cell<Option<(f64, Matrix3<f64>, Vector3<f64>)>>,
}

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::from(a)
}

impl Controller {
    pub fn new(kind: LawKind, gains: &Gains, robot: &Robot) -> Self {
        Self {
            kind,
            gains: *gains,
            mass_kg: robot.mass_kg,
            gravity_n: robot.gravity_load(),
            filter_cache: Cell::new(None),
        }
    }

    /// One control tick. Non-finite or non-positive `dt_s` is treated as "no time
    /// passed" (the filter and integral do not move).
    pub fn step(&self, state: &mut LawState, input: &LawInput) -> LawOutput {
        let dt = if input.dt_s.is_finite() && input.dt_s > 0.0 {
            input.dt_s
        } else {
            0.0
        };
        let r = &input.reference;
        let v_est = self.update_filter(state, &input.measured_m, dt);
        let e = r.position - input.measured_m;
        let e_dot = r.velocity - v_est;
        let (wrench, jpos) = match self.kind {
            LawKind::SmcHt => (self.smc(&e, &e_dot, r), input.measured_m),
            LawKind::Pid => (self.pid(state, &e, &e_dot, dt), input.measured_m),
            LawKind::Olc => (r.acceleration * self.mass_kg + self.gravity_n, r.position),
        };
        state.prev_error_m = e.into();
        LawOutput {
            wrench_n: wrench,
            jacobian_position_m: jpos,
            error_m: e,
            velocity_est_mps: v_est,
        }
    }

    fn smc(&self, e: &Vector3<f64>, e_dot: &Vector3<f64>, r: &RefPoint) -> Vector3<f64> {
        let g = &self.gains.smc_ht;
        let lambda = v3(g.lambda_per_s);
        let s = e_dot + lambda.component_mul(e);
        let xr_dd = r.acceleration + lambda.component_mul(e_dot);
        let switching = s.map(|si| g.eta_n * (si / g.epsilon_mps).tanh());
        xr_dd * self.mass_kg + self.gravity_n + v3(g.k_ns_per_m).component_mul(&s) + switching
    }

    fn pid(
        &self,
        state: &mut LawState,
        e: &Vector3<f64>,
        e_dot: &Vector3<f64>,
        dt: f64,
    ) -> Vector3<f64> {
        let g = &self.gains.pid;
        let mut integral = v3(state.integral_ms) + e * dt;
        // Anti-windup: clamp the integral so that |K_i ∫e| ≤ limit on every axis.
        for i in 0..3 {
            if g.ki_n_per_ms[i] > 0.0 {
                let lim = g.integral_limit_n / g.ki_n_per_ms[i];
                integral[i] = integral[i].clamp(-lim, lim);
            }
        }
        state.integral_ms = integral.into();
        v3(g.kp_n_per_m).component_mul(e)
            + v3(g.kd_ns_per_m).component_mul(e_dot)
            + v3(g.ki_n_per_ms).component_mul(&integral)
            + self.gravity_n
    }

    /// Advances the velocity estimator by `dt` with the new measurement; returns v̂.
    fn update_filter(&self, state: &mut LawState, x: &Vector3<f64>, dt: f64) -> Vector3<f64> {
        let finite = state
            .filt_position_m
            .iter()
            .chain(&state.filt_velocity_mps)
            .all(|v| v.is_finite());
        if state.initialized == 0 || !finite {
            state.filt_position_m = (*x).into();
            state.filt_velocity_mps = [0.0; 3];
            state.filt_acceleration_mps2 = [0.0; 3];
            state.initialized = 1;
            return Vector3::zeros();
        }
        let (phi, gamma) = self.filter_matrices(dt);
        for i in 0..3 {
            let z = Vector3::new(
                state.filt_position_m[i],
                state.filt_velocity_mps[i],
                state.filt_acceleration_mps2[i],
            );
            let z = phi * z + gamma * x[i];
            state.filt_position_m[i] = z[0];
            state.filt_velocity_mps[i] = z[1];
            state.filt_acceleration_mps2[i] = z[2];
        }
        Vector3::from(state.filt_velocity_mps)
    }

    /// Exact ZOH discretisation (Φ, Γ) of the observer for period `dt`, cached per period.
    fn filter_matrices(&self, dt: f64) -> (Matrix3<f64>, Vector3<f64>) {
        if let Some((d, phi, gamma)) = self.filter_cache.get() {
            if d == dt {
                return (phi, gamma);
            }
        }
        let w = 2.0 * PI * self.gains.velocity_filter.cutoff_hz;
        let l = Vector3::new(3.0 * w, 3.0 * w * w, w * w * w);
        // Augmented [[A, B], [0, 0]]·dt; its exponential holds Φ and Γ.
        let mut m = Matrix4::zeros();
        for r in 0..3 {
            m[(r, 0)] = -l[r];
            m[(r, 3)] = l[r];
        }
        m[(0, 1)] = 1.0;
        m[(1, 2)] = 1.0;
        let e = (m * dt).exp();
        let phi = e.fixed_view::<3, 3>(0, 0).into_owned();
        let gamma = e.fixed_view::<3, 1>(0, 3).into_owned();
        self.filter_cache.set(Some((dt, phi, gamma)));
        (phi, gamma)
    }
}

#[cfg(test)]
mod tests {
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
}
