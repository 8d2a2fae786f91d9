//! Everything `taut up` resolves and checks before a single process starts: each flag
//! over the launch file's `[run]` key, the robot, the gains against the loop, the
//! trajectory's feasibility (bounded in time), the log path, the attachments; then the
//! run's settings and the control path's policy.

use super::args::UpArgs;
use super::{RunSettings, SwapSettings};
use crate::launchfile::{Launch, Role, Sched, Vars};
use crate::preflight;
use crate::sim::load_robot;
use anyhow::{anyhow, bail, Context, Result};
use std::path::{Path, PathBuf};
use std::time::Duration;
use taut::control::{Gains, LawKind, LoopSpec, VelocitySource};
use taut::plant::World;
use taut::robot::Robot;
use taut::timing;
use taut::trajectory::{check_feasible_with, CheckSettings, Trajectory};

/// Everything resolved and checked before a single process starts.
pub struct Plan {
    pub launch: Launch,
    pub vars: Vars,
    pub log: PathBuf,
    pub prefix: String,
    pub traj_duration_s: f64,
    pub rate_hz: f64,
    pub duration: Option<Duration>,
    pub robot: Robot,
    pub velocity: VelocitySource,
    /// The live views' command lines (none with `--view off`).
    pub views: super::view::ViewLines,
}

/// The run's choices: each flag over its launch-file key, checked on its own.
struct Choices {
    law: LawKind,
    gains: String,
    world: String,
    velocity: VelocitySource,
    mocap: String,
    rate_hz: f64,
    duration: Option<Duration>,
    drives: String,
    robot: Option<PathBuf>,
    trajectory: String,
}

/// A launch-file duration as a `Duration` (validated finite and bounded there).
pub fn secs(s: f64) -> Duration {
    Duration::try_from_secs_f64(s).unwrap_or(Duration::MAX)
}

/// The launch file given, else `launch/sim.toml` here, else the built-in one (then
/// `true`).
fn load_launch(a: &UpArgs) -> Result<(Launch, bool)> {
    Ok(match &a.launch_file {
        Some(p) => (Launch::load(p)?, false),
        None if Path::new("launch/sim.toml").is_file() => {
            (Launch::load(Path::new("launch/sim.toml"))?, false)
        }
        None => (Launch::builtin()?, true),
    })
}

/// Shortest `--duration`, s: the Arm takes effect a command lead
/// ([`taut::timing::COMMAND_LEAD_S`]) after it is sent, and the chain needs a few
/// periods more for its first control tick; a shorter run would end before any motion.
pub const MIN_DURATION_S: f64 = 0.5;

/// `--duration`: at least [`MIN_DURATION_S`], a number of seconds a clock can hold.
pub(crate) fn parse_duration(d: f64) -> Result<Duration> {
    let shown = taut::config::human_number(d);
    if !d.is_finite() || d < MIN_DURATION_S {
        bail!(
            "--duration: must be at least {MIN_DURATION_S} s (the Arm takes effect {} s after \
             it is sent, and the first control tick comes after it), got {shown}",
            taut::timing::COMMAND_LEAD_S
        );
    }
    Duration::try_from_secs_f64(d).map_err(|_| anyhow!("--duration: {shown} s is too long"))
}

/// The camera source string, checked before anything starts (`sim:topic` is the
/// sim's direct path, which only the sim and mocap know).
fn check_mocap(s: &str) -> Result<()> {
    use taut::camera::source::SourceSpec;
    if s.trim() == "sim:topic" {
        return Ok(());
    }
    let spec = SourceSpec::parse(s.trim()).context("--mocap")?;
    // A replay's file is read now, as mocap will read it: not there, not a taut log.
    if let SourceSpec::Replay { path, pacing } = &spec {
        taut::camera::replay::ReplaySource::open(path, *pacing)
            .map_err(|e| anyhow!("--mocap {}: {e}", s.trim()))?;
    }
    Ok(())
}

