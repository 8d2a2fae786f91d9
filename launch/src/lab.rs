//! The lab preflight: before a set with real peers starts (a launch file with a
//! `[preflight]` table, as `launch/lab.toml`), `taut up` checks them with the same code
//! as `taut track` and `taut drives probe`, and refuses to start, moving nothing, with
//! what failed and how to fix it:
//!
//! - the camera streams the named body, at a rate, with no long gap, inside the robot's
//!   frame (a `taut track` watch with the set's own mocap flags: `--units`, `--axes`,
//!   `--offset-m`, the robot);
//! - every PLC symbol resolves with the right type and the feedback reads (a `taut
//!   drives probe` with the set's own symbol map), and the PLC's heartbeat runs (a
//!   second read, a moment later, sees it move).
//!
//! A launch file's `[run]` `mocap` or `drives` still holding the shipped placeholder
//! (`SET-ME`) is refused before anything, saying what to put there.

use crate::run::supervisor::Supervisor;
use crate::track::checks::{Limits, Plan as TrackPlan};
use anyhow::{anyhow, bail, Context, Result};
use clap::Parser;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use taut::args::{DriveioArgs, MocapArgs};
use taut::camera::source::SourceSpec;
use taut::drive::ads::probe::probe;
use taut::drive::spec::DriveSpec;
use taut::drive::symbols::SymbolMap;
use taut::robot::Robot;

/// The text a shipped launch file holds where the lab's own address goes.
pub const PLACEHOLDER: &str = "SET-ME";

/// The launch file's `[preflight]` table: its presence turns the preflight on.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PreflightFile {
    /// How long to watch the camera, s. Default 3.
    pub camera_s: f64,
    /// Lowest acceptable camera rate while frames arrive, Hz. Default 50.
    pub min_rate_hz: f64,
    /// Longest acceptable gap between camera frames, ms. Default 100 (the set's own
    /// lost-tracking bound).
    pub max_dropout_ms: f64,
    /// Sum-reads of the PLC feedback to time. Default 100.
    pub reads: usize,
    /// The PLC heartbeat must move within this long, ms. Default 500.
    pub heartbeat_ms: u64,
}

impl Default for PreflightFile {
    fn default() -> Self {
        Self {
            camera_s: 3.0,
            min_rate_hz: crate::track::MIN_RATE_HZ,
            max_dropout_ms: crate::track::MAX_DROPOUT_MS,
            reads: 100,
            heartbeat_ms: 500,
        }
    }
}

impl PreflightFile {
    /// Refuses values that cannot be meant, naming the key.
    pub fn check(&self, file: &str) -> Result<(), taut::config::ConfigError> {
        let c = taut::config::Checker { file };
        c.positive("preflight.camera_s", self.camera_s)?;
        if self.camera_s > 600.0 {
            return c.fail("preflight.camera_s", "must be at most 600 s");
        }
        c.positive("preflight.min_rate_hz", self.min_rate_hz)?;
        c.positive("preflight.max_dropout_ms", self.max_dropout_ms)?;
        if self.reads == 0 || self.reads > 100_000 {
            return c.fail("preflight.reads", "must be 1..=100000");
        }
        if self.heartbeat_ms == 0 || self.heartbeat_ms > 60_000 {
            return c.fail("preflight.heartbeat_ms", "must be 1..=60000");
        }
        Ok(())
    }
}

/// One address a launch file's `[run]` key or its flag gives (`run.mocap` or
/// `run.drives`), checked against the shipped placeholder.
pub struct Address<'a> {
    /// The `[run]` key: `mocap` or `drives`.
    pub key: &'static str,
    /// The flag over it: `--mocap` or `--drives`.
    pub flag: &'static str,
    /// The value the run would use.
    pub value: &'a str,
    /// Whether the value came from the flag (else from the launch file).
    pub from_flag: bool,
}

/// What goes where a `[run]` key holds the placeholder.
fn what_goes_there(key: &str) -> &'static str {
    match key {
        "mocap" => "your tracker, vrpn:BODY@CAMERA-PC-IP (the body name as the tracking software streams it), e.g. vrpn:Platform@192.168.10.2",
        _ => "your PLC, ads:PLC-IP/AMS-NET-ID:851, e.g. ads:192.168.10.5/5.80.201.232.1.1:851",
    }
}

