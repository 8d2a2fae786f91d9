//! taut-controller: one control law on one slot (`wrench/a` or `wrench/b`).
//!
//! Woken by `pose`; uses the reference with the same tick. The law state is fresh on every
//! tick up to and including the first one whose reference is Running. Lockstep: a pose waits until
//! its reference arrives. Real time: the newest reference is used and a missing one counts
//! as late. Runs `control::Controller::step` and publishes a `WrenchCommand` on its slot
//! with tick/t_meas of the pose, its instance id, law, mode and internal state. Mode is
//! Active when its slot is the active slot of `system/command` (slot a before any
//! command); `--standby` keeps it in Standby until a new command epoch selects its slot.

use anyhow::{bail, Context, Result};
use clap::{Parser, ValueEnum};
use std::time::Duration;
use taut::control::{Controller, Gains, LawInput, LawKind};
use taut::msg::{
    Command, ControllerMode, LawState, NodeState, PlanPhase, Pose, PoseStatus, Reference,
    WrenchCommand,
};
use taut::node::{now_ns, CommandTracker, NodeBuilder, Subscriber, Wake};
use taut::service::CommonArgs;
use taut::topics;
use taut::trajectory::RefPoint;

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Slot {
    A,
    B,
}

#[derive(Parser, Debug)]
#[command(about = "Controller: one control law (smc-ht, pid, olc) publishing wrench commands.")]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Control law: smc-ht | pid | olc.
    #[arg(long, default_value = "smc-ht")]
    law: String,
    /// Gains: sim | exp | a TOML file.
    #[arg(long, default_value = "sim")]
    gains: String,
    /// Controller slot: a (`wrench/a`) or b (`wrench/b`).
    #[arg(long, value_enum, default_value_t = Slot::A)]
    slot: Slot,
    /// Start in Standby even if this slot is the active one.
    #[arg(long)]
    standby: bool,
}

/// Largest tick gap the law integrates over in one step.
const MAX_GAP_TICKS: u64 = 100;

/// References by tick: keeps one that is ahead of the pose for later.
struct RefQueue<'a> {
    sub: &'a Subscriber<Reference>,
    ahead: Option<Reference>,
    last: Option<Reference>,
}

impl RefQueue<'_> {
    /// The reference for tick `k`, if it has arrived.
    fn for_tick(&mut self, k: u64) -> Result<Option<Reference>> {
        loop {
            if let Some(r) = self.ahead {
                if r.header.tick == k {
                    self.last = Some(r);
                    return Ok(Some(r));
                }
                if r.header.tick > k {
                    return Ok(None);
                }
            }
            match self.sub.receive()? {
                Some(r) => self.ahead = Some(r),
                None => return Ok(None),
            }
        }
    }
}

