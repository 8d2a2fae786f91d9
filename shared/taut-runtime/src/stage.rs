//! The stage: what every taut process is, as pure logic with time passed in.
//!
//! A process is one [`Stage`]: `start` once, then [`Stage::step`] for every input
//! sample, [`Stage::on_deadline`] when a time it asked for has come, `on_command` /
//! `activate` / `deactivate` when an operator command takes effect at its tick, and
//! `stop` at the end. The stage never touches the transport: it takes typed samples
//! and puts typed samples into its [`Context`]; the executor ([`crate::exec`])
//! owns the ports, the waiting, the heartbeat, shutdown and the command schedule. So
//! the same stage runs in real time, in lockstep and in replay, and its unit tests
//! need no processes: [`testing::Harness`] drives a stage by hand.
//!
//! **Commands at a tick.** Every `system/command` carries `at_tick`. The driver
//! applies it *before the first output of tick ≥ `at_tick`*: for most stages that is
//! before the first input of that tick; a stage that produces ahead of its input (the
//! planner publishes the reference for k+1 on pose k, the sim publishes frame k+1 after
//! the command of tick k) says so with [`Stage::next_tick`]. Every process applies a
//! command at the same tick boundary, whatever the scheduling.
//!
//! The shapes follow copper-rs's tasks (a pure `process` with the runtime owning the
//! loop) and ros2_control's controller lifecycle (activate/deactivate at an update
//! boundary), with the command schedule that a bumpless hot-swap needs.

use taut_core::msg::{Command, FaultKind, NodeState, Slot, SystemCommand};

/// An operator command as a stage sees it, when it takes effect.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Order {
    /// What to do (never `Shutdown`: the driver ends the loop itself).
    pub command: Command,
    /// The slot that drives from `at_tick` on.
    pub active_slot: Slot,
    /// The command's epoch (+1 at every deliberate change).
    pub epoch: u64,
    /// The tick it takes effect at (0 = at once).
    pub at_tick: u64,
    /// Published before this process started (a late joiner's history): a restarted
    /// process must not act on an Arm meant for its predecessor.
    pub history: bool,
}

impl Order {
    /// Decodes a `system/command`; `None` for an unknown command or slot.
    pub fn from_wire(c: &SystemCommand, started_ns: u64) -> Option<Order> {
        Some(Order {
            command: c.command().ok()?,
            active_slot: c.active_slot().ok()?,
            epoch: c.epoch,
            at_tick: c.at_tick,
            history: c.header.t_pub_ns < started_ns,
        })
    }

    /// True for a fresh (not history) Arm: the operator's re-arm.
    pub fn is_fresh_arm(&self) -> bool {
        self.command == Command::Arm && !self.history
    }
}

/// An input a stage reads itself, from a device or link it owns ([`Stage::poll_inputs`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Polled<I> {
    /// The control tick it belongs to (it reaches [`Stage::step`] in tick order).
    pub tick: u64,
    /// When it was received, monotonic ns (the start of the stage's hop; 0 unknown).
    pub t_recv_ns: u64,
    /// The input.
    pub item: I,
}

/// An error a stage cannot ride through; the driver latches [`FaultKind::StageError`],
/// beats it and ends the process (the supervisor decides about a restart).
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    /// Something below the stage failed (the transport, a device), with its error.
    #[error(transparent)]
    Source(Box<dyn std::error::Error + Send + Sync + 'static>),
    /// The stage's own failure, described.
    #[error("{0}")]
    Failed(String),
}

impl StageError {
    /// A failure below the stage, kept with its source.
    pub fn source(e: impl std::error::Error + Send + Sync + 'static) -> Self {
        StageError::Source(Box::new(e))
    }
}

/// How a run is clocked: the same for every stage of a set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clock {
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// Lockstep: the sim advances only when a tick's drive command has arrived; time
    /// stands still between ticks, so deadlines are not counted.
    pub lockstep: bool,
    /// Monotonic time at which this process started, ns.
    pub started_ns: u64,
}

