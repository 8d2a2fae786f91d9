//! The launcher's side of a running set: its ports, what it knows of the set (beats,
//! ticks, latched faults, the reference), the commands it schedules at a tick, and the
//! phases of a run (ready, armed, settling), each a loop that blocks in the
//! [`Reactor`] until something happens or its next deadline passes.

use crate::reactor::{Interrupt, Reactor};
use crate::supervisor::{tail, Event, Supervisor};
use anyhow::{bail, Result};
use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::io::IsTerminal;
use std::time::{Duration, Instant};
use taut::msg::{
    CameraFrame, Command, FaultKind, Health, LauncherResponse, NodeState, PlanPhase, Reference,
    RequestKind, ResponseStatus, SystemCommand, NO_SLOT,
};
use taut::node::{now_ns, NodeBuilder, NodeError, Publisher, Subscriber, TautNode};
use taut::request::{self, Incoming};
use taut::timing;
use taut::topics;

/// The node name the launcher beats under (only when it latches a fault of its own).
pub const LAUNCHER: &str = "launcher";

/// The launcher's own ports.
pub struct Ports {
    pub node: TautNode,
    command: Publisher<SystemCommand>,
    own_health: Publisher<Health>,
    pub health: Subscriber<Health>,
    reference: Subscriber<Reference>,
    camera: Subscriber<CameraFrame>,
    pub requests: request::Server,
}

impl Ports {
    /// Opens the ports on `prefix`; refuses a prefix another `taut up` runs on.
    pub fn open(prefix: &str) -> Result<Self> {
        let node = NodeBuilder::new(LAUNCHER)
            .prefix(prefix)
            .handle_signals(false)
            .create()?;
        let command = match node.publisher(&topics::SYSTEM_COMMAND) {
            Err(NodeError::PublisherRefused { .. }) => bail!(
                "another `taut up` is already running on prefix `{prefix}` (system/command has its one publisher); \
                 stop it, or give this run its own --prefix"
            ),
            other => other?,
        };
        let requests = request::Server::create(prefix)?;
        Ok(Self {
            health: node.subscriber_with_buffer(&topics::HEALTH, 64)?,
            reference: node.subscriber(&topics::REFERENCE)?,
            camera: node.subscriber(&topics::CAMERA)?,
            own_health: node.publisher(&topics::HEALTH)?,
            command,
            requests,
            node,
        })
    }
}

/// A latched fault, as the launcher learnt it.
#[derive(Debug, Clone, PartialEq)]
pub struct Latched {
    /// The node that latched it.
    pub node: String,
    /// Its kind; `None` when the node reports state Fault but its beat names no kind.
    pub kind: Option<FaultKind>,
    /// The tick at which it latched.
    pub tick: u64,
    /// Monotonic time at which it latched, ns.
    pub time_ns: u64,
    /// The kind's value (see [`FaultKind`]).
    pub value: f64,
    /// What it is about, when the launcher latched it (the process given up on).
    pub about: Option<String>,
    /// The beat gave no tick: `tick` is the newest tick when the launcher saw it.
    pub seen: bool,
}

impl Latched {
    /// From a beat: its latched fault, or a Fault state without a kind (then `newest`,
    /// the newest tick, stands for when it was seen).
    fn from_beat(h: &Health, newest: u64) -> Option<Self> {
        let (kind, tick, value) = match h.latched_fault() {
            // An echo of the launcher's own relay, not a new fault.
            Some((FaultKind::Relayed, ..)) => return None,
            Some((k, tick, value)) => (Some(k), tick, value),
            None if h.state() == Ok(NodeState::Fault) => (None, newest, 0.0),
            None => return None,
        };
        Some(Self {
            node: h.name_str(),
            kind,
            tick,
            time_ns: if kind.is_some() {
                h.fault_time_ns
            } else {
                h.header.t_meas_ns
            },
            value,
            about: None,
            seen: kind.is_none(),
        })
    }

