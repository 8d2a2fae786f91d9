//! Launch files: the process set as data (TOML, `deny_unknown_fields`).
//!
//! ```toml
//! [run]                       # defaults for the run; `taut up` flags override them
//! robot = ""                  # robot file, relative to this file ("" = built-in lab robot)
//! law = "smc-ht"
//! trajectory = "spiral-sim"
//! gains = "sim"
//! rate_hz = 1000.0
//! lockstep = false
//!
//! [[process]]                 # in start order; stopped in reverse order
//! name = "sim"
//! binary = "taut-sim"         # looked up beside the `taut` binary, then on PATH
//! args = ["--rate", "{rate}", "{lockstep}"]
//! restart = "never"           # never | on-failure | always
//! ```
//!
//! Arguments may use the placeholders `{robot}`, `{law}`, `{trajectory}`,
//! `{gains}`, `{rate}`, `{log}`, `{lockstep}` (→ `--lockstep` or dropped),
//! `{standby}`, and the logger's `{robot_attach}`, `{gains_attach}`, `{launch_attach}`,
//! `{trajectory_attach}` (→ `--attach=NAME=PATH`, or dropped when the run has no such
//! file); an argument that expands to nothing is dropped.

use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use taut::config::{load_toml, Checker, ConfigError};

/// A launch file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchFile {
    /// Run defaults.
    #[serde(default)]
    pub run: RunDefaults,
    /// The processes, in start order.
    pub process: Vec<ProcessSpec>,
}

/// Defaults of a run; every `taut up` flag overrides its key.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunDefaults {
    /// Robot file, relative to the launch file; empty = the built-in lab robot. Default "".
    pub robot: String,
    /// Control law: smc-ht, pid or olc. Default smc-ht.
    pub law: String,
    /// Trajectory preset or waypoint file. Default spiral-sim.
    pub trajectory: String,
    /// Gains: sim, exp or a file. Default sim.
    pub gains: String,
    /// Control rate, Hz. Default 1000.
    pub rate_hz: f64,
    /// Lockstep mode (the sim waits for each tick's command). Default false.
    pub lockstep: bool,
    /// How long every process has to report ready, s. Default 20.
    pub ready_timeout_s: f64,
    /// How long a process has to exit after SIGTERM before it is killed, s. Default 3.
    pub stop_grace_s: f64,
}

impl Default for RunDefaults {
    fn default() -> Self {
        Self {
            robot: String::new(),
            law: "smc-ht".into(),
            trajectory: "spiral-sim".into(),
            gains: "sim".into(),
            rate_hz: 1000.0,
            lockstep: false,
            ready_timeout_s: 20.0,
            stop_grace_s: 3.0,
        }
    }
}

/// When the supervisor restarts a process that exited.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    /// Never: its exit ends the run (if `critical`).
    Never,
    /// Only when it exits with a failure (non-zero or a signal).
    OnFailure,
    /// Whenever it exits before the run ends.
    Always,
}

/// One process of the set.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessSpec {
    /// Name, unique in the file.
    pub name: String,
    /// Node name it reports on `health`, if not `name` (e.g. `controller-a`).
    #[serde(default)]
    pub node: Option<String>,
    /// Arguments added when the supervisor restarts it (e.g. `--standby`: a restarted
    /// controller never takes control by itself). Default none.
    #[serde(default)]
    pub restart_args: Vec<String>,
    /// Executable: a bare name is looked up beside `taut`, then on PATH.
    pub binary: String,
    /// Arguments, with placeholders.
    #[serde(default)]
    pub args: Vec<String>,
    /// Extra environment.
    #[serde(default)]
    pub env: BTreeMap<String, String>,
    /// Restart policy. Default never.
    #[serde(default = "default_restart")]
    pub restart: RestartPolicy,
    /// Most restarts inside `restart_window_s` before the supervisor gives up
    /// (then safe state and a latched fault). Default 3.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    /// Window for `max_restarts`, s. Default 60.
    #[serde(default = "default_window")]
    pub restart_window_s: f64,
    /// First restart delay, doubled after each restart in the window, s. Default 0.2.
    #[serde(default = "default_backoff")]
    pub backoff_s: f64,
    /// Whether the run fails when this process is gone for good. Default true.
    #[serde(default = "default_true")]
    pub critical: bool,
    /// Whether the supervisor waits for its `health` beat before arming. Default true.
    #[serde(default = "default_true")]
    pub wait_ready: bool,
}

fn default_restart() -> RestartPolicy {
    RestartPolicy::Never
}
fn default_max_restarts() -> u32 {
    3
}
fn default_window() -> f64 {
    60.0
}
fn default_backoff() -> f64 {
    0.2
}
fn default_true() -> bool {
    true
}

impl ProcessSpec {
    /// The node name this process reports on `health`.
    pub fn node_name(&self) -> &str {
        self.node.as_deref().unwrap_or(&self.name)
    }
}

/// A validated launch file with its location (relative paths resolve against it).
#[derive(Debug, Clone)]
pub struct Launch {
    pub path: PathBuf,
    pub file: LaunchFile,
}

