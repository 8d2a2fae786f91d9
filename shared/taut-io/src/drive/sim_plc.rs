//! The simulator's drives served over ADS: a PLC stand-in around the project's ADS
//! server ([`AdsServer`]), exposing the [`SymbolMap`]'s variables at their types, so
//! driveio's [`super::ads::AdsBackend`] talks to the simulated robot through real ADS
//! bytes on the loopback (the lab's setup, with the simulator standing in for TwinCAT).
//!
//! - **Its PLC task** (a thread, [`PLC_CYCLE`]): `plc_heartbeat` +1 every cycle; the
//!   heartbeat watchdog of the shipped PLC side: taut's `heartbeat` frozen longer than
//!   [`HEARTBEAT_WATCHDOG`] while `enable` is TRUE trips it (status bit 1), latched
//!   until taut writes `enable` FALSE; `status` bit 0 = enabled and not tripped.
//! - **Each sim tick** the sim stage takes [`SimPlc::command`] (the setpoints, their
//!   tick and `enable`, one consistent snapshot) and hands its sensors to
//!   [`SimPlc::publish`] (tensions and cable lengths, one lock).
//! - Unlike the shipped function block, which switches the axes off, the simulated drives
//!   keep applying the last setpoints while `enable` is FALSE (they stand in for a
//!   brake): the sim's behaviour after a stop is the same as on its topics.
//! - Fault injection for tests ([`AdsFault`]): drop every connection, stall (answer late),
//!   answer with an ADS error.

use super::ads_server::{AdsServer, Fault};
use super::plc_type::PlcType;
use super::spec::AdsTarget;
use super::symbols::{Role, SymbolMap};
use std::io;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use taut_core::msg::{DriveCommand, DriveState, Header, SensorFrame, MAX_CABLES};

/// The PLC task's cycle.
pub const PLC_CYCLE: Duration = Duration::from_millis(1);
/// taut's heartbeat frozen this long while enabled trips the simulated PLC's watchdog.
/// Looser than the shipped function block's `tWatchdog` (20 ms) and than driveio's own
/// watchdog (50 periods), so that a stall of a busy machine trips driveio first.
pub const HEARTBEAT_WATCHDOG: Duration = Duration::from_millis(100);
/// How late a stalled answer comes ([`AdsFault::Stall`]): far beyond any tick.
pub const STALL: Duration = Duration::from_millis(500);

/// A fault the simulator's ADS server can be told to show (tests, `taut-sim --ads-fault`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AdsFault {
    /// Close every connection (as a crashed or rebooted PLC runtime would).
    Drop,
    /// Answer the next request [`STALL`] late.
    Stall,
    /// Answer the next request with ADS error 0x0710 (symbol not found).
    Error,
    /// The ADS server dies: every connection closed and every new one refused from
    /// now on (the PLC task runs on, so its watchdog sees taut's heartbeat stop).
    Kill,
}

impl std::str::FromStr for AdsFault {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "drop" => Ok(Self::Drop),
            "stall" => Ok(Self::Stall),
            "error" => Ok(Self::Error),
            "kill" => Ok(Self::Kill),
            _ => Err(format!(
                "unknown ADS fault `{s}`: drop | stall | error | kill"
            )),
        }
    }
}

/// What taut wrote to `enable`, as the PLC saw it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EnableSeen {
    /// `enable` now.
    pub value: bool,
    /// Writes of `enable` so far.
    pub writes: u64,
    /// Whether it was ever TRUE.
    pub ever_true: bool,
    /// The sim tick at which it was first seen falling from TRUE to FALSE
    /// ([`SimPlc::watch_enable`]).
    pub fell_at_tick: Option<u64>,
}

/// The simulator's drives over ADS.
pub struct SimPlc {
    server: Arc<AdsServer>,
    map: SymbolMap,
    n: usize,
    stop: Arc<AtomicBool>,
    task: Option<JoinHandle<()>>,
    ever_true: Arc<AtomicBool>,
    /// The PLC watchdog is tripped now.
    tripped: Arc<AtomicBool>,
    /// Whether [`Self::watch_trip`] has reported a trip.
    trip_told: bool,
    /// `enable` at the last [`Self::watch_enable`], and the first fall seen.
    was_enabled: bool,
    fell_at_tick: Option<u64>,
}

