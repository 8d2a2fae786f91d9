//! `taut report LOG.mcap [--json] [--plot DIR]`: the run summary, recomputed
//! from the log alone.
//!
//! - Tracking error e = x_d − x per axis (RMSE, max |e|, mm): `pose.position_m`
//!   against `reference.position_m` of the same `header.tick`, over the ticks
//!   whose reference is Running; "truth" uses `sim/truth.position_m` instead.
//! - Tensions (N): setpoints (`tension`) and measured (`drive/feedback`) while
//!   running; setpoint status counts over the whole log.
//! - Deadline misses: the last `drive/feedback.deadline_misses`, and the last
//!   `health.deadline_misses` per node.
//! - Latency (µs): end to end `t_pub_ns − t_meas_ns` of `drive/command`, and per
//!   hop the difference of `t_pub_ns` of two stages' samples of the same tick.
//! - Sequence gaps per topic (per publisher: health per node, wrench per
//!   controller id); a restart (seq going back) is counted apart, not as a gap.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::{Deserialize, Serialize};
use taut::mcaplog::{self, LogMessage};
use taut::msg::{PlanPhase, TensionStatus, MAX_CABLES, NAME_LEN};

// Topic names (the contract in `taut::msg`'s docs).
pub const T_CAMERA: &str = "camera";
pub const T_POSE: &str = "pose";
pub const T_REFERENCE: &str = "reference";
pub const T_WRENCH: [&str; 2] = ["wrench/a", "wrench/b"];
pub const T_TENSION: &str = "tension";
pub const T_DRIVE_COMMAND: &str = "drive/command";
pub const T_DRIVE_FEEDBACK: &str = "drive/feedback";
pub const T_TRUTH: &str = "sim/truth";
pub const T_HEALTH: &str = "health";

/// Arguments of `taut report`.
#[derive(Debug, Clone, clap::Args)]
pub struct ReportArgs {
    /// The MCAP log of a run.
    pub log: PathBuf,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Also write SVG plots (tracking error, path, tensions) into this directory.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
}

/// Entry point of `taut report`.
pub fn run_report(args: ReportArgs) -> anyhow::Result<()> {
    let data = collect(&args.log)?;
    let summary = summarize_data(&data);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_summary(&summary);
    }
    if let Some(dir) = &args.plot {
        let files = crate::plot::write_plots(&data, dir)
            .with_context(|| format!("writing plots into {}", dir.display()))?;
        if !args.json {
            for f in files {
                println!("plot: {}", f.display());
            }
        }
    }
    Ok(())
}

/// Per-axis figures, mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Axes {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// A range, N.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MinMax {
    pub min: f64,
    pub max: f64,
}

/// Latency percentiles (nearest rank), µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Percentiles {
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
    pub n: u64,
}

/// Setpoint status counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StatusCounts {
    pub optimal: u64,
    pub fallback: u64,
    pub saturated: u64,
    pub infeasible: u64,
    pub hold: u64,
    pub unknown: u64,
}

/// Sequence-number bookkeeping of one topic.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct SeqStats {
    /// Samples in the log.
    pub samples: u64,
    /// Sequence numbers missing between consecutive samples (dropped samples).
    pub missing: u64,
    /// Places where at least one sample is missing.
    pub gaps: u64,
    /// Samples whose seq repeats the previous one.
    pub duplicates: u64,
    /// Times the seq went back (a publisher restarted).
    pub resets: u64,
    /// Distinct publishers seen (health: node names; wrench: controller ids; else 1).
    pub publishers: u64,
}

