//! `taut track SOURCE`: a go/no-go on a camera link before arming, with no control.
//!
//! Every flag is checked first ([`checks`]: a bad one is refused at once). Then it runs
//! the mocap process on the source (the silence rule always on: a real camera streams
//! all the time) and the logger, on a private prefix, for `--seconds`; prints a live
//! line from `mocap/stats`; then reads its own MCAP log and judges the link
//! ([`verdict`]): the rate while frames arrive, the dropouts, the pose inside the
//! robot's frame, one sensor per body. Exits non-zero with the reason on every no-go,
//! and with mocap's own error when mocap could not run.
//!
//! `sim` is the simulator's VRPN server of a running `taut up` (found on `--prefix`):
//! track reads it as a second client, beside the set's own mocap. `taut up`'s lab
//! preflight runs the same watch ([`watch_link`]).

pub mod checks;
mod stats;
pub mod verdict;
use crate::preflight;
use crate::run::supervisor::{failure, Event, Supervisor};
use anyhow::{anyhow, bail, Context, Result};
use checks::Plan;
use clap::Args;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use taut::args::{LoggerArgs, MocapArgs, ServiceArgs};
use taut::camera::source::SourceSpec;
use taut::msg::{MocapStats, NodeState};
use taut::node::{NodeBuilder, Subscriber, TautNode};
use taut::runlog::RunLog;
use taut::topics;
use verdict::{Seen, Verdict};

/// The logger has this long to come up before track gives up, s.
const LOGGER_READY_S: f64 = 10.0;
/// Each process has this long to exit after SIGTERM, s.
const STOP_GRACE_S: f64 = 3.0;
/// The live line's period on a terminal (rewritten in place).
const LIVE_PERIOD: Duration = Duration::from_millis(200);
/// The live line's period elsewhere (a pipe, a CI log): a plain line each time.
const PLAIN_PERIOD: Duration = Duration::from_secs(10);
/// How long `track sim` looks for the sim's announcement on the prefix, s.
const SIM_LOOKUP_S: f64 = 2.0;
/// Default lowest frame rate while frames arrive, Hz.
pub const MIN_RATE_HZ: f64 = 50.0;
/// Default longest gap between frames, ms: the set latches lost tracking after
/// [`taut::timing::LOST_TRACKING_S`] of stale poses, so a longer gap would stop it.
pub const MAX_DROPOUT_MS: f64 = taut::timing::LOST_TRACKING_S * 1e3;

/// Check a camera link before arming: a go/no-go on the rate, the dropouts, the body's
/// pose in the robot's frame; exits non-zero with the reason on a no-go.
#[derive(Debug, Args)]
pub struct TrackArgs {
    /// Camera source: sim | vrpn:NAME@HOST[:PORT][?sensor=N] |
    /// vrpn:NAME@tcp://HOST[:PORT] | natnet:ID@HOST[...] | replay:LOG.mcap (the same
    /// string as `taut up --mocap`).
    pub source: String,
    /// How long to watch the link, s.
    #[arg(long, visible_alias = "duration", default_value_t = 5.0)]
    pub seconds: f64,
    /// MCAP log to write (must not exist). Default: logs/track-<UTC timestamp>.mcap.
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Unit of the camera's positions: m or mm. Default m.
    #[arg(long)]
    pub units: Option<String>,
    /// Robot x, y, z as signed camera axes, comma-separated (e.g. `x,-z,y`).
    #[arg(long, value_name = "A,B,C")]
    pub axes: Option<String>,
    /// Camera origin in the robot frame, m, comma-separated.
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    pub offset_m: Option<String>,
    /// Robot file: the frame the pose must lie in (default: the built-in lab robot).
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// Lowest acceptable frame rate while frames arrive, Hz.
    #[arg(long, default_value_t = MIN_RATE_HZ)]
    pub min_rate_hz: f64,
    /// Longest acceptable gap between frames, ms (default: the set's lost-tracking
    /// bound; a longer gap while armed stops the set).
    #[arg(long, default_value_t = MAX_DROPOUT_MS)]
    pub max_dropout_ms: f64,
    /// Control rate the frames are ticked at, Hz (as the run will use). Default 1000.
    #[arg(long, default_value_t = 1000.0)]
    pub rate: f64,
    /// Prefix of the running `taut up` whose sim serves `sim`. Default: $TAUT_PREFIX,
    /// else `taut`.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Print one JSON object at the end instead of the summary.
    #[arg(long)]
    pub json: bool,
    /// No live line.
    #[arg(long)]
    pub quiet: bool,
}