impl std::fmt::Debug for SimPlc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimPlc")
            .field("addr", &self.server.local_addr())
            .field("n", &self.n)
            .finish()
    }
}

fn le_f64s(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn u32_of(b: &Option<Vec<u8>>) -> Option<u32> {
    b.as_ref()
        .and_then(|b| <[u8; 4]>::try_from(b.as_slice()).ok())
        .map(u32::from_le_bytes)
}

fn u64_of(b: &Option<Vec<u8>>) -> Option<u64> {
    b.as_ref()
        .and_then(|b| <[u8; 8]>::try_from(b.as_slice()).ok())
        .map(u64::from_le_bytes)
}

/// What the PLC task tells the sim.
struct Flags {
    ever_true: Arc<AtomicBool>,
    tripped: Arc<AtomicBool>,
}

/// The PLC task's state between cycles.
struct Watch {
    last_hb: Option<u32>,
    since: Instant,
    tripped: bool,
}

/// One PLC cycle: the PLC heartbeat, the watchdog on taut's, the status word.
fn plc_cycle(s: &AdsServer, map: &SymbolMap, w: &mut Watch, flags: &Flags) {
    let names = [
        map.name(Role::Heartbeat),
        map.name(Role::Enable),
        map.name(Role::PlcHeartbeat),
    ];
    let (_, v) = s.snapshot(&names);
    let hb = u32_of(&v[0]);
    let enable = v[1].as_ref().is_some_and(|b| b.first() == Some(&1));
    let plc_hb = u32_of(&v[2]).unwrap_or(0).wrapping_add(1);
    let now = Instant::now();
    if hb != w.last_hb {
        w.last_hb = hb;
        w.since = now;
    }
    if enable {
        flags.ever_true.store(true, Ordering::Relaxed);
        if now.duration_since(w.since) > HEARTBEAT_WATCHDOG {
            w.tripped = true;
        }
    } else {
        w.tripped = false; // taut holds enable FALSE before it re-arms
    }
    flags.tripped.store(w.tripped, Ordering::Relaxed);
    let status = u32::from(enable && !w.tripped) | (u32::from(w.tripped) << 1);
    let _ = s.set_many(&[
        (map.name(Role::PlcHeartbeat), &plc_hb.to_le_bytes()),
        (map.name(Role::Status), &status.to_le_bytes()),
    ]);
}

impl SimPlc {
    /// Serves `map`'s variables for `n` cables at `target` (host, TCP port, AMS Net ID
    /// and port, as driveio's spec names them) and starts the PLC task. The host must
    /// be an address of this machine.
    pub fn serve(target: &AdsTarget, map: &SymbolMap, n: usize) -> io::Result<Self> {
        Self::serve_mistyped(target, map, n, None)
    }

    /// [`SimPlc::serve`], with one symbol given another type (fault injection: a PLC
    /// whose variable is mistyped) from the first connection on.
    pub fn serve_mistyped(
        target: &AdsTarget,
        map: &SymbolMap,
        n: usize,
        mistype: Option<(&str, PlcType)>,
    ) -> io::Result<Self> {
        let n = n.min(MAX_CABLES);
        // The whole table is in place before the server listens: a driveio that
        // connects at once must never find a symbol missing.
        let vars: Vec<(&str, PlcType)> = map
            .roles()
            .map(|r| match mistype {
                Some((sym, ty)) if sym == map.name(r) => (sym, ty),
                _ => (map.name(r), map.expected(r, n)),
            })
            .collect();
        let server = AdsServer::start_with(&target.socket(), target.net_id, target.ams_port, &vars)
            .map_err(|e| {
                io::Error::new(
                    e.kind(),
                    format!("serving ADS at {} ({target}): {e}", target.socket()),
                )
            })?;
        let server = Arc::new(server);
        let stop = Arc::new(AtomicBool::new(false));
        let ever_true = Arc::new(AtomicBool::new(false));
        let tripped = Arc::new(AtomicBool::new(false));
        let (s, m, st) = (Arc::clone(&server), map.clone(), Arc::clone(&stop));
        let flags = Flags {
            ever_true: Arc::clone(&ever_true),
            tripped: Arc::clone(&tripped),
        };
        let task = std::thread::Builder::new()
            .name("sim-plc".into())
            .spawn(move || {
                let _rt = taut_rt::control_helper();
                let mut w = Watch {
                    last_hb: None,
                    since: Instant::now(),
                    tripped: false,
                };
                while !st.load(Ordering::Relaxed) {
                    plc_cycle(&s, &m, &mut w, &flags);
                    std::thread::sleep(PLC_CYCLE);
                }
            })?;
        Ok(Self {
            server,
            map: map.clone(),
            n,
            stop,
            task: Some(task),
            ever_true,
            tripped,
            trip_told: false,
            was_enabled: false,
            fell_at_tick: None,
        })
    }

    /// Keeps serving, at most `max`, until taut's connections have closed (see
    /// [`AdsServer::linger`]); whether they all did.
    pub fn linger(&self, max: std::time::Duration) -> bool {
        self.server.linger(max)
    }

    /// The server itself (tests: stats, types).
    pub fn server(&self) -> &AdsServer {
        &self.server
    }

    /// What taut wrote last, as a drive command: the setpoints, their tick, and the
    /// state `enable` says (Armed or Safe). `None` before taut wrote any setpoint.
    pub fn command(&self) -> Option<DriveCommand> {
        let m = &self.map;
        let names = [
            m.name(Role::Setpoint),
            m.name(Role::Tick),
            m.name(Role::Enable),
        ];
        let (_, v) = self.server.snapshot(&names);
        if self.server.writes_of(names[0]) == 0 {
            return None;
        }
        let sp = v[0].as_ref()?;
        let mut c = DriveCommand {
            header: Header {
                tick: u64_of(&v[1]).unwrap_or(0),
                ..Header::default()
            },
            n_cables: self.n as u32,
            ..DriveCommand::default()
        };
        for (t, b) in c.tension_n.iter_mut().zip(sp.chunks_exact(8)) {
            *t = f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]);
        }
        let enabled = v[2].as_ref().is_some_and(|b| b.first() == Some(&1));
        c.state = if enabled {
            DriveState::Armed
        } else {
            DriveState::Safe
        } as u32;
        Some(c)
    }

    /// Publishes a sensor frame to the PLC variables (one lock: a sum-read sees one frame).
    pub fn publish(&self, s: &SensorFrame) {
        let n = self.n;
        let t = le_f64s(&s.tension_n[..n]);
        let l = le_f64s(&s.cable_length_m[..n]);
        let _ = self.server.set_many(&[
            (self.map.name(Role::Tension), &t),
            (self.map.name(Role::CableLength), &l),
        ]);
    }

    /// Injects `f` for the next requests.
    pub fn inject(&self, f: AdsFault) {
        self.server.inject(match f {
            AdsFault::Drop => Fault::DropConnection,
            AdsFault::Stall => Fault::Delay {
                by: STALL,
                count: 1,
            },
            AdsFault::Error => Fault::AdsError {
                code: 0x710,
                count: 1,
                symbol: None,
            },
            AdsFault::Kill => {
                self.server.inject(Fault::RefuseRoute);
                Fault::DropConnection
            }
        });
    }

    /// Looks at `enable` at sim tick `tick`; returns the tick when this is its first
    /// fall from TRUE to FALSE.
    pub fn watch_enable(&mut self, tick: u64) -> Option<u64> {
        let now = self
            .server
            .bool(self.map.name(Role::Enable))
            .unwrap_or(false);
        let fell = self.was_enabled && !now && self.fell_at_tick.is_none();
        self.was_enabled = now;
        if fell {
            self.fell_at_tick = Some(tick);
        }
        fell.then_some(tick)
    }

    /// Whether the PLC watchdog tripped (taut's heartbeat stopped while `enable` was
    /// TRUE): true the first time it is seen tripped.
    pub fn watch_trip(&mut self) -> bool {
        let now = self.tripped.load(Ordering::Relaxed);
        let first = now && !self.trip_told;
        self.trip_told |= now;
        first
    }

    /// `enable` as taut left it.
    pub fn enable_seen(&self) -> EnableSeen {
        let name = self.map.name(Role::Enable);
        EnableSeen {
            value: self.server.bool(name).unwrap_or(false),
            writes: self.server.writes_of(name),
            ever_true: self.ever_true.load(Ordering::Relaxed),
            fell_at_tick: self.fell_at_tick,
        }
    }
}