fn main() -> Result<()> {
    let args = Args::parse();
    let robot = args.common.robot()?;
    let kind: LawKind = args
        .law
        .parse()
        .map_err(|e: String| anyhow::anyhow!("--law: {e}"))?;
    let gains = Gains::from_arg(&args.gains).context("loading the gains")?;
    let law = Controller::new(kind, &gains, &robot);
    let slot = args.slot as u32;
    let Some(topic) = topics::wrench(slot) else {
        bail!("no wrench topic for slot {slot}")
    };
    let id = (u64::from(std::process::id()) << 32) ^ (now_ns() & 0xffff_ffff);

    let node = NodeBuilder::new(&format!("controller-{}", ["a", "b"][slot as usize]))
        .create()
        .context("starting the node")?;
    let pose = node.subscriber(&topics::POSE)?;
    let refs = node.subscriber(&topics::REFERENCE)?;
    let system = node.subscriber(&topics::SYSTEM_COMMAND)?;
    let out = node.publisher(&topic)?;
    let ws = node.waitset()?;
    let mut waiter = node.waiter(&ws, &[&pose, &refs, &system])?;
    let mut queue = RefQueue {
        sub: &refs,
        ahead: None,
        last: None,
    };
    let mut cmds = CommandTracker::default();
    let mut standby_until_epoch_after: Option<u64> = args.standby.then_some(0);
    let mut state = LawState::default();
    let mut pending: Option<Pose> = None;
    let mut started = false;
    let dt_s = args.common.dt_s();
    let mut last_tick: Option<u64> = None;
    node.set_state(NodeState::Ready);
    loop {
        if waiter.wait(Duration::from_secs(1))? == Wake::Shutdown {
            break;
        }
        if cmds.update(&system)? {
            if cmds.command() == Some(Command::Shutdown) {
                break;
            }
            if let (Some(c), Some(e)) = (cmds.latest, standby_until_epoch_after) {
                if e == 0 {
                    standby_until_epoch_after = Some(c.epoch.max(1)); // history: wait for a newer one
                } else if c.epoch > e && c.active_slot == slot {
                    standby_until_epoch_after = None;
                }
            }
        }
        let active_slot = cmds.latest.map_or(0, |c| c.active_slot);
        let mode = if active_slot == slot && standby_until_epoch_after.is_none() {
            ControllerMode::Active
        } else {
            ControllerMode::Standby
        };
        if let Some(p) = pose.latest()? {
            // A stale pose (tracking lost, NaN, jump) is no measurement: no command for
            // its tick, so tension holds gravity (FAULTS 8).
            pending = (p.status == PoseStatus::Valid as u32).then_some(p);
        }
        let Some(p) = pending else { continue };
        let r = match queue.for_tick(p.header.tick)? {
            Some(r) => r,
            None if args.common.lockstep => continue, // wait for the reference
            None => match queue.ahead.or(queue.last) {
                Some(r) => {
                    node.add_deadline_misses(1); // late reference: use the newest
                    r
                }
                None => continue,
            },
        };
        pending = None;
        if !started {
            // Until the trajectory starts (and at its first tick) the law starts afresh
            // every tick, as `closed_loop::run` does at t = 0: the idle frames before Arm,
            // whose number depends on start-up timing, leave no integral or filter state
            // behind, so lockstep runs are reproducible.
            state = LawState::default();
            started = r.phase == PlanPhase::Running as u32;
        }
        let reference = RefPoint {
            position: r.position_m.into(),
            velocity: r.velocity_mps.into(),
            acceleration: r.acceleration_mps2.into(),
        };
        // Time since the last measurement the law saw: ticks can be skipped (a stale pose,
        // a late process), and the observer and integral must see the real gap. Bounded so
        // that a long outage does not become one huge step.
        let gap = last_tick.map_or(1, |t| {
            p.header.tick.saturating_sub(t).clamp(1, MAX_GAP_TICKS)
        });
        last_tick = Some(p.header.tick);
        let input = LawInput {
            measured_m: p.position_m.into(),
            measured_velocity_mps: None,
            reference,
            dt_s: dt_s * gap as f64,
        };
        let o = law.step(&mut state, &input);
        let mut cmd = WrenchCommand {
            controller_id: id,
            law: kind.id() as u32,
            mode: mode as u32,
            jacobian_position_m: o.jacobian_position_m.into(),
            error_m: o.error_m.into(),
            velocity_est_mps: o.velocity_est_mps.into(),
            state,
            ..WrenchCommand::default()
        };
        cmd.wrench_n[..3].copy_from_slice(o.wrench_n.as_slice());
        cmd.header.tick = p.header.tick;
        cmd.header.t_meas_ns = p.header.t_meas_ns;
        out.publish(cmd)?;
        node.add_ticks(1);
        node.set_state(match mode {
            ControllerMode::Active => NodeState::Running,
            ControllerMode::Standby => NodeState::Holding,
        });
    }
    node.set_state(NodeState::Stopping);
    node.heartbeat()?;
    Ok(())
}