/// None of the run's addresses may still be the shipped placeholder: every one that
/// is, is named in one refusal (the file, the key or flag, what to put there).
pub fn refuse_placeholders(launch: &Path, addresses: &[Address]) -> Result<()> {
    let left: Vec<String> = addresses
        .iter()
        .filter(|a| a.value.contains(PLACEHOLDER))
        .map(|a| {
            let at = match a.from_flag {
                true => format!("{} {}", a.flag, a.value),
                false => format!("[run] {} = \"{}\"", a.key, a.value),
            };
            let or = match a.from_flag {
                true => String::new(),
                false => format!(" (or pass {})", a.flag),
            };
            format!(
                "  {at}: still the placeholder {PLACEHOLDER}: put {} there{or}",
                what_goes_there(a.key)
            )
        })
        .collect();
    if left.is_empty() {
        return Ok(());
    }
    bail!(
        "{}: {} address(es) still the placeholder {PLACEHOLDER}, nothing was started (docs/lab.md, step 4):\n{}",
        launch.display(),
        left.len(),
        left.join("\n")
    )
}

/// The args of the set's process of `role` (as the supervisor will start it).
fn args_of(sup: &Supervisor, role: crate::launchfile::Role) -> Option<Vec<String>> {
    sup.procs
        .iter()
        .find(|p| p.spec.role() == Some(role))
        .map(|p| p.args.clone())
}

/// The camera part: a `taut track` watch with the set's own mocap flags.
fn camera(mocap: MocapArgs, stem: &Path, pf: &PreflightFile, robot: &Robot) -> Result<String> {
    let given = mocap.source.trim().to_string();
    let spec = SourceSpec::parse(&given).context("the set's mocap --source")?;
    if matches!(spec, SourceSpec::Sim) {
        bail!("the set's mocap reads `sim`, but a preflight set has no sim: give the tracker (vrpn:BODY@HOST)");
    }
    mocap.frame_transform().map_err(anyhow::Error::msg)?;
    let plan = TrackPlan {
        given: given.clone(),
        spec: spec.clone(),
        mocap: MocapArgs {
            source: spec.to_string(),
            watch_always: true,
            ..mocap
        },
        seconds: pf.camera_s,
        log: PathBuf::from(format!("{}.preflight-camera.mcap", stem.display())),
        limits: Limits::new(robot, pf.min_rate_hz, pf.max_dropout_ms)?,
        robot: robot.clone(),
    };
    let v = crate::track::watch_link(&plan, false)
        .map_err(|e| anyhow!("preflight: the camera {given} could not be watched: {e:#}"))?;
    if let Some(why) = &v.reason {
        bail!(
            "preflight: the camera is not ready: {given}: {why}. Check it with `taut track {given}` (its log: {}); nothing was started",
            v.log
        );
    }
    let p = v.figures.position_m.unwrap_or_default();
    Ok(format!(
        "camera {given}: ok, {:.1} Hz, longest gap {:.1} ms, pose {:+.3} {:+.3} {:+.3} m",
        v.rate_hz, v.figures.longest_gap_ms, p[0], p[1], p[2]
    ))
}

/// The PLC part: a `taut drives probe` with the set's own map, then the heartbeat.
fn plc(driveio: &DriveioArgs, pf: &PreflightFile, robot: &Robot) -> Result<String> {
    let target = match driveio.drives.parse::<DriveSpec>().context("the set's driveio --drives")? {
        DriveSpec::Ads(t) => t,
        DriveSpec::Sim => bail!(
            "the set's driveio drives `sim`, but a preflight set has no sim: give the PLC (ads:HOST/NET.ID:PORT)"
        ),
    };
    let map = match &driveio.drives_map {
        Some(p) => SymbolMap::load(p).context("symbol map")?,
        None => SymbolMap::default(),
    };
    let fix = format!("Check it with `taut drives probe {}`", driveio.drives);
    let t0 = Instant::now();
    let first = probe(&target, &map, robot, pf.reads);
    if let Some(why) = &first.failure {
        bail!("preflight: the PLC is not ready: {why}. {fix}; nothing was started");
    }
    let wait = Duration::from_millis(pf.heartbeat_ms);
    std::thread::sleep(wait.saturating_sub(t0.elapsed()));
    let second = probe(&target, &map, robot, 1);
    if let Some(why) = &second.failure {
        bail!("preflight: the PLC is not ready (second read): {why}. {fix}; nothing was started");
    }
    let (a, b) = (first.plc_heartbeat, second.plc_heartbeat);
    if a == b {
        bail!(
            "preflight: the PLC heartbeat `{}` stood still at {} for {} ms: the PLC task is not running (start it in TwinCAT, RUN mode); nothing was started",
            map.name(taut::drive::symbols::Role::PlcHeartbeat),
            a.map_or("-".into(), |h| h.to_string()),
            pf.heartbeat_ms
        );
    }
    let rtt = first.rtt_us.map_or(String::new(), |t| {
        format!(", sum-read p50 {:.0} µs p99 {:.0} µs", t.p50, t.p99)
    });
    Ok(format!(
        "PLC {}: ok, {} symbols, state {}, heartbeat {} -> {}{rtt}",
        driveio.drives,
        first.symbols.len(),
        first.plc_state.as_deref().unwrap_or("-"),
        a.unwrap_or(0),
        b.unwrap_or(0)
    ))
}

