//! Tension distribution. (Interim: pseudoinverse of eq. 14 only; the QP lands from the `tension` branch.)

use crate::msg::{TensionStatus, MAX_CABLES};
use crate::robot::Robot;
use nalgebra::{DVector, Matrix3xX, Vector3};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TensionSettings {
    pub f_min_n: f64,
    pub f_max_n: f64,
    pub f_ref_n: f64,
    pub qp_time_budget_us: f64,
}

impl TensionSettings {
    pub fn from_robot(r: &Robot) -> Self {
        Self {
            f_min_n: r.f_min_n,
            f_max_n: r.f_max_n,
            f_ref_n: r.f_ref_n,
            qp_time_budget_us: 500.0,
        }
    }
}

#[derive(Debug, Clone, thiserror::Error)]
#[error("{0}")]
pub struct TensionError(String);

#[derive(Debug, Clone, Copy)]
pub struct TensionSolution {
    pub tension_n: [f64; MAX_CABLES],
    pub n_cables: usize,
    pub status: TensionStatus,
    pub residual_n: f64,
    pub solve_time_us: f64,
}

pub struct TensionSolver {
    n: usize,
    s: TensionSettings,
}

impl TensionSolver {
    pub fn new(n: usize, s: TensionSettings) -> Result<Self, TensionError> {
        Ok(Self { n, s })
    }
    pub fn solve(&mut self, j: &Matrix3xX<f64>, w: &Vector3<f64>) -> TensionSolution {
        let fref = DVector::from_element(self.n, self.s.f_ref_n);
        let jp = j.clone().pseudo_inverse(1e-12).unwrap_or_else(|_| {
            nalgebra::OMatrix::<f64, nalgebra::Dyn, nalgebra::U3>::zeros(self.n)
        });
        let f = &fref + &jp * (w - j * &fref);
        let mut out = [0.0; MAX_CABLES];
        let mut status = TensionStatus::Optimal;
        for i in 0..self.n {
            let c = f[i].clamp(self.s.f_min_n, self.s.f_max_n);
            if c != f[i] || !f[i].is_finite() {
                status = TensionStatus::Saturated;
            }
            out[i] = if c.is_finite() { c } else { self.s.f_min_n };
        }
        let fv = DVector::from_row_slice(&out[..self.n]);
        TensionSolution {
            tension_n: out,
            n_cables: self.n,
            status,
            residual_n: (j * fv - w).norm(),
            solve_time_us: 0.0,
        }
    }
}
