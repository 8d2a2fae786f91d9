//! Harness for the integration tests: finds (and if needed builds) the taut
//! binaries, gives each test its own topic prefix, and cleans up the processes
//! it started.

use serde::Deserialize;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;
use std::time::{Duration, Instant};
use taut::msg::PlanPhase;

/// Every executable of the workspace.
pub const BINARIES: &[&str] = &[
    "taut",
    "taut-sim",
    "taut-mocap",
    "taut-planner",
    "taut-controller",
    "taut-tension",
    "taut-driveio",
    "taut-logger",
];

/// The folder of the binaries: the profile folder of the target dir this test runs from.
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_default();
    exe.parent()
        .and_then(|d| d.parent())
        .map(PathBuf::from)
        .unwrap_or_default()
}

/// Makes sure every workspace binary is built and current. `cargo test` builds only
/// the binaries of the packages under test, so the first test to need the process set
/// runs `cargo build --bins` for the same profile once (a no-op when up to date).
pub fn ensure_built() -> Result<PathBuf, String> {
    static BUILT: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    BUILT
        .get_or_init(|| {
            let dir = bin_dir();
            let release = dir.file_name().is_some_and(|n| n == "release");
            let mut cmd = Command::new(env!("CARGO"));
            cmd.args(["build", "--workspace", "--bins", "--quiet"])
                .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
            if release {
                cmd.arg("--release");
            }
            let st = cmd
                .status()
                .map_err(|e| format!("cannot run cargo to build the binaries: {e}"))?;
            if !st.success() {
                return Err(format!("`cargo build --workspace --bins` failed ({st})"));
            }
            for b in BINARIES {
                if !dir.join(b).is_file() {
                    return Err(format!(
                        "binary {} is missing after the build",
                        dir.join(b).display()
                    ));
                }
            }
            Ok(dir)
        })
        .clone()
}

// ---------------------------------------------------------------------------
// Running `taut` from a test: unique prefixes, scratch folders, hang guards.

/// Sends signal `sig` to process `pid` (the tests' one wrapper around kill(2)).
pub fn signal(pid: u32, sig: i32) {
    if let Ok(p) = i32::try_from(pid) {
        // SAFETY: kill(2) on a process id; no memory is involved.
        unsafe { libc::kill(p, sig) };
    }
}

/// A topic prefix no other test (nor another run of this binary) uses:
/// `<tag><pid>x<n>`, at most 32 characters of `[A-Za-z0-9_-]`.
pub fn unique_prefix(tag: &str) -> String {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    let tail = format!("{}x{n}", std::process::id());
    let keep: String = tag
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .take(32usize.saturating_sub(tail.len()))
        .collect();
    format!("{keep}{tail}")
}

/// A fresh folder for one test's logs inside the target dir (beside the
/// binaries, under `test-scratch/`). Removed when the test passes, kept for
/// inspection when it fails.
pub struct Scratch {
    pub dir: PathBuf,
    keep: bool,
}

impl Scratch {
    /// `<target>/<profile>/test-scratch/<name>`, emptied first.
    pub fn new(name: &str) -> Result<Self, String> {
        let dir = bin_dir().join("test-scratch").join(name);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        Ok(Self { dir, keep: false })
    }

    /// Like [`Scratch::new`] but never removed (for runs shared by several tests).
    pub fn kept(name: &str) -> Result<Self, String> {
        let mut s = Self::new(name)?;
        s.keep = true;
        Ok(s)
    }

    /// A path inside the folder.
    pub fn path(&self, file: &str) -> PathBuf {
        self.dir.join(file)
    }

