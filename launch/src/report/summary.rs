//! The summary of a run, computed from its log alone (a [`RunLog`]).
//!
//! - Faults: every fault a node latched (its `health` beats carry it), in the order they
//!   latched, with the tick, the run time (s since the first Running tick's measurement)
//!   and the reason.
//! - Tracking error e = x_d − x per axis (RMSE, max |e|, mm): `pose.position_m` against
//!   `reference.position_m` of the same tick, over the ticks whose reference is Running
//!   and that come before the first latched fault (after a fault the robot holds while
//!   the reference may run on: that is not tracking); "truth" uses `sim/truth`.
//! - Tensions (N): setpoints (`tension`) and measured (`drive/feedback`) over the Running
//!   ticks; setpoint status counts over the whole log.
//! - Deadline misses: the last `drive/feedback.deadline_misses`, and the last
//!   `health.deadline_misses` per node.
//! - Latency (µs, [`taut::stats`]): end to end and per hop ([`RunLog::chain_latency`]).
//! - Sequence gaps per topic and publisher ([`RunLog::sequences`]).
//! - The drive link (ADS drives only): the round trips of each tick's sum-read and
//!   sum-write (`drive/feedback`, µs) and the overruns counted.

use super::segments::{segments, Segment};
use std::collections::BTreeMap;

use serde::Serialize;
use taut::mcaplog::RUN_METADATA;
use taut::msg::{DriveLinkKind, FaultKind, TensionStatus};
use taut::results::{Results, ResultsBuilder};
use taut::runlog::{RunLog, SeqStats};
use taut::stats::{percentiles_us, Percentiles};
use taut::topics;

pub use taut::results::StatusCounts;

/// A fault a node latched during the run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Fault {
    /// The node that latched it (`launcher` for a crash loop).
    pub node: String,
    /// What latched.
    pub kind: FaultKind,
    /// The tick at which it latched.
    pub tick: u64,
    /// When, s since the run started moving (the first Running tick's measurement);
    /// `None` when the run never moved.
    pub time_s: Option<f64>,
    /// Its value, in the unit of its kind.
    pub value: f64,
    /// A person's words, e.g. "drive watchdog: no setpoint for 52 ms".
    pub reason: String,
}

/// driveio's link to its drives, when it is an ADS link (from `drive/feedback`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DriveLink {
    /// `ads`.
    pub kind: String,
    /// Ticks whose feedback came over the link.
    pub ticks: u64,
    /// Round trip of each tick's sum-read (the feedback), µs.
    pub read_rtt_us: Option<Percentiles>,
    /// Round trip of each tick's sum-write (the command), µs; ticks without one (a
    /// latched link fault) left out.
    pub write_rtt_us: Option<Percentiles>,
    /// Calls slower than the link's overrun budget, the last count.
    pub overruns: u64,
}

/// A file stored in the log.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AttachmentInfo {
    pub name: String,
    pub media_type: String,
    pub bytes: usize,
    /// Where the logger read it from (a path or `builtin:ID`), when recorded.
    pub source: Option<String>,
}

/// The run summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// The log file.
    pub log: String,
    /// The run's metadata record (robot, law, trajectory, rate, version).
    pub run: BTreeMap<String, String>,
    /// False when the log was not finished: figures cover what could be read.
    pub complete: bool,
    /// Why the log is not complete.
    pub unfinished: Option<String>,
    /// What is damaged inside the log (a corrupt chunk skipped, with the messages lost).
    pub corrupt: Option<String>,
    /// The logger restarted: the run's other files and the ticks lost between them.
    pub logger_restart: Option<String>,
    /// A note on an old-format log (read all the same); `None` for a current one.
    pub note: Option<String>,
    /// Every latched fault, in the order they latched (empty for a clean run).
    pub faults: Vec<Fault>,
    /// The run's segments in run order (idle holds, each go, hold, swap and fault), each
    /// with its own law, trajectory, span and RMSE; the results block pools them.
    pub segments: Vec<Segment>,
    /// The tracking error, the tensions while running, chatter: the one computation
    /// `taut sim` and `taut up` use too ([`taut::results`]), fed the log's samples in
    /// the order they were logged. Its keys sit at the top level of the JSON.
    #[serde(flatten)]
    pub results: Results,
    /// Status of every setpoint in the log.
    pub tension_status: StatusCounts,
    /// Setpoints that are not the QP optimum nor a hold: fallback + saturated + infeasible.
    pub fallbacks: u64,
    /// Time tension took to solve each setpoint that is not a hold, µs (the same
    /// percentiles `taut sim` prints for its solves).
    pub solve_time_us: Option<Percentiles>,
    /// Last `drive/feedback.deadline_misses` (else the sum over health).
    pub deadline_misses: u64,
    /// Last `health.deadline_misses` per node.
    pub deadline_misses_by_node: BTreeMap<String, u64>,
    /// End to end, camera measurement to drive command, µs.
    pub latency_us: Option<Percentiles>,
    /// Per hop, µs.
    pub latency_hops_us: BTreeMap<String, Percentiles>,
    /// The ADS drive link's figures; `None` for the simulator's topics.
    pub drive_link: Option<DriveLink>,
    /// Missing samples per topic.
    pub seq_gaps: BTreeMap<String, u64>,
    /// Sequence details per topic.
    pub seq: BTreeMap<String, SeqStats>,
    /// Messages per topic.
    pub messages: BTreeMap<String, u64>,
    /// The files the run was made from, stored in the log.
    pub attachments: Vec<AttachmentInfo>,
}