/// The run summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// The log file.
    pub log: String,
    /// The run's metadata record (robot, law, trajectory, rate, version).
    pub run: BTreeMap<String, String>,
    /// False when the log was not finished (crash, full disk): figures cover what was flushed.
    pub complete: bool,
    /// Running ticks with both a reference and a pose.
    pub ticks: u64,
    /// Ticks whose reference is Running.
    pub ticks_running: u64,
    /// Trajectory time covered while running, s.
    pub duration_s: f64,
    pub rmse_mm: Option<Axes>,
    pub max_abs_error_mm: Option<Axes>,
    pub rmse_truth_mm: Option<Axes>,
    /// Tension setpoints while running, N.
    pub tension_n: Option<MinMax>,
    /// Measured tensions (drive/feedback) while running, N.
    pub tension_measured_n: Option<MinMax>,
    /// Status of every setpoint in the log.
    pub tension_status: StatusCounts,
    /// Setpoints that are not the QP optimum nor a hold: fallback + saturated + infeasible.
    pub fallbacks: u64,
    /// Last `drive/feedback.deadline_misses` (else the sum over health).
    pub deadline_misses: u64,
    /// Last `health.deadline_misses` per node.
    pub deadline_misses_by_node: BTreeMap<String, u64>,
    /// End to end, camera measurement to drive command, µs.
    pub latency_us: Option<Percentiles>,
    /// Per hop, µs.
    pub latency_hops_us: BTreeMap<String, Percentiles>,
    /// Missing samples per topic.
    pub seq_gaps: BTreeMap<String, u64>,
    /// Sequence details per topic.
    pub seq: BTreeMap<String, SeqStats>,
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
}

#[derive(Deserialize)]
struct H {
    seq: u64,
    tick: u64,
    t_meas_ns: u64,
    t_pub_ns: u64,
}

/// Any sample: the header, and the fields the report reads (absent = default).
#[derive(Deserialize)]
struct Any {
    header: H,
    #[serde(default)]
    position_m: Option<[Option<f64>; 3]>,
    #[serde(default)]
    phase: Option<u32>,
    #[serde(default)]
    t_traj_s: Option<f64>,
    #[serde(default)]
    tension_n: Option<[Option<f64>; MAX_CABLES]>,
    #[serde(default)]
    n_cables: Option<u32>,
    #[serde(default)]
    status: Option<u32>,
    #[serde(default)]
    mode: Option<u32>,
    #[serde(default)]
    controller_id: Option<u64>,
    #[serde(default)]
    deadline_misses: Option<u64>,
    #[serde(default)]
    name: Option<[u8; NAME_LEN]>,
}

/// A reference point of one tick.
#[derive(Debug, Clone, Copy)]
pub struct RefPoint {
    pub position_m: [f64; 3],
    pub phase: u32,
    pub t_traj_s: f64,
}

/// A tension sample (setpoint or measured).
#[derive(Debug, Clone, Copy)]
pub struct TensionPoint {
    pub tick: u64,
    pub status: u32,
    pub n_cables: usize,
    pub tension_n: [f64; MAX_CABLES],
}

/// Stages whose `t_pub_ns` per tick gives the hop latencies, in chain order.
pub const STAGES: [&str; 5] = ["camera", "pose", "wrench", "tension", "drive"];

/// What the report and the plots need from a log, gathered in one pass.
#[derive(Debug, Default)]
pub struct RunData {
    pub path: PathBuf,
    pub metadata: BTreeMap<String, String>,
    pub truncated: Option<String>,
    pub refs: BTreeMap<u64, RefPoint>,
    pub poses: HashMap<u64, [f64; 3]>,
    pub truth: HashMap<u64, [f64; 3]>,
    pub setpoints: Vec<TensionPoint>,
    pub measured: Vec<TensionPoint>,
    /// End-to-end latencies of drive commands, µs.
    pub e2e_us: Vec<f64>,
    /// `t_pub_ns` per tick for each of [`STAGES`].
    pub stage_pub: [HashMap<u64, u64>; 5],
    pub last_feedback_misses: Option<u64>,
    pub health_misses: BTreeMap<String, u64>,
    pub seq: BTreeMap<String, SeqStats>,
    seq_last: HashMap<(String, String), u64>,
    pub messages: BTreeMap<String, u64>,
    pub undecodable: u64,
}

fn pos(p: &Option<[Option<f64>; 3]>) -> Option<[f64; 3]> {
    let p = p.as_ref()?;
    Some([p[0]?, p[1]?, p[2]?])
}

fn tensions(t: &Option<[Option<f64>; MAX_CABLES]>) -> [f64; MAX_CABLES] {
    let mut out = [f64::NAN; MAX_CABLES];
    if let Some(t) = t {
        for (o, v) in out.iter_mut().zip(t) {
            *o = v.unwrap_or(f64::NAN);
        }
    }
    out
}

