//! A run's results, from its samples as they come: the tracking error against the
//! reference, the tensions, the setpoint statuses. One computation for every way a run
//! is made, so they agree to the last digit for the same samples: `taut report` feeds it
//! a log's messages in file order, `taut up` its own log, `taut sim` the samples of its
//! stages as they are handed over.
//!
//! **What counts.** Every tick whose reference is Running (the first reference sample of
//! the tick says so), up to and not including the first latched fault's tick (after a
//! fault the robot holds while the reference may run on: that is not tracking).
//! Tracking error e = x_d − x per axis, against the tick's first pose (`measured`) and
//! its first true state (`truth`, simulated runs only); the rotation error likewise, as
//! the angles α, β, γ of R_dᵀ R in degrees (the convention is in [`rotation`]); in a
//! simulated run of a robot with cable pairs, the RMS tension difference of each pair's
//! two cables (the paper's Fig. 6, from the true cable tensions); the tension setpoints and
//! measured tensions of those ticks; their setpoint statuses; the setpoints'
//! tick-to-tick change (chatter) and the drive limiter's count over them.
//!
//! **Streaming, bounded.** A tick is settled once a tick [`WINDOW_TICKS`] newer has been
//! seen on any topic (or at [`ResultsBuilder::finish`]): its samples are joined then,
//! and it is added to the sums in tick order, so the figures do not depend on how the
//! topics interleave within the window, and memory holds at most the window. A fault
//! is known long before the ticks after it settle: a node beats at once when it latches.

use serde::Serialize;
use taut_core::msg::{
    all_finite, DriveFeedback, FkCheck, PlanPhase, Pose, Reference, TensionSetpoint, TensionStatus,
    Truth, MAX_CABLES, MAX_PLANT_CABLES,
};
use taut_core::stats::{Histogram, Percentiles};

pub mod rotation;
pub use rotation::Angles;
use rotation::{unit_or_identity, AngleSums, PairSums};
mod pending;
use pending::Pending;
pub mod fk;
pub use fk::Divergence;

/// Ticks a tick waits for the rest of its samples before it is settled: 10 s at 1 kHz.
pub const WINDOW_TICKS: u64 = 10_000;

/// Per-axis figures, mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Axes {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Axes {
    /// As an array x, y, z.
    pub fn as_array(&self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }
    fn from_array(a: [f64; 3]) -> Self {
        Self {
            x: a[0],
            y: a[1],
            z: a[2],
        }
    }
}

/// A range, N.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MinMax {
    pub min: f64,
    pub max: f64,
}

/// Setpoint status counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct StatusCounts {
    pub optimal: u64,
    pub fallback: u64,
    pub saturated: u64,
    pub infeasible: u64,
    pub hold: u64,
    pub unknown: u64,
}

impl StatusCounts {
    /// Setpoints that are neither the QP's optimum nor a hold.
    pub fn fallbacks(&self) -> u64 {
        self.fallback + self.saturated + self.infeasible
    }
    fn count(&mut self, s: Result<TensionStatus, taut_core::msg::Unknown>) {
        match s {
            Ok(TensionStatus::Optimal) => self.optimal += 1,
            Ok(TensionStatus::Fallback) => self.fallback += 1,
            Ok(TensionStatus::Saturated) => self.saturated += 1,
            Ok(TensionStatus::Infeasible) => self.infeasible += 1,
            Ok(TensionStatus::Hold) => self.hold += 1,
            Err(_) => self.unknown += 1,
        }
    }
}

