//! The launcher during a run: what it knows of the set (beats, ticks, latched faults,
//! the reference, the controllers and a swap in progress), the commands it schedules
//! at a tick, and one wake of its loop ([`Run::step`]), which hands every request to
//! its verb's server and every child event to the supervisor's handling.

use super::ports::{Ports, LAUNCHER};
use super::reactor::{Interrupt, Reactor};
use super::state::{lead_rate, Latched, TickClock};
use super::supervisor::{Event, Supervisor};
use crate::swap::server::{Job, SwapSettings};
use crate::swap::successor::Ctl;
use anyhow::Result;
use std::collections::{BTreeMap, BTreeSet};
use std::io::IsTerminal;
use std::time::{Duration, Instant};
use taut::msg::{Command, FaultKind, Health, NodeState, PlanPhase, Slot, SystemCommand, NO_SLOT};
use taut::request::Incoming;
use taut::timing;
use taut::timing::now_ns;

/// What the run must know of the plan.
#[derive(Debug, Clone)]
pub struct RunSettings {
    pub rate_hz: f64,
    /// The pre-check's workspace condition (`run.workspace_margin_n`), for `taut go`.
    pub workspace: taut::trajectory::CheckSettings,
    /// `run.min_on_time`: the least share of ticks on time (see [`RateHeld`]).
    pub min_on_time: f64,
    pub lockstep: bool,
    pub duration: Option<Duration>,
    pub ready_timeout: Duration,
    pub traj_duration_s: f64,
    /// (process name, node name) of the processes to wait for before arming.
    pub wait_for: Vec<(String, String)>,
    /// The node whose ticks count the control ticks (the driveio role).
    pub driveio: String,
    /// The longest the ordered stop may take, s (told to `taut stop`).
    pub stop_bound_s: f64,
    pub progress: bool,
    /// What a hot-swap needs of the run.
    pub swap: SwapSettings,
    /// `taut up --idle`: arms and holds; the run ends only on `taut stop`, Ctrl-C or
    /// `--duration`, and a latched fault waits for `taut arm` instead of ending it.
    pub idle: bool,
    /// The trajectory the planner starts with.
    pub trajectory: String,
    /// The address each live view was asked to listen on, by process name.
    pub views: BTreeMap<String, std::net::SocketAddr>,
}

/// The Arm as sent.
#[derive(Debug, Clone)]
pub struct Armed {
    pub at_tick: u64,
    pub sent: Instant,
    pub sent_ns: u64,
    /// Ticks of each node when the Arm was sent.
    pub(crate) node_ticks: BTreeMap<String, u64>,
    /// driveio's ticks when the sim reached the Arm tick; then whether it ticked since.
    pub(crate) reached: Option<u64>,
    pub(crate) ticked: bool,
    /// The first camera tick at or after the Arm tick and the newest, with their
    /// measurement times, ns: the rate the run held ([`RateHeld`]).
    pub(crate) first_frame: Option<(u64, u64)>,
    pub(crate) last_frame: Option<(u64, u64)>,
}

/// What one wake brought that the phase must react to.
#[derive(Debug)]
pub enum Note {
    Interrupt,
    StopRequest,
    Fault,
    Child(Event),
}

/// The launcher during a run.
pub struct Run<'a, 'w, 's> {
    pub(crate) s: &'a RunSettings,
    pub(crate) ports: &'a Ports,
    pub(super) reactor: &'a Reactor<'w, 's>,
    pub(super) interrupt: &'a Interrupt,
    pub(super) interrupts_seen: usize,
    pub(super) epoch: u64,
    pub(crate) clock: TickClock,
    pub(crate) beats: BTreeMap<String, Health>,
    pub(crate) armed: Option<Armed>,
    /// The first latched fault: it decides the run's end and exit status.
    pub fault: Option<Latched>,
    /// Every latched fault seen, in order.
    pub faults: Vec<Latched>,
    pub(super) seen: BTreeSet<(String, u32, u64)>,
    pub(crate) phase: Option<PlanPhase>,
    pub(crate) t_traj_s: f64,
    pub(crate) at_rest: bool,
    pub(crate) seen_running: bool,
    /// `taut stop` requests, answered `Done` at the very end.
    pub stop_clients: Vec<Incoming>,
    pub(super) last_progress: (u64, Instant),
    pub(super) tty: bool,
    /// The tick the ordered stop was scheduled at.
    pub stop_tick: u64,
    /// The ordered stop has begun: a fault latched from now on does not decide the run.
    pub(crate) stopping: bool,
    /// The controller slot that drives (every command carries it).
    pub active_slot: Slot,
    /// The controller process of each slot.
    pub(crate) ctl: [Option<Ctl>; 2],
    /// The swap in progress.
    pub(crate) swap: Option<Job>,
    /// Swaps started so far (names the new controllers).
    pub(crate) swaps: u32,
    /// `taut arm`, `taut go`, `taut hold`.
    pub op: crate::operate::server::Operate,
    /// Where the live views listen, as printed.
    pub views: super::view::ViewAddresses,
}