    /// Why, in a person's words.
    pub fn why(&self) -> String {
        let base = match self.kind {
            Some(k) => k.describe(self.value),
            None => "state Fault (its heartbeat names no kind)".into(),
        };
        match &self.about {
            Some(a) => format!("{base}: {a}"),
            None => base,
        }
    }

    /// The whole line: what, where, at which tick and time, why.
    pub fn line(&self, arm_ns: Option<u64>) -> String {
        let at = if self.seen { "seen at" } else { "at" };
        let when = match arm_ns {
            Some(a) => format!(
                " {at} tick {} ({:.2} s after Arm)",
                self.tick,
                self.time_ns.saturating_sub(a) as f64 * 1e-9
            ),
            None => format!(" {at} tick {} (before Arm)", self.tick),
        };
        format!("`{}` latched a fault{when}: {}", self.node, self.why())
    }

    fn key(&self) -> (String, u32, u64) {
        (
            self.node.clone(),
            self.kind.map_or(u32::MAX, FaultKind::wire),
            self.tick,
        )
    }
}

/// The newest tick of the camera stream (the sim's clock) and the rate ticks come at.
#[derive(Debug, Default)]
pub struct TickClock {
    newest: u64,
    /// (tick, monotonic ns) at least 100 ms apart, oldest first.
    window: VecDeque<(u64, u64)>,
}

impl TickClock {
    pub fn observe(&mut self, tick: u64, t_ns: u64) {
        self.newest = self.newest.max(tick);
        let spaced = self
            .window
            .back()
            .is_none_or(|&(_, t)| t_ns >= t + 100_000_000);
        if spaced {
            self.window.push_back((tick, t_ns));
            let keep = (4.0 * timing::TICK_RATE_WINDOW_S / 0.1) as usize;
            while self.window.len() > keep.max(2) {
                self.window.pop_front();
            }
        }
    }

    pub fn newest(&self) -> u64 {
        self.newest
    }

    /// Ticks per second over at least [`timing::TICK_RATE_WINDOW_S`], when known.
    pub fn rate_hz(&self) -> Option<f64> {
        let (&(k0, t0), &(k1, t1)) = (self.window.front()?, self.window.back()?);
        let span = t1.saturating_sub(t0) as f64 * 1e-9;
        (span >= timing::TICK_RATE_WINDOW_S && k1 > k0).then(|| (k1 - k0) as f64 / span)
    }

    /// Forgets the rate (ticks change pace at Arm).
    pub fn restart_rate(&mut self) {
        self.window.clear();
    }
}

/// The rate to lead a command by ([`timing::command_lead_ticks`]): before Arm the
/// sim's idle rate, after it the control rate, the measured rate in lockstep (whose
/// pace is the chain's). A measured rate above the nominal one wins, so a sim idling
/// faster than [`timing::IDLE_RATE_HZ`] still gets the lead in time, not in ticks.
pub fn lead_rate(armed: bool, lockstep: bool, control_hz: f64, measured: Option<f64>) -> f64 {
    if armed && lockstep {
        return measured.unwrap_or(control_hz);
    }
    let nominal = if armed {
        control_hz
    } else {
        timing::IDLE_RATE_HZ
    };
    measured.map_or(nominal, |m| m.max(nominal))
}

/// Why a run ended (the ordered stop follows each).
#[derive(Debug, Clone, PartialEq)]
pub enum End {
    /// The trajectory ended and its controlled stop brought the reference to rest.
    Finished,
    /// `--duration` passed.
    Duration,
    /// Ctrl-C or SIGTERM.
    Interrupted,
    /// `taut stop`.
    StopRequested,
    /// A latched fault ([`Run::fault`]).
    Fault,
    /// Something else failed; the reason.
    Failed(String),
}

impl End {
    /// What ended the run, in a person's words.
    pub fn describe(&self) -> String {
        match self {
            End::Finished => "at the trajectory's end".into(),
            End::Duration => "after --duration".into(),
            End::Interrupted => "after Ctrl-C".into(),
            End::StopRequested => "after `taut stop`".into(),
            End::Fault => "after a latched fault".into(),
            End::Failed(why) => format!("after a failure: {why}"),
        }
    }

