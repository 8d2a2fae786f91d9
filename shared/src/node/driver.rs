//! The driver: the one loop under every stage.
//!
//! [`run`] owns everything around a [`Stage`]'s step: the ports, the waiting (one
//! iceoryx2 WaitSet holding every input's listener or file descriptor, the
//! `system/command` listener, a timerfd for the stage's deadlines, and an interval for
//! the heartbeat), the command schedule (each `system/command` applied at its
//! `at_tick`), the heartbeat on `health` (every [`HEARTBEAT_PERIOD_NS`] and at once
//! when the state or a latched fault changes), the hop latency histogram, and
//! shutdown (SIGINT/SIGTERM, `Command::Shutdown`, or the stage's own request).
//!
//! Nothing here spins or sleeps: the process blocks in `epoll_wait` until an input,
//! a command, its deadline or its heartbeat is due. Deadlines use an absolute
//! CLOCK_MONOTONIC timerfd (ns resolution; the WaitSet's own timeouts are whole ms).
//!
//! Inputs are read from every port after every wake and handed to the stage in tick
//! order (ties in the order the ports were declared), so a stage sees one consistent
//! sequence however the arrivals interleave. Wake strategies other than
//! [`WakeStrategy::Event`] plug in here and nowhere else.

use super::{now_ns, NodeError, Publisher, Subscriber, TautNode, WakeStrategy};
use crate::msg::{Command, Health, NodeState, Sample, NO_SLOT};
use crate::stage::{
    apply_order, Clock, Context, HealthState, Order, Polled, Schedule, Stage, StageError,
};
use crate::stats::Histogram;
use crate::timing::HEARTBEAT_PERIOD_NS;
use crate::topics::{self, Topic};
use core::time::Duration;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2_bb_posix::file_descriptor::{FileDescriptor, FileDescriptorBased};
use iceoryx2_bb_posix::file_descriptor_set::SynchronousMultiplexing;
use std::os::fd::{AsFd, AsRawFd, OwnedFd};

/// A file descriptor a WaitSet can wait on (a timerfd, a pidfd, a socket, an epoll fd).
#[derive(Debug)]
pub struct FdHandle {
    fd: FileDescriptor,
    _owned: Option<OwnedFd>,
}

impl FdHandle {
    /// Takes ownership of `fd` (closed when the handle drops).
    pub fn owned(fd: OwnedFd) -> Result<Self, NodeError> {
        let raw = fd.as_raw_fd();
        let fd_ = FileDescriptor::non_owning_new(raw)
            .ok_or_else(|| NodeError::Wait(format!("fd {raw} is not a valid descriptor")))?;
        Ok(Self {
            fd: fd_,
            _owned: Some(fd),
        })
    }

    /// Borrows `fd`, which the caller keeps open as long as the handle lives.
    pub fn borrowed(fd: impl AsFd) -> Result<Self, NodeError> {
        Self::borrowed_raw(fd.as_fd().as_raw_fd())
    }

    /// Borrows the raw descriptor `raw` (a camera source's epoll fd), which its owner
    /// keeps open as long as the handle lives.
    pub fn borrowed_raw(raw: std::os::fd::RawFd) -> Result<Self, NodeError> {
        let fd = FileDescriptor::non_owning_new(raw)
            .ok_or_else(|| NodeError::Wait(format!("fd {raw} is not a valid descriptor")))?;
        Ok(Self { fd, _owned: None })
    }
}

impl FileDescriptorBased for FdHandle {
    fn file_descriptor(&self) -> &FileDescriptor {
        &self.fd
    }
}
impl SynchronousMultiplexing for FdHandle {}

