//! `taut up`: launch the process set, arm, run the trajectory, stop in order,
//! and print the run's summary from its MCAP log.

use crate::launchfile::{expand, Launch, Vars};
use crate::report;
use crate::sim::load_robot;
use crate::supervisor::{tail, Event, Supervisor};
use anyhow::{bail, Context, Result};
use clap::Args;
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use taut::control::{Gains, LawKind};
use taut::msg::{Command, Health, NodeState, PlanPhase, SystemCommand};
use taut::node::{NodeBuilder, NodeError, Publisher, Subscriber, TautNode};
use taut::topics;
use taut::trajectory::{check_feasible, Trajectory};

/// Launch the process set (sim robot by default), run a trajectory, stop in
/// order, and print the summary: RMSE, tensions, deadline misses, latency.
#[derive(Debug, Args)]
pub struct UpArgs {
    /// Launch file. Default: launch/sim.toml if it exists here, else the built-in copy.
    pub launch_file: Option<PathBuf>,
    /// Control law: smc-ht, pid or olc (overrides the launch file).
    #[arg(long)]
    pub law: Option<String>,
    /// Trajectory preset or waypoint file (overrides the launch file).
    #[arg(long)]
    pub trajectory: Option<String>,
    /// Gains: sim, exp or a file (overrides the launch file).
    #[arg(long)]
    pub gains: Option<String>,
    /// Control rate, Hz (overrides the launch file).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Robot file (overrides the launch file).
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// Lockstep: the sim advances only when each tick's drive command has arrived;
    /// deterministic and as fast as the chain allows.
    #[arg(long)]
    pub lockstep: bool,
    /// Stop after this many seconds of wall time, even if the trajectory has not ended.
    #[arg(long)]
    pub duration: Option<f64>,
    /// MCAP log to write. Default: logs/<UTC timestamp>.mcap.
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Topic prefix; runs with different prefixes never touch each other.
    /// Default: $TAUT_PREFIX, else `taut`.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
}

/// Everything resolved before a single process starts.
struct Plan {
    launch: Launch,
    vars: Vars,
    log: PathBuf,
    prefix: String,
    traj_duration_s: f64,
}

fn plan(a: &UpArgs) -> Result<Plan> {
    let launch = match &a.launch_file {
        Some(p) => Launch::load(p)?,
        None if Path::new("launch/sim.toml").is_file() => {
            Launch::load(Path::new("launch/sim.toml"))?
        }
        None => Launch::builtin()?,
    };
    let run = &launch.file.run;
    let law = a.law.clone().unwrap_or_else(|| run.law.clone());
    law.parse::<LawKind>()
        .map_err(|e| anyhow::anyhow!("--law: {e}"))?;
    let gains = a.gains.clone().unwrap_or_else(|| run.gains.clone());
    Gains::from_arg(&gains)?;
    let rate = a.rate.unwrap_or(run.rate_hz);
    if !(rate.is_finite() && rate > 0.0) {
        bail!("--rate: must be a positive number of Hz, got {rate}");
    }
    if let Some(d) = a.duration.filter(|d| !(d.is_finite() && *d > 0.0)) {
        bail!("--duration: must be a positive number of seconds, got {d}");
    }
    let robot_path = a
        .robot
        .clone()
        .or_else(|| (!run.robot.is_empty()).then(|| launch.resolve(&run.robot)));
    let robot = load_robot(&robot_path)?;
    let trajectory = a
        .trajectory
        .clone()
        .unwrap_or_else(|| run.trajectory.clone());
    let traj = Trajectory::from_arg(&trajectory, &robot)?;
    check_feasible(&robot, &traj, 1.0 / rate.min(100.0)).context("refusing to start")?;
    let log = match &a.log {
        Some(p) => p.clone(),
        None => PathBuf::from("logs").join(format!("{}.mcap", utc_stamp())),
    };
    if let Some(dir) = log.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create log directory {}", dir.display()))?;
    }
    // Every run records the exact robot it ran: the built-in one is written beside the log.
    let robot_file = match robot_path {
        Some(p) => p,
        None => {
            let p = PathBuf::from(format!("{}.robot.toml", stem(&log).display()));
            std::fs::write(&p, taut::robot::LAB_6C3D)
                .with_context(|| format!("{}", p.display()))?;
            p
        }
    };
    let prefix = a
        .prefix
        .clone()
        .or_else(|| std::env::var(taut::node::PREFIX_ENV).ok())
        .unwrap_or_else(|| taut::node::DEFAULT_PREFIX.to_string());
    // The logger stores the run's files in the log (`--attach=NAME=PATH`).
    let attach = |name: &str, path: &dyn std::fmt::Display| format!("--attach={name}={path}");
    let gains_source = match gains.as_str() {
        "sim" | "exp" => format!("builtin:{gains}"),
        file => file.to_string(),
    };
    let file_attach = |name: &str, p: &Path| {
        if p.is_file() {
            attach(name, &p.display())
        } else {
            String::new()
        }
    };
    let vars = Vars {
        robot_attach: attach("robot", &robot_file.display()),
        gains_attach: attach("gains", &gains_source),
        launch_attach: file_attach("launch", &launch.path),
        trajectory_attach: file_attach("trajectory", Path::new(&trajectory)),
        robot: robot_file.display().to_string(),
        law,
        trajectory,
        gains,
        rate: format!("{rate}"),
        log: log.display().to_string(),
        lockstep: a.lockstep || run.lockstep,
    };
    Ok(Plan {
        launch,
        vars,
        log,
        prefix,
        traj_duration_s: traj.duration_s(),
    })
}