    /// The key of the JSON summary's `ended_by`.
    pub fn key(&self) -> &'static str {
        match self {
            End::Finished => "trajectory-end",
            End::Duration => "duration",
            End::Interrupted => "ctrl-c",
            End::StopRequested => "taut-stop",
            End::Fault => "fault",
            End::Failed(_) => "failure",
        }
    }
}

/// What the run must know of the plan.
#[derive(Debug, Clone)]
pub struct RunSettings {
    pub rate_hz: f64,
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
}

/// The Arm as sent.
#[derive(Debug, Clone)]
pub struct Armed {
    pub at_tick: u64,
    pub sent: Instant,
    pub sent_ns: u64,
    /// Ticks of each node when the Arm was sent.
    node_ticks: BTreeMap<String, u64>,
    /// driveio's ticks when the sim reached the Arm tick; then whether it ticked since.
    reached: Option<u64>,
    ticked: bool,
}

/// What one wake brought that the phase must react to.
#[derive(Debug)]
enum Note {
    Interrupt,
    StopRequest,
    Fault,
    Child(Event),
}

/// The launcher during a run.
pub struct Run<'a, 'w, 's> {
    s: &'a RunSettings,
    ports: &'a Ports,
    reactor: &'a Reactor<'w, 's>,
    interrupt: &'a Interrupt,
    interrupts_seen: usize,
    epoch: u64,
    clock: TickClock,
    beats: BTreeMap<String, Health>,
    pub armed: Option<Armed>,
    /// The first latched fault: it decides the run's end and exit status.
    pub fault: Option<Latched>,
    /// Every latched fault seen, in order.
    pub faults: Vec<Latched>,
    seen: BTreeSet<(String, u32, u64)>,
    phase: Option<PlanPhase>,
    t_traj_s: f64,
    at_rest: bool,
    seen_running: bool,
    /// `taut stop` requests, answered `Done` at the very end.
    pub stop_clients: Vec<Incoming>,
    last_progress: (u64, Instant),
    tty: bool,
    /// The tick the ordered stop was scheduled at.
    pub stop_tick: u64,
    /// The ordered stop has begun: a fault latched from now on does not decide the run.
    stopping: bool,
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
        }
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
        self.read_camera()?;
        self.epoch += 1;
        let at_tick = match c {
            Command::Fault | Command::Shutdown => 0,
            _ => {
                let rate = lead_rate(
                    self.armed.is_some(),
                    self.s.lockstep,
                    self.s.rate_hz,
                    self.clock.rate_hz(),
                );
                self.clock.newest() + 1 + timing::command_lead_ticks(rate)
            }
        };
        self.ports.command.publish(SystemCommand {
            command: c.wire(),
            active_slot: 0,
            epoch: self.epoch,
            at_tick,
            ..Default::default()
        })?;
        Ok(at_tick)
    }

    fn read_camera(&mut self) -> Result<()> {
        while let Some(f) = self.ports.camera.receive()? {
            self.clock.observe(f.header.tick, f.header.t_meas_ns);
        }
        Ok(())
    }

    /// One wait (at most `timeout`) and everything it brought.
    fn step(&mut self, sup: &mut Supervisor, timeout: Duration) -> Result<Vec<Note>> {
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
            notes.extend(sup.poll().into_iter().map(Note::Child));
        }
        while let Some(h) = self.ports.health.receive()? {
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
        if w.request {
            self.serve_requests(&mut notes)?;
        }
        self.read_camera()?;
        if let Some(r) = self.ports.reference.latest()? {
            self.phase = r.phase().ok();
            self.t_traj_s = r.t_traj_s;
            self.at_rest = r.velocity_mps.iter().all(|v| *v == 0.0);
            self.seen_running |= self.phase == Some(PlanPhase::Running);
        }
        if let Some(a) = self.armed.as_mut() {
            let drive_ticks = self.beats.get(&self.s.driveio).map_or(0, |h| h.ticks);
            match a.reached {
                None if self.clock.newest() >= a.at_tick => a.reached = Some(drive_ticks),
                Some(t) if drive_ticks > t => a.ticked = true,
                _ => {}
            }
        }
        if w.interval {
            self.progress_line();
        }
        Ok(notes)
    }

    /// Records a fault; true when it is the run's first.
    fn note_fault(&mut self, l: Latched) -> bool {
        if !self.seen.insert(l.key()) {
            return false;
        }
        let first = self.fault.is_none() && !self.stopping;
        let line = l.line(self.arm_ns());
        if self.tty && self.s.progress {
            eprintln!();
        }
        let tail = if first {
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
    fn relay_fault(&mut self) -> Result<()> {
        self.send(Command::Fault).map(|_| ())
    }

    fn serve_requests(&mut self, notes: &mut Vec<Note>) -> Result<()> {
        while let Some(inc) = self.ports.requests.receive()? {
            let req = *inc.request();
            match req.kind() {
                Ok(RequestKind::Stop) => {
                    let again = !self.stop_clients.is_empty();
                    let text = if again {
                        "already stopping in order"
                    } else {
                        "stopping in order: the planner stops, the controller holds, the drives go safe, the logger flushes"
                    };
                    let mut r = LauncherResponse::to(&req, ResponseStatus::Accepted, text);
                    r.value = self.s.stop_bound_s;
                    self.ports.requests.respond(&inc, r)?;
                    eprintln!(
                        "\ntaut up: `taut stop` (pid {}): stopping in order",
                        req.client_pid
                    );
                    self.stop_clients.push(inc);
                    if !again {
                        notes.push(Note::StopRequest);
                    }
                }
                Ok(k) => {
                    let text = format!(
                        "this `taut up` does not serve `{}` requests yet",
                        format!("{k:?}").to_lowercase()
                    );
                    self.ports.requests.respond(
                        &inc,
                        LauncherResponse::to(&req, ResponseStatus::Unsupported, &text),
                    )?;
                }
                Err(e) => {
                    self.ports.requests.respond(
                        &inc,
                        LauncherResponse::to(&req, ResponseStatus::Refused, &e.to_string()),
                    )?;
                }
            }
        }
        Ok(())
    }

    fn is_ready(&self, node: &str) -> bool {
        self.beats.get(node).is_some_and(|h| {
            matches!(
                h.state(),
                Ok(NodeState::Ready | NodeState::Running | NodeState::Holding)
            )
        })
    }

    /// Waits until every process that must be ready is, at most the ready timeout.
    /// `Ok(Some(end))` when Ctrl-C or `taut stop` came first.
    pub fn wait_ready(&mut self, sup: &mut Supervisor, stem: &str) -> Result<Option<End>> {
        let deadline = Instant::now() + self.s.ready_timeout;
        loop {
            let missing: Vec<&str> = self
                .s
                .wait_for
                .iter()
                .filter(|(_, node)| !self.is_ready(node))
                .map(|(name, _)| name.as_str())
                .collect();
            if missing.is_empty() {
                return Ok(None);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                bail!(
                    "not ready after {:.0} s: {} (see {stem}.<name>.log)",
                    self.s.ready_timeout.as_secs_f64(),
                    missing.join(", ")
                );
            }
            let notes = self.step(sup, left)?;
            for n in notes {
                match n {
                    Note::Interrupt => return Ok(Some(End::Interrupted)),
                    Note::StopRequest => return Ok(Some(End::StopRequested)),
                    Note::Fault => {
                        let line = self.fault.as_ref().map(|f| f.line(None));
                        bail!("{} before the set armed", line.unwrap_or_default());
                    }
                    Note::Child(
                        Event::Exited { name, ended, .. } | Event::Gone { name, ended, .. },
                    ) => {
                        let log = sup
                            .procs
                            .iter()
                            .find(|p| p.spec.name == name)
                            .map(|p| tail(&p.log, 12))
                            .unwrap_or_default();
                        bail!("process `{name}` failed to start ({ended}); its output:\n{log}");
                    }
                    Note::Child(Event::Restarted { .. }) => {}
                }
            }
        }
    }

    /// Sends the Arm and starts counting the run.
    pub fn arm(&mut self) -> Result<()> {
        let at_tick = self.send(Command::Arm)?;
        self.armed = Some(Armed {
            at_tick,
            sent: Instant::now(),
            sent_ns: now_ns(),
            node_ticks: self
                .beats
                .iter()
                .map(|(n, h)| (n.clone(), h.ticks))
                .collect(),
            reached: None,
            ticked: false,
        });
        self.clock.restart_rate();
        self.last_progress = (0, Instant::now());
        Ok(())
    }

    /// Why no control tick came after the Arm.
    fn no_tick_reason(&self, a: &Armed) -> String {
        let since: Vec<String> = self
            .beats
            .iter()
            .map(|(n, h)| {
                let t0 = a.node_ticks.get(n).copied().unwrap_or(0);
                format!("{n} {}", h.ticks.saturating_sub(t0))
            })
            .collect();
        let where_ = if a.reached.is_none() {
            format!(
                "the camera never reached the Arm tick {} (newest tick {})",
                a.at_tick,
                self.clock.newest()
            )
        } else {
            format!(
                "the sim passed the Arm tick {}, but `{}` processed no setpoint since",
                a.at_tick, self.s.driveio
            )
        };
        format!(
            "no control tick within {:.0} s after Arm: {where_}; ticks since Arm: {}",
            timing::FIRST_TICK_TIMEOUT_S,
            since.join(", ")
        )
    }

    /// The armed run, until it ends.
    pub fn run(&mut self, sup: &mut Supervisor) -> Result<End> {
        let first_tick = Duration::from_secs_f64(timing::FIRST_TICK_TIMEOUT_S);
        loop {
            let Some(a) = self.armed.clone() else {
                bail!("the run was not armed");
            };
            if !a.ticked && a.sent.elapsed() >= first_tick {
                return Ok(End::Failed(self.no_tick_reason(&a)));
            }
            if self.s.duration.is_some_and(|d| a.sent.elapsed() >= d) {
                // A run that never ticked is no run, however short it was asked to be.
                if !a.ticked {
                    return Ok(End::Failed(self.no_tick_reason(&a)));
                }
                return Ok(End::Duration);
            }
            let finished =
                self.seen_running && self.at_rest && self.phase == Some(PlanPhase::Finished);
            if finished {
                return Ok(End::Finished);
            }
            let mut deadlines = vec![Duration::from_secs_f64(timing::PROGRESS_PERIOD_S)];
            if !a.ticked {
                deadlines.push(first_tick.saturating_sub(a.sent.elapsed()));
            }
            if let Some(d) = self.s.duration {
                deadlines.push(d.saturating_sub(a.sent.elapsed()));
            }
            if let Some(t) = sup.next_restart() {
                deadlines.push(t.saturating_duration_since(Instant::now()));
            }
            let timeout = deadlines.into_iter().min().unwrap_or_default();
            let notes = self.step(sup, timeout)?;
            for n in notes {
                match n {
                    Note::Interrupt => {
                        eprintln!("\ntaut up: Ctrl-C: stopping in order");
                        return Ok(End::Interrupted);
                    }
                    Note::StopRequest => return Ok(End::StopRequested),
                    Note::Fault => {
                        self.relay_fault()?;
                        return Ok(End::Fault);
                    }
                    Note::Child(ev) => {
                        if let Some(end) = self.on_child(sup, ev)? {
                            return Ok(end);
                        }
                    }
                }
            }
        }
    }

    /// Reports a child's exit or restart; a critical process gone for good latches a
    /// fault (a crash loop, or a stage that died) and ends the run.
    fn on_child(&mut self, sup: &Supervisor, ev: Event) -> Result<Option<End>> {
        match ev {
            Event::Exited {
                name,
                ended,
                restart_in_s,
            } => {
                eprintln!(
                    "\ntaut up: `{name}` exited ({ended}); restarting in {restart_in_s:.1} s"
                );
            }
            Event::Restarted { name, count, .. } => {
                eprintln!("taut up: `{name}` restarted ({count})")
            }
            Event::Gone {
                name,
                ended,
                budget,
                critical,
            } => {
                let why = Event::why_gone(&ended, &budget);
                let log = sup
                    .procs
                    .iter()
                    .find(|p| p.spec.name == name)
                    .map(|p| tail(&p.log, 8))
                    .unwrap_or_default();
                if !critical {
                    eprintln!(
                        "\ntaut up: warning: process `{name}` is gone for good ({why}); the run goes on without it. Its last output:\n{log}"
                    );
                    return Ok(None);
                }
                eprintln!(
                    "\ntaut up: process `{name}` is gone for good ({why}); its last output:\n{log}"
                );
                let (kind, value) = match budget {
                    Some(b) => (FaultKind::CrashLoop, f64::from(b.restarts)),
                    None => (FaultKind::StageError, 0.0),
                };
                self.latch_own(kind, value, format!("process `{name}` ({why})"))?;
                return Ok(Some(End::Fault));
            }
        }
        Ok(None)
    }

    /// Waits, at most `limit`, until the reference is at rest after a stop (the
    /// controlled stop has run). A new Ctrl-C cuts it short.
    pub fn settle(&mut self, sup: &mut Supervisor, limit: Duration) -> Result<()> {
        let deadline = Instant::now() + limit;
        loop {
            let stopped = matches!(self.phase, Some(PlanPhase::Stopped | PlanPhase::Finished));
            if stopped && self.at_rest {
                return Ok(());
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(());
            }
            let notes = self.step(sup, left)?;
            for n in notes {
                match n {
                    Note::Interrupt => return Ok(()),
                    Note::Child(ev) => {
                        self.on_child(sup, ev)?;
                    }
                    Note::Fault | Note::StopRequest => {}
                }
            }
        }
    }

    /// The ordered stop: (after a fault, its controlled stop first) Stop, settle,
    /// Shutdown, then every process in reverse start order.
    pub fn ordered_stop(
        &mut self,
        sup: &mut Supervisor,
        end: &End,
        grace: Duration,
    ) -> Vec<(String, crate::supervisor::Ended)> {
        let settle = Duration::from_secs_f64(timing::STOP_SETTLE_S);
        if *end == End::Fault {
            let _ = self.settle(sup, settle);
        }
        self.stopping = true;
        if let Ok(t) = self.send(Command::Stop) {
            self.stop_tick = t;
        }
        if self.armed.is_some() {
            let _ = self.settle(sup, settle);
        }
        let _ = self.send(Command::Shutdown);
        if self.tty && self.s.progress {
            eprintln!();
        }
        sup.stop_all(grace)
    }

    /// Answers every `taut stop` with `Done` and waits briefly for each to read it.
    pub fn answer_stops(&mut self, text: &str, exit_code: i32) {
        for inc in std::mem::take(&mut self.stop_clients) {
            let req = *inc.request();
            let mut r = LauncherResponse::to(&req, ResponseStatus::Done, text);
            r.at_tick = self.stop_tick;
            r.value = f64::from(exit_code);
            if let Some(f) = &self.fault {
                r.fault = f.kind.map_or(0, FaultKind::wire);
                r.fault_tick = f.tick;
            }
            if self.ports.requests.respond(&inc, r).is_ok() {
                self.ports
                    .requests
                    .linger(&inc, Duration::from_secs_f64(timing::REQUEST_ANSWER_S));
            }
        }
    }

    fn progress_line(&mut self) {
        let Some(a) = &self.armed else { return };
        if !self.s.progress {
            return;
        }
        let ticks = self.clock.newest().saturating_sub(a.at_tick);
        let rate = ticks.saturating_sub(self.last_progress.0) as f64
            / self.last_progress.1.elapsed().as_secs_f64().max(1e-3);
        self.last_progress = (ticks, Instant::now());
        // Setpoints that reached the drives later than one period (as the summary counts).
        let misses = self
            .beats
            .get(&self.s.driveio)
            .map_or(0, |h| h.deadline_misses);
        let fault = match &self.fault {
            Some(f) => format!("  FAULT {}: {}", f.node, f.why()),
            None => String::new(),
        };
        let line = format!(
            "[{:6.1} s] trajectory {:6.1}/{:.1} s  ticks {ticks:>8}  {rate:7.0} Hz  deadline misses {misses}{fault}",
            a.sent.elapsed().as_secs_f64(),
            self.t_traj_s,
            self.s.traj_duration_s
        );
        if self.tty {
            eprint!("\r{line}");
        } else {
            eprintln!("{line}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_lead_by_the_rate_ticks_really_come_at() {
        // Before Arm: the idle rate, or faster if the sim idles faster.
        assert_eq!(lead_rate(false, false, 1000.0, None), timing::IDLE_RATE_HZ);
        assert_eq!(
            lead_rate(false, true, 1000.0, Some(9.8)),
            timing::IDLE_RATE_HZ
        );
        assert_eq!(lead_rate(false, false, 1000.0, Some(250.0)), 250.0);
        // After Arm: the control rate in real time, the measured rate in lockstep.
        assert_eq!(lead_rate(true, false, 1000.0, Some(990.0)), 1000.0);
        assert_eq!(lead_rate(true, true, 1000.0, Some(8000.0)), 8000.0);
        assert_eq!(lead_rate(true, true, 1000.0, None), 1000.0);
        assert_eq!(
            timing::command_lead_ticks(lead_rate(true, true, 1000.0, Some(8000.0))),
            800
        );
    }

    #[test]
    fn the_tick_rate_is_measured_over_the_window() {
        let mut c = TickClock::default();
        assert_eq!(c.rate_hz(), None);
        for i in 0..10u64 {
            c.observe(i * 100, i * 100_000_000);
        }
        assert_eq!(c.newest(), 900);
        let r = c.rate_hz().unwrap_or_default();
        assert!((r - 1000.0).abs() < 1e-9, "{r}");
        c.restart_rate();
        assert_eq!(c.rate_hz(), None);
        assert_eq!(c.newest(), 900);
    }

    #[test]
    fn a_fault_line_says_what_where_when_and_why() {
        let mut h = Health {
            fault: FaultKind::DriveWatchdog.wire(),
            fault_tick: 4712,
            fault_time_ns: 5_710_000_000,
            fault_value: 52.0,
            state: NodeState::Fault.wire(),
            ..Health::default()
        };
        h.set_name("driveio");
        let l = Latched::from_beat(&h, 99);
        let line = l.as_ref().map(|l| l.line(Some(1_000_000_000)));
        assert_eq!(
            line.as_deref(),
            Some("`driveio` latched a fault at tick 4712 (4.71 s after Arm): drive watchdog: no setpoint for 52 ms")
        );
        h.fault = FaultKind::Relayed.wire();
        assert_eq!(Latched::from_beat(&h, 99), None, "an echo of the relay");
        h.fault = FaultKind::None.wire();
        h.header.t_meas_ns = 2_500_000_000;
        let l = Latched::from_beat(&h, 1499);
        assert_eq!(
            l.map(|l| l.line(Some(1_000_000_000))).as_deref(),
            Some("`driveio` latched a fault seen at tick 1499 (1.50 s after Arm): state Fault (its heartbeat names no kind)")
        );
        h.state = NodeState::Running.wire();
        assert_eq!(Latched::from_beat(&h, 99), None);
    }
}