/// A run's results (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Results {
    /// Ticks whose reference is Running.
    pub ticks_running: u64,
    /// Of those, ticks with a measured pose.
    pub ticks: u64,
    /// Trajectory time covered while running, s (summed over the run's trajectories:
    /// each `taut go` starts at t = 0 again).
    pub duration_s: f64,
    /// The figures cover the ticks before this one: the first fault's tick.
    #[serde(rename = "rmse_before_tick")]
    pub before_tick: Option<u64>,
    /// Ticks the tracking figures cover.
    pub rmse_ticks: u64,
    /// RMSE of x_d − x_measured, mm.
    pub rmse_mm: Option<Axes>,
    /// Largest |x_d − x_measured|, mm.
    pub max_abs_error_mm: Option<Axes>,
    /// RMSE of x_d − x_true, mm (simulated runs).
    pub rmse_truth_mm: Option<Axes>,
    /// Largest |x_d − x_true|, mm.
    pub max_abs_error_truth_mm: Option<Axes>,
    /// RMSE of the rotation error R_dᵀ R_measured per angle (α, β, γ), degrees.
    pub rmse_rot_deg: Option<Angles>,
    /// Largest |angle of R_dᵀ R_measured|, degrees.
    pub max_abs_error_rot_deg: Option<Angles>,
    /// RMSE of R_dᵀ R_true per angle, degrees (simulated runs).
    pub rmse_rot_truth_deg: Option<Angles>,
    /// Largest |angle of R_dᵀ R_true|, degrees.
    pub max_abs_error_rot_truth_deg: Option<Angles>,
    /// Per cable pair the builder was given ([`ResultsBuilder::with_pairs`]), the RMS
    /// over the tracked ticks of its first cable's true tension minus its second's, N
    /// (simulated runs; empty otherwise).
    pub pair_tension_diff_rms_n: Vec<f64>,
    /// Tension setpoints while running, N.
    pub tension_n: Option<MinMax>,
    /// Measured tensions while running, N.
    pub tension_measured_n: Option<MinMax>,
    /// Statuses of the setpoints while running (`taut report`'s `tension_status` counts
    /// the whole log).
    #[serde(rename = "tension_status_running")]
    pub status: StatusCounts,
    /// Largest wrench residual ‖J f − w‖ of a setpoint while running, N.
    pub max_residual_n: f64,
    /// Chattering: RMS over running ticks and cables of the setpoints' tick-to-tick
    /// change, N.
    pub setpoint_step_rms_n: Option<f64>,
    /// Setpoints the drive limiter clamped or rate-limited while running.
    pub drive_limited: u64,
    /// Camera pose vs the pose from the drives' cable lengths (`mocap/fk`), over every
    /// camera pose compared, mm.
    pub fk_divergence_mm: Option<Divergence>,
    /// Time tension took to solve each setpoint while running (not a hold), µs: wall
    /// time, so it differs from run to run (not serialized: `taut report` has its own,
    /// exact, over the whole log).
    #[serde(skip)]
    pub solve_time_us: Option<Percentiles>,
}

/// One tick's samples until it settles.
#[derive(Debug, Clone, Copy, Default)]
struct Tick {
    reference: Option<(PlanPhase, f64, [f64; 3], [f64; 4])>,
    pose: Option<([f64; 3], [f64; 4])>,
    truth: Option<TruthTick>,
    /// The tick's first setpoint: (n, tensions, status, residual, solve µs).
    setpoint: Option<(usize, [f64; MAX_CABLES], TensionStatusOrUnknown, f64, f64)>,
    /// Every other setpoint of the tick only widens the range.
    extra_range: Option<(f64, f64)>,
    measured: Option<(usize, [f64; MAX_CABLES], u64)>,
}

type TensionStatusOrUnknown = Result<TensionStatus, taut_core::msg::Unknown>;

/// A tick's first true state: position, orientation, the plant's cable tensions.
#[derive(Debug, Clone, Copy)]
struct TruthTick {
    position: [f64; 3],
    orientation: [f64; 4],
    n_cables: usize,
    cable_tension_n: [f64; MAX_PLANT_CABLES],
}

/// Sums over settled ticks.
#[derive(Debug, Default)]
struct Sums {
    ticks_running: u64,
    ticks: u64,
    duration_s: f64,
    last_t_traj: Option<f64>,
    n: u64,
    se: [f64; 3],
    max: [f64; 3],
    n_truth: u64,
    se_truth: [f64; 3],
    max_truth: [f64; 3],
    rot: AngleSums,
    rot_truth: AngleSums,
    pairs: PairSums,
    setpoints: Option<MinMax>,
    measured: Option<MinMax>,
    status: StatusCounts,
    max_residual: f64,
    prev_setpoint: Option<(usize, [f64; MAX_CABLES])>,
    step_sq: f64,
    step_n: u64,
    first_clamped: Option<u64>,
    last_clamped: u64,
}