impl<'a, 'w, 's> Run<'a, 'w, 's> {
    pub fn new(
        s: &'a RunSettings,
        ports: &'a Ports,
        reactor: &'a Reactor<'w, 's>,
        interrupt: &'a Interrupt,
    ) -> Self {
        Self {
            s,
            ports,
            reactor,
            interrupt,
            interrupts_seen: 0,
            epoch: 0,
            clock: TickClock::default(),
            beats: BTreeMap::new(),
            armed: None,
            fault: None,
            faults: Vec::new(),
            seen: BTreeSet::new(),
            phase: None,
            t_traj_s: 0.0,
            at_rest: false,
            seen_running: false,
            stop_clients: Vec::new(),
            last_progress: (0, Instant::now()),
            tty: std::io::stderr().is_terminal(),
            stop_tick: 0,
            stopping: false,
            active_slot: Slot::A,
            ctl: [None, None],
            swap: None,
            swaps: 0,
            op: crate::operate::server::Operate::new(&s.trajectory, s.traj_duration_s),
            views: super::view::ViewAddresses::new(s.views.clone()),
        }
    }

    /// Learns the controllers of the set as the supervisor started them.
    pub fn learn_controllers(&mut self, sup: &Supervisor) {
        self.ctl = crate::swap::successor::controllers(sup);
    }

    /// Monotonic ns of the Arm, if sent.
    pub fn arm_ns(&self) -> Option<u64> {
        self.armed.as_ref().map(|a| a.sent_ns)
    }

    /// Broadcasts `c` on `system/command`. Each is scheduled `at_tick` = the newest
    /// tick + [`timing::command_lead_ticks`] of the rate ticks come at, so every
    /// process applies it at the same tick; a relayed Fault and Shutdown take effect at
    /// once (0). The newest tick counts the one that may be in flight: the camera may
    /// have published the tick after the newest one read here, and the planner makes
    /// the reference of tick k + 1 from the pose of tick k, so it must have the command
    /// before that in-flight tick reaches it. Returns the tick.
    pub fn send(&mut self, c: Command) -> Result<u64> {
        let at_tick = match c {
            Command::Fault | Command::Shutdown => 0,
            _ => self.command_tick()?,
        };
        self.epoch += 1;
        self.ports.command.publish(SystemCommand {
            command: c.wire(),
            active_slot: self.active_slot.wire(),
            epoch: self.epoch,
            at_tick,
            ..Default::default()
        })?;
        Ok(at_tick)
    }

    /// The tick a command sent now is scheduled at (see [`Run::send`]).
    pub(crate) fn command_tick(&mut self) -> Result<u64> {
        self.read_camera()?;
        let rate = lead_rate(
            self.armed.is_some(),
            self.s.lockstep,
            self.s.rate_hz,
            self.clock.rate_hz(),
        );
        Ok(self.clock.newest() + 1 + timing::command_lead_ticks(rate))
    }

    fn read_camera(&mut self) -> Result<()> {
        while let Some(f) = self.ports.camera.receive()? {
            self.clock.observe(f.header.tick, f.header.t_meas_ns);
            self.op.see_frame(&f);
            if let Some(a) = self.armed.as_mut().filter(|a| f.header.tick >= a.at_tick) {
                let k = (f.header.tick, f.header.t_meas_ns);
                a.first_frame.get_or_insert(k);
                a.last_frame = Some(k);
            }
        }
        Ok(())
    }