impl Clock {
    /// The control period, ns.
    pub fn period_ns(&self) -> u64 {
        taut_core::timing::period_ns(self.rate_hz)
    }
    /// The control period, s.
    pub fn dt_s(&self) -> f64 {
        1.0 / self.rate_hz
    }
}

/// A latched fault: what, at which tick and time, how much.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    /// What latched.
    pub kind: FaultKind,
    /// The tick at which it latched.
    pub tick: u64,
    /// The monotonic time at which it latched, ns.
    pub time_ns: u64,
    /// Its value, in the unit [`FaultKind`] gives.
    pub value: f64,
}

/// What a node reports in its heartbeat, kept by the driver and written by the stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HealthState {
    /// Life-cycle state.
    pub state: NodeState,
    /// Ticks processed.
    pub ticks: u64,
    /// Input samples rejected.
    pub rejected: u64,
    /// Deadline misses.
    pub deadline_misses: u64,
    /// Samples dropped.
    pub dropped: u64,
    /// The latched fault, if any.
    pub fault: Option<Fault>,
    /// The controller slot, for a controller.
    pub slot: Option<Slot>,
    /// Commands applied after their tick had passed.
    pub late_commands: u64,
}

impl Default for HealthState {
    fn default() -> Self {
        Self {
            state: NodeState::Starting,
            ticks: 0,
            rejected: 0,
            deadline_misses: 0,
            dropped: 0,
            fault: None,
            slot: None,
            late_commands: 0,
        }
    }
}

/// Slot switches remembered for [`Context::active_slot_at`].
const SLOT_HISTORY: usize = 8;

/// Everything a stage may read and write during one call: time, tick, the operator's
/// state, its outputs and its health. The driver owns one and reuses it.
#[derive(Debug)]
pub struct Context<O> {
    now_ns: u64,
    tick: u64,
    clock: Clock,
    /// (from tick, slot), newest last.
    slots: [(u64, Slot); SLOT_HISTORY],
    n_slots: usize,
    out: Vec<O>,
    wake_at: Option<u64>,
    shutdown: bool,
    health: HealthState,
}

impl<O> Context<O> {
    /// A context for `clock`; slot A drives until a command says otherwise.
    pub fn new(clock: Clock) -> Self {
        Self {
            now_ns: clock.started_ns,
            tick: 0,
            clock,
            slots: [(0, Slot::A); SLOT_HISTORY],
            n_slots: 1,
            out: Vec::with_capacity(16),
            wake_at: None,
            shutdown: false,
            health: HealthState::default(),
        }
    }

    /// Monotonic time of this call, ns.
    pub fn now_ns(&self) -> u64 {
        self.now_ns
    }
    /// The tick of the input being handled (or the newest one seen).
    pub fn tick(&self) -> u64 {
        self.tick
    }
    /// The run's clock.
    pub fn clock(&self) -> &Clock {
        &self.clock
    }
    /// Lockstep mode.
    pub fn lockstep(&self) -> bool {
        self.clock.lockstep
    }

    /// The controller slot that drives now.
    pub fn active_slot(&self) -> Slot {
        self.slots[self.n_slots - 1].1
    }

    /// The controller slot that drove at `tick` (for a sample of an older tick that
    /// arrives after a switch). Ticks older than the remembered switches get the oldest.
    pub fn active_slot_at(&self, tick: u64) -> Slot {
        self.slots[..self.n_slots]
            .iter()
            .rev()
            .find(|(from, _)| *from <= tick)
            .map_or(self.slots[0].1, |(_, s)| *s)
    }

    /// Queues a sample for publishing after this call.
    pub fn publish(&mut self, o: O) {
        self.out.push(o);
    }