/// The preflight of the set `sup` will start (the PLC first: it is quicker, and a
/// refused route is the commonest first-day failure). Prints one line per peer.
pub fn preflight(sup: &Supervisor, pf: &PreflightFile, stem: &Path, quiet: bool) -> Result<()> {
    use crate::launchfile::Role;
    let parse = |role: Role, bin: &str| -> Result<Vec<String>> {
        let mut v = vec![bin.to_string()];
        v.extend(args_of(sup, role).ok_or_else(|| anyhow!("the set has no {}", role.key()))?);
        Ok(v)
    };
    let driveio = DriveioArgs::try_parse_from(parse(Role::Driveio, "taut-driveio")?)
        .map_err(|e| anyhow!("the set's driveio arguments: {e}"))?;
    let mocap = MocapArgs::try_parse_from(parse(Role::Mocap, "taut-mocap")?)
        .map_err(|e| anyhow!("the set's mocap arguments: {e}"))?;
    let robot = crate::sim::load_robot(&mocap.common.robot)?;
    if !quiet {
        eprintln!(
            "taut up: preflight: the PLC at {}, then the camera {} ({} s)",
            driveio.drives, mocap.source, pf.camera_s
        );
    }
    let line = plc(&driveio, pf, &robot)?;
    if !quiet {
        eprintln!("taut up: preflight: {line}");
    }
    let line = camera(mocap, stem, pf, &robot)?;
    if !quiet {
        eprintln!("taut up: preflight: {line}");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn address<'a>(key: &'static str, value: &'a str, from_flag: bool) -> Address<'a> {
        let flag = if key == "mocap" {
            "--mocap"
        } else {
            "--drives"
        };
        Address {
            key,
            flag,
            value,
            from_flag,
        }
    }

    /// Contract: every address still holding the placeholder is named in one refusal,
    /// with the file, the key (or the flag that gave it) and what to put there; real
    /// addresses pass. A regression: a refusal naming only the first, so the user
    /// fixes one and meets the next.
    #[test]
    fn every_placeholder_is_refused_at_once_saying_what_to_put_there() {
        let lab = Path::new("launch/lab.toml");
        let both = [
            address("mocap", "vrpn:Platform@SET-ME", false),
            address("drives", "ads:SET-ME/SET-ME:851", false),
        ];
        let e = refuse_placeholders(lab, &both)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            e.starts_with("launch/lab.toml: 2 address(es) still the placeholder SET-ME")
                && e.contains("[run] mocap = \"vrpn:Platform@SET-ME\"")
                && e.contains("vrpn:BODY@")
                && e.contains("(or pass --mocap)")
                && e.contains("[run] drives = \"ads:SET-ME/SET-ME:851\"")
                && e.contains("ads:PLC-IP/AMS-NET-ID:851"),
            "{e}"
        );
        let flag = [
            address("mocap", "vrpn:Platform@10.0.0.2", true),
            address("drives", "ads:SET-ME/1.2.3.4.1.1:851", true),
        ];
        let e = refuse_placeholders(lab, &flag)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            e.contains("1 address(es)")
                && e.contains("--drives ads:SET-ME/1.2.3.4.1.1:851")
                && !e.contains("mocap"),
            "{e}"
        );
        let good = [
            address("mocap", "vrpn:Platform@10.0.0.2", false),
            address("drives", "ads:10.0.0.5/5.1.2.3.1.1:851", false),
        ];
        assert!(refuse_placeholders(lab, &good).is_ok());
    }

    #[test]
    fn bad_preflight_keys_are_refused_by_name() {
        let bad = PreflightFile {
            camera_s: 0.0,
            ..PreflightFile::default()
        };
        let e = bad
            .check("lab.toml")
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("preflight.camera_s"), "{e}");
        assert!(PreflightFile::default().check("lab.toml").is_ok());
    }
}