impl Drop for SimPlc {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.task.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drive::ads::AdsBackend;
    use crate::drive::spec::DriveSpec;
    use crate::drive::DriveBackend;
    use taut_domain::robot::Robot;

    fn target() -> AdsTarget {
        // TCP port 0: a free one; the spec is then read back from the server.
        AdsTarget {
            host: "127.0.0.1".into(),
            tcp_port: 0,
            net_id: [5, 80, 201, 232, 1, 1],
            ams_port: 851,
        }
    }

    fn spec_of(p: &SimPlc) -> AdsTarget {
        match p.server().spec().parse::<DriveSpec>() {
            Ok(DriveSpec::Ads(t)) => t,
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn driveio_s_backend_reads_the_sims_sensors_and_the_sim_takes_its_setpoints_and_tick() {
        let robot = Robot::lab_default().unwrap_or_else(|e| panic!("{e}"));
        let map = SymbolMap::default();
        let plc = SimPlc::serve(&target(), &map, 6).unwrap_or_else(|e| panic!("{e}"));
        let mut s = SensorFrame {
            n_cables: 6,
            ..SensorFrame::default()
        };
        s.tension_n[..6].copy_from_slice(&[9.0, 9.5, 10.0, 10.5, 11.0, 11.5]);
        s.cable_length_m[..6].fill(0.75);
        plc.publish(&s);
        assert_eq!(plc.command(), None, "nothing written yet");
        let mut b =
            AdsBackend::connect(&spec_of(&plc), &map, &robot).unwrap_or_else(|e| panic!("{e}"));
        let f = b.feedback().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            f.map(|f| f.tension_n[..6].to_vec()),
            Some(s.tension_n[..6].to_vec())
        );
        let mut c = DriveCommand {
            n_cables: 6,
            state: DriveState::Armed as u32,
            ..DriveCommand::default()
        };
        c.header.tick = 42;
        c.tension_n[..6].fill(12.5);
        b.command(&c).unwrap_or_else(|e| panic!("{e}"));
        let got = plc.command().unwrap_or_else(|| panic!("no command"));
        assert_eq!(got.header.tick, 42);
        assert_eq!(got.tension_n[..6], [12.5; 6]);
        assert_eq!(got.state(), Ok(DriveState::Armed));
        // The PLC task beats; enabled and not tripped.
        std::thread::sleep(PLC_CYCLE * 5);
        let st = plc.server().u32(map.name(Role::Status));
        assert_eq!(st.map(|s| s & 1), Some(1), "enabled: {st:?}");
        drop(b);
        let e = plc.enable_seen();
        assert!(!e.value && e.ever_true, "{e:?}");
    }

    #[test]
    fn a_frozen_heartbeat_while_enabled_trips_the_plc_watchdog_until_enable_goes_false() {
        let robot = Robot::lab_default().unwrap_or_else(|e| panic!("{e}"));
        let map = SymbolMap::default();
        let plc = SimPlc::serve(&target(), &map, 6).unwrap_or_else(|e| panic!("{e}"));
        let mut b =
            AdsBackend::connect(&spec_of(&plc), &map, &robot).unwrap_or_else(|e| panic!("{e}"));
        let mut c = DriveCommand {
            n_cables: 6,
            state: DriveState::Armed as u32,
            ..DriveCommand::default()
        };
        c.tension_n[..6].fill(10.0);
        b.command(&c).unwrap_or_else(|e| panic!("{e}"));
        std::thread::sleep(HEARTBEAT_WATCHDOG * 4);
        let status = |p: &SimPlc| p.server().u32(map.name(Role::Status)).unwrap_or(0);
        assert_eq!(status(&plc), 2, "tripped, not enabled");
        b.disable().unwrap_or_else(|e| panic!("{e}"));
        std::thread::sleep(PLC_CYCLE * 10);
        assert_eq!(status(&plc), 0, "the trip clears with enable FALSE");
    }
}
