//! The node runtime every taut service is built on (iceoryx2 0.10, `ipc` services).
//!
//! One mechanism for every process:
//! - [`NodeBuilder`] → [`TautNode`]: an iceoryx2 node whose files are isolated per
//!   prefix (env `TAUT_PREFIX`, default `taut`) and whose topics live at
//!   `<prefix>/<topic>`, so two robots or two parallel tests never collide. Dead
//!   nodes' shared memory is cleaned at start (FAULTS 4, 19).
//! - Typed ports from the table in [`taut_core::topics`]: [`TautNode::publisher`] and
//!   [`TautNode::subscriber`]. Publishing stamps `header.seq` and `header.t_pub_ns`,
//!   never blocks, and notifies the topic's event service so subscribers wake.
//! - The wake-up strategy lives in one place: [`Waiter::wait`], chosen by
//!   [`WakeStrategy`] (env `TAUT_WAKE`). It returns which inputs fired, a timeout or a
//!   shutdown request, and sends the heartbeat on `health` while it waits.
//! - Time: [`now_ns`] (CLOCK_MONOTONIC, never the wall clock: FAULTS 20).
//!
//! **Signals.** SIGINT/SIGTERM are handled by iceoryx2's own handler
//! (`SignalHandlingMode::HandleTerminationRequests`), not by the `ctrlc` crate: the
//! WaitSet checks the flag before every wait and its blocking `epoll_wait` returns on
//! the signal, so a blocked service stops at once without a helper thread or a
//! self-pipe. Two handlers for the same signal would fight; this is the only one. The
//! flag is consumed when read, so the node latches it ([`TautNode::shutdown_requested`]).

use core::cell::{Cell, RefCell};
use core::time::Duration;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use taut_core::msg::{Health, NodeState, Sample, SystemCommand};
use taut_core::timing::now_ns;
use taut_core::topics::{self, Topic, MAX_BUFFER};

/// Env var naming the prefix of every topic (default [`DEFAULT_PREFIX`]).
pub const PREFIX_ENV: &str = "TAUT_PREFIX";
/// Prefix used when `TAUT_PREFIX` is unset.
pub const DEFAULT_PREFIX: &str = "taut";
/// Env var choosing the [`WakeStrategy`] (`event` | `low-latency`; default `event`).
pub const WAKE_ENV: &str = "TAUT_WAKE";
pub use taut_core::timing::HEARTBEAT_PERIOD_NS;

/// What went wrong in the runtime. Every variant names the topic or step.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NodeError {
    /// The prefix, node name or an env setting is unusable.
    #[error("node config: {0}")]
    Config(String),
    /// The iceoryx2 node could not be created.
    #[error("cannot create node `{name}`: {reason}")]
    Create { name: String, reason: String },
    /// A service (pub-sub or event) of a topic could not be opened or created, e.g. its
    /// sample layout differs (`IncompatibleTypes`, FAULTS 15).
    #[error("topic `{topic}`: cannot open service: {reason}")]
    Service { topic: String, reason: String },
    /// The topic already has its maximum number of publishers (a command topic allows
    /// one): a second publisher is refused (FAULTS 18).
    #[error("topic `{topic}`: publisher refused, the topic already has its maximum of {max} publisher(s)")]
    PublisherRefused { topic: String, max: usize },
    /// A port (publisher, subscriber, notifier, listener) could not be created.
    #[error("topic `{topic}`: cannot create port: {reason}")]
    Port { topic: String, reason: String },
    /// Loaning, sending or notifying failed.
    #[error("topic `{topic}`: cannot publish: {reason}")]
    Send { topic: String, reason: String },
    /// Receiving failed.
    #[error("topic `{topic}`: cannot receive: {reason}")]
    Receive { topic: String, reason: String },
    /// The WaitSet could not be created, attached or waited on.
    #[error("wait: {0}")]
    Wait(String),
    /// The selected wake strategy is not implemented yet.
    #[error("wake strategy `{0}` is not implemented yet")]
    Unsupported(&'static str),
    /// A real-time setting was refused and the strict flag is set.
    #[error(transparent)]
    Realtime(#[from] taut_rt::Refused),
}

impl From<NodeError> for crate::stage::StageError {
    fn from(e: NodeError) -> Self {
        crate::stage::StageError::source(e)
    }
}

/// How a stage waits for its input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WakeStrategy {
    /// Block on the inputs' event listeners (WaitSet) with a timeout. No spinning.
    Event,
    /// Periodic loop: sleep on an absolute timer until just before the input is due,
    /// then poll it (see [`lowlat`]). Falls back to events where there is no period
    /// (before the Arm, in lockstep).
    LowLatency,
}