fn name_of(name: &Option<[u8; NAME_LEN]>) -> String {
    let Some(n) = name else {
        return String::new();
    };
    let end = n.iter().position(|&b| b == 0).unwrap_or(NAME_LEN);
    String::from_utf8_lossy(&n[..end]).into_owned()
}

impl RunData {
    fn add(&mut self, m: LogMessage<'_>) {
        *self.messages.entry(m.topic.to_string()).or_default() += 1;
        let Ok(s) = m.decode::<Any>() else {
            self.undecodable += 1;
            return;
        };
        self.track_seq(m.topic, &s);
        let h = &s.header;
        let stage = |i: usize, me: &mut Self| {
            me.stage_pub[i].entry(h.tick).or_insert(h.t_pub_ns);
        };
        match m.topic {
            T_CAMERA => stage(0, self),
            T_POSE => {
                stage(1, self);
                if let Some(p) = pos(&s.position_m) {
                    self.poses.entry(h.tick).or_insert(p);
                }
            }
            T_REFERENCE => self.add_reference(&s),
            t if T_WRENCH.contains(&t) && s.mode == Some(1) => stage(2, self),
            T_TENSION => {
                stage(3, self);
                self.setpoints.push(tension_point(&s));
            }
            T_DRIVE_COMMAND => {
                stage(4, self);
                let d = h.t_pub_ns as i128 - h.t_meas_ns as i128;
                self.e2e_us.push(d as f64 / 1e3);
            }
            T_DRIVE_FEEDBACK => {
                self.measured.push(tension_point(&s));
                self.last_feedback_misses = s.deadline_misses.or(self.last_feedback_misses);
            }
            T_TRUTH => {
                if let Some(p) = pos(&s.position_m) {
                    self.truth.entry(h.tick).or_insert(p);
                }
            }
            T_HEALTH => {
                if let Some(d) = s.deadline_misses {
                    self.health_misses.insert(name_of(&s.name), d);
                }
            }
            _ => {}
        }
    }

    fn add_reference(&mut self, s: &Any) {
        if let Some(p) = pos(&s.position_m) {
            self.refs.entry(s.header.tick).or_insert(RefPoint {
                position_m: p,
                phase: s.phase.unwrap_or(0),
                t_traj_s: s.t_traj_s.unwrap_or(f64::NAN),
            });
        }
    }

    fn track_seq(&mut self, topic: &str, s: &Any) {
        let source = match topic {
            T_HEALTH => name_of(&s.name),
            t if T_WRENCH.contains(&t) => s.controller_id.unwrap_or(0).to_string(),
            _ => String::new(),
        };
        let st = self.seq.entry(topic.to_string()).or_default();
        st.samples += 1;
        let seq = s.header.seq;
        let key = (topic.to_string(), source);
        if let Some(&last) = self.seq_last.get(&key) {
            if seq > last + 1 {
                st.missing += seq - last - 1;
                st.gaps += 1;
            } else if seq == last {
                st.duplicates += 1;
            } else if seq < last {
                st.resets += 1;
            }
        } else {
            st.publishers += 1;
        }
        self.seq_last.insert(key, seq);
    }

    /// Running ticks in tick order, with their reference.
    pub fn running(&self) -> impl Iterator<Item = (u64, &RefPoint)> {
        self.refs
            .iter()
            .filter(|(_, r)| r.phase == PlanPhase::Running as u32)
            .map(|(&k, r)| (k, r))
    }

    fn is_running(&self, tick: u64) -> bool {
        self.refs
            .get(&tick)
            .is_some_and(|r| r.phase == PlanPhase::Running as u32)
    }
}

fn tension_point(s: &Any) -> TensionPoint {
    TensionPoint {
        tick: s.header.tick,
        status: s.status.unwrap_or(u32::MAX),
        n_cables: (s.n_cables.unwrap_or(0) as usize).min(MAX_CABLES),
        tension_n: tensions(&s.tension_n),
    }
}

/// Reads the log at `path` in one pass.
pub fn collect(path: &Path) -> anyhow::Result<RunData> {
    let mut data = RunData {
        path: path.to_path_buf(),
        ..RunData::default()
    };
    let info = mcaplog::scan_log(path, |m| data.add(m))
        .with_context(|| format!("reading run log {}", path.display()))?;
    data.metadata = info
        .metadata
        .get(mcaplog::RUN_METADATA)
        .cloned()
        .unwrap_or_default();
    data.truncated = info.truncated;
    Ok(data)
}

