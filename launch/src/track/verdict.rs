//! `taut track`'s go/no-go, from its own log and mocap's last stats: a pure function of
//! what was seen (no clock read), so each way a link can be wrong has its test.
//!
//! No-go, each with its reason: nothing received (the link's own problem, in words);
//! several sensors and none chosen; nothing valid published; the pose outside the
//! robot's frame; the rate while frames arrive below the bound; a gap between frames,
//! or silence at the end that the server did not explain by closing the link, over
//! the bound. `ok` is true exactly when there is no `problem`.

use super::checks::Limits;
use super::stats::{link_figures, LinkFigures};
use serde::Serialize;
use taut::camera::{LinkState, ProblemKind};
use taut::msg::{CameraFrame, MocapStats, Pose};

/// Rejected frames by kind (JSON `rejected`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Rejected {
    pub non_finite: u64,
    pub duplicate: u64,
    pub out_of_order: u64,
    pub jump: u64,
    /// An orientation that is not a unit quaternion (FAULTS 27).
    pub non_unit: u64,
    /// Turned faster than w_max·dt + margin (FAULTS 27).
    pub rotation_jump: u64,
    /// The protocol's tracking flag said the body was lost.
    pub untracked: u64,
}

impl Rejected {
    pub fn total(&self) -> u64 {
        self.non_finite
            + self.duplicate
            + self.out_of_order
            + self.jump
            + self.non_unit
            + self.rotation_jump
            + self.untracked
    }
}

/// What a watch saw.
#[derive(Debug, Clone, Copy)]
pub struct Seen<'a> {
    /// The source as the user gave it.
    pub source: &'a str,
    /// The watch's length, s, and its end, monotonic ns (the clock of the frames'
    /// receive times).
    pub seconds: f64,
    pub end_ns: u64,
    /// mocap's newest stats.
    pub stats: Option<MocapStats>,
    /// Every frame mocap received (its `camera` record) and every pose, in order.
    pub frames: &'a [CameraFrame],
    pub poses: &'a [Pose],
    /// The source string chose a sensor (`?sensor=N`).
    pub sensor_chosen: bool,
}

/// The final verdict, as `--json` prints it.
#[derive(Debug, Clone, Serialize)]
pub struct Verdict {
    pub source: String,
    /// No problem: the link is good to arm on.
    pub ok: bool,
    /// The first problem's kind (`refused`, `no_such_body`, ..., `several_sensors`,
    /// `no_valid_pose`, `outside_frame`, `rate`, `dropout`); none when ok.
    pub problem: Option<String>,
    /// The first problem, in words, with what to do.
    pub reason: Option<String>,
    /// Every problem found, in words.
    pub problems: Vec<String>,
    /// How a link that streamed ended before the watch did, if it did (not a problem).
    pub ended: Option<String>,
    pub link: Option<LinkState>,
    pub seconds: f64,
    /// Frames of the body received: `published_valid + rejected + overtaken`.
    pub received: u64,
    pub published_valid: u64,
    pub rejected: Rejected,
    /// Valid frames a newer one of the same burst overtook (no pose).
    pub overtaken: u64,
    /// Stale and lost poses published (for rejected frames and ticks of silence).
    pub stale_published: u64,
    /// Every pose published (`published_valid + stale_published`).
    pub published: u64,
    /// Ticks of silence (no frame for the staleness bound).
    pub silent_ticks: u64,
    pub malformed: u64,
    pub unknown_sender: u64,
    pub other_bodies: u64,
    /// The body's sensors seen, the one read, and the other sensors' reports ignored.
    pub sensors_seen: Vec<u32>,
    pub sensor: Option<i64>,
    pub other_sensors: u64,
    pub sessions: u64,
    pub disconnects: u64,
    /// Frames per second while frames arrived (the dropouts left out).
    pub rate_hz: f64,
    /// How long frames arrived, s: first frame to last, the dropouts left out.
    pub streaming_s: f64,
    /// From the last frame to the end of the watch, s.
    pub silence_at_end_s: f64,
    pub min_rate_hz: f64,
    pub max_dropout_ms: f64,
    #[serde(flatten)]
    pub figures: LinkFigures,
    pub log: String,
}

fn sensor_list(mask: u64) -> Vec<u32> {
    (0..64).filter(|b| mask & (1u64 << b) != 0).collect()
}

/// The position outside `l`'s frame, if one valid position is.
fn outside(l: &Limits, poses: &[Pose]) -> Option<[f64; 3]> {
    poses
        .iter()
        .filter(|p| p.status() == Ok(taut::msg::PoseStatus::Valid))
        .map(|p| p.position_m)
        .find(|p| (0..3).any(|i| !(l.frame_min_m[i]..=l.frame_max_m[i]).contains(&p[i])))
}