impl WakeStrategy {
    /// The spelling of `TAUT_WAKE` and `--mode`.
    pub fn key(self) -> &'static str {
        match self {
            Self::Event => "event",
            Self::LowLatency => "low-latency",
        }
    }

    /// The wire value in `health.wake`.
    pub fn wire(self) -> u32 {
        match self {
            Self::Event => 0,
            Self::LowLatency => 1,
        }
    }

    /// From the wire value in `health.wake`.
    pub fn from_wire(v: u32) -> Option<Self> {
        match v {
            0 => Some(Self::Event),
            1 => Some(Self::LowLatency),
            _ => None,
        }
    }
}

impl core::str::FromStr for WakeStrategy {
    type Err = NodeError;
    fn from_str(s: &str) -> Result<Self, NodeError> {
        match s {
            "event" => Ok(Self::Event),
            "low-latency" => Ok(Self::LowLatency),
            other => Err(NodeError::Config(format!(
                "{WAKE_ENV}: unknown wake strategy `{other}` (expected `event` or `low-latency`)"
            ))),
        }
    }
}

/// Checks a prefix: 1–32 characters, ASCII letters, digits, `-` or `_`.
pub fn validate_prefix(p: &str) -> Result<(), NodeError> {
    let ok = !p.is_empty()
        && p.len() <= 32
        && p.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
    if ok {
        Ok(())
    } else {
        Err(NodeError::Config(format!(
            "{PREFIX_ENV}: prefix `{p}` must be 1-32 characters of [A-Za-z0-9_-]"
        )))
    }
}

/// Builds a [`TautNode`].
#[derive(Debug, Clone)]
pub struct NodeBuilder {
    name: String,
    prefix: Option<String>,
    wake: Option<WakeStrategy>,
    signals: bool,
}

impl NodeBuilder {
    /// A node called `name` (shown in `health` and by iceoryx2's node list).
    pub fn new(name: &str) -> Self {
        Self {
            name: name.to_string(),
            prefix: None,
            wake: None,
            signals: true,
        }
    }

    /// Whether iceoryx2 handles SIGINT/SIGTERM for this node (default true). The
    /// launcher turns it off: it catches Ctrl-C itself (ctrlc) to stop the set in order.
    pub fn handle_signals(mut self, on: bool) -> Self {
        self.signals = on;
        self
    }

    /// Sets the topic prefix; default: env `TAUT_PREFIX`, else `taut`.
    pub fn prefix(mut self, prefix: &str) -> Self {
        self.prefix = Some(prefix.to_string());
        self
    }

    /// Sets the wake strategy; default: env `TAUT_WAKE`, else [`WakeStrategy::Event`].
    pub fn wake(mut self, wake: WakeStrategy) -> Self {
        self.wake = Some(wake);
        self
    }