    /// Sets the stage's one deadline: [`Stage::on_deadline`] is called once the
    /// monotonic time `t_ns` has come, unless the stage moves or clears it first. It
    /// replaces any earlier deadline, and stays until it fires (the driver clears it
    /// then: ask again in `on_deadline` for another) or is replaced.
    pub fn wake_at(&mut self, t_ns: u64) {
        self.wake_at = Some(t_ns);
    }

    /// Clears the stage's deadline.
    pub fn clear_wake(&mut self) {
        self.wake_at = None;
    }

    /// The stage's deadline, if it has one.
    pub fn deadline(&self) -> Option<u64> {
        self.wake_at
    }

    /// Ends the process after this call (e.g. the sim's `--duration`).
    pub fn request_shutdown(&mut self) {
        self.shutdown = true;
    }

    /// Sets the life-cycle state reported in the heartbeat. A node's Fault always names
    /// its kind: Fault with no fault latched latches [`FaultKind::StageError`], so the
    /// launcher never reads a kindless Fault state.
    pub fn set_state(&mut self, s: NodeState) {
        if s == NodeState::Fault && self.health.fault.is_none() {
            self.latch_fault(FaultKind::StageError, 0.0);
        }
        self.health.state = s;
    }
    /// Sets the controller slot reported in the heartbeat.
    pub fn set_slot(&mut self, s: Slot) {
        self.health.slot = Some(s);
    }
    /// Counts a processed tick.
    pub fn count_tick(&mut self) {
        self.health.ticks += 1;
    }
    /// Counts rejected input samples.
    pub fn count_rejected(&mut self, n: u64) {
        self.health.rejected += n;
    }
    /// Counts deadline misses.
    pub fn count_deadline_misses(&mut self, n: u64) {
        self.health.deadline_misses += n;
    }
    /// Sets the dropped-samples count.
    pub fn set_dropped(&mut self, n: u64) {
        self.health.dropped = n;
    }

    /// Latches a fault at the current tick and time (the first one stays until
    /// [`Context::clear_fault`]); the driver beats it at once.
    pub fn latch_fault(&mut self, kind: FaultKind, value: f64) {
        if self.health.fault.is_none() {
            self.health.fault = Some(Fault {
                kind,
                tick: self.tick,
                time_ns: self.now_ns,
                value,
            });
        }
    }
    /// Clears the latched fault (an operator's re-arm).
    pub fn clear_fault(&mut self) {
        self.health.fault = None;
    }
    /// The latched fault.
    pub fn fault(&self) -> Option<Fault> {
        self.health.fault
    }
    /// The health so far.
    pub fn health(&self) -> &HealthState {
        &self.health
    }

    // --- for the driver (and the test harness) --------------------------------------

    pub(crate) fn begin(&mut self, now_ns: u64, tick: u64) {
        self.now_ns = now_ns;
        self.tick = self.tick.max(tick);
    }
    pub(crate) fn select_slot(&mut self, from_tick: u64, slot: Slot) {
        if self.active_slot() == slot {
            return;
        }
        if self.n_slots == SLOT_HISTORY {
            self.slots.copy_within(1.., 0);
            self.n_slots -= 1;
        }
        self.slots[self.n_slots] = (from_tick, slot);
        self.n_slots += 1;
    }
    pub(crate) fn count_late_command(&mut self) {
        self.health.late_commands += 1;
    }
    pub(crate) fn take_outputs(&mut self) -> std::vec::Drain<'_, O> {
        self.out.drain(..)
    }
    /// The deadline, if it has come at `now_ns` (cleared: it fires once).
    pub(crate) fn fire_deadline(&mut self, now_ns: u64) -> bool {
        if self.wake_at.is_some_and(|d| now_ns >= d) {
            self.wake_at = None;
            return true;
        }
        false
    }
    /// True once the stage asked to end the process.
    pub fn shutdown_requested(&self) -> bool {
        self.shutdown
    }
}