    /// Files in the folder whose name starts with `stem.` and ends with `.log`:
    /// the per-process output files `taut up` creates when it starts a process.
    pub fn process_logs(&self, stem: &str) -> Vec<String> {
        let Ok(rd) = std::fs::read_dir(&self.dir) else {
            return Vec::new();
        };
        let mut v: Vec<String> = rd
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with(&format!("{stem}.")) && n.ends_with(".log"))
            .collect();
        v.sort();
        v
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if !self.keep && !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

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
fn process_log_tails(args: &[String]) -> String {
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

/// Pids of the live processes whose environment carries `TAUT_PREFIX=<prefix>`:
/// every process `taut up` starts for that prefix (the launcher itself is given
/// `--prefix` instead, so it is not counted). Zombies are skipped.
pub fn processes_with_prefix(prefix: &str) -> Vec<u32> {
    let needle = format!("{}={prefix}\0", taut::node::PREFIX_ENV).into_bytes();
    let Ok(rd) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    let mut pids = Vec::new();
    for e in rd.filter_map(|e| e.ok()) {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
            continue;
        };
        let stat = std::fs::read_to_string(e.path().join("stat")).unwrap_or_default();
        let zombie = stat
            .rsplit_once(')')
            .is_some_and(|(_, rest)| rest.trim_start().starts_with('Z'));
        let env = std::fs::read(e.path().join("environ")).unwrap_or_default();
        if !zombie && env.windows(needle.len()).any(|w| w == needle.as_slice()) {
            pids.push(pid);
        }
    }
    pids
}

/// Waits until no process carries the prefix (children get SIGTERM from the
/// parent-death signal and may take a moment), up to `within`; returns the survivors.
pub fn wait_prefix_gone(prefix: &str, within: Duration) -> Vec<u32> {
    let t0 = Instant::now();
    loop {
        let left = processes_with_prefix(prefix);
        if left.is_empty() || t0.elapsed() >= within {
            return left;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

// ---------------------------------------------------------------------------
// Reading a run's MCAP log back, independently of `taut report`.

#[derive(Deserialize)]
struct LoggedHeader {
    seq: u64,
    tick: u64,
}

/// The fields the tests read from any sample (absent ones stay `None`; NaN is `null`).
#[derive(Deserialize)]
struct LoggedSample {
    header: LoggedHeader,
    #[serde(default)]
    position_m: Option<Vec<Option<f64>>>,
    #[serde(default)]
    phase: Option<u32>,
    #[serde(default)]
    n_cables: Option<u32>,
    #[serde(default)]
    tension_n: Option<Vec<Option<f64>>>,
    #[serde(default)]
    status: Option<u32>,
    #[serde(default)]
    controller_id: Option<u64>,
    #[serde(default)]
    name: Option<Vec<u8>>,
}

/// One tension sample: its tick, status and the `n_cables` first entries (NaN for null).
#[derive(Debug, Clone)]
pub struct Tensions {
    pub tick: u64,
    pub status: Option<u32>,
    pub tension_n: Vec<f64>,
}

/// What the tests need from a log, gathered in one pass over the file.
#[derive(Debug, Default)]
pub struct LogScan {
    /// The run's metadata record.
    pub metadata: BTreeMap<String, String>,
    /// Why reading stopped early (unfinished file), if it did.
    pub truncated: Option<String>,
    /// Messages per topic.
    pub counts: BTreeMap<String, u64>,
    /// Reference per tick: (phase, position m); the first one logged for the tick.
    pub refs: BTreeMap<u64, (u32, [f64; 3])>,
    /// Measured pose per tick, m.
    pub poses: BTreeMap<u64, [f64; 3]>,
    /// Simulated true position per tick, m.
    pub truth: BTreeMap<u64, [f64; 3]>,
    /// Every `tension` setpoint.
    pub setpoints: Vec<Tensions>,
    /// Every measured tension on `drive/feedback`.
    pub measured: Vec<Tensions>,
    /// Places where a publisher's `header.seq` did not go up by exactly 1.
    pub seq_breaks: Vec<String>,
    /// Distinct publishers per topic (health: node names; wrench: controller ids).
    pub publishers: BTreeMap<String, BTreeSet<String>>,
    /// Samples whose JSON did not decode.
    pub undecodable: u64,
}

fn position(p: &Option<Vec<Option<f64>>>) -> Option<[f64; 3]> {
    match p.as_deref() {
        Some([Some(x), Some(y), Some(z), ..]) => Some([*x, *y, *z]),
        _ => None,
    }
}

fn tensions(s: &LoggedSample) -> Tensions {
    let n = s.n_cables.unwrap_or(0) as usize;
    let all = s.tension_n.clone().unwrap_or_default();
    Tensions {
        tick: s.header.tick,
        status: s.status,
        tension_n: (0..n)
            .map(|i| all.get(i).copied().flatten().unwrap_or(f64::NAN))
            .collect(),
    }
}

impl LogScan {
    /// Reads the log at `path`.
    pub fn read(path: &Path) -> Result<Self, String> {
        let mut scan = LogScan::default();
        let mut last: HashMap<(String, String), u64> = HashMap::new();
        let info = taut::mcaplog::scan_log(path, |m| {
            *scan.counts.entry(m.topic.to_string()).or_default() += 1;
            let Ok(s) = m.decode::<LoggedSample>() else {
                scan.undecodable += 1;
                return;
            };
            scan.add(m.topic, &s, &mut last);
        })
        .map_err(|e| format!("reading {}: {e}", path.display()))?;
        scan.metadata = info
            .metadata
            .get(taut::mcaplog::RUN_METADATA)
            .cloned()
            .unwrap_or_default();
        scan.truncated = info.truncated;
        Ok(scan)
    }

    fn add(&mut self, topic: &str, s: &LoggedSample, last: &mut HashMap<(String, String), u64>) {
        let publisher = match topic {
            "health" => {
                let n = s.name.clone().unwrap_or_default();
                let end = n.iter().position(|&b| b == 0).unwrap_or(n.len());
                String::from_utf8_lossy(&n[..end]).into_owned()
            }
            t if t.starts_with("wrench/") => s.controller_id.unwrap_or(0).to_string(),
            _ => String::new(),
        };
        self.publishers
            .entry(topic.to_string())
            .or_default()
            .insert(publisher.clone());
        let seq = s.header.seq;
        if let Some(prev) = last.insert((topic.to_string(), publisher.clone()), seq) {
            if seq != prev + 1 {
                self.seq_breaks
                    .push(format!("{topic} [{publisher}]: seq {prev} then {seq}"));
            }
        }
        let tick = s.header.tick;
        match topic {
            "reference" => {
                if let (Some(p), Some(ph)) = (position(&s.position_m), s.phase) {
                    self.refs.entry(tick).or_insert((ph, p));
                }
            }
            "pose" => {
                if let Some(p) = position(&s.position_m) {
                    self.poses.entry(tick).or_insert(p);
                }
            }
            "sim/truth" => {
                if let Some(p) = position(&s.position_m) {
                    self.truth.entry(tick).or_insert(p);
                }
            }
            "tension" => self.setpoints.push(tensions(s)),
            "drive/feedback" => self.measured.push(tensions(s)),
            _ => {}
        }
    }

    /// Ticks whose reference is in `phase`, in order.
    pub fn ticks_in_phase(&self, phase: PlanPhase) -> Vec<u64> {
        self.refs
            .iter()
            .filter(|(_, (ph, _))| *ph == phase as u32)
            .map(|(&k, _)| k)
            .collect()
    }

    /// RMSE per axis (mm) of reference − `actual` over `ticks` (those with both),
    /// summed in tick order; `None` when no tick has both.
    pub fn rmse_mm(&self, ticks: &[u64], actual: &BTreeMap<u64, [f64; 3]>) -> Option<[f64; 3]> {
        let mut se = [0.0f64; 3];
        let mut n = 0usize;
        for k in ticks {
            let (Some((_, d)), Some(x)) = (self.refs.get(k), actual.get(k)) else {
                continue;
            };
            for i in 0..3 {
                let e = d[i] - x[i];
                se[i] += e * e;
            }
            n += 1;
        }
        (n > 0).then(|| se.map(|s| (s / n as f64).sqrt() * 1e3))
    }
}

/// Reads `[x, y, z]` (a `{x, y, z}` object of the summary JSON).
pub fn axes(v: &serde_json::Value) -> Option<[f64; 3]> {
    Some([v["x"].as_f64()?, v["y"].as_f64()?, v["z"].as_f64()?])
}