/// The camera and PLC addresses must not be the shipped placeholders (launch/lab.toml).
fn refuse_placeholders(a: &UpArgs, launch: &Launch, mocap: &str, drives: &str) -> Result<()> {
    use crate::lab::Address;
    let addresses = [
        Address {
            key: "mocap",
            flag: "--mocap",
            value: mocap,
            from_flag: a.mocap.is_some(),
        },
        Address {
            key: "drives",
            flag: "--drives",
            value: drives,
            from_flag: a.drives.is_some(),
        },
    ];
    crate::lab::refuse_placeholders(&launch.path, &addresses)
}

/// Each flag over the launch file's `[run]` key, each checked.
fn choices(a: &UpArgs, launch: &Launch) -> Result<Choices> {
    let run = &launch.file.run;
    let law = a.law.as_deref().unwrap_or(&run.law);
    let law: LawKind = law.parse().map_err(|e| anyhow!("--law: {e}"))?;
    let world = a.world.clone().unwrap_or_else(|| run.world.clone());
    let velocity = World::from_arg(&world).context("--world")?.velocity;
    let mocap = a.mocap.clone().unwrap_or_else(|| run.mocap.clone());
    let drives = a.drives.clone().unwrap_or_else(|| run.drives.clone());
    refuse_placeholders(a, launch, &mocap, &drives)?;
    check_mocap(&mocap)?;
    let rate_hz = match a.rate {
        Some(r) => taut::service::check_rate(r).map_err(|why| anyhow!("--rate: {why}"))?,
        None => run.rate_hz,
    };
    let duration = a.duration.map(parse_duration).transpose()?;
    drives
        .parse::<taut::drive::spec::DriveSpec>()
        .context("--drives")?;
    let robot = a
        .robot
        .clone()
        .or_else(|| (!run.robot.is_empty()).then(|| launch.resolve(&run.robot)));
    // Idle: the planner holds where the platform is (`hold`) until `taut go`.
    let trajectory = match (&a.trajectory, a.idle) {
        (_, true) => "hold".to_string(),
        (Some(t), false) => t.clone(),
        (None, false) => run.trajectory.clone(),
    };
    Ok(Choices {
        law,
        gains: a.gains.clone().unwrap_or_else(|| run.gains.clone()),
        world,
        velocity,
        mocap,
        rate_hz,
        duration,
        drives,
        robot,
        trajectory,
    })
}

/// `--sim-robot`: a valid robot file with the control robot's drives, and a launch file
/// whose simulator reads it (`{sim_robot}`).
fn check_sim_robot(a: &UpArgs, launch: &Launch, robot: &Robot) -> Result<()> {
    let Some(path) = &a.sim_robot else {
        return Ok(());
    };
    let sim = Robot::load(path).with_context(|| format!("--sim-robot {}", path.display()))?;
    if sim.n_drives() != robot.n_drives() {
        bail!(
            "--sim-robot {}: `{}` has {} drives, the control robot `{}` has {}: the simulator \
             must stand for the same robot with other geometry",
            path.display(),
            sim.name,
            sim.n_drives(),
            robot.name,
            robot.n_drives()
        );
    }
    let reads = launch
        .file
        .process
        .iter()
        .any(|p| p.args.iter().any(|s| s.contains("{sim_robot}")));
    if !reads {
        bail!(
            "--sim-robot {}: no process of the launch file takes `{{sim_robot}}` (the \
             built-in launch file passes it to taut-sim as --robot)",
            path.display()
        );
    }
    Ok(())
}

/// The gains must suit the loop they run in: refused before anything starts.
fn check_gains(robot: &Robot, c: &Choices) -> Result<()> {
    let spec = LoopSpec {
        file: &Gains::file_for_arg(&c.gains),
        law: c.law,
        rate_hz: c.rate_hz,
        velocity: c.velocity,
        allow_unstable: false,
    };
    Gains::from_arg(&c.gains)?
        .for_loop(robot, &spec)
        .with_context(|| format!("refusing to run {} at {} Hz", c.law, c.rate_hz))?;
    Ok(())
}