/// One taut process's logic. See the module docs for the life cycle.
pub trait Stage {
    /// The samples it takes: an enum over its input topics (or sources).
    type In;
    /// The samples it publishes: an enum over its output topics.
    type Out;

    /// Called once, before the first input.
    fn start(&mut self, cx: &mut Context<Self::Out>) -> Result<(), StageError> {
        let _ = cx;
        Ok(())
    }

    /// One input sample, in tick order across the inputs (ties: in the order the inputs
    /// were declared).
    fn step(&mut self, input: Self::In, cx: &mut Context<Self::Out>) -> Result<(), StageError>;

    /// Inputs the stage reads itself from a device or link it owns (a camera source), on
    /// every wake of the driver, after the ports are read: each joins the wake's batch
    /// and reaches [`Stage::step`] in tick order, after the commands due at its tick,
    /// like a port's sample. Must not publish; may ask for the wake its link needs
    /// ([`Context::wake_at`]). Never blocks. The fd that wakes the driver for it is a
    /// port of its own ([`crate::node::Ports::wake_on`]).
    fn poll_inputs(
        &mut self,
        cx: &mut Context<Self::Out>,
        out: &mut Vec<Polled<Self::In>>,
    ) -> Result<(), StageError> {
        let _ = (cx, out);
        Ok(())
    }

    /// The time asked for with [`Context::wake_at`] has come (watchdogs, timers, the
    /// sim's clock). Called with no input.
    fn on_deadline(&mut self, cx: &mut Context<Self::Out>) -> Result<(), StageError> {
        let _ = cx;
        Ok(())
    }

    /// An operator command takes effect now (its tick has come).
    fn on_command(&mut self, order: &Order, cx: &mut Context<Self::Out>) -> Result<(), StageError> {
        let _ = (order, cx);
        Ok(())
    }

    /// The controller slot this stage publishes on, if it is a controller: the driver
    /// then calls [`Stage::activate`] and [`Stage::deactivate`] when the active slot
    /// becomes, or stops being, this one.
    fn slot(&self) -> Option<Slot> {
        None
    }

    /// This stage's slot became the active one at `tick` (a fresh command selected it).
    fn activate(&mut self, order: &Order, cx: &mut Context<Self::Out>) {
        let _ = (order, cx);
    }

    /// This stage's slot stopped being the active one at `tick`.
    fn deactivate(&mut self, order: &Order, cx: &mut Context<Self::Out>) {
        let _ = (order, cx);
    }

    /// The tick of this stage's next output when it produces ahead of its input (see the
    /// module docs); `None`: the tick of the input being handled.
    fn next_tick(&self) -> Option<u64> {
        None
    }

    /// The loop ends (shutdown): last outputs, e.g. the drives safe.
    fn stop(&mut self, cx: &mut Context<Self::Out>) {
        let _ = cx;
    }
}

/// The command schedule: operator commands waiting for their tick.
#[derive(Debug, Default)]
pub struct Schedule {
    pending: Vec<Order>,
    last_epoch: Option<u64>,
}

impl Schedule {
    /// Queues `order` until its tick; an order whose epoch is not newer than the last one
    /// queued (a re-sent command) is dropped. Nothing is returned: a command the stage
    /// never sees (an unknown command or slot) is filtered out before, by
    /// [`Order::from_wire`].
    pub fn push(&mut self, order: Order) {
        if self.last_epoch.is_some_and(|e| order.epoch <= e) {
            return;
        }
        self.last_epoch = Some(order.epoch);
        self.pending.push(order);
    }

    /// Removes and returns the first command due at `tick` (at_tick ≤ tick, or 0).
    pub fn pop_due(&mut self, tick: u64) -> Option<Order> {
        let i = self
            .pending
            .iter()
            .position(|o| o.at_tick == 0 || o.at_tick <= tick)?;
        Some(self.pending.remove(i))
    }

    /// Commands still waiting.
    pub fn len(&self) -> usize {
        self.pending.len()
    }

