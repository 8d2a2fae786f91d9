//! A fake TwinCAT PLC runtime: an ADS server over AMS/TCP, on the project's own terms,
//! for the tests, the benchmarks and the simulator (which serves its drives through
//! it). It is not Beckhoff's code and has never been compared byte for byte with a
//! real TwinCAT router; it follows the published AMS/ADS frame layouts that the `ads`
//! client crate also follows.
//!
//! It serves a table of named, typed variables (see [`service`] for the services) and
//! injects faults on request ([`Fault`]): drop the connection, answer late, answer with
//! an ADS error code, refuse a host without a route; a wrong symbol type is
//! [`AdsServer::set_type`].
//!
//! Threads: one accepts connections, one serves each connection; both are control-path
//! helpers ([`taut_rt::control_helper`]): in a process whose loop runs at a real-time
//! policy (the simulator standing in for the PLC), they run at it too. The owner (a test,
//! the simulator's periodic loop) only takes the state's lock for a copy in or out and
//! never blocks on a client; [`AdsServer::wait_write`] is there for a loop that wants
//! to wait for a client's write, with a timeout, and [`AdsServer::write_events`] for a
//! loop that waits on file descriptors (an eventfd, signalled once per request that
//! wrote a variable). [`AdsServer::snapshot`] and [`AdsServer::set_many`] copy several
//! variables out or in under one lock, so a whole sum-write or a whole frame is seen
//! at once, never half of one.

pub mod service;
#[cfg(test)]
mod tests;

use super::plc_type::PlcType;

use service::{Answer, State, AMS_HEADER_LEN};
pub use service::{Fault, ServerStats};
use std::io::{self, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::os::fd::OwnedFd;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, OnceLock};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Largest request frame accepted, bytes; a longer one closes the connection.
pub const MAX_FRAME: usize = 1 << 20;

/// The AMS Net ID the fake PLC answers to unless told otherwise.
pub const DEFAULT_NET_ID: [u8; 6] = [5, 80, 201, 232, 1, 1];
/// The AMS port of the first TwinCAT 3 PLC runtime.
pub const PLC_PORT: u16 = 851;

struct Shared {
    state: Mutex<State>,
    written: Condvar,
    stop: AtomicBool,
    /// Open connections by id, to close them on a fault or at the end.
    conns: Mutex<Vec<(u64, TcpStream)>>,
    /// Signalled (+1) after every request that wrote a variable, once asked for.
    events: OnceLock<OwnedFd>,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic while holding the lock leaves plain data behind: keep serving it.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
    fn conns(&self) -> MutexGuard<'_, Vec<(u64, TcpStream)>> {
        self.conns.lock().unwrap_or_else(|p| p.into_inner())
    }
    /// Tells the owner's loop that variables were written (never blocks: a full
    /// counter is already a wake-up).
    fn signal_written(&self) {
        self.written.notify_all();
        if let Some(fd) = self.events.get() {
            let _ = rustix::io::write(fd, &1u64.to_ne_bytes());
        }
    }
}

/// A running fake ADS server; stops (and closes every connection) when dropped.
pub struct AdsServer {
    shared: Arc<Shared>,
    addr: SocketAddr,
    accept: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for AdsServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AdsServer")
            .field("addr", &self.addr)
            .finish()
    }
}

impl AdsServer {
    /// Starts a server on `bind` (e.g. `127.0.0.1:0` for a free loopback port) that
    /// answers as AMS address `net_id:ams_port`, with no variables yet.
    pub fn start(bind: &str, net_id: [u8; 6], ams_port: u16) -> io::Result<Self> {
        Self::start_with(bind, net_id, ams_port, &[])
    }

    /// [`AdsServer::start`] with the variables `vars` in place before the first client
    /// can connect (a client that connects at once never sees a partial symbol table).
    pub fn start_with(
        bind: &str,
        net_id: [u8; 6],
        ams_port: u16,
        vars: &[(&str, PlcType)],
    ) -> io::Result<Self> {
        let listener = TcpListener::bind(bind)?;
        let addr = listener.local_addr()?;
        let mut state = State::new(net_id, ams_port);
        for (name, ty) in vars {
            state.set_var(name, *ty);
        }
        let shared = Arc::new(Shared {
            state: Mutex::new(state),
            written: Condvar::new(),
            stop: AtomicBool::new(false),
            conns: Mutex::new(Vec::new()),
            events: OnceLock::new(),
        });
        let sh = Arc::clone(&shared);
        let accept = std::thread::Builder::new()
            .name("ads-accept".into())
            .spawn(move || {
                let _rt = taut_rt::control_helper();
                accept_loop(&listener, &sh);
            })?;
        Ok(Self {
            shared,
            addr,
            accept: Some(accept),
        })
    }

    /// Starts a loopback server with the default AMS address and `vars`.
    pub fn loopback(vars: &[(&str, PlcType)]) -> io::Result<Self> {
        Self::start_with("127.0.0.1:0", DEFAULT_NET_ID, PLC_PORT, vars)
    }