fn stem(p: &Path) -> PathBuf {
    p.with_extension("")
}

/// `YYYYMMDD-HHMMSS` in UTC, for file names only (never for timing).
fn utc_stamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil from days (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// How many camera ticks ahead of the newest one an Arm takes effect.
const ARM_LEAD_TICKS: u64 = 3;

/// The launcher's own ports.
struct Ports {
    node: TautNode,
    command: Publisher<SystemCommand>,
    health: Subscriber<Health>,
    reference: Subscriber<taut::msg::Reference>,
    camera: Subscriber<taut::msg::CameraFrame>,
    /// Newest camera tick seen (the sim's clock).
    last_tick: u64,
    epoch: u64,
    beats: BTreeMap<String, Health>,
}

impl Ports {
    fn open(prefix: &str) -> Result<Self> {
        let node = NodeBuilder::new("launcher")
            .prefix(prefix)
            .handle_signals(false)
            .create()?;
        let command = match node.publisher(&topics::SYSTEM_COMMAND) {
            Err(NodeError::PublisherRefused { .. }) => bail!(
                "another `taut up` is already running on prefix `{prefix}` (system/command has its one publisher); \
                 stop it, or give this run its own --prefix"
            ),
            other => other?,
        };
        let health = node.subscriber_with_buffer(&topics::HEALTH, 64)?;
        let reference = node.subscriber(&topics::REFERENCE)?;
        let camera = node.subscriber(&topics::CAMERA)?;
        Ok(Self {
            node,
            command,
            health,
            reference,
            camera,
            last_tick: 0,
            epoch: 0,
            beats: BTreeMap::new(),
        })
    }

    fn send(&mut self, c: Command) -> Result<()> {
        self.epoch += 1;
        // Arm takes effect a few idle frames ahead (the sim idles at 10 Hz before Arm:
        // 300 ms), at one tick for every process.
        if let Some(f) = self.camera.latest()? {
            self.last_tick = f.header.tick;
        }
        let at_tick = if c == Command::Arm {
            self.last_tick + ARM_LEAD_TICKS
        } else {
            0
        };
        let s = SystemCommand {
            command: c as u32,
            active_slot: 0,
            epoch: self.epoch,
            at_tick,
            ..Default::default()
        };
        self.command.publish(s)?;
        Ok(())
    }

    /// Reads every pending heartbeat into `beats`.
    fn read_health(&mut self) -> Result<()> {
        while let Some(h) = self.health.receive()? {
            self.beats.insert(h.name_str(), h);
        }
        Ok(())
    }

    fn is_ready(&self, name: &str) -> bool {
        self.beats.get(name).is_some_and(|h| {
            matches!(
                NodeState::from_u32(h.state),
                Some(NodeState::Ready | NodeState::Running | NodeState::Holding)
            )
        })
    }
}

pub fn run_up(a: UpArgs) -> Result<()> {
    let plan = plan(&a)?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .context("cannot install the Ctrl-C handler")?;
    let specs = plan
        .launch
        .file
        .process
        .iter()
        .map(|p| (p.clone(), expand(&p.args, &plan.vars)))
        .collect();
    let stem = stem(&plan.log);
    let mut sup = Supervisor::new(specs, &stem, &plan.prefix)?;
    let mut ports = Ports::open(&plan.prefix)?;
    ports.send(Command::Standby)?;
    let progress = !a.quiet && !a.json;
    if progress {
        eprintln!(
            "taut up: {} on {} at {} Hz{}, prefix `{}`, log {}",
            plan.vars.law,
            plan.vars.trajectory,
            plan.vars.rate,
            if plan.vars.lockstep {
                " (lockstep)"
            } else {
                ""
            },
            plan.prefix,
            plan.log.display()
        );
    }
    let outcome = drive_run(&a, &plan, &mut sup, &mut ports, &stop, progress);
    // Ordered stop: planner stops, controller holds, drives go safe; then the processes
    // end in reverse start order, the logger last so its file is complete.
    let _ = ports.send(Command::Stop);
    settle(&mut ports, Duration::from_secs(3));
    let _ = ports.send(Command::Shutdown);
    let grace = Duration::from_secs_f64(plan.launch.file.run.stop_grace_s);
    let ended = sup.stop_all(grace);
    let mut failures = match &outcome {
        Ok(f) => f.clone(),
        Err(e) => vec![format!("{e:#}")],
    };
    for (name, how) in &ended {
        if how.contains("killed") && !how.contains("signal 15") {
            failures.push(format!("`{name}` {how}"));
        }
    }
    finish(&a, &plan, &failures)
}

/// Starts everything, waits until ready, arms, runs. Returns the failures seen
/// during the run (a critical process gone for good ends it early).
fn drive_run(
    a: &UpArgs,
    plan: &Plan,
    sup: &mut Supervisor,
    ports: &mut Ports,
    stop: &AtomicBool,
    progress: bool,
) -> Result<Vec<String>> {
    for i in 0..sup.procs.len() {
        sup.start(i)?;
    }
    wait_ready(plan, sup, ports, stop)?;
    ports.send(Command::Arm)?;
    let t0 = Instant::now();
    let mut last_print = Instant::now();
    let mut seen_running = false;
    let mut phase: Option<(Option<PlanPhase>, f64)> = None;
    let mut at_rest = false;
    let mut last_ticks = (0u64, Instant::now());
    let mut failures = Vec::new();
    let tty = std::io::stderr().is_terminal();
    let ws = ports.node.waitset()?;
    loop {
        {
            let mut w = ports.node.waiter(&ws, &[&ports.health])?;
            let _ = w.wait(Duration::from_millis(100))?;
        }
        ports.read_health()?;
        for ev in sup.poll() {
            match ev {
                Event::Exited {
                    name,
                    status,
                    restart_in_s,
                } => {
                    eprintln!(
                        "\ntaut up: `{name}` exited ({status}); restarting in {restart_in_s:.1} s"
                    );
                }
                Event::Restarted { name, count } => {
                    eprintln!("taut up: `{name}` restarted ({count})")
                }
                Event::Gone {
                    name,
                    status,
                    critical,
                } => {
                    let log = sup
                        .procs
                        .iter()
                        .find(|p| p.spec.name == name)
                        .map(|p| p.log.clone());
                    let t = log.as_deref().map(|l| tail(l, 8)).unwrap_or_default();
                    let msg = format!(
                        "process `{name}` died during the run ({status}); its last output:\n{t}"
                    );
                    if critical {
                        failures.push(msg);
                        return Ok(failures);
                    }
                    eprintln!("\ntaut up: warning: {msg}");
                }
            }
        }
        if let Some(r) = ports.reference.latest()? {
            phase = Some((PlanPhase::from_u32(r.phase), r.t_traj_s));
            at_rest = r.velocity_mps.iter().all(|v| *v == 0.0);
        }
        if let Some((Some(PlanPhase::Running), _)) = phase {
            seen_running = true;
        }
        // The trajectory has ended and its controlled stop has brought the reference to rest.
        if seen_running && at_rest && matches!(phase, Some((Some(PlanPhase::Finished), _))) {
            break;
        }
        if stop.load(Ordering::SeqCst) {
            eprintln!("\ntaut up: Ctrl-C: stopping in order");
            break;
        }
        if a.duration.is_some_and(|d| t0.elapsed().as_secs_f64() >= d) {
            break;
        }
        if progress && last_print.elapsed() >= Duration::from_secs(1) {
            last_print = Instant::now();
            let ticks = ports.beats.get("sim").map(|h| h.ticks).unwrap_or(0);
            let rate = (ticks.saturating_sub(last_ticks.0)) as f64
                / last_ticks.1.elapsed().as_secs_f64().max(1e-3);
            last_ticks = (ticks, Instant::now());
            // Setpoints that reached the drives later than one period (as the summary counts).
            let misses = ports
                .beats
                .get("driveio")
                .map(|h| h.deadline_misses)
                .unwrap_or(0);
            let t_traj = phase.map(|p| p.1).unwrap_or(0.0);
            let line = format!(
                "[{:6.1} s] trajectory {:6.1}/{:.1} s  ticks {ticks:>8}  {rate:7.0} Hz  deadline misses {misses}",
                t0.elapsed().as_secs_f64(),
                t_traj,
                plan.traj_duration_s
            );
            if tty {
                eprint!("\r{line}");
            } else {
                eprintln!("{line}");
            }
        }
    }
    if progress && tty {
        eprintln!();
    }
    Ok(failures)
}

fn wait_ready(
    plan: &Plan,
    sup: &mut Supervisor,
    ports: &mut Ports,
    stop: &AtomicBool,
) -> Result<()> {
    let timeout = Duration::from_secs_f64(plan.launch.file.run.ready_timeout_s);
    let t0 = Instant::now();
    let ws = ports.node.waitset()?;
    loop {
        for ev in sup.poll() {
            if let Event::Exited { name, status, .. } | Event::Gone { name, status, .. } = ev {
                let log = sup
                    .procs
                    .iter()
                    .find(|p| p.spec.name == name)
                    .map(|p| p.log.clone());
                let t = log.as_deref().map(|l| tail(l, 12)).unwrap_or_default();
                bail!("process `{name}` failed to start ({status}); its output:\n{t}");
            }
        }
        ports.read_health()?;
        let missing: Vec<&str> = sup
            .procs
            .iter()
            .filter(|p| p.spec.wait_ready && !ports.is_ready(p.spec.node_name()))
            .map(|p| p.spec.name.as_str())
            .collect();
        if missing.is_empty() {
            return Ok(());
        }
        if stop.load(Ordering::SeqCst) {
            bail!("interrupted while starting");
        }
        if t0.elapsed() > timeout {
            bail!(
                "not ready after {:.0} s: {} (see {}.<name>.log)",
                timeout.as_secs_f64(),
                missing.join(", "),
                stem(&plan.log).display()
            );
        }
        let mut w = ports.node.waiter(&ws, &[&ports.health])?;
        let _ = w.wait(Duration::from_millis(100))?;
    }
}

/// After Stop: waits (at most `limit`) until the planner's controlled stop has
/// brought the reference to rest, so the drives go safe with the platform still.
fn settle(ports: &mut Ports, limit: Duration) {
    let t0 = Instant::now();
    let Ok(ws) = ports.node.waitset() else { return };
    while t0.elapsed() < limit {
        match ports.reference.latest() {
            Ok(Some(r)) if PlanPhase::from_u32(r.phase) == Some(PlanPhase::Stopped) => {
                if r.velocity_mps.iter().all(|v| *v == 0.0) {
                    return;
                }
            }
            Ok(_) => {}
            Err(_) => return,
        }
        let Ok(mut w) = ports.node.waiter(&ws, &[&ports.reference]) else {
            return;
        };
        if w.wait(Duration::from_millis(20)).is_err() {
            return;
        }
    }
}

/// Prints the summary from the log, and fails if the run did.
fn finish(a: &UpArgs, plan: &Plan, failures: &[String]) -> Result<()> {
    let summary = if plan.log.is_file() {
        match report::summarize(&plan.log) {
            Ok(s) => Some(s),
            Err(e) => {
                eprintln!("taut up: cannot read the log {}: {e:#}", plan.log.display());
                None
            }
        }
    } else {
        None
    };
    if a.json {
        let mut v = summary
            .as_ref()
            .map(serde_json::to_value)
            .transpose()?
            .unwrap_or_else(|| serde_json::json!({}));
        v["log"] = serde_json::json!(plan.log.display().to_string());
        v["failures"] = serde_json::json!(failures);
        v["lockstep"] = serde_json::json!(plan.vars.lockstep);
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else if let Some(s) = &summary {
        report::print_summary(s);
    }
    if let Some(f) = failures.first() {
        bail!("{f}");
    }
    Ok(())
}