/// The time frames arrived, s, and their rate, Hz, from their receive times: the
/// spacings between frames, without the dropouts (gaps over
/// [`super::stats::DROPOUT_SPACINGS`] median spacings), so neither a reconnect in the
/// middle nor silence after the end lowers the rate.
fn stream_rate(recv: &[u64]) -> (f64, f64) {
    let gaps: Vec<f64> = recv
        .windows(2)
        .map(|w| w[1].saturating_sub(w[0]) as f64 * 1e-9)
        .collect();
    let mut sorted = gaps.clone();
    sorted.sort_by(f64::total_cmp);
    let Some(median) = sorted.get(sorted.len() / 2).copied() else {
        return (0.0, 0.0);
    };
    let kept: Vec<f64> = gaps
        .into_iter()
        .filter(|g| *g <= super::stats::DROPOUT_SPACINGS * median)
        .collect();
    let t: f64 = kept.iter().sum();
    (t, if t > 0.0 { kept.len() as f64 / t } else { 0.0 })
}

/// The verdict of a watch.
pub fn verdict(seen: &Seen, limits: &Limits, log: &str) -> Verdict {
    let s = seen.stats.unwrap_or_default();
    let figures = link_figures(seen.frames, seen.poses);
    let rejected = Rejected {
        non_finite: s.non_finite,
        duplicate: s.duplicate,
        out_of_order: s.out_of_order,
        jump: s.jump,
        non_unit: s.non_unit,
        rotation_jump: s.rotation_jump,
        untracked: s.lost,
    };
    let recv: Vec<u64> = seen.frames.iter().map(|f| f.header.t_meas_ns).collect();
    let last = recv.last().copied();
    let (streaming_s, rate_hz) = stream_rate(&recv);
    let silence_at_end_s = last.map_or(seen.seconds, |t| {
        seen.end_ns.saturating_sub(t) as f64 * 1e-9
    });
    let link_problem = s.problem().ok().filter(|p| *p != ProblemKind::None);
    let finished = s.link_state() == Ok(LinkState::Finished);
    let ended = if s.received == 0 {
        None
    } else if finished {
        Some("the replay delivered every frame".to_string())
    } else if link_problem.is_some() || s.disconnects > 0 {
        let why = s.problem_message();
        Some(if why.is_empty() {
            "server closed".to_string()
        } else {
            format!("server closed ({why})")
        })
    } else {
        None
    };
    let mut problems: Vec<(String, String)> = Vec::new();
    let mut no = |kind: &str, why: String| problems.push((kind.to_string(), why));
    let sensors = sensor_list(s.sensors_seen);
    if s.received == 0 {
        let text = s.problem_message();
        let kind = link_problem.map_or("no_data", ProblemKind::name);
        no(
            kind,
            if text.is_empty() {
                format!("no data from the source in {:.1} s", seen.seconds)
            } else {
                text
            },
        );
    } else {
        if sensors.len() > 1 && !seen.sensor_chosen {
            let list: Vec<String> = sensors.iter().map(u32::to_string).collect();
            no(
                "several_sensors",
                format!(
                    "the tracker sends {} sensors for this body ({}); mocap read sensor {} only (the first seen). Choose the platform's sensor: add `?sensor=N` to the source, e.g. {}?sensor={}",
                    sensors.len(),
                    list.join(", "),
                    s.sensor,
                    seen.source,
                    sensors[0]
                ),
            );
        }
        if s.published_valid == 0 {
            let kinds = [
                ("non-finite", rejected.non_finite),
                ("duplicate", rejected.duplicate),
                ("out-of-order", rejected.out_of_order),
                ("jump", rejected.jump),
                ("non-unit", rejected.non_unit),
                ("rotation-jump", rejected.rotation_jump),
                ("untracked", rejected.untracked),
            ];
            let list: Vec<String> = kinds
                .iter()
                .filter(|(_, n)| *n > 0)
                .map(|(k, n)| format!("{n} {k}"))
                .collect();
            let hint = if rejected.jump > 0 {
                ": positions jump farther than the platform can move; check --units (mm read as m?), --axes, --offset-m"
            } else {
                ""
            };
            no(
                "no_valid_pose",
                format!(
                    "{} frames received, none valid (rejected: {}){hint}",
                    s.received,
                    if list.is_empty() {
                        "none".into()
                    } else {
                        list.join(", ")
                    }
                ),
            );
        }
        if let Some(p) = outside(limits, seen.poses) {
            let (lo, hi) = (limits.frame_min_m, limits.frame_max_m);
            no(
                "outside_frame",
                format!(
                    "the pose x {:+.3} y {:+.3} z {:+.3} m lies outside the robot's frame (x {:.2}..{:.2}, y {:.2}..{:.2}, z {:.2}..{:.2} m): check --units, --axes, --offset-m",
                    p[0], p[1], p[2], lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]
                ),
            );
        }
        if recv.len() > 1 && rate_hz < limits.min_rate_hz {
            no(
                "rate",
                format!(
                    "{rate_hz:.1} Hz while frames arrived, below the {} Hz bound (--min-rate-hz): check the tracker's streaming rate",
                    limits.min_rate_hz
                ),
            );
        }
        if figures.longest_gap_ms > limits.max_dropout_ms {
            no(
                "dropout",
                format!(
                    "a gap of {:.0} ms between frames ({} dropouts), over the {} ms bound (--max-dropout-ms): the set would hold or latch lost tracking; check the network and the tracker",
                    figures.longest_gap_ms, figures.dropouts, limits.max_dropout_ms
                ),
            );
        }
        if ended.is_none() && silence_at_end_s * 1e3 > limits.max_dropout_ms {
            no(
                "dropout",
                format!(
                    "no frame for the last {:.1} ms of the watch, over the {} ms bound (--max-dropout-ms): the stream stopped",
                    silence_at_end_s * 1e3,
                    limits.max_dropout_ms
                ),
            );
        }
    }
    let problem = problems.first().map(|(k, _)| k.clone());
    let reason = problems.first().map(|(_, w)| w.clone());
    Verdict {
        source: seen.source.to_string(),
        ok: problem.is_none(),
        problem,
        reason,
        problems: problems.into_iter().map(|(_, w)| w).collect(),
        ended,
        link: s.link_state().ok(),
        seconds: seen.seconds,
        received: s.received,
        published_valid: s.published_valid,
        rejected,
        overtaken: s.overtaken_valid,
        stale_published: s.stale_published,
        published: s.published,
        silent_ticks: s.silence,
        malformed: s.malformed,
        unknown_sender: s.unknown_sender,
        other_bodies: s.other_bodies,
        sensors_seen: sensors,
        sensor: (s.sensor >= 0).then_some(s.sensor),
        other_sensors: s.other_sensors,
        sessions: s.sessions,
        disconnects: s.disconnects,
        rate_hz,
        streaming_s,
        silence_at_end_s,
        min_rate_hz: limits.min_rate_hz,
        max_dropout_ms: limits.max_dropout_ms,
        figures,
        log: log.to_string(),
    }
}