    /// Creates the node: iceoryx2 config isolated per prefix, dead nodes cleaned,
    /// signal handler installed, heartbeat publisher open.
    pub fn create(self) -> Result<TautNode, NodeError> {
        set_log_level_from_env_or(LogLevel::Warn);
        let prefix = match self.prefix {
            Some(p) => p,
            None => std::env::var(PREFIX_ENV).unwrap_or_else(|_| DEFAULT_PREFIX.to_string()),
        };
        validate_prefix(&prefix)?;
        let wake = match self.wake {
            Some(w) => w,
            None => match std::env::var(WAKE_ENV) {
                Ok(s) => s.parse()?,
                Err(_) => WakeStrategy::Event,
            },
        };
        let rt = taut_rt::RealtimeSettings::from_env().map_err(NodeError::Config)?;
        let applied = rt.apply_start(&self.name)?;
        if wake == WakeStrategy::LowLatency {
            // Its absolute sleeps must end on time, not up to 50 µs late.
            if let Err(e) = taut_rt::tight_timer_slack() {
                eprintln!(
                    "{}: warning: cannot set the timer slack to 1 ns ({e})",
                    self.name
                );
            }
        }
        let create_err = |reason: String| NodeError::Create {
            name: self.name.clone(),
            reason,
        };
        let config = iceoryx_config(&prefix)?;
        release::note_used(&prefix);
        let node_name = NodeName::new(&self.name).map_err(|e| create_err(format!("{e:?}")))?;
        let node = iceoryx2::prelude::NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .signal_handling_mode(signal_mode(self.signals))
            .create::<ipc::Service>()
            .map_err(|e| {
                create_err(format!(
                    "{e:?}{}",
                    folder_hint(std::path::Path::new(config.global.root_path().as_str()))
                ))
            })?;
        let cleaned = node.try_cleanup_dead_nodes().cleanups;
        // Installs iceoryx2's SIGINT/SIGTERM handler now rather than at the first wait.
        let early_stop = node.wait(Duration::ZERO).is_err();
        let mut taut = TautNode {
            node,
            prefix: prefix.clone(),
            name: self.name,
            wake,
            cleaned,
            shutdown: Cell::new(early_stop),
            stats: Stats::default(),
            health: None,
            signals: self.signals,
            applied: RefCell::new(applied),
            policy: Cell::new(Some(rt)),
            _release: release::OnDrop(prefix),
        };
        taut.health = Some(taut.publisher(&topics::HEALTH)?);
        Ok(taut)
    }
}

/// Counters and state reported in the heartbeat.
#[derive(Debug, Default)]
struct Stats {
    state: Cell<u32>,
    ticks: Cell<u64>,
    rejected: Cell<u64>,
    deadline_misses: Cell<u64>,
    dropped: Cell<u64>,
    next_beat_ns: Cell<u64>,
}

/// A running taut node: ports, heartbeat, shutdown flag.
pub struct TautNode {
    node: Node<ipc::Service>,
    prefix: String,
    name: String,
    wake: WakeStrategy,
    cleaned: u64,
    shutdown: Cell<bool>,
    stats: Stats,
    health: Option<Publisher<Health>>,
    signals: bool,
    applied: RefCell<taut_rt::Applied>,
    /// The settings whose scheduling policy is still to apply ([`TautNode::enter_loop`]).
    policy: Cell<Option<taut_rt::RealtimeSettings>>,
    /// Declared last, so dropped after the node and its heartbeat port: then removes the
    /// prefix's leftover file if this was its last user ([`release_prefix`]).
    _release: release::OnDrop,
}

impl core::fmt::Debug for TautNode {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("TautNode")
            .field("name", &self.name)
            .field("prefix", &self.prefix)
            .finish()
    }
}

impl TautNode {
    /// The node name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The topic prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }
    /// The wake strategy in use.
    pub fn wake_strategy(&self) -> WakeStrategy {
        self.wake
    }
    /// What the real-time settings of the environment did so far (the affinity and
    /// `mlockall` at creation, the policy once the loop started).
    pub fn realtime(&self) -> taut_rt::Applied {
        self.applied.borrow().clone()
    }

    /// The node's loop starts: applies the scheduling policy of the environment's
    /// real-time settings (`TAUT_SCHED`) to the calling thread, once. The start-up
    /// before it (ports, loading, checks) ran at the inherited policy, so a process
    /// started beside a running set does not take a real-time priority's CPU from it
    /// while it starts. [`crate::exec::run`] calls it; a loop of its own must too.
    pub fn enter_loop(&self) -> Result<(), NodeError> {
        if let Some(rt) = self.policy.take() {
            let done = rt.apply_policy(&self.name)?;
            self.applied.borrow_mut().merge(done);
        }
        Ok(())
    }
    /// Dead nodes whose resources were cleaned when this node started.
    pub fn dead_nodes_cleaned(&self) -> u64 {
        self.cleaned
    }

    /// The iceoryx2 service name of a topic: `<prefix>/<topic>`.
    pub fn service_name(&self, topic: &str) -> String {
        format!("{}/{}", self.prefix, topic)
    }

