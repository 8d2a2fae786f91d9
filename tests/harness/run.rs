//! The shape every fault test shares: start `taut up` on its own prefix and log, act on
//! the running set, wait for the end, read the log; clean-up is automatic.

use std::path::{Path, PathBuf};

use serde_json::Value;
use taut::runlog::RunLog;

use crate::files::Scratch;
use crate::observe::Observer;
use crate::procs::{heavy, signal, unique_prefix};
use crate::taut_cmd::{spawn_taut, up_args, TautRun};

/// A `taut up` run in progress, as the test's action sees it.
pub struct Live<'a> {
    /// The run's topic prefix.
    pub prefix: &'a str,
    /// Its scratch folder (the log and the per-process output files are there).
    pub dir: &'a Path,
    /// The launcher's pid.
    pub launcher: u32,
    /// Heartbeats of the set, through our own node on the prefix.
    pub obs: Observer,
}

/// How a run ended. Its scratch folder goes when the test passes, and stays when it fails.
pub struct Ended {
    /// Exit status and output of `taut up`.
    pub run: TautRun,
    /// The `--json` summary (Null when none was printed).
    pub json: Value,
    /// The run's log, read back (`None` when no log file was written).
    pub log: Option<RunLog>,
    /// Where the log was written.
    pub log_path: PathBuf,
    /// The run's prefix.
    pub prefix: String,
    /// The scratch folder.
    pub dir: Scratch,
}

impl Ended {
    /// The run's log, or an error saying there is none.
    pub fn log(&self) -> Result<&RunLog, String> {
        self.log
            .as_ref()
            .ok_or_else(|| format!("no log at {}:\n{}", self.log_path.display(), self.run))
    }

    /// The `failures` list of the JSON summary.
    pub fn failures(&self) -> Vec<String> {
        self.json["failures"]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|v| v.as_str().map(String::from))
                    .collect()
            })
            .unwrap_or_default()
    }

    /// Fails (with the whole output) unless `taut up` exited non-zero because `node`
    /// latched a fault first whose description contains `reason` (FAULTS 21).
    pub fn faulted(&self, node: &str, reason: &str) -> Result<&Self, String> {
        let first = self.failures().into_iter().next().unwrap_or_default();
        let named = first.contains(&format!("`{node}` latched a fault")) && first.contains(reason);
        match (self.run.status.success(), named) {
            (false, true) => Ok(self),
            _ => Err(format!(
                "expected `{node}` to latch \"{reason}\" first and the run to fail; first failure {first:?}:\n{}",
                self.run
            )),
        }
    }

    /// Fails (with the whole output) unless `taut up` exited 0.
    pub fn succeeded(&self) -> Result<&Self, String> {
        match self.run.status.success() {
            true => Ok(self),
            false => Err(format!("taut up failed:\n{}", self.run)),
        }
    }
}

/// Runs `taut up --prefix P --log DIR/run.mcap --json --quiet ARGS` on a fresh prefix,
/// calls `during` while it runs, waits for its end and reads its log. Takes [`heavy`]:
/// one process set at a time.
pub fn run_to_end(
    tag: &str,
    args: &[&str],
    during: impl FnOnce(&mut Live) -> Result<(), String>,
) -> Result<Ended, String> {
    run_on_prefix(&unique_prefix(tag), tag, args, during)
}

/// [`run_to_end`] on a given prefix (a second run on the prefix of an earlier one).
pub fn run_on_prefix(
    prefix: &str,
    tag: &str,
    args: &[&str],
    during: impl FnOnce(&mut Live) -> Result<(), String>,
) -> Result<Ended, String> {
    let _heavy = heavy();
    let dir = Scratch::new(&format!("run-{tag}"))?;
    let log_path = dir.path("run.mcap");
    let child = spawn_taut(&up_args(prefix, &log_path, args), &dir.dir)?;
    let launcher = child.id().unwrap_or(0);
    let acted = Observer::open(prefix).and_then(|obs| {
        let mut live = Live {
            prefix,
            dir: &dir.dir,
            launcher,
            obs,
        };
        during(&mut live)
    });
    if let Err(e) = acted {
        // Stop the run in order and show what it said.
        signal(launcher, libc::SIGTERM);
        let said = child.finish().map(|r| r.to_string()).unwrap_or_else(|e| e);
        return Err(format!("{e}\n{said}"));
    }
    let run = child.finish()?;
    let json = serde_json::from_str(&run.stdout).unwrap_or(Value::Null);
    let log = match log_path.exists() {
        true => Some(RunLog::read(&log_path).map_err(|e| format!("{e}\n{run}"))?),
        false => None,
    };
    Ok(Ended {
        run,
        json,
        log,
        log_path,
        prefix: prefix.to_string(),
        dir,
    })
}
