//! Starts, watches, restarts and stops the processes of a launch file.
//!
//! - Each child runs in its own process group, so a Ctrl-C at the terminal
//!   reaches only `taut`, which then stops the set in order (FAULTS 7).
//! - Each child gets `PR_SET_PDEATHSIG = SIGTERM`: if `taut` itself is killed
//!   (even `kill -9`), every child is told to stop, so no orphan keeps
//!   commanding motion (FAULTS 4).
//! - stdout/stderr of each child go to `<run>.<name>.log` beside the MCAP file;
//!   when a child fails, the tail of that file is shown.
//! - Restarts follow the process's policy with exponential backoff and a
//!   budget per window; past the budget the process is given up (FAULTS 6).

use crate::launchfile::{ProcessSpec, RestartPolicy};
use anyhow::{bail, Context, Result};
use std::fs::File;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// One supervised process.
pub struct Proc {
    pub spec: ProcessSpec,
    pub args: Vec<String>,
    pub exe: PathBuf,
    pub log: PathBuf,
    child: Option<Child>,
    restarts: Vec<Instant>,
    next_start: Option<Instant>,
    /// Given up on: exited and will not be restarted.
    pub gone: Option<String>,
}

/// What changed in one [`Supervisor::poll`].
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// The process exited; it will be restarted after the backoff.
    Exited {
        name: String,
        status: String,
        restart_in_s: f64,
    },
    /// The process was restarted.
    Restarted { name: String, count: usize },
    /// The process exited and will not come back.
    Gone {
        name: String,
        status: String,
        critical: bool,
    },
}

pub struct Supervisor {
    pub procs: Vec<Proc>,
    prefix: String,
}

/// Finds an executable: beside the running `taut` first, then on PATH.
pub fn find_binary(name: &str) -> Result<PathBuf> {
    let p = Path::new(name);
    if p.components().count() > 1 {
        if p.is_file() {
            return Ok(p.to_path_buf());
        }
        bail!("binary `{name}` does not exist");
    }
    let mut searched = Vec::new();
    if let Some(dir) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf))
    {
        let c = dir.join(name);
        if c.is_file() {
            return Ok(c);
        }
        searched.push(dir.display().to_string());
    }
    if let Some(path) = std::env::var_os("PATH") {
        for dir in std::env::split_paths(&path) {
            let c = dir.join(name);
            if c.is_file() {
                return Ok(c);
            }
        }
        searched.push("$PATH".into());
    }
    bail!(
        "binary `{name}` not found (searched {}); build it with `cargo build --release --workspace`",
        searched.join(", ")
    )
}

fn describe(s: ExitStatus) -> String {
    match (s.code(), s.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(sig)) => format!("killed by signal {sig}"),
        _ => "unknown status".into(),
    }
}

/// The last `n` lines of a file, for error messages.
pub fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..].join("\n")
}

impl Supervisor {
    /// Resolves every binary first, so a missing one fails before anything starts.
    pub fn new(
        specs: Vec<(ProcessSpec, Vec<String>)>,
        log_stem: &Path,
        prefix: &str,
    ) -> Result<Self> {
        let mut procs = Vec::new();
        for (spec, args) in specs {
            let exe =
                find_binary(&spec.binary).with_context(|| format!("process `{}`", spec.name))?;
            let log = PathBuf::from(format!("{}.{}.log", log_stem.display(), spec.name));
            procs.push(Proc {
                spec,
                args,
                exe,
                log,
                child: None,
                restarts: Vec::new(),
                next_start: None,
                gone: None,
            });
        }
        Ok(Self {
            procs,
            prefix: prefix.to_string(),
        })
    }