    /// True when nothing waits.
    pub fn is_empty(&self) -> bool {
        self.pending.is_empty()
    }
}

/// Applies one due order to a stage: the slot switch (with activate/deactivate for a
/// controller), then `on_command`. `tick` is the tick the stage is about to handle; an
/// order whose tick has passed counts as late.
pub fn apply_order<S: Stage>(
    stage: &mut S,
    order: &Order,
    tick: u64,
    cx: &mut Context<S::Out>,
) -> Result<(), StageError> {
    if order.at_tick != 0 && order.at_tick < tick && !order.history {
        cx.count_late_command();
    }
    let from = if order.at_tick == 0 {
        tick
    } else {
        order.at_tick
    };
    let before = cx.active_slot();
    // Only a command that selects (Arm, Select) moves the slot; Stop, Standby and Fault
    // leave it, so a stop never hands control to a restarted controller.
    let selects = matches!(order.command, Command::Arm | Command::Select);
    if selects {
        cx.select_slot(from, order.active_slot);
    }
    if let Some(mine) = stage.slot() {
        let now_active = cx.active_slot() == mine;
        if selects && !order.history && now_active {
            stage.activate(order, cx);
        } else if before == mine && !now_active {
            stage.deactivate(order, cx);
        }
    }
    stage.on_command(order, cx)
}

/// Driving a stage by hand, for unit tests: no processes, no transport, time chosen by
/// the test.
pub mod testing {
    use super::*;

    /// A stage with its context and the outputs of the last call.
    #[derive(Debug)]
    pub struct Harness<S: Stage> {
        /// The stage under test.
        pub stage: S,
        /// Its context.
        pub cx: Context<S::Out>,
        /// What the stage published in `start`.
        pub started: Vec<S::Out>,
        schedule: Schedule,
        epoch: u64,
    }

    impl<S: Stage> Harness<S> {
        /// Starts `stage` at 1 kHz, real time, at t = 1 s.
        pub fn new(stage: S) -> Result<Self, StageError> {
            Self::with_clock(
                stage,
                Clock {
                    rate_hz: 1000.0,
                    lockstep: false,
                    started_ns: 1_000_000_000,
                },
            )
        }

        /// Starts `stage` with `clock`.
        pub fn with_clock(mut stage: S, clock: Clock) -> Result<Self, StageError> {
            let mut cx = Context::new(clock);
            stage.start(&mut cx)?;
            let started = cx.take_outputs().collect();
            Ok(Self {
                stage,
                cx,
                started,
                schedule: Schedule::default(),
                epoch: 0,
            })
        }

        /// Schedules an operator command (fresh, next epoch) for `at_tick`.
        pub fn command(&mut self, command: Command, slot: Slot, at_tick: u64) {
            self.epoch += 1;
            self.schedule.push(Order {
                command,
                active_slot: slot,
                epoch: self.epoch,
                at_tick,
                history: false,
            });
        }

        /// Schedules a command that predates the process (a late joiner's history).
        pub fn history(&mut self, command: Command, slot: Slot) {
            self.epoch += 1;
            self.schedule.push(Order {
                command,
                active_slot: slot,
                epoch: self.epoch,
                at_tick: 0,
                history: true,
            });
        }

        fn apply_due(&mut self, tick: u64) -> Result<(), StageError> {
            let due = self.stage.next_tick().map_or(tick, |n| n.max(tick));
            while let Some(o) = self.schedule.pop_due(due) {
                apply_order(&mut self.stage, &o, due, &mut self.cx)?;
            }
            Ok(())
        }

        /// Hands `input` of `tick` to the stage at `now_ns`; returns what it published.
        pub fn step(
            &mut self,
            input: S::In,
            tick: u64,
            now_ns: u64,
        ) -> Result<Vec<S::Out>, StageError> {
            self.cx.begin(now_ns, tick);
            self.apply_due(tick)?;
            self.cx.begin(now_ns, tick);
            self.stage.step(input, &mut self.cx)?;
            Ok(self.cx.take_outputs().collect())
        }

