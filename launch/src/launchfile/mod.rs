//! Launch files: the process set as data (TOML, `deny_unknown_fields`).
//!
//! ```toml
//! [run]                       # defaults for the run; `taut up` flags override them
//! robot = ""                  # robot file, relative to this file ("" = built-in lab robot)
//! law = "smc-ht"
//! trajectory = "spiral-sim"
//! gains = "sim"
//! rate_hz = 1000.0            # 10 ..= 10000 (taut::timing::MIN_RATE_HZ..=MAX_RATE_HZ)
//! lockstep = false
//!
//! [[process]]                 # in start order; stopped in reverse order
//! name = "sim"
//! role = "sim"                # what it is to the launcher (see below)
//! binary = "taut-sim"         # looked up beside the `taut` binary, then on PATH
//! args = ["--robot", "{robot}", "--rate", "{rate}", "{lockstep}"]
//! restart = "never"           # never | on-failure | always
//! ```
//!
//! **Roles.** Every run needs a camera source (`mocap`), a `planner`, a `controller`,
//! `tension`, `driveio` and a `logger`; `taut up` refuses a set that lacks one, naming
//! it, before anything starts (a set without a logger would record nothing, and no
//! summary could be made). A process's role is its `role` key; without one, its binary
//! `taut-<role>`, else its name `<role>`; else it has none (a helper process).
//!
//! **Placeholders** in `args`: `{robot}`, `{sim_robot}` (the simulator's physical robot,
//! `taut up --sim-robot`; without it the same as `{robot}`), `{law}`, `{trajectory}`, `{gains}`, `{world}`,
//! `{mocap}` (the camera source string), `{rate}`, `{log}`, `{drives}`,
//! `{fk_divergence_fault_mm}` (values); `{lockstep}` (→ `--lockstep` or dropped); and the run's files for
//! the logger's MCAP attachments, `{robot_attach}`, `{gains_attach}`, `{launch_attach}`,
//! `{trajectory_attach}`, each → `NAME=PATH` after an `--attach` argument, or
//! `--attach=NAME=PATH` standing alone (`PATH` may be `builtin:lab-6c3d`, `builtin:sim`,
//! `builtin:exp`). A placeholder with no value (`{robot}` for the built-in robot,
//! `{trajectory_attach}` for a preset trajectory, `{launch_attach}` for the built-in
//! launch file) drops its argument, and the flag before it when the argument is the
//! placeholder alone: each process then uses its own default (the built-in robot). An
//! argument that expands to nothing is dropped.

use serde::Deserialize;
use std::path::{Path, PathBuf};
use taut::config::{load_toml, Checker, ConfigError};

mod expand;
mod group;
mod process;
mod realtime;
mod role;

use expand::placeholders_in;
pub use expand::{expand, Attachments, Vars, PLACEHOLDERS};
pub use group::{group_process, GroupSpec};
pub use process::{ProcessSpec, RestartPolicy, ViewKeys};
pub use realtime::{Sched, Wake};
pub use role::Role;

/// A launch file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchFile {
    /// Run defaults.
    #[serde(default)]
    pub run: RunDefaults,
    /// The lab preflight (`crate::lab`): when present, `taut up` checks the camera and
    /// the PLC before anything starts.
    #[serde(default)]
    pub preflight: Option<crate::lab::PreflightFile>,
    /// The processes, in start order.
    pub process: Vec<ProcessSpec>,
    /// Stages that share a process (see [`group`]).
    #[serde(default)]
    pub group: Vec<GroupSpec>,
}