/// The whole path's feasibility, within [`timing::STARTUP_CHECK_S`]; its duration.
fn check_path(robot: &Robot, trajectory: &str, rate_hz: f64, ws: CheckSettings) -> Result<f64> {
    let traj = Trajectory::from_arg(trajectory, robot)?;
    let duration_s = traj.duration_s();
    let dt = 1.0 / rate_hz.min(100.0);
    let robot = robot.clone();
    preflight::within(
        "the trajectory's feasibility check",
        secs(timing::STARTUP_CHECK_S),
        move || check_feasible_with(&robot, &traj, dt, &ws).map_err(|e| anyhow!(e)),
    )?
    .context("refusing to start")?;
    Ok(duration_s)
}

/// Resolves and checks everything, in the order a user fixes them.
pub fn plan(a: &UpArgs) -> Result<Plan> {
    let prefix = preflight::resolve_prefix(a.prefix.as_deref())?;
    let (mut launch, builtin_launch) = load_launch(a)?;
    if let Some(v) = a.fk_fault_mm {
        taut::stages::mocap::fk::check_fk_fault_mm(v)
            .map_err(|why| anyhow::anyhow!("--fk-fault-mm: {why}"))?;
        launch.file.run.fk_divergence_fault_mm = v;
        crate::launchfile::check_fk_reaches_mocap(&launch.file)
            .map_err(|e| anyhow::anyhow!("--fk-fault-mm: {}", e.reason))?;
    }
    launch.add_groups(&a.group)?;
    let c = choices(a, &launch)?;
    let robot = load_robot(&c.robot)?;
    check_sim_robot(a, &launch, &robot)?;
    check_gains(&robot, &c)?;
    let ws = CheckSettings::with_margin(launch.file.run.workspace_margin_n)
        .map_err(|why| anyhow!("run.workspace_margin_n: {why}"))?;
    let traj_duration_s = check_path(&robot, &c.trajectory, c.rate_hz, ws)?;
    let log = match &a.log {
        Some(p) => p.clone(),
        None => PathBuf::from("logs").join(format!("{}.mcap", preflight::utc_stamp())),
    };
    preflight::check_log_path(&log)?;
    let attach = preflight::attachments(&launch, builtin_launch, &c.robot, &c.gains, &c.trajectory);
    let vars = Vars {
        robot: c.robot.map(|p| p.display().to_string()),
        sim_robot: a.sim_robot.as_ref().map(|p| p.display().to_string()),
        law: c.law.name().to_string(),
        trajectory: c.trajectory,
        gains: c.gains,
        world: c.world,
        mocap: c.mocap,
        rate: format!("{}", c.rate_hz),
        log: log.display().to_string(),
        lockstep: a.lockstep || launch.file.run.lockstep,
        drives: c.drives,
        fk_divergence_fault_mm: format!("{}", launch.file.run.fk_divergence_fault_mm),
        workspace_margin: format!("{}", launch.file.run.workspace_margin_n),
        attach,
    };
    let views = super::view::plan_views(a, &mut launch, &vars)?;
    Ok(Plan {
        launch,
        vars,
        log,
        prefix,
        traj_duration_s,
        rate_hz: c.rate_hz,
        duration: c.duration,
        robot,
        velocity: c.velocity,
        views,
    })
}