    fn open_services<T: Sample>(
        &self,
        topic: &Topic<T>,
    ) -> Result<(PubSubFactory<T>, EventFactory), NodeError> {
        let service_err = |reason: String| NodeError::Service {
            topic: topic.name.to_string(),
            reason,
        };
        let name = ServiceName::new(&self.service_name(topic.name))
            .map_err(|e| service_err(format!("bad service name: {e:?}")))?;
        let q = topic.qos;
        let pubsub = self
            .node
            .service_builder(&name)
            .publish_subscribe::<Wire<T>>()
            .enable_safe_overflow(true)
            .history_size(q.history)
            .subscriber_max_buffer_size(MAX_BUFFER)
            .max_publishers(q.max_publishers)
            .max_subscribers(q.max_subscribers)
            .open_or_create()
            .map_err(|e| service_err(format!("{e:?}")))?;
        let event = self
            .node
            .service_builder(&name)
            .event()
            .max_notifiers(q.max_publishers + 2)
            .max_listeners(q.max_subscribers + 2)
            .open_or_create()
            .map_err(|e| service_err(format!("event service: {e:?}")))?;
        Ok((pubsub, event))
    }

    /// Opens a publisher on `topic`. Never blocks when a subscriber is full (its oldest
    /// sample is dropped). Refused with [`NodeError::PublisherRefused`] when the topic
    /// already has its maximum of publishers.
    pub fn publisher<T: Sample>(&self, topic: &Topic<T>) -> Result<Publisher<T>, NodeError> {
        let (pubsub, event) = self.open_services(topic)?;
        let port_err = |reason: String| NodeError::Port {
            topic: topic.name.to_string(),
            reason,
        };
        let publisher = pubsub
            .publisher_builder()
            .backpressure_strategy(
                iceoryx2::port::backpressure_strategy::BackpressureStrategy::DiscardData,
            )
            .create()
            .map_err(|e| match e {
                PublisherCreateError::ExceedsMaxSupportedPublishers => {
                    NodeError::PublisherRefused {
                        topic: topic.name.to_string(),
                        max: topic.qos.max_publishers,
                    }
                }
                other => port_err(format!("{other:?}")),
            })?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| port_err(format!("notifier: {e:?}")))?;
        Ok(Publisher {
            topic: topic.name,
            publisher,
            notifier,
            seq: Cell::new(0),
        })
    }

    /// Opens a subscriber on `topic` with the topic's default buffer.
    pub fn subscriber<T: Sample>(&self, topic: &Topic<T>) -> Result<Subscriber<T>, NodeError> {
        self.subscriber_with_buffer(topic, topic.qos.subscriber_buffer)
    }

    /// Opens a subscriber with its own buffer depth (1..=[`MAX_BUFFER`]), e.g. the logger's.
    pub fn subscriber_with_buffer<T: Sample>(
        &self,
        topic: &Topic<T>,
        buffer: usize,
    ) -> Result<Subscriber<T>, NodeError> {
        let (pubsub, event) = self.open_services(topic)?;
        let port_err = |reason: String| NodeError::Port {
            topic: topic.name.to_string(),
            reason,
        };
        // The listener first: a sample published after it exists always wakes us.
        let listener = event
            .listener_builder()
            .create()
            .map_err(|e| port_err(format!("listener: {e:?}")))?;
        let subscriber = pubsub
            .subscriber_builder()
            .buffer_size(buffer.clamp(1, MAX_BUFFER))
            .create()
            .map_err(|e| port_err(format!("{e:?}")))?;
        Ok(Subscriber {
            topic: topic.name,
            subscriber,
            listener,
            received: Cell::new(0),
        })
    }

    /// A WaitSet for [`TautNode::waiter`]. Keep it alive as long as the waiter.
    pub fn waitset(&self) -> Result<WaitSet<ipc::Service>, NodeError> {
        WaitSetBuilder::new()
            .signal_handling_mode(signal_mode(self.signals))
            .create::<ipc::Service>()
            .map_err(|e| NodeError::Wait(format!("cannot create WaitSet: {e:?}")))
    }

    /// A waiter woken by any of `inputs` (at most 32). See [`Waiter::wait`].
    pub fn waiter<'w, 'a>(
        &'w self,
        waitset: &'w WaitSet<ipc::Service>,
        inputs: &[&'a dyn Input],
    ) -> Result<Waiter<'w, 'a>, NodeError> {
        Waiter::new(self, waitset, inputs)
    }

    /// True once SIGINT or SIGTERM was received (latched).
    pub fn shutdown_requested(&self) -> bool {
        if !self.shutdown.get() && self.node.wait(Duration::ZERO).is_err() {
            self.shutdown.set(true);
        }
        self.shutdown.get()
    }

    /// Like [`TautNode::shutdown_requested`] without a system call (for polling loops):
    /// reads the flag iceoryx2's signal handler sets. Latched.
    pub fn termination_pending(&self) -> bool {
        if !self.shutdown.get()
            && self.signals
            && iceoryx2_bb_posix::signal::SignalHandler::termination_requested()
        {
            self.shutdown.set(true);
        }
        self.shutdown.get()
    }

    pub(crate) fn latch_shutdown(&self) {
        self.shutdown.set(true);
    }

    /// Sets the life-cycle state reported in the heartbeat.
    pub fn set_state(&self, s: NodeState) {
        self.stats.state.set(s as u32);
    }
    /// Counts processed ticks.
    pub fn add_ticks(&self, n: u64) {
        self.stats.ticks.set(self.stats.ticks.get() + n);
    }
    /// Counts rejected input samples.
    pub fn add_rejected(&self, n: u64) {
        self.stats.rejected.set(self.stats.rejected.get() + n);
    }
    /// Counts deadline misses.
    pub fn add_deadline_misses(&self, n: u64) {
        self.stats
            .deadline_misses
            .set(self.stats.deadline_misses.get() + n);
    }
    /// Counts dropped samples.
    pub fn add_dropped(&self, n: u64) {
        self.stats.dropped.set(self.stats.dropped.get() + n);
    }
    /// Sets the dropped-samples counter (for a count kept elsewhere, e.g. the logger's writer).
    pub fn set_dropped(&self, n: u64) {
        self.stats.dropped.set(n);
    }
    /// Ticks counted so far.
    pub fn ticks(&self) -> u64 {
        self.stats.ticks.get()
    }
    /// Deadline misses counted so far.
    pub fn deadline_misses(&self) -> u64 {
        self.stats.deadline_misses.get()
    }
    /// Rejected input samples counted so far.
    pub fn rejected(&self) -> u64 {
        self.stats.rejected.get()
    }

    /// Publishes a heartbeat now.
    pub fn heartbeat(&self) -> Result<(), NodeError> {
        let Some(p) = &self.health else {
            return Ok(());
        };
        let s = &self.stats;
        let mut h = Health {
            slot: taut_core::msg::NO_SLOT,
            pid: std::process::id(),
            state: s.state.get(),
            ticks: s.ticks.get(),
            rejected: s.rejected.get(),
            deadline_misses: s.deadline_misses.get(),
            dropped: s.dropped.get(),
            ..Health::default()
        };
        h.set_name(&self.name);
        h.header.tick = s.ticks.get();
        h.header.t_meas_ns = now_ns();
        s.next_beat_ns.set(h.header.t_meas_ns + HEARTBEAT_PERIOD_NS);
        p.publish(h)
    }

    /// Publishes `h` on `health` as this node's beat (name and time stamped here).
    pub fn beat(&self, h: &Health) -> Result<(), NodeError> {
        self.beat_as(&self.name, h)
    }

    /// Publishes `h` on `health` as the beat of `name`: a stage of this process's set
    /// beats under its own name, as it would in a process of its own.
    pub fn beat_as(&self, name: &str, h: &Health) -> Result<(), NodeError> {
        let Some(p) = &self.health else {
            return Ok(());
        };
        let mut h = *h;
        h.set_name(name);
        h.header.t_meas_ns = now_ns();
        self.stats
            .next_beat_ns
            .set(h.header.t_meas_ns + HEARTBEAT_PERIOD_NS);
        p.publish(h)
    }

    /// Publishes a heartbeat if one is due at `now`; returns the time the next one is due.
    pub fn heartbeat_if_due(&self, now: u64) -> Result<u64, NodeError> {
        if now >= self.stats.next_beat_ns.get() {
            self.heartbeat()?;
        }
        Ok(self.stats.next_beat_ns.get())
    }
}

mod ports;
mod release;
mod setup;
use ports::{EventFactory, PubSubFactory};
pub use ports::{Input, Publisher, Subscriber};
pub(crate) use release::note_used;
pub use release::{release_prefix, release_used, Release};
pub use setup::iceoryx_config;
use setup::{folder_hint, signal_mode};
mod wait;
pub use wait::{CommandTracker, Fired, Waiter, Wake};
mod wire;
pub use wire::Wire;

#[cfg(test)]
mod tests;
