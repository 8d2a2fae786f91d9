//! The flags of taut-sim and what is built from them before the driver runs.

use clap::Parser;
use std::net::SocketAddrV4;
use std::path::PathBuf;
use taut::drive::sim_plc::AdsFault;
use taut::service::CommonArgs;
#[derive(Parser, Debug)]
#[command(about = "The simulated robot: plant, drives, force sensors, encoders and camera.")]
pub(crate) struct Args {
    #[command(flatten)]
    pub(crate) common: CommonArgs,
    /// The world: lab | paper | a world file (its plant, drives and camera).
    #[arg(long, default_value = "lab")]
    pub(crate) world: String,
    /// Plant file (TOML): its keys override the world's plant.
    #[arg(long)]
    pub(crate) plant: Option<PathBuf>,
    /// Stop after this much simulated time once armed, s.
    #[arg(long)]
    pub(crate) duration: Option<f64>,
    /// Fault injection: the camera loses the platform this many seconds after Arm
    /// (frames report tracked = 0) ...
    #[arg(long, value_name = "S")]
    pub(crate) lose_tracking_at: Option<f64>,
    /// ... for this long, s.
    #[arg(long, value_name = "S", default_value_t = 0.5)]
    pub(crate) lose_tracking_for: f64,
    /// The drives: `sim` (the `drive/command` and `sim/sensors` topics) or
    /// `ads:HOST[:TCP_PORT]/NET.ID:AMS_PORT`: serve them over ADS at that address (one
    /// of this machine's). Default sim.
    #[arg(long, default_value = "sim")]
    pub(crate) drives: String,
    /// Symbol map served over ADS (TOML). Default: the built-in names.
    #[arg(long)]
    pub(crate) drives_map: Option<PathBuf>,
    /// Fault injection over ADS: drop | stall | error ...
    #[arg(long, value_name = "FAULT")]
    pub(crate) ads_fault: Option<AdsFault>,
    /// ... this many seconds after Arm.
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    pub(crate) ads_fault_at: f64,
    /// Fault injection over ADS: serve SYMBOL as TYPE instead (e.g.
    /// `GVL_Taut.setpoint_n=ARRAY [1..6] OF REAL`).
    #[arg(long, value_name = "SYMBOL=TYPE")]
    pub(crate) ads_mistype: Option<String>,
    /// The source mocap reads (the launch file's `{mocap}`): `sim:topic` publishes the
    /// camera on the `camera` topic; anything else serves it over VRPN.
    #[arg(long, default_value = "sim")]
    pub(crate) mocap: String,
    /// Where the VRPN camera server listens (TCP and UDP). Port 0: a free port.
    #[arg(long, default_value = "127.0.0.1:0")]
    pub(crate) camera_bind: SocketAddrV4,
}
