//! What is built from taut-mocap's flags ([`taut::args::MocapArgs`]) before the
//! driver runs.

use anyhow::{bail, Context, Result};
use std::time::{Duration, Instant};
use taut::args::MocapArgs;
use taut::camera::source::{OpenOptions, SourceSpec};
use taut::fk::FkSettings;
use taut::mocap::ValidatorSettings;
use taut::node::TautNode;
use taut::stages::mocap::fk::{check_fk_fault_mm, FkSetup};
use taut::stages::mocap::{MocapSettings, Watch};
use taut::timing::{CAMERA_SERVER_WAIT_S, CAMERA_STALE_NS, LOCKSTEP_STALE_NS};
use taut::topics;

/// Waits for the sim's announcement on the prefix and returns its VRPN server as a
/// source string (connect-back form, as on the lab PC).
pub(crate) fn find_sim_server(node: &TautNode) -> Result<SourceSpec> {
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

/// The link's staleness bound: the lockstep one where time stands still between ticks.
pub(crate) fn open_options(a: &MocapArgs) -> OpenOptions {
    OpenOptions {
        stale_after_ns: if a.common.lockstep {
            LOCKSTEP_STALE_NS.max(CAMERA_STALE_NS)
        } else {
            CAMERA_STALE_NS
        },
    }
}

/// The stage's settings from the flags, the source (`None`: the `camera` topic), and
/// whether the camera comes on the topic.
pub(crate) fn settings(
    args: &MocapArgs,
) -> Result<(MocapSettings, FkSetup, Option<SourceSpec>, bool)> {
    let robot = args.common.robot()?;
    let validator = ValidatorSettings {
        v_max_mps: args.v_max,
        noise_margin_m: args.noise_margin,
        w_max_rps: args.w_max,
        noise_margin_rad: args.noise_margin_rad,
        ..ValidatorSettings::default()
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
    let transform = args.frame_transform().map_err(anyhow::Error::msg)?;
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
    let fk = FkSetup {
        robot,
        settings: FkSettings::default(),
        threshold_mm: check_fk_fault_mm(args.fk_fault_mm)
            .map_err(|why| anyhow::anyhow!("--fk-fault-mm: {why}"))?,
        stretch: args.fk_stretch,
    };
    Ok((settings, fk, parsed, topic_camera))
}
