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

/// Scheduling policy and real-time priority of a running process's main thread, from
/// `/proc/<pid>/stat` (fields 41 and 40).
pub fn policy(pid: u64) -> Result<(i32, u32), String> {
    stat_policy(&format!("/proc/{pid}/stat"))
}

/// (thread name, policy, priority) of every thread of a running process, from
/// `/proc/<pid>/task/<tid>/{comm,stat}`.
pub fn thread_policies(pid: u64) -> Result<Vec<(String, i32, u32)>, String> {
    let dir = format!("/proc/{pid}/task");
    let rd = std::fs::read_dir(&dir).map_err(|e| format!("{dir}: {e}"))?;
    let mut out = Vec::new();
    for t in rd.flatten() {
        let p = t.path();
        let Ok(comm) = std::fs::read_to_string(p.join("comm")) else {
            continue; // the thread ended meanwhile
        };
        if let Ok((pol, prio)) = stat_policy(&p.join("stat").display().to_string()) {
            out.push((comm.trim().to_string(), pol, prio));
        }
    }
    Ok(out)
}

fn stat_policy(path: &str) -> Result<(i32, u32), String> {
    let stat = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    // Fields after the command name (which may hold spaces) start at field 3.
    let rest = stat.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let num = |n: usize| f.get(n - 3).and_then(|v| v.parse::<u64>().ok());
    match (num(41), num(40)) {
        (Some(p), Some(q)) => Ok((p as i32, q as u32)),
        _ => Err(format!("{path}: no policy in {stat:?}")),
    }
}

/// A loopback port free for TCP and UDP now, chosen below the kernel's ephemeral range
/// (`/proc/sys/net/ipv4/ip_local_port_range`), for a server a test's process set will
/// bind. A port the kernel handed out for `:0` (the usual trick) is in that range, so
/// between the check and the server's bind the kernel may give it to any new client
/// connection (a VRPN link, a probe); below the range only an explicit bind takes it.
/// Spread by the test process's id, and never the same twice in one process.
pub fn free_port() -> Result<u16, String> {
    use std::net::{Ipv4Addr, TcpListener, UdpSocket};
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let low = std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .unwrap_or(32768);
    let base = low.saturating_sub(12_000).max(1024);
    let span = low.saturating_sub(base);
    if span == 0 {
        return Err(format!(
            "the ephemeral port range starts at {low}: no room below it above 1024"
        ));
    }
    let offset = u64::from(std::process::id()) * 7919;
    for _ in 0..200 {
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let port = (base + (offset + n * 37) % span) as u16;
        let tcp = TcpListener::bind((Ipv4Addr::LOCALHOST, port));
        if tcp.is_ok() && UdpSocket::bind((Ipv4Addr::LOCALHOST, port)).is_ok() {
            return Ok(port);
        }
    }
    Err(format!("no free loopback port in {base}..{}", base + span))
}
