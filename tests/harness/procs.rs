//! Processes: signals, prefixes, the heavy-run lock, and single services started by hand.

use std::process::{Child, Command};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use crate::bins::ensure_built;

/// Sends signal `sig` to process `pid` (the tests' one wrapper around kill(2)).
pub fn signal(pid: u32, sig: i32) {
    let pid = i32::try_from(pid)
        .ok()
        .and_then(rustix::process::Pid::from_raw);
    if let (Some(pid), Some(sig)) = (pid, rustix::process::Signal::from_named_raw(sig)) {
        let _ = rustix::process::kill_process(pid, sig);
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

/// Held while a test runs process sets, so at most one such test runs at a time in a
/// test binary: two 1 kHz sets on a 2-core machine starve each other, and a logger
/// starved long enough overflows even its 2048-sample buffers
/// ([`taut::topics::MAX_BUFFER`]). Cheap tests (refused at start) do not take it.
pub fn heavy() -> MutexGuard<'static, ()> {
    static HEAVY: Mutex<()> = Mutex::new(());
    HEAVY.lock().unwrap_or_else(|e| e.into_inner())
}

/// True while a process with this id exists (a zombie counts as gone).
pub fn alive(pid: u32) -> bool {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // Field 3 is the state; `Z` = zombie, `X` = dead.
    let state = stat
        .rsplit(')')
        .next()
        .and_then(|s| s.split_whitespace().next());
    matches!(state, Some(s) if s != "Z" && s != "X")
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
        let env = std::fs::read(e.path().join("environ")).unwrap_or_default();
        if alive(pid) && env.windows(needle.len()).any(|w| w == needle.as_slice()) {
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

/// Single services started by hand on one prefix (no launcher), stopped with SIGTERM
/// and reaped when dropped.
pub struct ProcessSet {
    prefix: String,
    children: Vec<(String, Child)>,
}

impl ProcessSet {
    /// An empty set on `prefix`.
    pub fn new(prefix: &str) -> Self {
        Self {
            prefix: prefix.to_string(),
            children: Vec::new(),
        }
    }

    /// Starts `taut-<name> ARGS` with the set's prefix in its environment.
    pub fn start(&mut self, name: &str, args: &[&str]) -> Result<(), String> {
        let path = ensure_built()?.join(format!("taut-{name}"));
        let child = Command::new(&path)
            .args(args)
            .env(taut::node::PREFIX_ENV, &self.prefix)
            .spawn()
            .map_err(|e| format!("cannot start {}: {e}", path.display()))?;
        self.children.push((name.to_string(), child));
        Ok(())
    }

    /// True once the service `name` has exited.
    pub fn exited(&mut self, name: &str) -> bool {
        self.children
            .iter_mut()
            .find(|(n, _)| n == name)
            .is_some_and(|(_, c)| matches!(c.try_wait(), Ok(Some(_))))
    }
}

impl Drop for ProcessSet {
    fn drop(&mut self) {
        for (_, c) in &mut self.children {
            signal(c.id(), libc::SIGTERM);
        }
        for (_, c) in &mut self.children {
            let _ = c.wait();
        }
    }
}