    /// The TCP address it listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The drive spec that reaches it: `ads:HOST:PORT/NET.ID:AMS_PORT`.
    pub fn spec(&self) -> String {
        let st = self.shared.lock();
        let net = st.net_id.map(|b| b.to_string()).join(".");
        format!("ads:{}/{}:{}", self.addr, net, st.ams_port)
    }

    /// Adds a variable, or gives an existing one another type (fault injection: a
    /// symbol of the wrong type). Its value becomes zeros.
    pub fn set_type(&self, name: &str, ty: PlcType) {
        self.shared.lock().set_var(name, ty);
    }

    /// The ADS state `ReadState` reports (RUN unless set).
    pub fn set_state(&self, state: super::ams::AdsState) {
        self.shared.lock().ads_state = state as u16;
    }

    /// Injects a fault for the next requests.
    pub fn inject(&self, f: Fault) {
        if f == Fault::DropConnection {
            for (_, c) in self.shared.conns().drain(..) {
                let _ = c.shutdown(Shutdown::Both);
            }
        } else {
            self.shared.lock().faults.push(f);
        }
    }

    /// Removes every pending fault.
    pub fn clear_faults(&self) {
        self.shared.lock().faults.clear();
    }

    /// Counters of what clients did.
    pub fn stats(&self) -> ServerStats {
        self.shared.lock().stats.clone()
    }

    /// How often variable `name` was written.
    pub fn writes_of(&self, name: &str) -> u64 {
        self.shared.lock().var(name).map_or(0, |v| v.writes)
    }

    /// The raw bytes of variable `name`.
    pub fn raw(&self, name: &str) -> Option<Vec<u8>> {
        self.shared.lock().var(name).map(|v| v.data.clone())
    }

    /// Sets the raw bytes of variable `name` (the PLC's own side); false when the name
    /// is unknown or the length differs from the variable's size.
    pub fn set_raw(&self, name: &str, bytes: &[u8]) -> bool {
        let mut st = self.shared.lock();
        match st.var_mut(name) {
            Some(v) if v.data.len() == bytes.len() => {
                v.data.copy_from_slice(bytes);
                true
            }
            _ => false,
        }
    }

    /// Variable `name` as LREALs.
    pub fn f64s(&self, name: &str) -> Option<Vec<f64>> {
        self.raw(name).map(|b| {
            b.chunks_exact(8)
                .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
                .collect()
        })
    }

    /// Sets variable `name` from LREALs.
    pub fn set_f64s(&self, name: &str, v: &[f64]) -> bool {
        let b: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.set_raw(name, &b)
    }

    /// Sets variable `name` from INTs.
    pub fn set_i16s(&self, name: &str, v: &[i16]) -> bool {
        let b: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.set_raw(name, &b)
    }