/// Defaults of a run; every `taut up` flag overrides its key.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunDefaults {
    /// Robot file, relative to the launch file; empty = the built-in lab robot. Default "".
    pub robot: String,
    /// Control law: smc-ht, pid, olc, smc-ht-dob; on a 6-DOF robot also smc-ht-6d, pid-6d, olc-6d, smc-ht-dob-6d. Default smc-ht.
    pub law: String,
    /// Trajectory preset or waypoint file. Default spiral-sim.
    pub trajectory: String,
    /// Gains: sim, exp or a file. Default sim.
    pub gains: String,
    /// The simulated world: lab, paper or a world file (the sim's plant; the law's
    /// velocity source and measurement latency). Default lab.
    pub world: String,
    /// The camera source mocap reads (`{mocap}`): `sim` (the sim's VRPN server),
    /// `sim:topic` (the sim's `camera` topic), `vrpn:NAME@HOST[:PORT]`,
    /// `vrpn:NAME@tcp://HOST[:PORT]`, `natnet:...` or `replay:LOG.mcap`. Default sim.
    pub mocap: String,
    /// Control rate, Hz, within taut::timing::MIN_RATE_HZ..=MAX_RATE_HZ (10 ..= 10000).
    /// Default 1000.
    pub rate_hz: f64,
    /// Lockstep mode (the sim waits for each tick's command). Default false.
    pub lockstep: bool,
    /// driveio's drives: `sim` (the simulator's topics) or `ads:HOST/NET.ID:PORT` (a
    /// TwinCAT PLC, or the simulator serving ADS on this machine). Default sim.
    pub drives: String,
    /// How long every process has to report ready, s. Default 20.
    pub ready_timeout_s: f64,
    /// How long a process has to exit after SIGTERM before it is killed, s. Default 3.
    pub stop_grace_s: f64,
    /// Wake strategy of every process without its own `wake`: `event` (block on the
    /// inputs' events) or `low-latency` (sleep until just before the input is due, then
    /// poll; see docs/realtime.md). `taut up --wake` overrides it. Default event.
    pub wake: Wake,
    /// A refused real-time setting (`sched`, `cpus`, `mlockall`) stops the process with
    /// an error naming it, instead of a warning. Default false.
    pub realtime_strict: bool,
    /// Scheduling policy of the control path (every process but the logger) in a
    /// real-time run: `fifo:PRIO`, `rr:PRIO` or `other` (off). A process's own `sched`
    /// wins over it, `taut up --sched` over both. Applied only where the system permits
    /// it (the launcher probes once and says so), never in lockstep (a lockstep chain
    /// runs flat out and would starve the time-shared logger). Default `fifo:50`
    /// (docs/realtime.md).
    pub control_sched: Sched,
    /// Least share of the asked ticks a real-time run must deliver on time (0..1):
    /// ticks that came, less those late at the drives, over rate × time. Below it
    /// `taut up` exits non-zero ("rate 2003 Hz of 10000 asked"); below 99 % it warns.
    /// Not checked in lockstep (no rate is asked there). Default 0.95.
    pub min_on_time: f64,
    /// Divergence between the camera pose and the pose from the drives' cable lengths
    /// (mocap's forward kinematics) that latches the `fk-divergence` fault while armed,
    /// mm: 0 (never; the cross-check is still logged and shown) or 0.5 ..= 1000.
    /// Reaches mocap through `{fk_divergence_fault_mm}` (its `--fk-fault-mm`). Default 5.
    pub fk_divergence_fault_mm: f64,
    /// The least capacity margin every sample of a path must keep, N (`{workspace_margin}`;
    /// `taut up`, `taut go`): how far the worst vertex of the path's wrench plus the
    /// default disturbance box of `taut workspace` (±2 N, ±0.1 N·m) stays from needing
    /// a tension outside [f_min, f_max]. A path that leaves that region is refused
    /// before it moves, naming the point, the time and the cable. −1000 ..= 1000;
    /// default 0 (inside the region `taut workspace` calls feasible).
    pub workspace_margin_n: f64,
}

impl Default for RunDefaults {
    fn default() -> Self {
        Self {
            robot: String::new(),
            law: "smc-ht".into(),
            trajectory: "spiral-sim".into(),
            gains: "sim".into(),
            world: "lab".into(),
            mocap: "sim".into(),
            rate_hz: 1000.0,
            lockstep: false,
            drives: "sim".into(),
            ready_timeout_s: 20.0,
            stop_grace_s: 3.0,
            wake: Wake::default(),
            realtime_strict: false,
            control_sched: taut::realtime::CONTROL_SCHED_DEFAULT
                .parse()
                .unwrap_or(Sched(taut::realtime::Policy::Other)),
            min_on_time: 0.95,
            fk_divergence_fault_mm: taut::stages::mocap::fk::DEFAULT_THRESHOLD_MM,
            workspace_margin_n: taut::trajectory::DEFAULT_WORKSPACE_MARGIN_N,
        }
    }
}

/// Longest `run.ready_timeout_s`, s: a start-up that takes longer is broken.
const MAX_READY_S: f64 = 600.0;
/// Longest `run.stop_grace_s`, s.
const MAX_GRACE_S: f64 = 60.0;
/// Longest `restart_window_s`, s (a day).
const MAX_WINDOW_S: f64 = 86_400.0;
/// Longest first restart delay `backoff_s`, s.
const MAX_BACKOFF_S: f64 = 60.0;

