//! What the tests compute from a run's log on their own, beside `taut report`: the log
//! is read by [`taut::runlog`] (typed samples), the figures here are the tests' own.

use std::collections::BTreeMap;

use taut::msg::{PlanPhase, MAX_CABLES};
use taut::runlog::{Logged, RunLog};
use taut::topics;

/// Ticks whose (first logged) reference is in `phase`, in tick order.
pub fn ticks_in_phase(log: &RunLog, phase: PlanPhase) -> Vec<u64> {
    log.first_per_tick(&topics::REFERENCE)
        .into_iter()
        .filter(|(_, r)| r.phase() == Ok(phase))
        .map(|(k, _)| k)
        .collect()
}

/// Which position a tracking error is taken against.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Actual {
    /// The measured pose (`pose`).
    Pose,
    /// The simulated truth (`sim/truth`).
    Truth,
}

/// RMSE per axis (mm) of reference − actual over `ticks` (those with both, first sample
/// of each per tick), summed in tick order; `None` when no tick has both.
pub fn rmse_mm(log: &RunLog, ticks: &[u64], actual: Actual) -> Option<[f64; 3]> {
    let refs = log.first_per_tick(&topics::REFERENCE);
    let positions: BTreeMap<u64, [f64; 3]> = match actual {
        Actual::Pose => log
            .first_per_tick(&topics::POSE)
            .into_iter()
            .map(|(k, p)| (k, p.position_m))
            .collect(),
        Actual::Truth => log
            .first_per_tick(&topics::SIM_TRUTH)
            .into_iter()
            .map(|(k, t)| (k, t.position_m))
            .collect(),
    };
    let mut se = [0.0f64; 3];
    let mut n = 0usize;
    for k in ticks {
        let (Some(r), Some(x)) = (refs.get(k), positions.get(k)) else {
            continue;
        };
        for i in 0..3 {
            let e = r.position_m[i] - x[i];
            se[i] += e * e;
        }
        n += 1;
    }
    (n > 0).then(|| se.map(|s| (s / n as f64).sqrt() * 1e3))
}

/// The `n_cables` first entries of a sample's tensions.
pub fn cable_tensions(n_cables: u32, tension_n: &[f64; MAX_CABLES]) -> &[f64] {
    &tension_n[..(n_cables as usize).min(MAX_CABLES)]
}

/// The samples published after `t_ns` (monotonic, the nodes' clock).
pub fn published_after<T>(samples: &[Logged<T>], t_ns: u64) -> Vec<&Logged<T>> {
    samples
        .iter()
        .filter(|l| l.publish_time_ns > t_ns)
        .collect()
}

/// Reads `[x, y, z]` (a `{x, y, z}` object of the summary JSON).
pub fn axes(v: &serde_json::Value) -> Option<[f64; 3]> {
    Some([v["x"].as_f64()?, v["y"].as_f64()?, v["z"].as_f64()?])
}
