//! `taut up`'s flags.

use crate::launchfile::{Sched, Wake};
use clap::{Args, ValueEnum};
use std::net::SocketAddr;
use std::path::PathBuf;

/// `--view`: whether the launch file's live view starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ValueEnum)]
pub enum ViewSwitch {
    /// Start it (the default).
    #[default]
    On,
    /// Start none: no port is opened.
    Off,
}

/// Launch the process set (sim robot by default), run a trajectory, stop in order, and
/// print the summary: RMSE, tensions, deadline misses, latency.
#[derive(Debug, Args)]
pub struct UpArgs {
    /// Launch file. Default: launch/sim.toml if it exists here, else the built-in copy.
    pub launch_file: Option<PathBuf>,
    /// Control law: smc-ht, pid, olc, smc-ht-dob; on a 6-DOF robot also smc-ht-6d, pid-6d, olc-6d, smc-ht-dob-6d (overrides the launch file).
    #[arg(long)]
    pub law: Option<String>,
    /// Trajectory preset or waypoint file (overrides the launch file).
    #[arg(long)]
    pub trajectory: Option<String>,
    /// Gains: sim, exp or a file (overrides the launch file).
    #[arg(long)]
    pub gains: Option<String>,
    /// The simulated world: lab, paper or a world file (overrides the launch file).
    #[arg(long)]
    pub world: Option<String>,
    /// Camera source mocap reads: sim | sim:topic | vrpn:NAME@HOST[:PORT] |
    /// vrpn:NAME@tcp://HOST[:PORT] | natnet:ID@HOST | replay:LOG.mcap (overrides the
    /// launch file's `run.mocap`).
    #[arg(long)]
    pub mocap: Option<String>,
    /// Control rate, Hz, from 10 to 10000 (overrides the launch file).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Least share (0..1) of the asked ticks a real-time run must deliver on time, or it
    /// exits non-zero: overrides the launch file's `run.min_on_time` (default 0.95).
    /// 0 never fails on the rate (the summary still says it).
    #[arg(long, value_name = "SHARE")]
    pub min_on_time: Option<f64>,
    /// Camera vs cable-length divergence that latches `fk-divergence`, mm: 0 (never) or
    /// 0.5 ..= 1000; overrides the launch file's `run.fk_divergence_fault_mm` (default
    /// 5). 0 suits a run whose anchors are known to be off (a calibration run).
    #[arg(long, value_name = "MM")]
    pub fk_fault_mm: Option<f64>,
    /// Robot file (overrides the launch file).
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// The simulator's physical robot (anchors, attachments), when it differs from the
    /// control robot file: a lab whose model is wrong, for `taut calibrate`. Same drive
    /// count. Default: the control robot.
    #[arg(long)]
    pub sim_robot: Option<PathBuf>,
    /// driveio's drives: `sim` (the simulator's topics) or `ads:HOST/NET.ID:PORT`, e.g.
    /// `ads:127.0.0.1/5.80.201.232.1.1:851` for the simulator serving ADS (overrides the
    /// launch file).
    #[arg(long)]
    pub drives: Option<String>,
    /// Lockstep: the sim advances only when each tick's drive command has arrived;
    /// deterministic and as fast as the chain allows.
    #[arg(long)]
    pub lockstep: bool,
    /// Stop after this many seconds from the Arm (when motion may start), even if the
    /// trajectory has not ended. Start-up before the Arm is bounded on its own
    /// (`run.ready_timeout_s`).
    #[arg(long)]
    pub duration: Option<f64>,
    /// MCAP log to write (must not exist). Default: logs/<UTC timestamp>.mcap.
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Topic prefix; runs with different prefixes never touch each other.
    /// Default: $TAUT_PREFIX, else `taut`.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// No progress line.
    #[arg(long)]
    pub quiet: bool,
    /// Wake strategy of every process: event (block on the inputs' events) or
    /// low-latency (sleep until just before the input is due, then poll). Overrides the
    /// launch file's `wake` keys. See docs/realtime.md.
    #[arg(long)]
    pub wake: Option<Wake>,
    /// Scheduling policy of every process: other, fifo:PRIO or rr:PRIO (overrides the
    /// launch file's `sched` keys; refused settings warn and run on).
    #[arg(long)]
    pub sched: Option<Sched>,
    /// Operating mode: arm and hold the platform where it is, running no trajectory;
    /// then `taut go`, `taut hold`, `taut swap`, `taut arm` from another terminal. The
    /// run ends only on `taut stop`, Ctrl-C or `--duration`; a latched fault stops
    /// motion and waits for `taut arm` instead of ending the run. See docs/operate.md.
    #[arg(long, conflicts_with = "trajectory")]
    pub idle: bool,
    /// Make every check and the launch file's preflight (the camera and the PLC, see
    /// launch/lab.toml and docs/lab.md), start nothing, exit: 0 when all passed.
    #[arg(long)]
    pub preflight_only: bool,
    /// Run these stages in one process (a group, as the launch file's `[[group]]`):
    /// `[NAME=]STAGE,STAGE,...`, the launch file's process names, e.g.
    /// `--group controller,tension,driveio` (named `group`) or
    /// `--group control=controller,tension,driveio`. Repeatable. The sim and the logger
    /// cannot be grouped. A grouped controller cannot be swapped. See docs/runtime.md.
    #[arg(long, value_name = "[NAME=]STAGES")]
    pub group: Vec<String>,
    /// The live view (taut-view: the robot in Foxglove): on starts the launch file's
    /// view, off starts none and opens no port. `taut up` prints its WebSocket address
    /// once it listens. See docs/view.md.
    #[arg(long, value_enum, default_value = "on")]
    pub view: ViewSwitch,
    /// Address the view listens on, IP:PORT (default 127.0.0.1:8765, the loopback only;
    /// 0.0.0.0:8765 opens it to the lab network). Overrides the launch file's
    /// `[process.view] bind` and the view's `--bind`.
    #[arg(long, value_name = "ADDR", value_parser = taut::stages::view::parse_bind)]
    pub view_bind: Option<SocketAddr>,
    /// The view offers the Foxglove services go, hold, arm, stop and swap, each
    /// forwarded to this launcher as its `taut` command is. ANYONE WHO CAN REACH THE
    /// VIEW'S PORT CAN THEN MOVE THE ROBOT. Off by default (the launch file's
    /// `[process.view] control`).
    #[arg(long)]
    pub view_control: bool,
}