/// What wakes the driver for one input.
#[derive(Debug, Clone, Copy)]
pub enum Waitable<'a> {
    /// An iceoryx2 listener (a topic's event service).
    Listener(&'a Listener<ipc::Service>),
    /// A file descriptor (a device, a socket, a source's own epoll fd).
    Fd(&'a FdHandle),
    /// Nothing: read on every wake only.
    None,
}

/// One input sample as the driver hands it on.
#[derive(Debug, Clone, Copy)]
pub struct Received<I> {
    /// The control tick it belongs to.
    pub tick: u64,
    /// Monotonic time it was published (0 when unknown), ns.
    pub t_pub_ns: u64,
    /// The sample, as the stage's input type.
    pub item: I,
}

/// A stage's input: a subscriber, a device, a camera link.
pub trait InPort<I> {
    /// Name for errors and diagnostics.
    fn name(&self) -> &str;
    /// What the driver waits on for it.
    fn waitable(&self) -> Waitable<'_>;
    /// Clears the wake-up after it fired (e.g. drains a listener); never blocks.
    fn clear(&self) -> Result<(), NodeError>;
    /// The next unread sample, if any; never blocks.
    fn receive(&self) -> Result<Option<Received<I>>, NodeError>;
}

/// A file descriptor that only wakes the driver: the stage reads what it signals itself
/// ([`Stage::poll_inputs`]), e.g. a camera source's epoll fd.
struct WakePort {
    name: String,
    handle: FdHandle,
}

impl<I> InPort<I> for WakePort {
    fn name(&self) -> &str {
        &self.name
    }
    fn waitable(&self) -> Waitable<'_> {
        Waitable::Fd(&self.handle)
    }
    fn clear(&self) -> Result<(), NodeError> {
        Ok(())
    }
    fn receive(&self) -> Result<Option<Received<I>>, NodeError> {
        Ok(None)
    }
}

/// A stage's output: a publisher, a device.
pub trait OutPort<O> {
    /// Publishes `o` if it belongs here; `None` when it is another port's sample.
    fn offer(&self, o: &O) -> Option<Result<(), NodeError>>;
}

struct SubPort<T: Sample, I> {
    sub: Subscriber<T>,
    map: fn(T) -> I,
}

impl<T: Sample, I> InPort<I> for SubPort<T, I> {
    fn name(&self) -> &str {
        self.sub.topic()
    }
    fn waitable(&self) -> Waitable<'_> {
        Waitable::Listener(self.sub.listener())
    }
    fn clear(&self) -> Result<(), NodeError> {
        self.sub.clear_events()
    }
    fn receive(&self) -> Result<Option<Received<I>>, NodeError> {
        Ok(self.sub.receive()?.map(|s| Received {
            tick: s.header().tick,
            t_pub_ns: s.header().t_pub_ns,
            item: (self.map)(s),
        }))
    }
}

struct PubPort<T: Sample, O> {
    publisher: Publisher<T>,
    pick: fn(&O) -> Option<T>,
}

impl<T: Sample, O> OutPort<O> for PubPort<T, O> {
    fn offer(&self, o: &O) -> Option<Result<(), NodeError>> {
        (self.pick)(o).map(|s| self.publisher.publish(s))
    }
}

/// The ports of a stage, declared by its service's `main`.
pub struct Ports<I, O> {
    inputs: Vec<Box<dyn InPort<I>>>,
    outputs: Vec<Box<dyn OutPort<O>>>,
}

impl<I: 'static, O: 'static> Ports<I, O> {
    /// No ports yet.
    pub fn new() -> Self {
        Self {
            inputs: Vec::new(),
            outputs: Vec::new(),
        }
    }

    /// Subscribes to `topic`; each sample becomes `map(sample)`. Inputs of the same tick
    /// reach the stage in the order they are declared here.
    pub fn input<T: Sample>(
        mut self,
        node: &TautNode,
        topic: &Topic<T>,
        map: fn(T) -> I,
    ) -> Result<Self, NodeError> {
        let sub = node.subscriber(topic)?;
        self.inputs.push(Box::new(SubPort { sub, map }));
        Ok(self)
    }

    /// Publishes on `topic` every output for which `pick` returns a sample.
    pub fn output<T: Sample>(
        mut self,
        node: &TautNode,
        topic: &Topic<T>,
        pick: fn(&O) -> Option<T>,
    ) -> Result<Self, NodeError> {
        let publisher = node.publisher(topic)?;
        self.outputs.push(Box::new(PubPort { publisher, pick }));
        Ok(self)
    }

    /// Adds an input that is not a topic (a camera link, a device).
    pub fn source(mut self, port: Box<dyn InPort<I>>) -> Self {
        self.inputs.push(port);
        self
    }

