//! mocap's forward kinematics: the pose the drives' cable lengths give
//! ([`taut_domain::fk`]), solved on each pose mocap publishes from the newest lengths
//! of `drive/feedback` (read, never waited for: newest wins), seeded by its own last
//! solution, and compared with the camera (the cross-check, `mocap/fk`).
//!
//! **The lengths.** A drive's `cable_length_m` is the mean of its cables' lengths, as
//! the kinematics model it. The simulator's encoders report the geometric length (the
//! stretched cable); a drive whose encoder reports the paid-out cable needs the
//! stretch at the measured tension added ([`FkSetup::stretch`], `--fk-stretch`).
//!
//! **The fault.** While armed, a divergence beyond [`FkSetup::threshold_mm`] on
//! [`FAULT_AFTER`] camera poses in a row, of well-conditioned solves, latches
//! `fk-divergence` (a single glitch of the camera does not); an operator's re-arm
//! clears it. 0 mm: the cross-check is logged and shown, never a fault. Lengths more
//! than [`MAX_LENGTH_AGE_TICKS`] older than the pose are not compared.

use std::time::Instant;
use taut_core::msg::{DriveFeedback, FkCheck, Pose, PoseSource, PoseStatus, MAX_CABLES};
use taut_domain::fk::{stretched_lengths, FkSettings, FkSolution, ForwardKinematics};
use taut_domain::kinematics::PlatformPose;
use taut_domain::robot::Robot;

/// Camera poses in a row beyond the threshold that latch the fault.
pub const FAULT_AFTER: u32 = 3;

/// Lengths older than this many ticks than the pose are not compared: stale lengths
/// (driveio stalled, killed or restarting) are driveio's fault to report, not a
/// divergence of the cables.
pub const MAX_LENGTH_AGE_TICKS: u64 = 10;

/// Default fault threshold, mm: ~15 σ of the lab camera's 3-D noise (0.2 mm per axis)
/// plus the motion of a few ticks between camera and encoder, far below what a slipped
/// cable or a misplaced anchor makes.
pub const DEFAULT_THRESHOLD_MM: f64 = 5.0;

/// Largest fault threshold, mm: beyond it the check could never catch a cable fault.
pub const MAX_THRESHOLD_MM: f64 = 1000.0;

/// Smallest fault threshold, mm: the lab camera's own 3-D noise is ~0.35 mm RMS.
pub const MIN_THRESHOLD_MM: f64 = 0.5;

/// The fault threshold, checked: 0 (off) or within [`MIN_THRESHOLD_MM`] ..=
/// [`MAX_THRESHOLD_MM`] mm.
pub fn check_fk_fault_mm(v: f64) -> Result<f64, String> {
    if v == 0.0 || (MIN_THRESHOLD_MM..=MAX_THRESHOLD_MM).contains(&v) {
        Ok(v)
    } else {
        Err(format!(
            "must be 0 (off) or between {MIN_THRESHOLD_MM} and {MAX_THRESHOLD_MM} mm (below, the camera's own noise of ~0.35 mm would trip it), got {v}"
        ))
    }
}

/// What the forward kinematics of mocap needs.
#[derive(Debug, Clone)]
pub struct FkSetup {
    /// The control robot (its anchors, attachments, drive map).
    pub robot: Robot,
    /// The solver's settings.
    pub settings: FkSettings,
    /// Divergence that latches `fk-divergence`, mm; 0: never.
    pub threshold_mm: f64,
    /// Add each cable's elastic stretch at the measured tension to the drives' lengths
    /// (encoders that count the paid-out cable). Off for the simulator's encoders.
    pub stretch: bool,
}

/// A solve of the newest lengths.
#[derive(Debug, Clone, Copy)]
pub struct Solved {
    pub solution: FkSolution,
    pub lengths_tick: u64,
    pub solve_us: f64,
}

/// The cross-check's state.
#[derive(Debug, Clone)]
pub struct CrossCheck {
    setup: FkSetup,
    fk: ForwardKinematics,
    /// The newest feedback's tick, lengths and tensions.
    lengths: Option<(u64, [f64; MAX_CABLES], [f64; MAX_CABLES])>,
    seed: Option<PlatformPose>,
    sum_sq: f64,
    max_mm: f64,
    compared: u64,
    over: u32,
    latched: bool,
}

/// The pose of a sample (a zero quaternion reads as the identity).
pub fn pose_of(p: &Pose) -> PlatformPose {
    let [x, y, z, w] = p.orientation_xyzw;
    let q = nalgebra::Quaternion::new(w, x, y, z);
    PlatformPose {
        position: p.position_m.into(),
        rotation: if q.norm() > 0.5 {
            nalgebra::UnitQuaternion::from_quaternion(q)
        } else {
            nalgebra::UnitQuaternion::identity()
        },
    }
}

/// x, y, z, w of a rotation.
pub fn xyzw(q: &nalgebra::UnitQuaternion<f64>) -> [f64; 4] {
    [q.i, q.j, q.k, q.w]
}

impl CrossCheck {
    pub fn new(setup: FkSetup) -> Self {
        Self {
            fk: ForwardKinematics::new(&setup.robot, setup.settings),
            setup,
            lengths: None,
            seed: None,
            sum_sq: 0.0,
            max_mm: 0.0,
            compared: 0,
            over: 0,
            latched: false,
        }
    }

    /// The threshold, mm (0: no fault).
    pub fn threshold_mm(&self) -> f64 {
        self.setup.threshold_mm
    }