/// Builds [`Results`] from samples (see the module docs).
#[derive(Debug, Default)]
pub struct ResultsBuilder {
    pending: Pending<Tick>,
    newest: u64,
    fault_tick: Option<u64>,
    sums: Sums,
    solve_us: Option<Histogram>,
    fk: fk::FkSums,
}

fn widen(r: &mut Option<MinMax>, n: usize, t: &[f64; MAX_CABLES]) {
    for &f in t[..n.min(MAX_CABLES)].iter().filter(|f| f.is_finite()) {
        let m = r.get_or_insert(MinMax { min: f, max: f });
        m.min = m.min.min(f);
        m.max = m.max.max(f);
    }
}

impl ResultsBuilder {
    /// Nothing seen yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Also the tension difference of these pairs of the plant's cables (indices into
    /// `Truth::cable_tension_n`), e.g. the two cables of each drive that winds two.
    pub fn with_pairs(mut self, pairs: Vec<[usize; 2]>) -> Self {
        self.sums.pairs = PairSums::new(pairs);
        self
    }

    fn tick(&mut self, tick: u64) -> Option<&mut Tick> {
        if self.newest >= WINDOW_TICKS && tick < self.newest - WINDOW_TICKS {
            return None; // later than its window: it settled already
        }
        if tick > self.newest {
            self.newest = tick;
            self.settle_older_than(tick.saturating_sub(WINDOW_TICKS));
        }
        Some(self.pending.entry(tick))
    }

    /// A reference sample.
    pub fn reference(&mut self, r: &Reference) {
        let phase = r.phase();
        if let Some(t) = self.tick(r.header.tick) {
            if t.reference.is_none() {
                if let Ok(p) = phase {
                    let q = unit_or_identity(&r.orientation_xyzw);
                    t.reference = Some((p, r.t_traj_s, r.position_m, q));
                }
            }
        }
    }

    /// A measured pose.
    pub fn pose(&mut self, p: &Pose) {
        if let Some(t) = self.tick(p.header.tick) {
            if t.pose.is_none() && all_finite(&p.position_m) {
                t.pose = Some((p.position_m, unit_or_identity(&p.orientation_xyzw)));
            }
        }
    }

    /// A simulated true state.
    pub fn truth(&mut self, s: &Truth) {
        if let Some(t) = self.tick(s.header.tick) {
            if t.truth.is_none() && all_finite(&s.position_m) {
                t.truth = Some(TruthTick {
                    position: s.position_m,
                    orientation: unit_or_identity(&s.orientation_xyzw),
                    n_cables: (s.n_cables as usize).min(MAX_PLANT_CABLES),
                    cable_tension_n: s.cable_tension_n,
                });
            }
        }
    }

    /// A tension setpoint.
    pub fn setpoint(&mut self, s: &TensionSetpoint) {
        let n = (s.n_cables as usize).min(MAX_CABLES);
        let status = s.status();
        if let Some(t) = self.tick(s.header.tick) {
            match t.setpoint {
                None => {
                    t.setpoint = Some((n, s.tension_n, status, s.residual_n, s.solve_time_us));
                }
                Some(_) => {
                    let mut r = None;
                    widen(&mut r, n, &s.tension_n);
                    if let Some(r) = r {
                        let e = t.extra_range.get_or_insert((r.min, r.max));
                        e.0 = e.0.min(r.min);
                        e.1 = e.1.max(r.max);
                    }
                }
            }
        }
    }

    /// driveio's feedback (measured tensions, the limiter's count).
    pub fn feedback(&mut self, f: &DriveFeedback) {
        let n = (f.n_cables as usize).min(MAX_CABLES);
        if let Some(t) = self.tick(f.header.tick) {
            if t.measured.is_none() {
                t.measured = Some((n, f.tension_n, f.clamped_total));
            }
        }
    }

    /// mocap's forward-kinematics cross-check.
    pub fn fk_check(&mut self, c: &FkCheck) {
        self.fk.add(c);
    }