/// The shipped default process set, compiled in for when no file is given and
/// `launch/sim.toml` is not in the working directory.
pub const SIM_TOML: &str = include_str!("../sim.toml");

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
        c.positive("run.rate_hz", file.run.rate_hz)?;
        c.positive("run.ready_timeout_s", file.run.ready_timeout_s)?;
        c.non_negative("run.stop_grace_s", file.run.stop_grace_s)?;
        if file.process.is_empty() {
            return c.fail("process", "the launch file lists no process");
        }
        let known = [
            "{robot}",
            "{law}",
            "{trajectory}",
            "{gains}",
            "{rate}",
            "{log}",
            "{lockstep}",
            "{standby}",
            "{robot_attach}",
            "{gains_attach}",
            "{launch_attach}",
            "{trajectory_attach}",
        ];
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
            for a in &p.args {
                if let Some(start) = a.find('{') {
                    let end = a[start..]
                        .find('}')
                        .map(|e| start + e + 1)
                        .unwrap_or(a.len());
                    let ph = &a[start..end];
                    if !known.contains(&ph) {
                        return c.fail(
                            &key("args"),
                            format!("unknown placeholder `{ph}`; known: {}", known.join(" ")),
                        );
                    }
                }
            }
            c.positive(&key("restart_window_s"), p.restart_window_s)?;
            c.non_negative(&key("backoff_s"), p.backoff_s)?;
        }
        Ok(Self { path, file })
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

/// Values for the placeholders.
#[derive(Debug, Clone)]
pub struct Vars {
    pub robot: String,
    pub law: String,
    pub trajectory: String,
    pub gains: String,
    pub rate: String,
    pub log: String,
    pub lockstep: bool,
    /// The logger's `--attach=NAME=PATH` arguments ("" = nothing to attach).
    pub robot_attach: String,
    pub gains_attach: String,
    pub launch_attach: String,
    pub trajectory_attach: String,
}

/// Expands one process's arguments.
pub fn expand(args: &[String], v: &Vars) -> Vec<String> {
    args.iter()
        .filter_map(|a| {
            let s = a
                .replace("{robot}", &v.robot)
                .replace("{law}", &v.law)
                .replace("{trajectory}", &v.trajectory)
                .replace("{gains}", &v.gains)
                .replace("{rate}", &v.rate)
                .replace("{log}", &v.log)
                .replace("{lockstep}", if v.lockstep { "--lockstep" } else { "" })
                .replace("{robot_attach}", &v.robot_attach)
                .replace("{gains_attach}", &v.gains_attach)
                .replace("{launch_attach}", &v.launch_attach)
                .replace("{trajectory_attach}", &v.trajectory_attach)
                .replace("{standby}", "");
            (!s.is_empty()).then_some(s)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Launch, ConfigError> {
        let file: LaunchFile = taut::config::parse_toml("t.toml", text)?;
        Launch::validate(PathBuf::from("t.toml"), file)
    }

    #[test]
    fn shipped_launch_file_is_valid() {
        let l = Launch::builtin();
        assert!(l.is_ok(), "{l:?}");
    }

    #[test]
    fn unknown_key_in_a_process_is_named() {
        let e = parse("[[process]]\nname = \"a\"\nbinary = \"b\"\nrestat = \"always\"\n").err();
        assert_eq!(e.map(|e| e.key), Some("restat".into()));
    }

    #[test]
    fn bad_restart_policy_is_refused() {
        let e = parse("[[process]]\nname = \"a\"\nbinary = \"b\"\nrestart = \"sometimes\"\n").err();
        assert!(e.map(|e| e.reason.contains("sometimes")).unwrap_or(false));
    }

    #[test]
    fn duplicate_name_and_unknown_placeholder_are_refused() {
        let e = parse("[[process]]\nname = \"a\"\nbinary = \"b\"\n[[process]]\nname = \"a\"\nbinary = \"c\"\n").err();
        assert_eq!(e.map(|e| e.key), Some("process[1].name".into()));
        let e = parse("[[process]]\nname = \"a\"\nbinary = \"b\"\nargs = [\"{rat}\"]\n").err();
        assert_eq!(e.as_ref().map(|e| e.key.as_str()), Some("process[0].args"));
    }

    #[test]
    fn zero_rate_is_refused() {
        let e = parse("[run]\nrate_hz = 0.0\n[[process]]\nname = \"a\"\nbinary = \"b\"\n").err();
        assert_eq!(e.map(|e| e.key), Some("run.rate_hz".into()));
    }

    #[test]
    fn placeholders_expand_and_empty_ones_drop() {
        let v = Vars {
            robot: "r.toml".into(),
            law: "pid".into(),
            trajectory: "triangle".into(),
            gains: "sim".into(),
            rate: "500".into(),
            log: "x.mcap".into(),
            lockstep: false,
            robot_attach: "--attach=robot=r.toml".into(),
            gains_attach: "--attach=gains=builtin:sim".into(),
            launch_attach: String::new(),
            trajectory_attach: String::new(),
        };
        let a = expand(
            &[
                "--law".into(),
                "{law}".into(),
                "{lockstep}".into(),
                "--rate={rate}".into(),
                "{robot_attach}".into(),
                "{trajectory_attach}".into(),
            ],
            &v,
        );
        assert_eq!(
            a,
            vec!["--law", "pid", "--rate=500", "--attach=robot=r.toml"]
        );
    }
}
