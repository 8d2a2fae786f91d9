//! taut-sim: the physical world when no robot is attached.
//!
//! Tick k: publish `camera` (noisy, delayed), `sim/sensors` and `sim/truth` for k, get the
//! `drive/command` for tick k, advance the plant one period. Real time: the command is the
//! newest one when the absolute deadline k+1 comes (a command for another tick is a
//! deadline miss; the previous setpoints are held). Lockstep: wait until the command for k
//! arrives. Before `system/command` says Arm the world is frozen (plant not stepped) and
//! frames go out at `--idle-rate`, so every stage can come up and report ready; ticks keep
//! counting so the chain runs on them. The world restarts (noise from its seed) at the first armed
//! tick, so the idle period leaves no trace. Until a first drive command arrives the plant holds
//! its initial (gravity-holding) tensions. Stops on Shutdown, SIGINT/SIGTERM or `--duration`.

use anyhow::{bail, Context, Result};
use clap::Parser;
use std::path::PathBuf;
use std::time::Duration;
use taut::msg::{CameraFrame, Command, DriveCommand, Header, NodeState, SensorFrame, Truth};
use taut::node::{now_ns, CommandTracker, NodeBuilder, PeriodicTimer, Publisher, Wake};
use taut::plant::{Plant, PlantParams};
use taut::service::CommonArgs;
use taut::topics;

#[derive(Parser, Debug)]
#[command(about = "The simulated robot: plant, drives, force sensors, encoders and camera.")]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Plant file (TOML, true-world mismatch); default: the built-in lab world.
    #[arg(long)]
    plant: Option<PathBuf>,
    /// Stop after this much simulated time once armed, s.
    #[arg(long)]
    duration: Option<f64>,
    /// Frame rate while not armed (world frozen), Hz.
    #[arg(long, default_value_t = 10.0)]
    idle_rate: f64,
    /// Fault injection: the camera loses the platform this many seconds after Arm
    /// (frames report tracked = 0) ...
    #[arg(long, value_name = "S")]
    lose_tracking_at: Option<f64>,
    /// ... for this long, s (default 0.5).
    #[arg(long, value_name = "S", default_value_t = 0.5)]
    lose_tracking_for: f64,
}

struct World {
    plant: Plant,
    /// Armed ticks during which the camera reports the platform as lost.
    blind: Option<(u64, u64)>,
    k_armed: u64,
    setpoints: Vec<f64>,
    camera: Publisher<CameraFrame>,
    sensors: Publisher<SensorFrame>,
    truth: Publisher<Truth>,
}

impl World {
    fn publish(&mut self, k: u64) -> Result<()> {
        let header = Header {
            tick: k,
            t_meas_ns: now_ns(),
            ..Header::default()
        };
        let cam = CameraFrame {
            header,
            position_m: self.plant.camera().into(),
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            tracked: u32::from(
                !self
                    .blind
                    .is_some_and(|(a, b)| self.k_armed >= a && self.k_armed < b),
            ),
            _pad: 0,
        };
        self.camera.publish(cam)?;
        let mut s = SensorFrame {
            header,
            ..SensorFrame::default()
        };
        let n = self.setpoints.len().min(taut::msg::MAX_CABLES);
        s.n_cables = n as u32;
        s.tension_n[..n].copy_from_slice(&self.plant.measured_tensions_n()[..n]);
        s.cable_length_m[..n].copy_from_slice(&self.plant.cable_lengths_m()[..n]);
        self.sensors.publish(s)?;
        let (p, v) = self.plant.truth();
        self.truth.publish(Truth {
            header,
            position_m: p.into(),
            velocity_mps: v.into(),
        })?;
        Ok(())
    }

    /// Takes a command's tensions if it is for tick `k`; returns whether it was.
    fn apply(&mut self, cmd: Option<DriveCommand>, k: u64) -> bool {
        match cmd {
            Some(c) if c.header.tick == k && taut::msg::all_finite(&c.tension_n) => {
                let n = self.setpoints.len();
                self.setpoints.copy_from_slice(&c.tension_n[..n]);
                true
            }
            _ => false,
        }
    }
}