    /// Wakes the driver when `handle` becomes readable, with no input of its own: the
    /// stage reads what it signals in [`Stage::poll_inputs`] (a level-triggered fd such
    /// as a camera source's epoll set: the stage must drain it on each wake).
    pub fn wake_on(mut self, name: &str, handle: FdHandle) -> Self {
        self.inputs.push(Box::new(WakePort {
            name: name.to_string(),
            handle,
        }));
        self
    }

    /// Adds an output that is not a topic (a device).
    pub fn sink(mut self, port: Box<dyn OutPort<O>>) -> Self {
        self.outputs.push(port);
        self
    }
}

impl<I: 'static, O: 'static> Default for Ports<I, O> {
    fn default() -> Self {
        Self::new()
    }
}

/// An absolute-deadline timer on CLOCK_MONOTONIC (a timerfd): the stage's deadlines.
#[derive(Debug)]
struct DeadlineTimer {
    /// What the WaitSet waits on (does not own the fd).
    handle: FdHandle,
    fd: OwnedFd,
    armed: core::cell::Cell<Option<u64>>,
}

impl DeadlineTimer {
    fn new() -> Result<Self, NodeError> {
        use rustix::time::{timerfd_create, TimerfdClockId, TimerfdFlags};
        let fd = timerfd_create(
            TimerfdClockId::Monotonic,
            TimerfdFlags::NONBLOCK | TimerfdFlags::CLOEXEC,
        )
        .map_err(|e| NodeError::Wait(format!("timerfd_create: {e}")))?;
        Ok(Self {
            handle: FdHandle::borrowed(&fd)?,
            fd,
            armed: core::cell::Cell::new(None),
        })
    }

    /// Fires at `at_ns` (monotonic); `None` disarms.
    fn set(&self, at_ns: Option<u64>) -> Result<(), NodeError> {
        use rustix::time::{timerfd_settime, Itimerspec, TimerfdTimerFlags, Timespec};
        if self.armed.get() == at_ns {
            return Ok(());
        }
        // An all-zero value disarms; a due time of 0 ns would too, so it becomes 1 ns.
        let t = at_ns.map_or(0, |t| t.max(1));
        let spec = Itimerspec {
            it_interval: Timespec {
                tv_sec: 0,
                tv_nsec: 0,
            },
            it_value: Timespec {
                tv_sec: (t / 1_000_000_000) as i64,
                tv_nsec: (t % 1_000_000_000) as i64,
            },
        };
        timerfd_settime(&self.fd, TimerfdTimerFlags::ABSTIME, &spec)
            .map_err(|e| NodeError::Wait(format!("timerfd_settime: {e}")))?;
        self.armed.set(at_ns);
        Ok(())
    }

    /// Clears the expiry count after the timer fired.
    fn clear(&self) {
        let mut buf = [0u8; 8];
        let _ = rustix::io::read(&self.fd, &mut buf);
        self.armed.set(None);
    }
}

/// How a driver loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ended {
    /// SIGINT or SIGTERM.
    Signal,
    /// `Command::Shutdown` on `system/command`.
    Shutdown,
    /// The stage asked to end (e.g. the sim's `--duration`).
    Stage,
}