    /// A fault latched at `tick`: the figures end before the first one.
    pub fn fault_at(&mut self, tick: u64) {
        self.fault_tick = Some(self.fault_tick.map_or(tick, |f| f.min(tick)));
    }

    fn settle_older_than(&mut self, tick: u64) {
        while let Some((k, t)) = self.pending.pop_older_than(tick) {
            self.settle(k, t);
        }
    }

    /// Adds one tick to the sums (ticks settle in tick order).
    fn settle(&mut self, k: u64, t: Tick) {
        let Some((PlanPhase::Running, t_traj, x_d, q_d)) = t.reference else {
            return;
        };
        let s = &mut self.sums;
        s.ticks_running += 1;
        if let Some(prev) = s.last_t_traj {
            s.duration_s += (t_traj - prev).max(0.0);
        }
        s.last_t_traj = Some(t_traj);
        if t.pose.is_some() {
            s.ticks += 1;
        }
        let tracked = self.fault_tick.is_none_or(|f| k < f);
        if tracked {
            if let Some((x, q)) = t.pose {
                s.n += 1;
                for i in 0..3 {
                    let e = x_d[i] - x[i];
                    s.se[i] += e * e;
                    s.max[i] = s.max[i].max(e.abs());
                }
                s.rot.add(&q_d, &q);
            }
            if let Some(tr) = t.truth {
                s.n_truth += 1;
                for i in 0..3 {
                    let e = x_d[i] - tr.position[i];
                    s.se_truth[i] += e * e;
                    s.max_truth[i] = s.max_truth[i].max(e.abs());
                }
                s.rot_truth.add(&q_d, &tr.orientation);
                s.pairs.add(tr.n_cables, &tr.cable_tension_n);
            }
        }
        if let Some((n, f, status, residual, solve_us)) = t.setpoint {
            widen(&mut s.setpoints, n, &f);
            s.status.count(status);
            if residual.is_finite() {
                s.max_residual = s.max_residual.max(residual);
            }
            if let Some((pn, pf)) = s.prev_setpoint.filter(|(pn, _)| *pn == n) {
                let _ = pn;
                for i in 0..n {
                    let d = f[i] - pf[i];
                    if d.is_finite() {
                        s.step_sq += d * d;
                        s.step_n += 1;
                    }
                }
            }
            s.prev_setpoint = Some((n, f));
            if status != Ok(TensionStatus::Hold) {
                self.solve_us
                    .get_or_insert_with(Histogram::new)
                    .record_us(solve_us);
            }
        }
        if let Some((lo, hi)) = t.extra_range {
            let m = s.setpoints.get_or_insert(MinMax { min: lo, max: hi });
            m.min = m.min.min(lo);
            m.max = m.max.max(hi);
        }
        if let Some((n, f, clamped)) = t.measured {
            widen(&mut s.measured, n, &f);
            s.first_clamped.get_or_insert(clamped);
            s.last_clamped = s.last_clamped.max(clamped);
        }
    }

    /// Settles every tick and returns the results.
    pub fn finish(mut self) -> Results {
        self.settle_older_than(u64::MAX);
        let s = &self.sums;
        let rms = |se: [f64; 3], n: u64| {
            (n > 0).then(|| Axes::from_array(se.map(|v| (v / n as f64).sqrt() * 1e3)))
        };
        let max = |m: [f64; 3], n: u64| (n > 0).then(|| Axes::from_array(m.map(|v| v * 1e3)));
        Results {
            ticks_running: s.ticks_running,
            ticks: s.ticks,
            duration_s: s.duration_s,
            before_tick: self.fault_tick,
            rmse_ticks: s.n,
            rmse_mm: rms(s.se, s.n),
            max_abs_error_mm: max(s.max, s.n),
            rmse_truth_mm: rms(s.se_truth, s.n_truth),
            max_abs_error_truth_mm: max(s.max_truth, s.n_truth),
            rmse_rot_deg: s.rot.rmse_deg(),
            max_abs_error_rot_deg: s.rot.max_deg(),
            rmse_rot_truth_deg: s.rot_truth.rmse_deg(),
            max_abs_error_rot_truth_deg: s.rot_truth.max_deg(),
            pair_tension_diff_rms_n: s.pairs.rms_n(),
            tension_n: s.setpoints,
            tension_measured_n: s.measured,
            status: s.status,
            max_residual_n: s.max_residual,
            setpoint_step_rms_n: (s.step_n > 0).then(|| (s.step_sq / s.step_n as f64).sqrt()),
            drive_limited: s.first_clamped.map_or(0, |f| s.last_clamped - f),
            fk_divergence_mm: self.fk.finish(),
            solve_time_us: self.solve_us.as_ref().and_then(|h| h.percentiles()),
        }
    }
}