fn main() -> Result<()> {
    let args = Args::parse();
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if !positive(args.idle_rate) {
        bail!(
            "--idle-rate: must be a finite number > 0 Hz, got {}",
            args.idle_rate
        );
    }
    if let Some(d) = args.duration.filter(|d| !positive(*d)) {
        bail!("--duration: must be a finite number > 0 s, got {d}");
    }
    if let Some(at) = args
        .lose_tracking_at
        .filter(|v| !(v.is_finite() && *v >= 0.0))
    {
        bail!("--lose-tracking-at: must be a finite number >= 0 s, got {at}");
    }
    if !(args.lose_tracking_for.is_finite() && args.lose_tracking_for >= 0.0) {
        bail!(
            "--lose-tracking-for: must be a finite number >= 0 s, got {}",
            args.lose_tracking_for
        );
    }
    let robot = args.common.robot()?;
    let params = match &args.plant {
        Some(p) => PlantParams::load(p).context("loading the plant")?,
        None => PlantParams::lab_default(),
    };
    let node = NodeBuilder::new("sim")
        .create()
        .context("starting the node")?;
    let plant = Plant::new(&robot, params, robot.home_m);
    let dt_s = args.common.dt_s();
    let blind = args.lose_tracking_at.map(|at| {
        let a = (at / dt_s).round() as u64;
        (a, a + (args.lose_tracking_for / dt_s).round() as u64)
    });
    let mut w = World {
        setpoints: plant.measured_tensions_n().to_vec(),
        plant,
        blind,
        k_armed: 0,
        camera: node.publisher(&topics::CAMERA)?,
        sensors: node.publisher(&topics::SIM_SENSORS)?,
        truth: node.publisher(&topics::SIM_TRUTH)?,
    };
    let drive = node.subscriber(&topics::DRIVE_COMMAND)?;
    let system = node.subscriber(&topics::SYSTEM_COMMAND)?;
    let ws = node.waitset()?;
    let mut waiter = node.waiter(&ws, &[&drive, &system])?;
    let period_ns = args.common.period_ns();
    let idle = Duration::from_secs_f64(1.0 / args.idle_rate);
    let mut cmds = CommandTracker::default();
    let mut k = 0u64;
    let mut timer: Option<PeriodicTimer> = None;
    node.set_state(NodeState::Ready);
    while !node.shutdown_requested() {
        cmds.update(&system)?;
        // Arm takes effect at its tick (`at_tick`), the same tick the planner starts on.
        let arm_due = cmds.latest.is_some_and(|c| k >= c.at_tick);
        match cmds.command() {
            Some(Command::Shutdown) => break,
            Some(Command::Arm) if arm_due || w.k_armed > 0 => {}
            _ if timer.is_none() && w.k_armed == 0 => {
                // Not armed yet: frozen world, slow frames.
                w.publish(k)?;
                k += 1;
                if !idle_wait(&mut waiter, &drive, &system, &mut cmds, idle)? {
                    break;
                }
                continue;
            }
            _ => {}
        }
        if w.k_armed == 0 {
            // First armed tick. The world was frozen, but every idle frame drew camera
            // noise, and how many there were depends on start-up timing: restart the
            // world (same state, noise from its seed) so lockstep runs are reproducible.
            w.plant = Plant::new(&robot, params, robot.home_m);
        }
        node.set_state(NodeState::Running);
        w.publish(k)?;
        let got = if args.common.lockstep {
            wait_for_command(&mut waiter, &drive, k)?
        } else {
            let t = match timer.as_mut() {
                Some(t) => t,
                None => timer.insert(PeriodicTimer::new(now_ns(), period_ns)?),
            };
            match t.wait_next(&node) {
                Some(tick) => node.add_deadline_misses(tick.missed),
                None => break,
            }
            node.heartbeat_if_due(now_ns())?;
            drive.latest()?
        };
        if !w.apply(got, k) {
            node.add_deadline_misses(1);
        }
        w.plant.step(&w.setpoints, dt_s);
        node.add_ticks(1);
        k += 1;
        w.k_armed += 1;
        if args.duration.is_some_and(|d| w.k_armed as f64 * dt_s >= d) {
            break;
        }
    }
    node.set_state(NodeState::Stopping);
    node.heartbeat()?;
    Ok(())
}

/// Waits out one idle period (drive commands are read and dropped); returns early when
/// the operator's command changes, and `false` on shutdown.
fn idle_wait(
    waiter: &mut taut::node::Waiter<'_, '_>,
    drive: &taut::node::Subscriber<DriveCommand>,
    system: &taut::node::Subscriber<taut::msg::SystemCommand>,
    cmds: &mut CommandTracker,
    idle: Duration,
) -> Result<bool> {
    let until = now_ns() + idle.as_nanos() as u64;
    loop {
        let left = until.saturating_sub(now_ns());
        if left == 0 {
            return Ok(true);
        }
        if waiter.wait(Duration::from_nanos(left))? == Wake::Shutdown {
            return Ok(false);
        }
        drive.latest()?;
        if cmds.update(system)? {
            return Ok(true);
        }
    }
}

/// Lockstep: waits (woken by `drive/command`) until the command for tick `k` arrives.
/// `None` on shutdown or when no command came for 2 s (the previous setpoints hold).
fn wait_for_command(
    waiter: &mut taut::node::Waiter<'_, '_>,
    drive: &taut::node::Subscriber<DriveCommand>,
    k: u64,
) -> Result<Option<DriveCommand>> {
    let give_up = now_ns() + 2_000_000_000;
    loop {
        if let Some(c) = drive.receive_until(|c| c.header.tick >= k)? {
            return Ok(Some(c));
        }
        let left = give_up.saturating_sub(now_ns());
        if left == 0 {
            return Ok(None);
        }
        match waiter.wait(Duration::from_nanos(left))? {
            Wake::Shutdown => return Ok(None),
            Wake::Inputs(_) | Wake::Timeout => {}
        }
    }
}