/// What the running launcher must know of the plan.
pub fn settings(a: &UpArgs, plan: &Plan) -> Result<RunSettings> {
    let file = &plan.launch.file;
    let driveio = plan
        .launch
        .with_role(Role::Driveio)
        .map(|p| p.node_name().to_string())
        .ok_or_else(|| anyhow!("no driveio"))?;
    let n = file.process.len() as f64;
    Ok(RunSettings {
        rate_hz: plan.rate_hz,
        workspace: CheckSettings::with_margin(file.run.workspace_margin_n)
            .map_err(|why| anyhow!("run.workspace_margin_n: {why}"))?,
        min_on_time: match a.min_on_time {
            Some(s) if (0.0..=1.0).contains(&s) => s,
            Some(s) => anyhow::bail!(
                "--min-on-time: must be a share from 0 to 1, got {}",
                taut::config::human_number(s)
            ),
            None => file.run.min_on_time,
        },
        lockstep: plan.vars.lockstep,
        duration: plan.duration,
        ready_timeout: secs(file.run.ready_timeout_s),
        traj_duration_s: plan.traj_duration_s,
        wait_for: file
            .process
            .iter()
            .filter(|p| p.wait_ready)
            .map(|p| (p.name.clone(), p.node_name().to_string()))
            .collect(),
        driveio,
        stop_bound_s: 2.0 * timing::STOP_SETTLE_S
            + n * file.run.stop_grace_s
            + timing::REQUEST_ANSWER_S,
        progress: !a.quiet && !a.json,
        swap: SwapSettings {
            robot: plan.robot.clone(),
            velocity: plan.velocity,
            grace_s: file.run.stop_grace_s,
        },
        idle: a.idle,
        trajectory: plan.vars.trajectory.clone(),
        views: super::view::ViewAddresses::asked(&plan.views),
    })
}

/// The control path's scheduling policy for this run (`run.control_sched`), or `None`:
/// in lockstep, when it is `other`, when `--sched` sets every process anyway, or when
/// the system does not permit it (said once, here, instead of by every process).
pub fn control_sched(plan: &Plan, flag: Option<Sched>) -> Option<Sched> {
    use taut::realtime::{permitted, Policy};
    let asked = plan.launch.file.run.control_sched;
    if plan.vars.lockstep || flag.is_some() || asked.0 == Policy::Other {
        return None;
    }
    match permitted(asked.0) {
        Ok(()) => Some(asked),
        Err(why) => {
            eprintln!(
                "taut up: note: the control path runs at the normal policy: `run.control_sched = \"{}\"` is not permitted here ({why}); docs/realtime.md says how to allow it",
                asked.spelling()
            );
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use taut::realtime::{permitted, Policy};

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        up: UpArgs,
    }

    fn control(args: &[&str]) -> Option<String> {
        let cli = Cli::try_parse_from(std::iter::once("up").chain(args.iter().copied()));
        let a = cli.map(|c| c.up).map_err(|e| e.to_string());
        let p = a
            .as_ref()
            .map_err(|e| e.clone())
            .and_then(|a| plan(a).map_err(|e| format!("{e:#}")));
        match (&a, &p) {
            (Ok(a), Ok(p)) => control_sched(p, a.sched).map(Sched::spelling),
            _ => panic!("{:?} {:?}", a.err(), p.err()),
        }
    }

    #[test]
    fn the_control_path_takes_fifo_50_in_real_time_only_and_only_where_permitted() {
        let fifo = permitted(Policy::Fifo(50)).is_ok();
        assert_eq!(
            control(&[]),
            fifo.then(|| "fifo:50".to_string()),
            "real time"
        );
        assert_eq!(control(&["--lockstep"]), None, "lockstep never");
        assert_eq!(
            control(&["--sched", "other"]),
            None,
            "--sched sets every process itself"
        );
    }

    #[test]
    fn a_duration_shorter_than_the_arm_takes_is_refused_with_the_reason() {
        // Contract: --duration has a minimum, said with why. A regression: 0.05 ran and
        // failed after 1.2 s with "no control tick within 5 s after Arm".
        let e = parse_duration(0.05).err().map(|e| e.to_string());
        assert!(
            e.as_ref()
                .is_some_and(|e| e.contains("at least 0.5 s") && e.contains("Arm")),
            "{e:?}"
        );
        assert!(parse_duration(f64::NAN).is_err());
        assert_eq!(parse_duration(2.0).ok(), Some(Duration::from_secs(2)));
    }
}