fn at_most(c: &Checker, key: &str, v: f64, max: f64) -> Result<(), ConfigError> {
    if v <= max {
        return Ok(());
    }
    c.fail(
        key,
        format!(
            "must be at most {} s (every wait of `taut up` is bounded), got {}",
            taut::config::human_number(max),
            taut::config::human_number(v)
        ),
    )
}

/// A threshold other than mocap's default must reach mocap: a launch file that sets
/// `run.fk_divergence_fault_mm` while no mocap process has `{fk_divergence_fault_mm}` in
/// its arguments would run with another threshold than it says.
pub fn check_fk_reaches_mocap(file: &LaunchFile) -> Result<(), ConfigError> {
    let c = Checker {
        file: "the launch file",
    };
    let v = file.run.fk_divergence_fault_mm;
    if v == taut::stages::mocap::fk::DEFAULT_THRESHOLD_MM {
        return Ok(());
    }
    let reaches = file.process.iter().any(|p| {
        p.role() == Some(Role::Mocap)
            && p.args
                .iter()
                .any(|a| a.contains("{fk_divergence_fault_mm}"))
    });
    if reaches {
        return Ok(());
    }
    c.fail(
        "run.fk_divergence_fault_mm",
        format!(
            "is {} but no mocap process passes it on: add \"--fk-fault-mm\", \"{{fk_divergence_fault_mm}}\" to mocap's args",
            taut::config::human_number(v)
        ),
    )
}

/// Every placeholder of a process's arguments (and restart arguments) must be known.
fn check_placeholders(c: &Checker, key: &str, p: &ProcessSpec) -> Result<(), ConfigError> {
    let unknown = p
        .args
        .iter()
        .chain(&p.restart_args)
        .flat_map(|a| placeholders_in(a))
        .find(|ph| !PLACEHOLDERS.contains(ph));
    match unknown {
        Some(ph) => c.fail(
            key,
            format!(
                "unknown placeholder `{ph}`; known: {}",
                PLACEHOLDERS.join(" ")
            ),
        ),
        None => Ok(()),
    }
}

/// A group's own supervision numbers are bounded as a process's are.
fn check_group_bounds(
    c: &Checker,
    key: &dyn Fn(usize, &str) -> String,
    g: &GroupSpec,
    i: usize,
) -> Result<(), ConfigError> {
    if let Some(w) = g.restart_window_s {
        c.positive(&key(i, "restart_window_s"), w)?;
        at_most(c, &key(i, "restart_window_s"), w, MAX_WINDOW_S)?;
    }
    if let Some(b) = g.backoff_s {
        c.non_negative(&key(i, "backoff_s"), b)?;
        at_most(c, &key(i, "backoff_s"), b, MAX_BACKOFF_S)?;
    }
    Ok(())
}

/// `[process.view]`: only on the view's entry, each key valid.
fn check_view(c: &Checker, key: &str, p: &ProcessSpec, v: &ViewKeys) -> Result<(), ConfigError> {
    use taut::stages::view::{check_view_rate, parse_bind};
    if p.role() != Some(Role::View) {
        return c.fail(
            key,
            format!(
                "`{}` is not the view: only the view's entry (binary taut-view) takes a \
                 [process.view] table, right after its [[process]]",
                p.name
            ),
        );
    }
    if let Some(b) = &v.bind {
        parse_bind(b).or_else(|why| c.fail(&format!("{key}.bind"), why))?;
    }
    if let Some(r) = v.rate_hz {
        check_view_rate(r).or_else(|why| c.fail(&format!("{key}.rate_hz"), why))?;
    }
    Ok(())
}

/// A validated launch file with its location (relative paths resolve against it).
#[derive(Debug, Clone)]
pub struct Launch {
    pub path: PathBuf,
    pub file: LaunchFile,
}

/// The shipped default process set, compiled in for when no file is given and
/// `launch/sim.toml` is not in the working directory.
pub const SIM_TOML: &str = include_str!("../../sim.toml");