/// Computes the summary of a run log. A log with no sample at all has none.
pub fn summarize(log: &RunLog) -> anyhow::Result<Summary> {
    if log.sample_count() == 0 {
        let robot = log.run.get("robot").map(|r| format!(" (robot `{r}`)"));
        let unfinished = log
            .unfinished
            .as_ref()
            .map(|u| format!(" (unfinished: {u})"));
        anyhow::bail!(
            "{} is a taut run log{} with no samples in it{}: no summary can be made",
            log.path().display(),
            robot.unwrap_or_default(),
            unfinished.unwrap_or_default()
        );
    }
    let faults = faults(log);
    let tension_status = status_counts(log);
    let (deadline_misses, by_node) = deadline_misses(log);
    let latency = log.chain_latency();
    let seq = log.sequences().stats;
    Ok(Summary {
        log: log.path().display().to_string(),
        run: log.run.clone(),
        complete: log.is_complete(),
        unfinished: log.unfinished.clone(),
        segments: segments(log, &faults, &log.tracking()),
        corrupt: log.corrupt.clone(),
        logger_restart: super::parts::restart_line(log.path(), log),
        note: log.format_note(),
        results: results(log, faults.first().map(|f| f.tick)),
        faults,
        tension_status,
        fallbacks: tension_status.fallback + tension_status.saturated + tension_status.infeasible,
        solve_time_us: percentiles_us(&solve_times(log)),
        deadline_misses,
        deadline_misses_by_node: by_node,
        latency_us: percentiles_us(&latency.end_to_end_us),
        latency_hops_us: latency
            .hops
            .iter()
            .filter_map(|(name, v)| Some((name.clone(), percentiles_us(v)?)))
            .collect(),
        drive_link: drive_link(log),
        seq_gaps: seq.iter().map(|(k, s)| (k.clone(), s.missing)).collect(),
        seq,
        messages: log.messages.clone(),
        attachments: attachments(log),
    })
}

/// The log's samples fed to the results in the order they were logged (within a topic
/// that is the order they were published), cut at the first fault's tick.
fn results(log: &RunLog, fault_tick: Option<u64>) -> Results {
    #[derive(Clone, Copy)]
    enum Of {
        Reference,
        Pose,
        Truth,
        Setpoint,
        Feedback,
        Fk,
    }
    let (r, p, t, s, f, k) = (
        log.samples(&topics::REFERENCE),
        log.samples(&topics::POSE),
        log.samples(&topics::SIM_TRUTH),
        log.samples(&topics::TENSION),
        log.samples(&topics::DRIVE_FEEDBACK),
        log.samples(&topics::MOCAP_FK),
    );
    let mut order: Vec<(u64, Of, usize)> =
        Vec::with_capacity(r.len() + p.len() + t.len() + s.len() + f.len() + k.len());
    let mut add = |of: Of, times: &mut dyn Iterator<Item = u64>| {
        order.extend(times.enumerate().map(|(i, at)| (at, of, i)));
    };
    add(Of::Reference, &mut r.iter().map(|m| m.log_time_ns));
    add(Of::Pose, &mut p.iter().map(|m| m.log_time_ns));
    add(Of::Truth, &mut t.iter().map(|m| m.log_time_ns));
    add(Of::Setpoint, &mut s.iter().map(|m| m.log_time_ns));
    add(Of::Feedback, &mut f.iter().map(|m| m.log_time_ns));
    add(Of::Fk, &mut k.iter().map(|m| m.log_time_ns));
    order.sort_by_key(|&(at, _, _)| at); // stable: a topic keeps its own order
    let mut b = ResultsBuilder::new().with_pairs(pairs_of(log));
    if let Some(k) = fault_tick {
        b.fault_at(k);
    }
    for (_, of, i) in order {
        match of {
            Of::Reference => b.reference(&r[i].sample),
            Of::Pose => b.pose(&p[i].sample),
            Of::Truth => b.truth(&t[i].sample),
            Of::Setpoint => b.setpoint(&s[i].sample),
            Of::Feedback => b.feedback(&f[i].sample),
            Of::Fk => b.fk_check(&k[i].sample),
        }
    }
    b.finish()
}