/// Reads the log at `path` and computes its summary (the launcher calls this after a run).
#[cfg_attr(not(test), allow(dead_code))]
pub fn summarize(path: &Path) -> anyhow::Result<Summary> {
    Ok(summarize_data(&collect(path)?))
}

/// Tracking error e = x_d − x (m) over running ticks against `actual`, with trajectory time.
pub fn errors(data: &RunData, actual: &HashMap<u64, [f64; 3]>) -> Vec<(f64, [f64; 3])> {
    data.running()
        .filter_map(|(k, r)| {
            let x = actual.get(&k)?;
            let d = r.position_m;
            Some((r.t_traj_s, [d[0] - x[0], d[1] - x[1], d[2] - x[2]]))
        })
        .collect()
}

fn rmse_mm(e: &[(f64, [f64; 3])]) -> Option<Axes> {
    if e.is_empty() {
        return None;
    }
    let n = e.len() as f64;
    let r = |i: usize| (e.iter().map(|(_, v)| v[i] * v[i]).sum::<f64>() / n).sqrt() * 1e3;
    Some(Axes {
        x: r(0),
        y: r(1),
        z: r(2),
    })
}

fn max_abs_mm(e: &[(f64, [f64; 3])]) -> Option<Axes> {
    if e.is_empty() {
        return None;
    }
    let m = |i: usize| e.iter().map(|(_, v)| v[i].abs()).fold(0.0, f64::max) * 1e3;
    Some(Axes {
        x: m(0),
        y: m(1),
        z: m(2),
    })
}

/// Nearest-rank percentiles of `v` (unsorted); `None` when empty.
pub fn percentiles(v: &[f64]) -> Option<Percentiles> {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return None;
    }
    s.sort_by(f64::total_cmp);
    let rank = |p: f64| s[((p / 100.0 * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1];
    Some(Percentiles {
        p50: rank(50.0),
        p99: rank(99.0),
        max: s[s.len() - 1],
        n: s.len() as u64,
    })
}

fn tension_range<'a>(pts: impl Iterator<Item = &'a TensionPoint>) -> Option<MinMax> {
    let mut r: Option<MinMax> = None;
    for p in pts {
        for &f in p.tension_n[..p.n_cables].iter().filter(|f| f.is_finite()) {
            let m = r.get_or_insert(MinMax { min: f, max: f });
            m.min = m.min.min(f);
            m.max = m.max.max(f);
        }
    }
    r
}

fn status_counts(pts: &[TensionPoint]) -> StatusCounts {
    let mut c = StatusCounts::default();
    for p in pts {
        match TensionStatus::from_u32(p.status) {
            Some(TensionStatus::Optimal) => c.optimal += 1,
            Some(TensionStatus::Fallback) => c.fallback += 1,
            Some(TensionStatus::Saturated) => c.saturated += 1,
            Some(TensionStatus::Infeasible) => c.infeasible += 1,
            Some(TensionStatus::Hold) => c.hold += 1,
            None => c.unknown += 1,
        }
    }
    c
}

/// Hop latencies between consecutive [`STAGES`], µs.
fn hops(data: &RunData) -> BTreeMap<String, Percentiles> {
    let mut out = BTreeMap::new();
    for i in 0..STAGES.len() - 1 {
        let (a, b) = (&data.stage_pub[i], &data.stage_pub[i + 1]);
        let d: Vec<f64> = b
            .iter()
            .filter_map(|(k, &tb)| a.get(k).map(|&ta| (tb as i128 - ta as i128) as f64 / 1e3))
            .collect();
        if let Some(p) = percentiles(&d) {
            out.insert(format!("{}->{}", STAGES[i], STAGES[i + 1]), p);
        }
    }
    out
}