impl Launch {
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let file: LaunchFile = load_toml(path)?;
        Self::validate(path.to_path_buf(), file)
    }

    pub fn builtin() -> Result<Self, ConfigError> {
        let file: LaunchFile = taut::config::parse_toml("launch/sim.toml", SIM_TOML)?;
        Self::validate(PathBuf::from("launch/sim.toml"), file)
    }

    fn validate(path: PathBuf, file: LaunchFile) -> Result<Self, ConfigError> {
        let name = path.display().to_string();
        let c = Checker { file: &name };
        taut::service::check_rate(file.run.rate_hz)
            .map_err(|why| ConfigError::new(&name, "run.rate_hz", why))?;
        c.positive("run.ready_timeout_s", file.run.ready_timeout_s)?;
        c.non_negative("run.stop_grace_s", file.run.stop_grace_s)?;
        // Every wait of `taut up` is bounded, these too.
        at_most(
            &c,
            "run.ready_timeout_s",
            file.run.ready_timeout_s,
            MAX_READY_S,
        )?;
        at_most(&c, "run.stop_grace_s", file.run.stop_grace_s, MAX_GRACE_S)?;
        c.within(
            "run.min_on_time",
            file.run.min_on_time,
            0.0,
            1.0,
            "",
            "a share of the asked ticks",
        )?;
        if let Err(why) =
            taut::stages::mocap::fk::check_fk_fault_mm(file.run.fk_divergence_fault_mm)
        {
            return c.fail("run.fk_divergence_fault_mm", why);
        }
        taut::trajectory::check_workspace_margin(file.run.workspace_margin_n)
            .or_else(|why| c.fail("run.workspace_margin_n", why))?;
        if file.process.is_empty() {
            return c.fail("process", "the launch file lists no process");
        }
        check_fk_reaches_mocap(&file).map_err(|e| ConfigError::new(&name, &e.key, e.reason))?;
        if let Some(p) = &file.preflight {
            p.check(&name)?;
        }
        for (i, p) in file.process.iter().enumerate() {
            let key = |k: &str| format!("process[{i}].{k}");
            if p.name.is_empty()
                || !p
                    .name
                    .chars()
                    .all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_')
            {
                return c.fail(
                    &key("name"),
                    format!("`{}`: use letters, digits, - and _", p.name),
                );
            }
            if file.process[..i].iter().any(|q| q.name == p.name) {
                return c.fail(&key("name"), format!("`{}` is listed twice", p.name));
            }
            if p.binary.trim().is_empty() {
                return c.fail(&key("binary"), "must name an executable");
            }
            check_placeholders(&c, &key("args"), p)?;
            c.positive(&key("restart_window_s"), p.restart_window_s)?;
            c.non_negative(&key("backoff_s"), p.backoff_s)?;
            at_most(
                &c,
                &key("restart_window_s"),
                p.restart_window_s,
                MAX_WINDOW_S,
            )?;
            at_most(&c, &key("backoff_s"), p.backoff_s, MAX_BACKOFF_S)?;
            if let Some(v) = &p.view {
                check_view(&c, &key("view"), p, v)?;
            }
        }
        role::check_roles(&file.process).or_else(|(key, why)| c.fail(&key, why))?;
        let key = |i: usize, k: &str| format!("group[{i}].{k}");
        for i in 0..file.group.len() {
            group::check(&c, &key, &file.process, &file.group, i)?;
            check_group_bounds(&c, &key, &file.group[i], i)?;
        }
        Ok(Self { path, file })
    }

    /// Adds the groups of `taut up --group` (each `[NAME=]STAGE,STAGE,...`), checked as
    /// the file's are, after them; the error names the flag.
    pub fn add_groups(&mut self, flags: &[String]) -> Result<(), ConfigError> {
        let c = Checker {
            file: "taut up --group",
        };
        let key = |_: usize, _: &str| "--group".to_string();
        for (n, f) in flags.iter().enumerate() {
            self.file.group.push(GroupSpec::from_flag(f, n));
            let i = self.file.group.len() - 1;
            group::check(&c, &key, &self.file.process, &self.file.group, i)?;
        }
        Ok(())
    }

    /// The group `process` runs in, if any.
    pub fn group_of(&self, process: &str) -> Option<&GroupSpec> {
        self.file
            .group
            .iter()
            .find(|g| g.stages.iter().any(|s| s == process))
    }

    /// The required roles no process of the set has.
    pub fn missing_roles(&self) -> Vec<Role> {
        Role::REQUIRED
            .into_iter()
            .filter(|r| !self.file.process.iter().any(|p| p.role() == Some(*r)))
            .collect()
    }

    /// The first process of `role`.
    pub fn with_role(&self, role: Role) -> Option<&ProcessSpec> {
        self.file.process.iter().find(|p| p.role() == Some(role))
    }

    /// A path from the launch file, resolved against the file's folder.
    pub fn resolve(&self, rel: &str) -> PathBuf {
        let p = Path::new(rel);
        if p.is_absolute() {
            return p.to_path_buf();
        }
        match self.path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.join(p),
            _ => p.to_path_buf(),
        }
    }
}

#[cfg(test)]
mod tests;