    /// One wait (at most `timeout`) and everything it brought.
    pub(crate) fn step(&mut self, sup: &mut Supervisor, timeout: Duration) -> Result<Vec<Note>> {
        let w = self.reactor.wait(timeout)?;
        let mut notes = Vec::new();
        if w.interrupt {
            let n = self.interrupt.count();
            if n > self.interrupts_seen {
                self.interrupts_seen = n;
                notes.push(Note::Interrupt);
            }
        }
        if w.children || sup.next_restart().is_some_and(|t| t <= Instant::now()) {
            for ev in sup.poll() {
                if let Some(ev) = self.swap_child(sup, ev)? {
                    notes.push(Note::Child(ev));
                }
            }
        }
        let mut beats = false;
        while let Some(h) = self.ports.health.receive()? {
            beats = true;
            let name = h.name_str();
            if name == LAUNCHER {
                continue;
            }
            if let Some(l) = Latched::from_beat(&h, self.clock.newest()) {
                if self.note_fault(l) {
                    notes.push(Note::Fault);
                }
            }
            self.beats.insert(name, h);
        }
        if beats {
            // A process that (re)started since the last command gets the newest one, its
            // history (`system/command` keeps one): a restarted stage must know the set
            // is armed. A no-op when nobody new subscribed.
            self.ports.command.update_connections()?;
        }
        if w.request {
            self.serve_requests(sup, &mut notes)?;
        }
        self.advance_swap(sup)?;
        self.read_camera()?;
        self.read_reference()?;
        self.advance_goal()?;
        if let Some(a) = self.armed.as_mut() {
            let drive_ticks = self.beats.get(&self.s.driveio).map_or(0, |h| h.ticks);
            match a.reached {
                None if self.clock.newest() >= a.at_tick => a.reached = Some(drive_ticks),
                Some(t) if drive_ticks > t => a.ticked = true,
                _ => {}
            }
        }
        if w.interval {
            let on_progress = self.tty && self.s.progress && self.armed.is_some();
            self.views.poll(sup, on_progress);
            self.progress_line();
        }
        Ok(notes)
    }

    /// Records a fault; true when it is the run's first.
    pub(crate) fn note_fault(&mut self, l: Latched) -> bool {
        if !self.seen.insert(l.key()) {
            return false;
        }
        let first = self.fault.is_none() && !self.stopping;
        let line = l.line(self.arm_ns());
        if self.tty && self.s.progress {
            eprintln!();
        }
        let tail = if first && self.s.idle {
            "; stopping motion; `taut arm` re-arms once the cause is gone"
        } else if first {
            "; stopping motion, then the run ends"
        } else if self.stopping {
            " (during the ordered stop)"
        } else {
            ""
        };
        eprintln!("taut up: FAULT: {line}{tail}");
        if first {
            self.fault = Some(l.clone());
        }
        self.faults.push(l);
        first
    }

    /// A fault the launcher itself latches (a process given up on): beaten on its own
    /// `health` (so the log has it) and relayed like any other.
    pub fn latch_own(&mut self, kind: FaultKind, value: f64, about: String) -> Result<()> {
        let now = now_ns();
        let l = Latched {
            node: LAUNCHER.into(),
            kind: Some(kind),
            tick: self.clock.newest(),
            time_ns: now,
            value,
            about: Some(about),
            seen: false,
        };
        let mut h = Health {
            pid: std::process::id(),
            state: NodeState::Fault.wire(),
            fault: kind.wire(),
            fault_tick: l.tick,
            fault_time_ns: now,
            fault_value: value,
            slot: NO_SLOT,
            ..Health::default()
        };
        h.set_name(LAUNCHER);
        h.header.tick = l.tick;
        h.header.t_meas_ns = now;
        self.ports.own_health.publish(h)?;
        if self.note_fault(l) {
            self.relay_fault()?;
        }
        Ok(())
    }

    /// Relays the run's first fault at once: the planner makes a controlled stop and
    /// tension holds, until an operator re-arms.
    pub(crate) fn relay_fault(&mut self) -> Result<()> {
        self.send(Command::Fault).map(|_| ())
    }

    pub(crate) fn is_ready(&self, node: &str) -> bool {
        self.beats.get(node).is_some_and(|h| {
            matches!(
                h.state(),
                Ok(NodeState::Ready | NodeState::Running | NodeState::Holding)
            )
        })
    }
}