/// The verdict as a table (stdout), or one JSON object.
pub fn print_verdict(json: bool, v: &Verdict) -> anyhow::Result<()> {
    if json {
        crate::out::json_line(&v)?;
        return Ok(());
    }
    let f = &v.figures;
    println!("source         {}", v.source);
    println!(
        "frames         received {} = valid {} + rejected {} + overtaken {}",
        v.received,
        v.published_valid,
        v.rejected.total(),
        v.overtaken
    );
    println!(
        "rejected       non-finite {}  duplicate {}  out-of-order {}  jump {}  non-unit {}  rotation jump {}  untracked {}  (malformed input {})",
        v.rejected.non_finite,
        v.rejected.duplicate,
        v.rejected.out_of_order,
        v.rejected.jump,
        v.rejected.non_unit,
        v.rejected.rotation_jump,
        v.rejected.untracked,
        v.malformed
    );
    println!(
        "stale poses    {}  (silent ticks {})",
        v.stale_published, v.silent_ticks
    );
    println!(
        "rate           {:.1} Hz while streaming ({:.2} s), silence at the end {:.2} s, watched {:.1} s",
        v.rate_hz, v.streaming_s, v.silence_at_end_s, v.seconds
    );
    println!(
        "link           sessions {}  disconnects {}  other bodies' reports {}",
        v.sessions, v.disconnects, v.other_bodies
    );
    if !v.sensors_seen.is_empty() {
        println!(
            "sensors        seen {:?}, read {}  (other sensors' reports {})",
            v.sensors_seen,
            v.sensor.map_or("-".into(), |s| s.to_string()),
            v.other_sensors
        );
    }
    if let Some(i) = &f.interval_ms {
        println!(
            "frame spacing  p50 {:.3} ms  p99 {:.3} ms  max {:.3} ms  (jitter p99-p50 {:.3} ms)",
            i.p50,
            i.p99,
            i.max,
            i.p99 - i.p50
        );
    }
    println!(
        "dropouts       {}  (longest gap {:.1} ms, bound {} ms)",
        f.dropouts, f.longest_gap_ms, v.max_dropout_ms
    );
    if let Some(d) = &f.delay_spread_us {
        println!(
            "receive delay  above its minimum: p50 {:.1} µs  p99 {:.1} µs  (camera clock vs ours)",
            d.p50, d.p99
        );
    }
    if let Some(l) = &f.mocap_latency_us {
        println!(
            "mocap latency  receive->pose p50 {:.1} µs  p99 {:.1} µs",
            l.p50, l.p99
        );
    }
    if let Some(p) = f.position_m {
        println!(
            "pose           x {:+.5}  y {:+.5}  z {:+.5} m   (spread {:.3} mm)",
            p[0],
            p[1],
            p[2],
            f.position_spread_mm.unwrap_or(0.0)
        );
    }
    if let Some(e) = &v.ended {
        println!("ended          {e}");
    }
    println!("log            {}", v.log);
    match &v.reason {
        None => println!("\nok: the link is good to arm on"),
        Some(_) => {
            println!("\nNOT OK:");
            for p in &v.problems {
                println!("  - {p}");
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests;
