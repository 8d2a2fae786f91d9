//! taut-mocap: reads a camera source and validates its frames (NaN, jumps, order,
//! tracking) into poses.
//!
//! Its logic is [`taut::stages::mocap`]. The source is one string (`--source`, the same
//! as the launch file's `run.mocap` and `taut up --mocap`):
//! - `sim` (the default): the simulator's VRPN server, found on the prefix through its
//!   `sim/camera-server` announcement, read by the same VRPN client as a lab tracker;
//! - `sim:topic`: the simulator's frames on the `camera` topic (iceoryx2, no sockets);
//! - `vrpn:NAME@HOST[:PORT]`, `vrpn:NAME@tcp://HOST[:PORT]`, `natnet:...`,
//!   `replay:LOG.mcap` (see [`taut::camera::source`]).

use anyhow::{bail, Context, Result};
use clap::Parser;
use std::time::{Duration, Instant};
use taut::camera::source::{open, CameraSource, OpenOptions, SourceSpec};
use taut::camera::transform::{FrameConfig, FrameTransform, Units};
use taut::mocap::ValidatorSettings;
use taut::node::{FdHandle, NodeBuilder, Ports, TautNode};
use taut::service::CommonArgs;
use taut::stages::mocap::{MocapIn, MocapOut, MocapSettings, MocapStage, Watch};
use taut::timing::{CAMERA_SERVER_WAIT_S, CAMERA_STALE_NS, LOCKSTEP_STALE_NS};
use taut::topics;

#[derive(Parser, Debug)]
#[command(
    about = "Motion capture: reads a camera source (sim, vrpn:, natnet:, replay:) and validates its frames into poses."
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Camera source: sim | sim:topic | vrpn:NAME@HOST[:PORT] | vrpn:NAME@tcp://HOST[:PORT]
    /// | natnet:ID@HOST[...] | replay:LOG.mcap[?pace=recorded|lockstep]. Default sim.
    #[arg(long, default_value = "sim")]
    source: String,
    /// Robot x, y, z as signed camera axes, comma-separated (e.g. `x,-z,y`). Default x,y,z.
    #[arg(long, value_name = "A,B,C")]
    axes: Option<String>,
    /// Unit of the camera's positions: m or mm. Default m.
    #[arg(long)]
    units: Option<String>,
    /// Camera origin in the robot frame, m, comma-separated. Default 0,0,0.
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    offset_m: Option<String>,
    /// Apply the silence rule (no frame for the staleness bound: a stale pose) always,
    /// not only while armed (`taut track`: a real camera streams all the time).
    #[arg(long)]
    watch_always: bool,
    /// Fastest plausible platform speed, m/s.
    #[arg(long, default_value_t = 2.0)]
    v_max: f64,
    /// Extra jump allowance for camera noise, m.
    #[arg(long, default_value_t = 0.002)]
    noise_margin: f64,
}

/// The camera transform from the flags (the identity, in metres, when none is given).
fn transform(a: &Args) -> Result<FrameTransform> {
    let axes = match &a.axes {
        None => None,
        Some(s) => {
            let v: Vec<String> = s.split(',').map(|x| x.trim().to_string()).collect();
            match <[String; 3]>::try_from(v) {
                Ok(axes) => Some(axes),
                Err(_) => {
                    bail!("--axes: must be three comma-separated axes such as x,-z,y, got {s:?}")
                }
            }
        }
    };
    let offset_m = match &a.offset_m {
        None => None,
        Some(s) => {
            let v: Result<Vec<f64>, _> = s.split(',').map(|x| x.trim().parse::<f64>()).collect();
            match v.ok().and_then(|v| <[f64; 3]>::try_from(v).ok()) {
                Some(o) => Some(o),
                None => bail!("--offset-m: must be three comma-separated numbers (m), got {s:?}"),
            }
        }
    };
    let units = a
        .units
        .as_deref()
        .map(Units::parse)
        .transpose()
        .context("--units")?;
    let c = FrameConfig {
        axes,
        offset_m,
        units,
    };
    FrameTransform::from_config(&c, "mocap command line").context("camera frame")
}