/// The private prefix track runs its mocap and logger on.
fn private_prefix() -> String {
    format!("track{}", std::process::id())
}

/// `sim` as the VRPN server a running sim announces on `prefix`.
fn sim_server(prefix: &str) -> Result<SourceSpec> {
    let node = NodeBuilder::new("track-lookup")
        .prefix(prefix)
        .handle_signals(false)
        .create()
        .context("opening the prefix")?;
    let sub = node.subscriber(&topics::CAMERA_SERVER)?;
    let deadline = Instant::now() + Duration::from_secs_f64(SIM_LOOKUP_S);
    while Instant::now() < deadline {
        if let Some(a) = sub.latest()? {
            let port = u16::try_from(a.port)
                .ok()
                .filter(|p| *p != 0)
                .ok_or_else(|| anyhow!("the sim announced an invalid port {}", a.port))?;
            let mut spec = SourceSpec::sim_vrpn(port);
            if let SourceSpec::Vrpn { host, body, .. } = &mut spec {
                *host = std::net::Ipv4Addr::from(a.ipv4).to_string();
                *body = a.body_str();
            }
            return Ok(spec);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    bail!(
        "`sim`: no sim announces its camera server on prefix `{prefix}` (start `taut up` first, or name the server: vrpn:Platform@HOST:PORT)"
    )
}

fn spec_of(binary: &str, name: &str) -> Result<crate::launchfile::ProcessSpec> {
    // Never restarted: a watch that fails says why, at once.
    toml::from_str(&format!(
        "name = {name:?}\nbinary = {binary:?}\nrestart = \"never\"\n"
    ))
    .map_err(|e| anyhow!("process spec `{name}`: {e}"))
}

/// Waits for node `name`'s heartbeat on the private prefix.
fn wait_ready(health: &Subscriber<taut::msg::Health>, name: &str, within_s: f64) -> Result<()> {
    let deadline = Instant::now() + Duration::from_secs_f64(within_s);
    while Instant::now() < deadline {
        while let Some(h) = health.receive()? {
            let up = matches!(h.state(), Ok(NodeState::Ready | NodeState::Running));
            if h.name_str() == name && up {
                return Ok(());
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    bail!("the {name} did not come up within {within_s} s")
}

/// `taut track`.
pub fn run_track(a: TrackArgs) -> Result<()> {
    let plan = checks::check(&a, || {
        sim_server(&preflight::resolve_prefix(a.prefix.as_deref())?)
    })?;
    let live = !a.quiet && !a.json;
    let v = watch_link(&plan, live)?;
    verdict::print_verdict(a.json, &v)?;
    if let Some(why) = &v.reason {
        bail!("{}: {why}", plan.given);
    }
    Ok(())
}

/// Runs the watch of `plan` (mocap and the logger on a private prefix) and judges it.
/// `Err` only when the watch itself could not run (mocap failed: its own error).
pub fn watch_link(plan: &Plan, live: bool) -> Result<Verdict> {
    let log = &plan.log;
    if let Some(dir) = log.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("log {}: cannot create its folder", log.display()))?;
    }
    let prefix = private_prefix();
    let mut logger = LoggerArgs::new(log.clone());
    logger.meta.push(format!("source={}", plan.spec));
    let logger = (spec_of(LoggerArgs::BINARY, "logger")?, logger.to_args());
    let mocap = (spec_of(MocapArgs::BINARY, "mocap")?, plan.mocap.to_args());
    let stem = log.with_extension("");
    let mut sup = Supervisor::new(vec![logger, mocap], &stem, &prefix)?;
    let node = NodeBuilder::new("track")
        .prefix(&prefix)
        .create()
        .context("starting the node")?;
    let health = node.subscriber_with_buffer(&topics::HEALTH, 64)?;
    let stats = node.subscriber_with_buffer(&topics::MOCAP_STATS, 16)?;
    sup.start(0)?;
    wait_ready(&health, "logger", LOGGER_READY_S)?;
    sup.start(1)?;
    let watched = watch(plan, live, &node, &mut sup, &stats, &stem);
    let end_ns = taut::timing::now_ns();
    let ended = sup.stop_all(Duration::from_secs_f64(STOP_GRACE_S));
    if live && std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        eprintln!();
    }
    let (seconds, mut last) = watched?;
    for (name, how) in &ended {
        if !how.success() && name == "mocap" && last.is_none() {
            bail!(
                "mocap ended {how} before it reported anything:\n{}",
                failure(&PathBuf::from(format!("{}.mocap.log", stem.display())), 3)
            );
        }
    }
    let run = RunLog::read(log).with_context(|| format!("reading {}", log.display()))?;
    if let Some(s) = run.samples(&topics::MOCAP_STATS).last() {
        last = Some(s.sample);
    }
    let frames: Vec<_> = run
        .samples(&topics::CAMERA)
        .iter()
        .map(|l| l.sample)
        .collect();
    let poses: Vec<_> = run
        .samples(&topics::POSE)
        .iter()
        .map(|l| l.sample)
        .collect();
    let sensor_chosen = matches!(
        &plan.spec,
        SourceSpec::Vrpn {
            sensor: Some(_),
            ..
        }
    );
    let seen = Seen {
        source: &plan.given,
        seconds,
        end_ns,
        stats: last,
        frames: &frames,
        poses: &poses,
        sensor_chosen,
    };
    Ok(verdict::verdict(
        &seen,
        &plan.limits,
        &log.display().to_string(),
    ))
}

/// Watches for `--seconds` (from the mocap's start); the live line. Returns the time
/// watched and the newest stats.
fn watch(
    plan: &Plan,
    live: bool,
    node: &TautNode,
    sup: &mut Supervisor,
    stats: &Subscriber<MocapStats>,
    stem: &Path,
) -> Result<(f64, Option<MocapStats>)> {
    let t0 = Instant::now();
    let end = t0 + Duration::from_secs_f64(plan.seconds);
    let mut last: Option<MocapStats> = None;
    let mut next_line = t0;
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let period = if tty { LIVE_PERIOD } else { PLAIN_PERIOD };
    while Instant::now() < end && !node.shutdown_requested() {
        if let Some(s) = stats.latest()? {
            last = Some(s);
        }
        for ev in sup.poll() {
            if let Event::Exited { name, ended, .. } = ev {
                let log = PathBuf::from(format!("{}.{name}.log", stem.display()));
                bail!("{name} ended {ended}:\n{}", failure(&log, 3));
            }
        }
        if live && Instant::now() >= next_line {
            live_line(t0.elapsed().as_secs_f64(), last.as_ref(), tty);
            next_line += period;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok((t0.elapsed().as_secs_f64(), last))
}

/// The live line: rewritten in place with a carriage return on a terminal, else a line.
fn live_line(t: f64, s: Option<&MocapStats>, tty: bool) {
    let mut err = std::io::stderr();
    let line = match s {
        None => format!("{t:5.1} s  waiting for mocap"),
        Some(s) => {
            let age = match s.header.t_meas_ns {
                0 => "-".to_string(),
                t => format!(
                    "{:.0} ms",
                    taut::timing::now_ns().saturating_sub(t) as f64 * 1e-6
                ),
            };
            let p = s.last_position_m;
            let link = s.link_state().map_or("?", |l| l.name());
            format!(
                "{t:5.1} s  {link:<11} {:7.1} Hz  pos m {:+.4} {:+.4} {:+.4}  age {age:>7}  recv {} valid {} nan {} dup {} ooo {} jump {} rot {} untracked {} silent {} bad {}",
                s.rate_hz, p[0], p[1], p[2], s.received, s.published_valid, s.non_finite + s.non_unit,
                s.duplicate, s.out_of_order, s.jump, s.rotation_jump, s.lost, s.silence, s.malformed
            )
        }
    };
    let _ = match tty {
        true => write!(err, "\r{line:<150}"),
        false => writeln!(err, "{line}"),
    };
    let _ = err.flush();
}