/// What ended a run with an error.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The runtime itself failed (ports, waiting).
    #[error(transparent)]
    Node(#[from] NodeError),
    /// The stage failed.
    #[error("stage: {0}")]
    Stage(#[from] StageError),
}

/// One input sample waiting in the batch of a wake: (tick, port, t_pub, item).
type Pending<I> = (u64, usize, u64, I);

/// Runs `stage` on `node` until shutdown: see the module docs.
pub fn run<S: Stage>(
    node: &TautNode,
    clock: Clock,
    stage: &mut S,
    ports: Ports<S::In, S::Out>,
) -> Result<Ended, RunError> {
    if node.wake_strategy() != WakeStrategy::Event {
        return Err(NodeError::Unsupported("low-latency").into());
    }
    let system = node.subscriber(&topics::SYSTEM_COMMAND)?;
    let ws = node.waitset()?;
    let timer = DeadlineTimer::new()?;
    let mut guards = Vec::with_capacity(ports.inputs.len());
    for p in &ports.inputs {
        let g = match p.waitable() {
            Waitable::Listener(l) => Some(ws.attach_notification(l)),
            Waitable::Fd(f) => Some(ws.attach_notification(f)),
            Waitable::None => None,
        };
        if let Some(g) = g {
            guards.push(g.map_err(|e| NodeError::Wait(format!("attach `{}`: {e:?}", p.name())))?);
        }
    }
    let attach = |what: &str, e: iceoryx2::waitset::WaitSetAttachmentError| {
        NodeError::Wait(format!("attach {what}: {e:?}"))
    };
    let system_guard = ws
        .attach_notification(system.listener())
        .map_err(|e| attach("system/command", e))?;
    let timer_guard = ws
        .attach_notification(&timer.handle)
        .map_err(|e| attach("deadline timer", e))?;
    let beat_guard = ws
        .attach_interval(Duration::from_nanos(HEARTBEAT_PERIOD_NS))
        .map_err(|e| attach("heartbeat", e))?;

    let mut cx: Context<S::Out> = Context::new(clock);
    let mut beat = Beat::new();
    let mut schedule = Schedule::default();
    let mut batch: Vec<Pending<S::In>> = Vec::with_capacity(64);
    let mut polled: Vec<Polled<S::In>> = Vec::with_capacity(64);
    cx.set_state(NodeState::Ready);
    cx.begin(now_ns(), 0);
    stage.start(&mut cx)?;
    flush(&mut cx, &ports, None, &mut beat)?;
    beat.send(node, &cx, true)?;

    let ended = loop {
        timer.set(cx.deadline())?;
        let mut timer_fired = false;
        let mut beat_due = false;
        let r = ws
            .wait_and_process_once(|id| {
                timer_fired |= id.has_event_from(&timer_guard);
                beat_due |= id.has_event_from(&beat_guard);
                let _ = id.has_event_from(&system_guard);
                CallbackProgression::Continue
            })
            .map_err(|e| NodeError::Wait(format!("{e:?}")))?;
        if r == iceoryx2::waitset::WaitSetRunResult::TerminationRequest {
            node.latch_shutdown();
            break Ended::Signal;
        }
        if timer_fired {
            timer.clear();
        }
        for p in &ports.inputs {
            p.clear()?;
        }
        system.clear_events()?;
        let now = now_ns();
        let mut shutdown = false;
        while let Some(c) = system.receive()? {
            if c.command() == Ok(Command::Shutdown) {
                shutdown = true;
            } else if let Some(o) = Order::from_wire(&c, clock.started_ns) {
                schedule.push(o);
            }
        }
        if shutdown {
            break Ended::Shutdown;
        }
        // Commands due now (at once, or at a tick already reached), even with no input.
        apply_due(stage, &mut schedule, cx.tick(), now, &mut cx)?;
        batch.clear();
        for (i, p) in ports.inputs.iter().enumerate() {
            while let Some(r) = p.receive()? {
                batch.push((r.tick, i, r.t_pub_ns, r.item));
            }
        }
        // The stage's own inputs (a link it owns) join the batch after every port's.
        cx.begin(now, cx.tick());
        stage.poll_inputs(&mut cx, &mut polled)?;
        let own = ports.inputs.len();
        batch.extend(polled.drain(..).map(|p| (p.tick, own, p.t_recv_ns, p.item)));
        batch.sort_unstable_by_key(|(tick, port, ..)| (*tick, *port));
        for (tick, _, t_pub, item) in batch.drain(..) {
            apply_due(stage, &mut schedule, tick, now, &mut cx)?;
            cx.begin(now, tick);
            stage.step(item, &mut cx)?;
            flush(&mut cx, &ports, Some(t_pub), &mut beat)?;
        }
        let now = now_ns();
        if cx.fire_deadline(now) {
            apply_due(stage, &mut schedule, cx.tick(), now, &mut cx)?;
            cx.begin(now, cx.tick());
            stage.on_deadline(&mut cx)?;
            flush(&mut cx, &ports, None, &mut beat)?;
        }
        beat.send(node, &cx, beat_due)?;
        if cx.shutdown_requested() {
            break Ended::Stage;
        }
    };
    cx.begin(now_ns(), cx.tick());
    stage.stop(&mut cx);
    flush(&mut cx, &ports, None, &mut beat)?;
    cx.set_state(NodeState::Stopping);
    beat.send(node, &cx, true)?;
    Ok(ended)
}

/// Applies every order due for the stage's next output at or after input tick `tick`.
fn apply_due<S: Stage>(
    stage: &mut S,
    schedule: &mut Schedule,
    tick: u64,
    now: u64,
    cx: &mut Context<S::Out>,
) -> Result<(), StageError> {
    if schedule.is_empty() {
        return Ok(());
    }
    let due = stage.next_tick().map_or(tick, |n| n.max(tick));
    while let Some(o) = schedule.pop_due(due) {
        cx.begin(now, tick);
        apply_order(stage, &o, due, cx)?;
    }
    Ok(())
}

/// Publishes what the stage queued; records the hop from `input_t_pub` if it produced.
fn flush<I, O>(
    cx: &mut Context<O>,
    ports: &Ports<I, O>,
    input_t_pub: Option<u64>,
    beat: &mut Beat,
) -> Result<(), NodeError> {
    let mut any = false;
    for o in cx.take_outputs() {
        any = true;
        for p in &ports.outputs {
            if let Some(r) = p.offer(&o) {
                r?;
                break;
            }
        }
    }
    if let (true, Some(t)) = (any, input_t_pub.filter(|t| *t > 0)) {
        beat.hop.record_ns(now_ns().saturating_sub(t));
    }
    Ok(())
}

/// The heartbeat: what was last sent, the tick rate and the hop latency window.
struct Beat {
    last: Option<(NodeState, Option<crate::msg::FaultKind>)>,
    last_ns: u64,
    last_ticks: u64,
    rate_hz: f64,
    hop: Histogram,
    hop_p99_us: f64,
    hop_since_ns: u64,
}

impl Beat {
    fn new() -> Self {
        let now = now_ns();
        Self {
            last: None,
            last_ns: now,
            last_ticks: 0,
            rate_hz: 0.0,
            hop: Histogram::new(),
            hop_p99_us: 0.0,
            hop_since_ns: now,
        }
    }

    /// Sends a beat when `due`, or when the state or the fault changed.
    fn send<O>(&mut self, node: &TautNode, cx: &Context<O>, due: bool) -> Result<(), NodeError> {
        let h = cx.health();
        let key = (h.state, h.fault.map(|f| f.kind));
        if !due && self.last == Some(key) {
            return Ok(());
        }
        let now = now_ns();
        let dt = now.saturating_sub(self.last_ns);
        if due && dt > 0 {
            self.rate_hz = (h.ticks.saturating_sub(self.last_ticks)) as f64 * 1e9 / dt as f64;
            self.last_ticks = h.ticks;
            self.last_ns = now;
        }
        if now.saturating_sub(self.hop_since_ns) >= 1_000_000_000 {
            self.hop_p99_us = self.hop.quantile_us(0.99);
            self.hop.reset();
            self.hop_since_ns = now;
        }
        self.last = Some(key);
        node.beat(&health_sample(h, cx.tick(), self.rate_hz, self.hop_p99_us))
    }
}

/// The `health` sample for a node's state.
pub fn health_sample(h: &HealthState, tick: u64, rate_hz: f64, hop_p99_us: f64) -> Health {
    let (fault, fault_tick, fault_time_ns, fault_value) = h.fault.map_or((0, 0, 0, 0.0), |f| {
        (f.kind.wire(), f.tick, f.time_ns, f.value)
    });
    let mut s = Health {
        pid: std::process::id(),
        state: h.state.wire(),
        ticks: h.ticks,
        rejected: h.rejected,
        deadline_misses: h.deadline_misses,
        dropped: h.dropped,
        fault,
        slot: h.slot.map_or(NO_SLOT, |s| s.wire()),
        fault_tick,
        fault_time_ns,
        fault_value,
        rate_hz,
        hop_p99_us,
        late_commands: h.late_commands,
        ..Health::default()
    };
    s.header.tick = tick;
    s
}