/// The cable pairs of the run's robot (its `robot` attachment), as `taut sim` counts
/// them; none without a readable robot file in the log.
fn pairs_of(log: &RunLog) -> Vec<[usize; 2]> {
    log.attachment("robot")
        .and_then(|a| {
            let text = String::from_utf8_lossy(&a.data);
            taut::robot::Robot::from_toml("the log's robot attachment", &text).ok()
        })
        .map_or_else(Vec::new, |r| taut::simulate::cable_pairs(&r))
}

/// The solve time of every setpoint that came from a solve (not a hold), µs.
fn solve_times(log: &RunLog) -> Vec<f64> {
    log.samples(&topics::TENSION)
        .iter()
        .filter(|s| s.sample.status() != Ok(TensionStatus::Hold))
        .map(|s| s.sample.solve_time_us)
        .collect()
}

fn faults(log: &RunLog) -> Vec<Fault> {
    let start = log.run_start_ns();
    log.faults()
        .iter()
        .map(|f| Fault {
            node: f.node(),
            kind: f.kind,
            tick: f.tick,
            time_s: start.map(|s| (f.time_ns as i128 - s as i128) as f64 / 1e9),
            value: f.value,
            reason: f.describe(),
        })
        .collect()
}

fn drive_link(log: &RunLog) -> Option<DriveLink> {
    let ads: Vec<_> = log
        .samples(&topics::DRIVE_FEEDBACK)
        .iter()
        .filter(|f| f.sample.link() == Ok(DriveLinkKind::Ads))
        .collect();
    let last = ads.last()?;
    let reads: Vec<f64> = ads.iter().map(|f| f.sample.read_rtt_us).collect();
    let writes: Vec<f64> = ads
        .iter()
        .map(|f| f.sample.write_rtt_us)
        .filter(|w| *w > 0.0)
        .collect();
    Some(DriveLink {
        kind: "ads".into(),
        ticks: ads.len() as u64,
        read_rtt_us: percentiles_us(&reads),
        write_rtt_us: percentiles_us(&writes),
        overruns: last.sample.link_overruns,
    })
}

fn attachments(log: &RunLog) -> Vec<AttachmentInfo> {
    let sources = log.metadata.get(RUN_METADATA);
    log.attachments
        .iter()
        .map(|a| AttachmentInfo {
            name: a.name.clone(),
            media_type: a.media_type.clone(),
            bytes: a.data.len(),
            source: sources
                .and_then(|m| m.get(&taut::logger::source_key(&a.name)))
                .cloned(),
        })
        .collect()
}

fn status_counts(log: &RunLog) -> StatusCounts {
    let mut c = StatusCounts::default();
    for s in log.samples(&topics::TENSION) {
        match s.sample.status() {
            Ok(TensionStatus::Optimal) => c.optimal += 1,
            Ok(TensionStatus::Fallback) => c.fallback += 1,
            Ok(TensionStatus::Saturated) => c.saturated += 1,
            Ok(TensionStatus::Infeasible) => c.infeasible += 1,
            Ok(TensionStatus::Hold) => c.hold += 1,
            Err(_) => c.unknown += 1,
        }
    }
    c
}

/// The last `drive/feedback.deadline_misses` (else the sum over nodes), and the last
/// `health.deadline_misses` of each node.
fn deadline_misses(log: &RunLog) -> (u64, BTreeMap<String, u64>) {
    let mut by_node = BTreeMap::new();
    for h in log.samples(&topics::HEALTH) {
        by_node.insert(h.sample.name_str(), h.sample.deadline_misses);
    }
    let total = log
        .samples(&topics::DRIVE_FEEDBACK)
        .last()
        .map(|f| f.sample.deadline_misses)
        .unwrap_or_else(|| by_node.values().sum());
    (total, by_node)
}