        /// A wake of the driver at `now_ns` with no port input: the stage's own inputs
        /// ([`Stage::poll_inputs`]) in tick order, each after the commands due at its
        /// tick, then its deadline if it has come. Returns what it published.
        pub fn poll(&mut self, now_ns: u64) -> Result<Vec<S::Out>, StageError> {
            let tick = self.cx.tick();
            self.cx.begin(now_ns, tick);
            self.apply_due(tick)?;
            let mut polled = Vec::new();
            self.stage.poll_inputs(&mut self.cx, &mut polled)?;
            polled.sort_by_key(|p| p.tick);
            let mut out: Vec<S::Out> = self.cx.take_outputs().collect();
            for p in polled {
                self.cx.begin(now_ns, p.tick);
                self.apply_due(p.tick)?;
                self.cx.begin(now_ns, p.tick);
                self.stage.step(p.item, &mut self.cx)?;
                out.extend(self.cx.take_outputs());
            }
            if self.cx.fire_deadline(now_ns) {
                let tick = self.cx.tick();
                self.apply_due(tick)?;
                self.cx.begin(now_ns, tick);
                self.stage.on_deadline(&mut self.cx)?;
                out.extend(self.cx.take_outputs());
            }
            Ok(out)
        }

        /// Calls the stage's deadline at `now_ns`, as the driver does once the deadline
        /// has come (it is cleared first); returns what it published.
        pub fn deadline(&mut self, now_ns: u64) -> Result<Vec<S::Out>, StageError> {
            let tick = self.cx.tick();
            self.cx.begin(now_ns, tick);
            self.apply_due(tick)?;
            self.cx.clear_wake();
            self.stage.on_deadline(&mut self.cx)?;
            Ok(self.cx.take_outputs().collect())
        }

        /// The stage's deadline.
        pub fn wake(&self) -> Option<u64> {
            self.cx.deadline()
        }

