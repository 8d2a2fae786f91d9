//! The velocity observer: a critically damped α-β-γ tracking observer (the
//! steady-state Kalman filter of a constant-acceleration model) with a triple
//! pole at −ω:
//!   p̂' = v̂ + 3ω (x − p̂),  v̂' = â + 3ω² (x − p̂),  â' = ω³ (x − p̂).
//! Being a type-3 loop it follows a constant acceleration with no velocity
//! lag. It is discretised exactly (zero-order hold on x, matrix exponential).
//!
//! What a rate can carry. The exact discretisation is stable at any period,
//! but a pole faster than the sampling is not an observer any more: at
//! ω·dt > 1 its time constant is shorter than one period and the estimate
//! degenerates into a differentiator of the last samples (at 40 Hz, the
//! `sim` gains' 25 Hz pole sits above the 20 Hz Nyquist limit). The limit we
//! hold to is ω·dt ≤ 1, i.e. a cutoff of at most rate/2π (6.4 Hz at 40 Hz,
//! 159 Hz at 1 kHz).

use nalgebra::{Matrix3, Matrix4, Vector3};
use std::f64::consts::PI;

/// Largest ω·dt the observer may run at.
pub const MAX_OMEGA_DT: f64 = 1.0;

/// The fastest observer cutoff `rate_hz` can carry, Hz: rate/2π.
pub fn max_cutoff_hz(rate_hz: f64) -> f64 {
    MAX_OMEGA_DT * rate_hz / (2.0 * PI)
}

/// Exact ZOH discretisation (Φ, Γ) of the observer with cutoff `cutoff_hz` for period `dt`:
/// z⁺ = Φ z + Γ x per axis, z = (p̂, v̂, â).
pub fn matrices(cutoff_hz: f64, dt: f64) -> (Matrix3<f64>, Vector3<f64>) {
    let w = 2.0 * PI * cutoff_hz;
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
    (phi, gamma)
}
