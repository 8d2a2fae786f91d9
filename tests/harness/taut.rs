//! Running the `taut` command from a test: captured output, a hang guard, clean-up.

use std::io::Read;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use crate::bins::ensure_built;
use crate::procs::signal;

/// Longest a single `taut` invocation may take before the test kills it. Not a
/// timing assert: only a guard so a hung launcher fails the test instead of the suite.
pub const HANG_GUARD: Duration = Duration::from_secs(120);

/// What one `taut` invocation did.
#[derive(Debug)]
pub struct TautRun {
    pub args: Vec<String>,
    pub status: ExitStatus,
    pub stdout: String,
    pub stderr: String,
}

impl TautRun {
    /// The whole stdout as one JSON value (`--json`).
    pub fn json(&self) -> Result<serde_json::Value, String> {
        serde_json::from_str(&self.stdout).map_err(|e| {
            format!(
                "stdout of `taut {}` is not JSON ({e}):\n{self}",
                self.args.join(" ")
            )
        })
    }
}

impl TautRun {
    /// Whether stdout holds nothing but a refusal: empty, or (with `--json`) the one
    /// JSON value `{"ok": false, ...}`: no summary, no result.
    pub fn printed_only_a_refusal(&self) -> bool {
        let out = self.stdout.trim();
        out.is_empty()
            || serde_json::from_str::<serde_json::Value>(out)
                .is_ok_and(|v| v["ok"] == false && v["error"].is_string())
    }
}

impl std::fmt::Display for TautRun {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "`taut {}`: {}\n--- stdout\n{}\n--- stderr\n{}",
            self.args.join(" "),
            self.status,
            self.stdout,
            self.stderr
        )
    }
}

/// A running `taut`, killed (SIGTERM, so it stops its set in order) if dropped unfinished.
pub struct TautChild {
    args: Vec<String>,
    child: Option<Child>,
}

/// Starts `taut ARGS` in `cwd` with stdout and stderr captured.
pub fn spawn_taut(args: &[String], cwd: &Path) -> Result<TautChild, String> {
    let exe = ensure_built()?.join("taut");
    // Timing belongs in benches: a test's `taut up` never fails on the rate it held on
    // a loaded machine (the summary still says it), unless the test asks.
    let mut args = args.to_vec();
    if args.first().is_some_and(|a| a == "up") && !args.iter().any(|a| a == "--min-on-time") {
        args.extend(["--min-on-time".to_string(), "0".to_string()]);
    }
    let args = &args[..];
    let child = Command::new(&exe)
        .args(args)
        .current_dir(cwd)
        .env_remove(taut::node::PREFIX_ENV)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot start {}: {e}", exe.display()))?;
    Ok(TautChild {
        args: args.to_vec(),
        child: Some(child),
    })
}

impl TautChild {
    /// The pid of the launcher.
    pub fn id(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    /// True while the launcher has not exited.
    pub fn running(&mut self) -> bool {
        self.child
            .as_mut()
            .is_some_and(|c| matches!(c.try_wait(), Ok(None)))
    }

    /// Waits for the end (at most [`HANG_GUARD`]) and collects its output.
    pub fn finish(mut self) -> Result<TautRun, String> {
        let mut child = self.child.take().ok_or("already finished")?;
        // Drain the pipes in threads so a chatty child never blocks on a full pipe.
        let out = child.stdout.take().map(drain);
        let err = child.stderr.take().map(drain);
        let t0 = Instant::now();
        let status = loop {
            match child.try_wait() {
                Ok(Some(st)) => break st,
                Ok(None) if t0.elapsed() < HANG_GUARD => {
                    std::thread::sleep(Duration::from_millis(20))
                }
                Ok(None) => {
                    signal(child.id(), libc::SIGTERM);
                    let _ = child.wait();
                    return Err(format!(
                        "`taut {}` still running after {} s; stopped it. Its processes said:\n{}",
                        self.args.join(" "),
                        HANG_GUARD.as_secs(),
                        process_log_tails(&self.args)
                    ));
                }
                Err(e) => return Err(format!("waiting for taut: {e}")),
            }
        };
        let join = |h: Option<std::thread::JoinHandle<String>>| {
            h.and_then(|h| h.join().ok()).unwrap_or_default()
        };
        Ok(TautRun {
            args: std::mem::take(&mut self.args),
            status,
            stdout: join(out),
            stderr: join(err),
        })
    }
}

/// The last lines of every `<log stem>.<process>.log` of a `taut up` run (for a hang's
/// error message: the next reader sees which process stopped where).
pub fn process_log_tails(args: &[String]) -> String {
    let Some(log) = args
        .iter()
        .position(|a| a == "--log")
        .and_then(|i| args.get(i + 1))
    else {
        return String::new();
    };
    let log = Path::new(log);
    let (Some(dir), Some(stem)) = (log.parent(), log.file_stem().and_then(|s| s.to_str())) else {
        return String::new();
    };
    let mut out = String::new();
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .map(|rd| rd.filter_map(|e| e.ok()).map(|e| e.path()).collect())
        .unwrap_or_default();
    files.sort();
    for f in files {
        let name = f
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default()
            .to_string();
        if name.starts_with(&format!("{stem}.")) && name.ends_with(".log") {
            let text = std::fs::read_to_string(&f).unwrap_or_default();
            let lines: Vec<&str> = text.lines().collect();
            let tail = lines[lines.len().saturating_sub(5)..].join("\n    ");
            out.push_str(&format!("  {name}:\n    {tail}\n"));
        }
    }
    out
}

fn drain(mut r: impl Read + Send + 'static) -> std::thread::JoinHandle<String> {
    std::thread::spawn(move || {
        let mut s = String::new();
        let _ = r.read_to_string(&mut s);
        s
    })
}

impl Drop for TautChild {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            // SIGTERM: it stops its process set in order.
            signal(c.id(), libc::SIGTERM);
            let _ = c.wait();
        }
    }
}

/// Runs `taut ARGS` in `cwd` to the end.
pub fn run_taut(args: &[String], cwd: &Path) -> Result<TautRun, String> {
    spawn_taut(args, cwd)?.finish()
}

/// The arguments of `taut up` for a test: its own prefix and log, JSON summary, no progress.
pub fn up_args(prefix: &str, log: &Path, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = ["up", "--prefix", prefix, "--log"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    v.push(log.display().to_string());
    v.extend(["--json", "--quiet"].iter().map(|s| s.to_string()));
    v.extend(extra.iter().map(|s| s.to_string()));
    v
}