    fn spawn(&self, p: &Proc, extra: &[&str]) -> Result<Child> {
        let out = File::options()
            .create(true)
            .append(true)
            .open(&p.log)
            .with_context(|| format!("{}", p.log.display()))?;
        let err = out.try_clone()?;
        let mut cmd = Command::new(&p.exe);
        cmd.args(&p.args)
            .args(extra)
            .envs(&p.spec.env)
            .env(taut::node::PREFIX_ENV, &self.prefix)
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .process_group(0);
        // SAFETY: prctl is async-signal-safe and touches no memory of the parent; it
        // only asks the kernel to send SIGTERM to the child when `taut` dies.
        #[allow(unsafe_code)]
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                Ok(())
            });
        }
        cmd.spawn()
            .with_context(|| format!("cannot start `{}` ({})", p.spec.name, p.exe.display()))
    }

    /// Starts the process at `i`.
    pub fn start(&mut self, i: usize) -> Result<()> {
        let child = self.spawn(&self.procs[i], &[])?;
        self.procs[i].child = Some(child);
        Ok(())
    }

    /// Reaps exits and performs due restarts (with the process's `restart_args`:
    /// a restarted controller comes back in standby, never in control).
    pub fn poll(&mut self) -> Vec<Event> {
        let mut events = Vec::new();
        let now = Instant::now();
        for i in 0..self.procs.len() {
            let exited = match self.procs[i].child.as_mut().map(|c| c.try_wait()) {
                Some(Ok(Some(st))) => Some(st),
                _ => None,
            };
            if let Some(st) = exited {
                self.procs[i].child = None;
                events.push(self.on_exit(i, st, now));
            }
            let due = self.procs[i].next_start.is_some_and(|t| now >= t);
            if due {
                self.procs[i].next_start = None;
                let extra: Vec<&str> = self.procs[i]
                    .spec
                    .restart_args
                    .iter()
                    .map(String::as_str)
                    .collect();
                match self.spawn(&self.procs[i], &extra) {
                    Ok(c) => {
                        self.procs[i].child = Some(c);
                        self.procs[i].restarts.push(now);
                        let count = self.procs[i].restarts.len();
                        events.push(Event::Restarted {
                            name: self.procs[i].spec.name.clone(),
                            count,
                        });
                    }
                    Err(e) => {
                        let p = &mut self.procs[i];
                        p.gone = Some(format!("{e:#}"));
                        events.push(Event::Gone {
                            name: p.spec.name.clone(),
                            status: format!("{e:#}"),
                            critical: p.spec.critical,
                        });
                    }
                }
            }
        }
        events
    }

    fn on_exit(&mut self, i: usize, st: ExitStatus, now: Instant) -> Event {
        let p = &mut self.procs[i];
        let status = describe(st);
        let wants = match p.spec.restart {
            RestartPolicy::Never => false,
            RestartPolicy::OnFailure => !st.success(),
            RestartPolicy::Always => true,
        };
        let window = Duration::from_secs_f64(p.spec.restart_window_s);
        p.restarts.retain(|t| now.duration_since(*t) <= window);
        let n = p.restarts.len() as u32;
        if wants && n < p.spec.max_restarts {
            let delay = p.spec.backoff_s * 2f64.powi(n as i32);
            p.next_start = Some(now + Duration::from_secs_f64(delay));
            return Event::Exited {
                name: p.spec.name.clone(),
                status,
                restart_in_s: delay,
            };
        }
        let why = if wants {
            format!(
                "{status}; restart budget of {} in {:.0} s used up",
                p.spec.max_restarts, p.spec.restart_window_s
            )
        } else {
            status
        };
        p.gone = Some(why.clone());
        Event::Gone {
            name: p.spec.name.clone(),
            status: why,
            critical: p.spec.critical,
        }
    }

    /// Stops every process in reverse start order: SIGTERM, then SIGKILL after
    /// `grace`. Returns (name, how it ended) for each process that was running.
    pub fn stop_all(&mut self, grace: Duration) -> Vec<(String, String)> {
        let mut ended = Vec::new();
        for i in (0..self.procs.len()).rev() {
            self.procs[i].next_start = None;
            let Some(mut child) = self.procs[i].child.take() else {
                continue;
            };
            let name = self.procs[i].spec.name.clone();
            signal(child.id(), libc::SIGTERM);
            let t0 = Instant::now();
            let how = loop {
                match child.try_wait() {
                    Ok(Some(st)) => break describe(st),
                    Ok(None) if t0.elapsed() < grace => {
                        std::thread::sleep(Duration::from_millis(10))
                    }
                    _ => {
                        let _ = child.kill();
                        let _ = child.wait();
                        break format!("ignored SIGTERM for {:.1} s; killed", grace.as_secs_f64());
                    }
                }
            };
            ended.push((name, how));
        }
        ended
    }
}

/// Sends a signal to a process id.
pub fn signal(pid: u32, sig: i32) {
    if let Ok(p) = i32::try_from(pid) {
        // SAFETY: kill(2) with a pid we spawned; no memory is involved.
        #[allow(unsafe_code)]
        unsafe {
            libc::kill(p, sig);
        }
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        for p in &mut self.procs {
            if let Some(mut c) = p.child.take() {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }
}