/// Computes the summary of collected run data.
pub fn summarize_data(data: &RunData) -> Summary {
    let e = errors(data, &data.poses);
    let et = errors(data, &data.truth);
    let running: Vec<&RefPoint> = data.running().map(|(_, r)| r).collect();
    let duration_s = match (running.first(), running.last()) {
        (Some(a), Some(b)) => b.t_traj_s - a.t_traj_s,
        _ => 0.0,
    };
    let tension_status = status_counts(&data.setpoints);
    let deadline_misses = data
        .last_feedback_misses
        .unwrap_or_else(|| data.health_misses.values().sum());
    Summary {
        log: data.path.display().to_string(),
        run: data.metadata.clone(),
        complete: data.truncated.is_none(),
        ticks: e.len() as u64,
        ticks_running: running.len() as u64,
        duration_s,
        rmse_mm: rmse_mm(&e),
        max_abs_error_mm: max_abs_mm(&e),
        rmse_truth_mm: rmse_mm(&et),
        tension_n: tension_range(data.setpoints.iter().filter(|p| data.is_running(p.tick))),
        tension_measured_n: tension_range(data.measured.iter().filter(|p| data.is_running(p.tick))),
        tension_status,
        fallbacks: tension_status.fallback + tension_status.saturated + tension_status.infeasible,
        deadline_misses,
        deadline_misses_by_node: data.health_misses.clone(),
        latency_us: percentiles(&data.e2e_us),
        latency_hops_us: hops(data),
        seq_gaps: data
            .seq
            .iter()
            .map(|(k, s)| (k.clone(), s.missing))
            .collect(),
        seq: data.seq.clone(),
        messages: data.messages.clone(),
    }
}

fn axes(a: &Option<Axes>) -> String {
    match a {
        Some(a) => format!("x {:8.3}  y {:8.3}  z {:8.3}", a.x, a.y, a.z),
        None => "-".into(),
    }
}

fn range(r: &Option<MinMax>) -> String {
    match r {
        Some(r) => format!("{:.2} .. {:.2}", r.min, r.max),
        None => "-".into(),
    }
}

fn pct(p: &Percentiles) -> String {
    format!(
        "p50 {:8.1}  p99 {:8.1}  max {:8.1}  (n {})",
        p.p50, p.p99, p.max, p.n
    )
}

/// Prints the summary as a table for a person.
pub fn print_summary(s: &Summary) {
    println!(
        "run log        {}{}",
        s.log,
        if s.complete {
            ""
        } else {
            "  (unfinished: figures cover what was flushed)"
        }
    );
    for (k, v) in &s.run {
        println!("  {k:<13}{v}");
    }
    println!(
        "ticks          {} with pose of {} running ({:.2} s)",
        s.ticks, s.ticks_running, s.duration_s
    );
    println!("RMSE mm        {}", axes(&s.rmse_mm));
    println!("max |e| mm     {}", axes(&s.max_abs_error_mm));
    println!("RMSE truth mm  {}", axes(&s.rmse_truth_mm));
    println!(
        "tension N      setpoint {}   measured {}",
        range(&s.tension_n),
        range(&s.tension_measured_n)
    );
    let c = &s.tension_status;
    println!(
        "setpoints      optimal {}  fallback {}  saturated {}  infeasible {}  hold {}{}",
        c.optimal,
        c.fallback,
        c.saturated,
        c.infeasible,
        c.hold,
        if c.unknown > 0 {
            format!("  unknown {}", c.unknown)
        } else {
            String::new()
        }
    );
    println!("deadline miss  {}", s.deadline_misses);
    for (n, d) in s.deadline_misses_by_node.iter().filter(|(_, d)| **d > 0) {
        println!("  {n:<13}{d}");
    }
    match &s.latency_us {
        Some(p) => println!("latency µs     {}", pct(p)),
        None => println!("latency µs     -"),
    }
    for w in STAGES.windows(2) {
        let hop = format!("{}->{}", w[0], w[1]);
        if let Some(p) = s.latency_hops_us.get(&hop) {
            println!("  {hop:<16}{}", pct(p));
        }
    }
    println!("topic             samples  missing  gaps  dup  resets  publishers");
    for (t, q) in &s.seq {
        println!(
            "  {t:<16}{:>8} {:>8} {:>5} {:>4} {:>7} {:>11}",
            q.samples, q.missing, q.gaps, q.duplicates, q.resets, q.publishers
        );
    }
}

#[cfg(test)]
#[path = "report_tests.rs"]
mod tests;