/// Waits for the sim's announcement on the prefix and returns its VRPN server as a
/// source string (connect-back form, as on the lab PC).
fn find_sim_server(node: &TautNode) -> Result<SourceSpec> {
    let sub = node
        .subscriber(&topics::CAMERA_SERVER)
        .context("subscribing to sim/camera-server")?;
    let deadline = Instant::now() + Duration::from_secs_f64(CAMERA_SERVER_WAIT_S);
    loop {
        if let Some(a) = sub.latest()? {
            let port = u16::try_from(a.port).ok().filter(|p| *p != 0);
            let Some(port) = port else {
                bail!("the sim announced an invalid camera port {}", a.port);
            };
            let ip = std::net::Ipv4Addr::from(a.ipv4);
            let mut spec = SourceSpec::sim_vrpn(port);
            if let SourceSpec::Vrpn { host, body, .. } = &mut spec {
                *host = ip.to_string();
                *body = a.body_str();
            }
            return Ok(spec);
        }
        if node.shutdown_requested() {
            bail!("stopped while waiting for the sim's camera server");
        }
        if Instant::now() >= deadline {
            bail!(
                "--source sim: no sim announced its camera server on `sim/camera-server` within {CAMERA_SERVER_WAIT_S} s (is taut-sim running on this prefix, serving VRPN?)"
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn main() -> Result<()> {
    let args = Args::parse();
    let _robot = args.common.robot()?;
    let validator = ValidatorSettings {
        v_max_mps: args.v_max,
        noise_margin_m: args.noise_margin,
    };
    validator
        .validate("mocap command line")
        .context("mocap settings")?;
    let spec = args.source.trim();
    let topic_camera = spec == "sim:topic";
    let parsed = if topic_camera {
        None
    } else {
        Some(SourceSpec::parse(spec).context("--source")?)
    };
    let transform = transform(&args)?;
    let settings = MocapSettings {
        validator,
        transform,
        rate_hz: args.common.rate,
        lockstep: args.common.lockstep,
        watch: if args.watch_always {
            Watch::Always
        } else {
            Watch::Armed
        },
    };

    let node = NodeBuilder::new("mocap")
        .create()
        .context("starting the node")?;
    let source: Option<Box<dyn CameraSource>> = match parsed {
        None => None,
        Some(SourceSpec::Sim) => {
            let spec = find_sim_server(&node)?;
            eprintln!("mocap: reading the sim's camera at {spec}");
            Some(open(&spec, open_options(&args)).context("--source sim")?)
        }
        Some(spec) => Some(open(&spec, open_options(&args)).context("--source")?),
    };
    let fd = source.as_ref().and_then(|s| s.fd());
    let mut stage = MocapStage::new(settings, source);
    let mut ports = Ports::new();
    if topic_camera {
        ports = ports.input(&node, &topics::CAMERA, MocapIn::Frame)?;
    } else {
        ports = ports.output(&node, &topics::CAMERA, |o| match o {
            MocapOut::Camera(c) => Some(*c),
            _ => None,
        })?;
    }
    if let Some(fd) = fd {
        // The source owns the fd and lives (in the stage) as long as the driver runs.
        ports = ports.wake_on("camera-source", FdHandle::borrowed_raw(fd)?);
    }
    let ports = ports
        .output(&node, &topics::POSE, |o| match o {
            MocapOut::Pose(p) => Some(*p),
            _ => None,
        })?
        .output(&node, &topics::MOCAP_STATS, |o| match o {
            MocapOut::Stats(s) => Some(**s),
            _ => None,
        })?;
    taut::node::run(&node, args.common.clock(), &mut stage, ports)?;
    Ok(())
}

/// The link's staleness bound: the lockstep one where time stands still between ticks.
fn open_options(a: &Args) -> OpenOptions {
    OpenOptions {
        stale_after_ns: if a.common.lockstep {
            LOCKSTEP_STALE_NS.max(CAMERA_STALE_NS)
        } else {
            CAMERA_STALE_NS
        },
    }
}
