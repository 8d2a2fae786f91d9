//! Placeholders in a process's `args` and their expansion (the rules are the module
//! docs of [`super`]).

/// The placeholders a launch file may use.
pub const PLACEHOLDERS: [&str; 17] = [
    "{robot}",
    "{sim_robot}",
    "{mocap}",
    "{law}",
    "{trajectory}",
    "{gains}",
    "{world}",
    "{rate}",
    "{log}",
    "{lockstep}",
    "{drives}",
    "{fk_divergence_fault_mm}",
    "{workspace_margin}",
    "{robot_attach}",
    "{gains_attach}",
    "{launch_attach}",
    "{trajectory_attach}",
];

/// Every `{...}` in an argument (an unclosed one runs to the end).
pub(super) fn placeholders_in(a: &str) -> Vec<&str> {
    let mut v = Vec::new();
    let mut rest = a;
    while let Some(start) = rest.find('{') {
        let end = rest[start..]
            .find('}')
            .map(|e| start + e + 1)
            .unwrap_or(rest.len());
        v.push(&rest[start..end]);
        rest = &rest[end..];
    }
    v
}

/// The run's files as the logger's MCAP attachments: `PATH` or `builtin:<name>`;
/// `None` where there is no file (a preset trajectory, the built-in launch file).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Attachments {
    pub robot: Option<String>,
    pub gains: Option<String>,
    pub launch: Option<String>,
    pub trajectory: Option<String>,
}

/// Values for the placeholders.
#[derive(Debug, Clone)]
pub struct Vars {
    /// The robot file; `None` = the built-in robot (each process's default).
    pub robot: Option<String>,
    /// The simulator's physical robot (`taut up --sim-robot`); `None` = the same as
    /// `robot`.
    pub sim_robot: Option<String>,
    pub law: String,
    pub trajectory: String,
    pub gains: String,
    pub world: String,
    /// The camera source string (`run.mocap`, `taut up --mocap`).
    pub mocap: String,
    pub rate: String,
    pub log: String,
    pub lockstep: bool,
    /// The drive spec (`sim` or `ads:...`).
    pub drives: String,
    /// `run.fk_divergence_fault_mm`, mm.
    pub fk_divergence_fault_mm: String,
    /// The least capacity margin of the path, N (`run.workspace_margin_n`).
    pub workspace_margin: String,
    pub attach: Attachments,
}

impl Vars {
    /// The value of a placeholder: `Some(None)` for a known one without a value.
    pub(super) fn value(&self, ph: &str) -> Option<Option<String>> {
        let att = |name: &str, v: &Option<String>| v.as_ref().map(|p| format!("{name}={p}"));
        Some(match ph {
            "{robot}" => self.robot.clone(),
            "{sim_robot}" => self.sim_robot.clone().or_else(|| self.robot.clone()),
            "{law}" => Some(self.law.clone()),
            "{trajectory}" => Some(self.trajectory.clone()),
            "{gains}" => Some(self.gains.clone()),
            "{world}" => Some(self.world.clone()),
            "{mocap}" => Some(self.mocap.clone()),
            "{rate}" => Some(self.rate.clone()),
            "{log}" => Some(self.log.clone()),
            "{lockstep}" => Some(if self.lockstep { "--lockstep" } else { "" }.to_string()),
            "{drives}" => Some(self.drives.clone()),
            "{fk_divergence_fault_mm}" => Some(self.fk_divergence_fault_mm.clone()),
            "{workspace_margin}" => Some(self.workspace_margin.clone()),
            "{robot_attach}" => att("robot", &self.attach.robot),
            "{gains_attach}" => att("gains", &self.attach.gains),
            "{launch_attach}" => att("launch", &self.attach.launch),
            "{trajectory_attach}" => att("trajectory", &self.attach.trajectory),
            _ => return None,
        })
    }
}

/// A literal flag such as `--robot` (no value, no placeholder).
fn is_literal_flag(a: &str) -> bool {
    a.starts_with("--") && !a.contains('=') && !a.contains('{')
}

/// One argument expanded; `None` when a placeholder in it has no value.
fn expand_arg(a: &str, v: &Vars) -> Option<String> {
    let mut s = a.to_string();
    for ph in placeholders_in(a) {
        // Unknown placeholders were refused when the file was loaded.
        if let Some(val) = v.value(ph) {
            s = s.replace(ph, &val?);
        }
    }
    Some(s)
}

/// Expands one process's arguments (rules in the module docs).
pub fn expand(args: &[String], v: &Vars) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    let mut prev: Option<&str> = None;
    for a in args {
        let alone = placeholders_in(a).len() == 1 && a.starts_with('{') && a.ends_with('}');
        match expand_arg(a, v) {
            None => {
                if alone && prev.is_some_and(is_literal_flag) {
                    out.pop();
                }
            }
            Some(s) if s.is_empty() => {}
            Some(s) => {
                let attach = alone && a.ends_with("_attach}");
                if attach && prev != Some("--attach") {
                    out.push(format!("--attach={s}"));
                } else {
                    out.push(s);
                }
            }
        }
        prev = Some(a);
    }
    out
}