        /// Stops the stage; returns its last outputs.
        pub fn stop(&mut self) -> Vec<S::Out> {
            self.stage.stop(&mut self.cx);
            self.cx.take_outputs().collect()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::testing::Harness;
    use super::*;

    /// Echoes every input with the slot in force; records the orders it was given.
    #[derive(Debug, Default)]
    struct Echo {
        slot: Option<Slot>,
        orders: Vec<(Command, u64)>,
        active: Vec<u64>,
        inactive: Vec<u64>,
    }

    impl Stage for Echo {
        type In = u64;
        type Out = (u64, Slot);
        fn step(&mut self, input: u64, cx: &mut Context<(u64, Slot)>) -> Result<(), StageError> {
            let s = cx.active_slot();
            cx.publish((input, s));
            Ok(())
        }
        fn on_command(
            &mut self,
            o: &Order,
            cx: &mut Context<(u64, Slot)>,
        ) -> Result<(), StageError> {
            self.orders.push((o.command, cx.tick()));
            Ok(())
        }
        fn slot(&self) -> Option<Slot> {
            self.slot
        }
        fn activate(&mut self, _: &Order, cx: &mut Context<(u64, Slot)>) {
            self.active.push(cx.tick());
        }
        fn deactivate(&mut self, _: &Order, cx: &mut Context<(u64, Slot)>) {
            self.inactive.push(cx.tick());
        }
    }

    /// Contract: a heartbeat's Fault state always carries a kind. A regression: a stage
    /// that sets Fault without latching one, read by the launcher as "state Fault (its
    /// heartbeat names no kind)".
    #[test]
    fn a_fault_state_without_a_latched_fault_latches_a_stage_error() -> Result<(), StageError> {
        let mut h = Harness::new(Echo::default())?;
        h.cx.latch_fault(FaultKind::LostTracking, 3.0);
        h.cx.set_state(NodeState::Fault);
        assert_eq!(h.cx.fault().map(|f| f.kind), Some(FaultKind::LostTracking));
        h.cx.clear_fault();
        h.cx.set_state(NodeState::Fault);
        assert_eq!(h.cx.fault().map(|f| f.kind), Some(FaultKind::StageError));
        Ok(())
    }

    #[test]
    fn a_command_takes_effect_before_the_first_input_of_its_tick() -> Result<(), StageError> {
        let mut h = Harness::new(Echo::default())?;
        h.command(Command::Select, Slot::B, 5);
        let mut seen = Vec::new();
        for k in 3..8 {
            seen.extend(h.step(k, k, 0)?);
        }
        assert_eq!(
            seen,
            [
                (3, Slot::A),
                (4, Slot::A),
                (5, Slot::B),
                (6, Slot::B),
                (7, Slot::B)
            ]
        );
        assert_eq!(h.stage.orders, [(Command::Select, 5)]);
        assert_eq!(h.cx.active_slot_at(4), Slot::A);
        assert_eq!(h.cx.active_slot_at(5), Slot::B);
        assert_eq!(h.cx.health().late_commands, 0);
        Ok(())
    }

    #[test]
    fn a_controller_is_activated_and_deactivated_at_the_switch_tick() -> Result<(), StageError> {
        let mut a = Harness::new(Echo {
            slot: Some(Slot::A),
            ..Echo::default()
        })?;
        let mut b = Harness::new(Echo {
            slot: Some(Slot::B),
            ..Echo::default()
        })?;
        for h in [&mut a, &mut b] {
            h.command(Command::Arm, Slot::A, 2);
            h.command(Command::Select, Slot::B, 10);
            for k in 0..12 {
                h.step(k, k, 0)?;
            }
        }
        assert_eq!(
            (a.stage.active.as_slice(), a.stage.inactive.as_slice()),
            (&[2][..], &[10][..])
        );
        assert_eq!(
            (b.stage.active.as_slice(), b.stage.inactive.as_slice()),
            (&[10][..], &[][..])
        );
        Ok(())
    }

    #[test]
    fn history_and_stop_never_activate_a_restarted_controller() -> Result<(), StageError> {
        let mut a = Harness::new(Echo {
            slot: Some(Slot::A),
            ..Echo::default()
        })?;
        a.history(Command::Arm, Slot::A);
        a.step(1, 1, 0)?;
        a.command(Command::Stop, Slot::A, 3);
        a.command(Command::Fault, Slot::A, 4);
        for k in 2..6 {
            a.step(k, k, 0)?;
        }
        assert!(a.stage.active.is_empty());
        a.command(Command::Arm, Slot::A, 7);
        for k in 6..9 {
            a.step(k, k, 0)?;
        }
        assert_eq!(a.stage.active, [7]);
        Ok(())
    }

    #[test]
    fn a_command_that_arrives_after_its_tick_is_applied_at_once_and_counted_late(
    ) -> Result<(), StageError> {
        let mut h = Harness::new(Echo::default())?;
        h.step(20, 20, 0)?;
        h.command(Command::Select, Slot::B, 15);
        let out = h.step(21, 21, 0)?;
        assert_eq!(out, [(21, Slot::B)]);
        assert_eq!(h.cx.health().late_commands, 1);
        Ok(())
    }

    #[test]
    fn a_resent_epoch_is_ignored() {
        let mut s = Schedule::default();
        let o = Order {
            command: Command::Arm,
            active_slot: Slot::A,
            epoch: 4,
            at_tick: 0,
            history: false,
        };
        s.push(o);
        s.push(o);
        s.push(Order { epoch: 3, ..o });
        assert_eq!(s.len(), 2 - 1);
        assert_eq!(s.pop_due(0), Some(o));
        assert!(s.is_empty());
    }
}
