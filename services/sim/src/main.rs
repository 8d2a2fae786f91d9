//! taut-sim: the simulated robot (plant, drives, force sensors, encoders, camera) and
//! the clock of the whole set.
//!
//! Its logic is [`taut::stages::sim`]: frozen and idling until the operator's Arm takes
//! effect, then one tick per period (real time) or per drive command (lockstep). Stops
//! on Shutdown, SIGINT/SIGTERM or `--duration`.
//!
//! With `--drives ads:HOST/NET.ID:PORT` it serves its drives over ADS at that address,
//! as a PLC with the symbol map of `--drives-map` (driveio given the same spec talks
//! to it), and says at its end what taut last wrote to `enable`.

use anyhow::{Context, Result};
use clap::Parser;
use std::path::PathBuf;
use taut::drive::plc_type::PlcType;
use taut::drive::sim_plc::{AdsFault, SimPlc};
use taut::drive::spec::DriveSpec;
use taut::drive::symbols::SymbolMap;
use taut::node::{NodeBuilder, Ports};
use taut::plant::World;
use taut::service::CommonArgs;
use taut::stages::sim::{SimOptions, SimOut, SimStage};
use taut::topics;

#[derive(Parser, Debug)]
#[command(about = "The simulated robot: plant, drives, force sensors, encoders and camera.")]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// The world: lab | paper | a world file (its plant, drives and camera).
    #[arg(long, default_value = "lab")]
    world: String,
    /// Plant file (TOML): its keys override the world's plant.
    #[arg(long)]
    plant: Option<PathBuf>,
    /// Stop after this much simulated time once armed, s.
    #[arg(long)]
    duration: Option<f64>,
    /// Fault injection: the camera loses the platform this many seconds after Arm
    /// (frames report tracked = 0) ...
    #[arg(long, value_name = "S")]
    lose_tracking_at: Option<f64>,
    /// ... for this long, s.
    #[arg(long, value_name = "S", default_value_t = 0.5)]
    lose_tracking_for: f64,
    /// The drives: `sim` (the `drive/command` and `sim/sensors` topics) or
    /// `ads:HOST[:TCP_PORT]/NET.ID:AMS_PORT`: serve them over ADS at that address (one
    /// of this machine's). Default sim.
    #[arg(long, default_value = "sim")]
    drives: String,
    /// Symbol map served over ADS (TOML). Default: the built-in names.
    #[arg(long)]
    drives_map: Option<PathBuf>,
    /// Fault injection over ADS: drop | stall | error ...
    #[arg(long, value_name = "FAULT")]
    ads_fault: Option<AdsFault>,
    /// ... this many seconds after Arm.
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    ads_fault_at: f64,
    /// Fault injection over ADS: serve SYMBOL as TYPE instead (e.g.
    /// `GVL_Taut.setpoint_n=ARRAY [1..6] OF REAL`).
    #[arg(long, value_name = "SYMBOL=TYPE")]
    ads_mistype: Option<String>,
}

/// The drives served over ADS, when `--drives` names an ADS target.
fn serve_ads(a: &Args, n: usize) -> Result<Option<SimPlc>> {
    let t = match a.drives.parse::<DriveSpec>().context("--drives")? {
        DriveSpec::Sim => return Ok(None),
        DriveSpec::Ads(t) => t,
    };
    let map = match &a.drives_map {
        Some(p) => SymbolMap::load(p)?,
        None => SymbolMap::default(),
    };
    map.validate()?;
    let plc = SimPlc::serve(&t, &map, n)?;
    if let Some(m) = &a.ads_mistype {
        let (sym, ty) = m
            .split_once('=')
            .context("--ads-mistype: expected SYMBOL=TYPE")?;
        let ty = PlcType::parse(ty.trim())
            .with_context(|| format!("--ads-mistype: unknown PLC type `{ty}`"))?;
        anyhow::ensure!(
            plc.mistype(sym.trim(), ty),
            "--ads-mistype: `{sym}` is not a symbol of {}",
            map.source
        );
    }
    eprintln!("sim: serving the drives over ADS at {t} ({})", map.source);
    Ok(Some(plc))
}

fn main() -> Result<()> {
    let a = Args::parse();
    let dt = a.common.dt_s();
    let opts = SimOptions::from_flags(a.duration, a.lose_tracking_at, a.lose_tracking_for, dt)?;
    let robot = a.common.robot()?;
    let mut world = World::from_arg(&a.world).context("--world")?;
    if let Some(p) = &a.plant {
        world = world.with_plant_file(p).context("loading the plant")?;
    }
    let n = robot.n_cables();
    let mut stage = SimStage::new(robot, world.plant, opts);
    if let Some(plc) = serve_ads(&a, n)? {
        let ticks = (a.ads_fault_at / dt).round().max(1.0) as u64;
        stage = stage.with_ads(plc, a.ads_fault.map(|f| (ticks, f)));
    }

    let node = NodeBuilder::new("sim")
        .create()
        .context("starting the node")?;
    let ports = Ports::new()
        .input(&node, &topics::DRIVE_COMMAND, |c| c)?
        .output(&node, &topics::CAMERA, |o| match o {
            SimOut::Camera(c) => Some(*c),
            _ => None,
        })?
        .output(&node, &topics::SIM_SENSORS, |o| match o {
            SimOut::Sensors(s) => Some(*s),
            _ => None,
        })?
        .output(&node, &topics::SIM_TRUTH, |o| match o {
            SimOut::Truth(t) => Some(*t),
            _ => None,
        })?;
    let res = taut::node::run(&node, a.common.clock(), &mut stage, ports);
    if let Some(p) = stage.ads() {
        let e = p.enable_seen();
        let word = |b: bool| if b { "TRUE" } else { "FALSE" };
        let fell = e
            .fell_at_tick
            .map_or("never".to_string(), |k| format!("at tick {k}"));
        eprintln!(
            "sim: ADS enable at the end: {} ({} writes, TRUE at some point: {}, first fell to FALSE: {fell})",
            word(e.value),
            e.writes,
            if e.ever_true { "yes" } else { "no" }
        );
    }
    res?;
    Ok(())
}