    /// A divergence fault is latched.
    pub fn latched(&self) -> bool {
        self.latched
    }

    /// An operator's re-arm: the latch and the count in a row start again.
    pub fn rearm(&mut self) {
        self.latched = false;
        self.over = 0;
    }

    /// Lengths have arrived.
    pub fn has_lengths(&self) -> bool {
        self.lengths.is_some()
    }

    /// A drive feedback sample: kept when newer than the one held, and when it carries
    /// a finite, non-zero length for each of the robot's drives.
    pub fn feedback(&mut self, f: &DriveFeedback) {
        let n = self.setup.robot.n_drives();
        let l = &f.cable_length_m[..n.min(MAX_CABLES)];
        let usable = f.n_cables as usize == n
            && l.iter().all(|x| x.is_finite())
            && l.iter().any(|x| *x != 0.0);
        let newer = self.lengths.is_none_or(|(k, ..)| f.header.tick >= k);
        if usable && newer {
            self.lengths = Some((f.header.tick, f.cable_length_m, f.tension_n));
        }
    }

    /// Seeds the next solve (the camera's pose before the first solve).
    pub fn seed_with(&mut self, p: &PlatformPose) {
        if self.seed.is_none() {
            self.seed = Some(*p);
        }
    }

    /// Solves the newest lengths from the last solution (or the seed, or home).
    pub fn solve(&mut self) -> Option<Solved> {
        let (tick, l, t) = self.lengths?;
        let robot = &self.setup.robot;
        let n = robot.n_drives();
        let mut lengths = [0.0; MAX_CABLES];
        if self.setup.stretch {
            stretched_lengths(robot, &l[..n], &t[..n], &mut lengths[..n]);
        } else {
            lengths = l;
        }
        let seed = self
            .seed
            .unwrap_or_else(|| PlatformPose::translation(robot.home_m));
        let t0 = Instant::now();
        let solution = self.fk.solve(robot, &lengths[..n], &seed);
        let solve_us = t0.elapsed().as_secs_f64() * 1e6;
        let finite = solution.pose.position.iter().all(|x| x.is_finite());
        if finite {
            self.seed = Some(solution.pose);
        }
        Some(Solved {
            solution,
            lengths_tick: tick,
            solve_us,
        })
    }

    /// The check of pose `p` against `s` at control period `dt_s`; `armed`: a divergence
    /// may latch the fault (returns the divergence that latched it, mm, when it does
    /// now).
    ///
    /// The lengths are of an earlier tick than the camera's pose (newest wins: at least
    /// one tick older, and the camera is late by up to a tick more), so a moving
    /// platform diverges by its own motion in between: at 40 Hz on the paper's spiral,
    /// 5 mm with every model exact. The fault therefore wants the divergence beyond the
    /// threshold plus that motion, |v|·(ticks between them + 1)·dt, with the pose's
    /// measured velocity; the logged divergence is the plain distance.
    pub fn check(
        &mut self,
        p: &Pose,
        s: &Solved,
        source: PoseSource,
        armed: bool,
        dt_s: f64,
    ) -> (FkCheck, Option<f64>) {
        let cam = pose_of(p);
        let fk = &s.solution.pose;
        let mut c = FkCheck {
            header: p.header.downstream(),
            camera_position_m: p.position_m,
            camera_orientation_xyzw: xyzw(&cam.rotation),
            fk_position_m: fk.position.into(),
            fk_orientation_xyzw: xyzw(&fk.rotation),
            threshold_mm: self.setup.threshold_mm,
            residual_mm: s.solution.residual_rms_m * 1e3,
            gain: s.solution.gain,
            solve_us: s.solve_us,
            lengths_tick: s.lengths_tick,
            iterations: s.solution.iterations as u32,
            ill_conditioned: u32::from(s.solution.ill_conditioned),
            source: source.wire(),
            ..FkCheck::default()
        };
        let mut tripped = None;
        // Only a camera pose is compared (an encoder pose is the solve itself).
        let fresh = s.lengths_tick + MAX_LENGTH_AGE_TICKS >= p.header.tick;
        let valid = p.status() == Ok(PoseStatus::Valid) && source == PoseSource::Camera && fresh;
        let d = (cam.position - fk.position).norm() * 1e3;
        if valid && d.is_finite() {
            c.compared = 1;
            c.divergence_mm = d;
            if self.fk.dof() == 6 {
                c.divergence_deg = cam.rotation.angle_to(&fk.rotation).to_degrees();
            }
            self.compared += 1;
            self.sum_sq += d * d;
            self.max_mm = self.max_mm.max(d);
            let ticks = p.header.tick.saturating_sub(s.lengths_tick) + 1;
            let motion_mm = p
                .velocity()
                .map_or(0.0, |v| nalgebra::Vector3::from(v).norm())
                * ticks as f64
                * dt_s
                * 1e3;
            let over = self.setup.threshold_mm > 0.0
                && d > self.setup.threshold_mm + motion_mm
                && !s.solution.ill_conditioned;
            self.over = if over { self.over + 1 } else { 0 };
            if armed && !self.latched && self.over >= FAULT_AFTER {
                self.latched = true;
                tripped = Some(d);
            }
        }
        c.compared_total = self.compared;
        c.max_mm = self.max_mm;
        c.rms_mm = if self.compared > 0 {
            (self.sum_sq / self.compared as f64).sqrt()
        } else {
            0.0
        };
        (c, tripped)
    }
}
