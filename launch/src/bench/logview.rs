//! What `taut bench` reads from the process set's run log beyond `taut report`'s
//! summary: the compute time per stage (the driver's step times, carried by each node's
//! `health` beats), the tension status counts over the Running ticks, and the raw
//! latencies the plots draw (end to end with its time, and each hop).

use serde_json::{json, Value};
use std::collections::{BTreeMap, BTreeSet};
use taut::msg::TensionStatus;
use taut::runlog::RunLog;
use taut::topics;

/// Raw latencies of one run of the process set, µs.
#[derive(Debug, Clone, Default)]
pub struct Raw {
    /// End to end per drive command: (s since the run's start, µs), in log order.
    pub e2e: Vec<(f64, f64)>,
    /// Per hop, in chain order.
    pub hops: Vec<(String, Vec<f64>)>,
}

/// The raw latencies of `log`: the same samples as the summary's (one drive command per
/// tick with a measurement; each hop for every tick both stages published).
pub fn raw(log: &RunLog) -> Raw {
    let t0 = log
        .run_start_ns()
        .or_else(|| {
            log.samples(&topics::DRIVE_COMMAND)
                .iter()
                .map(|d| d.sample.header.t_meas_ns)
                .find(|t| *t > 0)
        })
        .unwrap_or(0);
    let mut seen = BTreeSet::new();
    let e2e = log
        .samples(&topics::DRIVE_COMMAND)
        .iter()
        .filter(|d| d.sample.header.t_meas_ns > 0 && seen.insert(d.sample.header.tick))
        .map(|d| {
            let h = &d.sample.header;
            let t = (h.t_meas_ns as i128 - t0 as i128) as f64 * 1e-9;
            (t, (h.t_pub_ns as i128 - h.t_meas_ns as i128) as f64 / 1e3)
        })
        .collect();
    Raw {
        e2e,
        hops: log.chain_latency().hops,
    }
}

/// `compute_us`: per node, the stage step's compute time since the node was first
/// Running (`{n, p50, p99, max}`, µs), from its last `health` beat that carries one.
/// Nodes that never stepped while Running are left out.
pub fn compute_us(log: &RunLog) -> Value {
    let mut last: BTreeMap<String, Value> = BTreeMap::new();
    for b in log.samples(&topics::HEALTH) {
        let h = &b.sample;
        if h.run_steps == 0 {
            continue;
        }
        last.insert(
            h.name_str(),
            json!({
                "n": h.run_steps,
                "p50": h.run_step_p50_us,
                "p99": h.run_step_p99_us,
                "max": h.run_step_max_us,
            }),
        );
    }
    Value::Object(last.into_iter().collect())
}

/// `tension_status`: the status of the first setpoint of every Running tick, counted
/// (`unknown` for a status the log's version does not know), and `ticks_running`.
pub fn tension_status(log: &RunLog) -> (Value, u64) {
    let running: BTreeSet<u64> = log.tracking().iter().map(|p| p.tick).collect();
    let mut c = [0u64; 6];
    for (tick, sp) in log.first_per_tick(&topics::TENSION) {
        if !running.contains(&tick) {
            continue;
        }
        let i = match sp.status() {
            Ok(TensionStatus::Optimal) => 0,
            Ok(TensionStatus::Fallback) => 1,
            Ok(TensionStatus::Saturated) => 2,
            Ok(TensionStatus::Infeasible) => 3,
            Ok(TensionStatus::Hold) => 4,
            Err(_) => 5,
        };
        c[i] += 1;
    }
    let v = json!({
        "optimal": c[0], "fallback": c[1], "saturated": c[2], "infeasible": c[3],
        "hold": c[4], "unknown": c[5],
    });
    (v, running.len() as u64)
}

/// The rate drive commands were made at while running, Hz of wall time: the commands
/// measured after the run's start over the span of their measurement times (`None` with
/// fewer than two).
pub fn achieved_rate_hz(raw: &Raw) -> Option<f64> {
    let t: Vec<f64> = raw
        .e2e
        .iter()
        .map(|(t, _)| *t)
        .filter(|t| *t >= 0.0)
        .collect();
    let (first, last) = (t.first()?, t.last()?);
    (t.len() >= 2 && last > first).then(|| (t.len() - 1) as f64 / (last - first))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn achieved_rate_counts_commands_after_the_start_over_their_span() {
        let e2e = (-5..=1000).map(|k| (f64::from(k) * 1e-3, 100.0)).collect();
        let raw = Raw { e2e, hops: vec![] };
        let r = achieved_rate_hz(&raw).unwrap_or(0.0);
        assert!((r - 1000.0).abs() < 1e-6, "{r}");
        assert_eq!(achieved_rate_hz(&Raw::default()), None);
    }
}