    /// Variable `name` as a UDINT.
    pub fn u32(&self, name: &str) -> Option<u32> {
        self.raw(name)
            .filter(|b| b.len() == 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    /// Sets a UDINT variable.
    pub fn set_u32(&self, name: &str, v: u32) -> bool {
        self.set_raw(name, &v.to_le_bytes())
    }

    /// Variable `name` as a BOOL.
    pub fn bool(&self, name: &str) -> Option<bool> {
        self.raw(name).filter(|b| b.len() == 1).map(|b| b[0] != 0)
    }

    /// Variable `name` as a ULINT.
    pub fn u64(&self, name: &str) -> Option<u64> {
        self.raw(name)
            .and_then(|b| <[u8; 8]>::try_from(b.as_slice()).ok())
            .map(u64::from_le_bytes)
    }

    /// The raw bytes of every variable of `names` (`None` for an unknown one) and the
    /// write count, all under one lock: one consistent picture, never half a sum-write.
    pub fn snapshot(&self, names: &[&str]) -> (u64, Vec<Option<Vec<u8>>>) {
        let st = self.shared.lock();
        let vals = names
            .iter()
            .map(|n| st.var(n).map(|v| v.data.clone()))
            .collect();
        (st.write_seq, vals)
    }

    /// Sets several variables under one lock (the PLC's side: a client reads all of them
    /// from the same cycle). Returns the names that are unknown or of another size; the
    /// others are set.
    pub fn set_many(&self, vals: &[(&str, &[u8])]) -> Vec<String> {
        let mut st = self.shared.lock();
        let mut bad = Vec::new();
        for (name, bytes) in vals {
            match st.var_mut(name) {
                Some(v) if v.data.len() == bytes.len() => v.data.copy_from_slice(bytes),
                _ => bad.push((*name).to_string()),
            }
        }
        bad
    }

    /// A file descriptor that becomes readable after every request that wrote a
    /// variable (an eventfd: reading it clears it), for a loop that waits on file
    /// descriptors. Each call returns a new descriptor of the same eventfd.
    pub fn write_events(&self) -> io::Result<OwnedFd> {
        use rustix::event::{eventfd, EventfdFlags};
        if self.shared.events.get().is_none() {
            let fd = eventfd(0, EventfdFlags::NONBLOCK | EventfdFlags::CLOEXEC)?;
            // Another thread may have set it first: then that one is used.
            let _ = self.shared.events.set(fd);
        }
        match self.shared.events.get() {
            Some(fd) => fd.try_clone(),
            None => Err(io::Error::other("the write eventfd could not be kept")),
        }
    }

    /// The count of variable writes so far (a sequence number for [`Self::wait_write`]).
    pub fn write_seq(&self) -> u64 {
        self.shared.lock().write_seq
    }

    /// Waits until the variable-write count passes `seen`, at most `timeout`; returns
    /// the count then.
    pub fn wait_write(&self, seen: u64, timeout: Duration) -> u64 {
        let deadline = Instant::now() + timeout;
        let mut st = self.shared.lock();
        while st.write_seq <= seen {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            st = match self.shared.written.wait_timeout(st, left) {
                Ok((g, _)) => g,
                Err(p) => p.into_inner().0,
            };
        }
        st.write_seq
    }
}

impl AdsServer {
    /// Waits, at most `max`, until every client has closed its connection, and says
    /// whether they all did: a PLC outlives the controller it serves, so a client's last
    /// writes at its own exit (`enable := FALSE`) still land when the owner of this
    /// server stops at the same moment (a sim shut down with the set).
    pub fn linger(&self, max: Duration) -> bool {
        let deadline = Instant::now() + max;
        // Checked under the state lock, which the connection threads take before they
        // notify a close: a close between the check and the wait is not missed.
        let mut st = self.shared.lock();
        loop {
            if self.shared.conns().is_empty() {
                return true;
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return false;
            }
            st = match self.shared.written.wait_timeout(st, left) {
                Ok((g, _)) => g,
                Err(p) => p.into_inner().0,
            };
        }
    }
}

impl Drop for AdsServer {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        for (_, c) in self.shared.conns().drain(..) {
            let _ = c.shutdown(Shutdown::Both);
        }
        // Wake the blocking accept.
        let _ = TcpStream::connect_timeout(&self.addr, Duration::from_millis(200));
        if let Some(h) = self.accept.take() {
            let _ = h.join();
        }
    }
}

fn accept_loop(listener: &TcpListener, sh: &Arc<Shared>) {
    for stream in listener.incoming() {
        if sh.stop.load(Ordering::SeqCst) {
            return;
        }
        let Ok(stream) = stream else {
            // An accept that fails at once again (no file descriptors left) must not
            // spin: this thread may run at a real-time priority.
            std::thread::sleep(Duration::from_millis(1));
            continue;
        };
        let (refuse, id) = {
            let mut st = sh.lock();
            st.stats.connections += 1;
            (
                st.faults.contains(&Fault::RefuseRoute),
                st.stats.connections,
            )
        };
        if refuse {
            let _ = stream.shutdown(Shutdown::Both);
            continue;
        }
        let _ = stream.set_nodelay(true);
        if let Ok(c) = stream.try_clone() {
            sh.conns().push((id, c));
        }
        let sh = Arc::clone(sh);
        let _ = std::thread::Builder::new()
            .name("ads-conn".into())
            .spawn(move || {
                let _rt = taut_rt::control_helper();
                serve_connection(stream, &sh);
                sh.conns().retain(|(i, _)| *i != id);
                let _st = sh.lock();
                sh.written.notify_all();
            });
    }
}

/// Reads one AMS/TCP frame; `None` at the end of the stream or on a bad frame.
fn read_frame(s: &mut TcpStream) -> Option<(u16, Vec<u8>)> {
    let mut head = [0u8; 6];
    s.read_exact(&mut head).ok()?;
    let ams_cmd = u16::from_le_bytes([head[0], head[1]]);
    let len = u32::from_le_bytes([head[2], head[3], head[4], head[5]]) as usize;
    if len > MAX_FRAME {
        return None;
    }
    let mut body = vec![0u8; len];
    s.read_exact(&mut body).ok()?;
    Some((ams_cmd, body))
}

fn serve_connection(mut s: TcpStream, sh: &Arc<Shared>) {
    while let Some((ams_cmd, body)) = read_frame(&mut s) {
        if ams_cmd != 0 || body.len() < AMS_HEADER_LEN {
            break; // router commands (port open/close) are not served
        }
        let (answer, seq) = {
            let mut st = sh.lock();
            let before = st.write_seq;
            let a = st.serve(&body);
            (a, (st.write_seq != before).then_some(()))
        };
        if seq.is_some() {
            sh.signal_written();
        }
        match answer {
            Answer::Drop => break,
            Answer::Mute => {
                // Read on, answer nothing, until the client goes.
                while read_frame(&mut s).is_some() {}
                break;
            }
            Answer::Reply { frame, delay } => {
                if !delay.is_zero() {
                    std::thread::sleep(delay);
                }
                if s.write_all(&frame).is_err() {
                    break;
                }
            }
        }
    }
    let _ = s.shutdown(Shutdown::Both);
}