impl Results {
    /// The results as a person reads them, the same lines for `taut up`, `taut report`
    /// and `taut sim` (the solve time, which is wall time, is not among them).
    pub fn lines(&self) -> Vec<String> {
        let axes = |a: &Option<Axes>| {
            a.map_or("-".to_string(), |a| {
                format!("x {:>8.3}  y {:>8.3}  z {:>8.3}", a.x, a.y, a.z)
            })
        };
        // α about x, β about y, γ about z: R = Rz(γ) Ry(β) Rx(α), error R_dᵀ R.
        let angles = |a: &Option<Angles>| {
            a.map_or("-".to_string(), |a| {
                format!("α {:>8.4}  β {:>8.4}  γ {:>8.4}", a.alpha, a.beta, a.gamma)
            })
        };
        let range = |r: &Option<MinMax>| {
            r.map_or("-".to_string(), |r| format!("{:.2} .. {:.2}", r.min, r.max))
        };
        let mut out = vec![format!(
            "ticks          {} with pose of {} running ({:.2} s)",
            self.ticks, self.ticks_running, self.duration_s
        )];
        if let Some(k) = self.before_tick {
            out.push(format!(
                "tracking       over the {} ticks before the first fault (tick {k})",
                self.rmse_ticks
            ));
        }
        out.push(format!("RMSE mm        {}", axes(&self.rmse_mm)));
        out.push(format!("max |e| mm     {}", axes(&self.max_abs_error_mm)));
        out.push(format!("RMSE deg       {}", angles(&self.rmse_rot_deg)));
        out.push(format!(
            "max |e| deg    {}",
            angles(&self.max_abs_error_rot_deg)
        ));
        if self.rmse_truth_mm.is_some() {
            out.push(format!("RMSE truth mm  {}", axes(&self.rmse_truth_mm)));
            out.push(format!(
                "max truth mm   {}",
                axes(&self.max_abs_error_truth_mm)
            ));
            out.push(format!(
                "RMSE truth deg {}",
                angles(&self.rmse_rot_truth_deg)
            ));
            out.push(format!(
                "max truth deg  {}",
                angles(&self.max_abs_error_rot_truth_deg)
            ));
        }
        if !self.pair_tension_diff_rms_n.is_empty() {
            let p: Vec<String> = self
                .pair_tension_diff_rms_n
                .iter()
                .map(|v| format!("{v:.3}"))
                .collect();
            out.push(format!("pair Δf rms N  {}", p.join("  ")));
        }
        out.push(format!(
            "tension N      setpoint {}   measured {}",
            range(&self.tension_n),
            range(&self.tension_measured_n)
        ));
        let s = &self.status;
        out.push(format!(
            "setpoints      optimal {}  fallback {}  saturated {}  infeasible {}  hold {}{}",
            s.optimal,
            s.fallback,
            s.saturated,
            s.infeasible,
            s.hold,
            if s.unknown > 0 {
                format!("  unknown {}", s.unknown)
            } else {
                String::new()
            }
        ));
        out.push(format!(
            "chatter        setpoint step rms {} N; drive-limited {}; max residual {:.3e} N",
            self.setpoint_step_rms_n
                .map_or("-".into(), |v| format!("{v:.4}")),
            self.drive_limited,
            self.max_residual_n
        ));
        out.push(fk::line(&self.fk_divergence_mm));
        out
    }
}

#[cfg(test)]
mod tests;
