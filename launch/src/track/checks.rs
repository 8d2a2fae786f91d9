//! Everything `taut track` checks before a process starts: every flag, the source
//! string, a replay's file (read as mocap would read it), the frame flags (through
//! mocap's own parser), the bounds of the verdict. A bad flag is refused at once with
//! its reason, never after `--seconds` of waiting.

use super::TrackArgs;
use anyhow::{anyhow, bail, Context, Result};
use std::path::PathBuf;
use taut::args::{MocapArgs, ServiceArgs};
use taut::camera::replay::ReplaySource;
use taut::camera::source::SourceSpec;
use taut::robot::Robot;

/// A valid pose may lie this far outside the robot's frame (camera noise, a marker
/// above the platform), m.
pub const FRAME_MARGIN_M: f64 = 0.05;

/// The go/no-go bounds of a watch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Lowest acceptable frame rate while frames arrive, Hz.
    pub min_rate_hz: f64,
    /// Longest acceptable gap between frames (and silence at the end of the watch,
    /// unless the server closed the link), ms.
    pub max_dropout_ms: f64,
    /// The robot's frame, m (min, max), with [`FRAME_MARGIN_M`] added.
    pub frame_min_m: [f64; 3],
    pub frame_max_m: [f64; 3],
}

impl Limits {
    /// The bounds for `robot` with the two figures (each checked: positive, finite).
    pub fn new(robot: &Robot, min_rate_hz: f64, max_dropout_ms: f64) -> Result<Self> {
        if !(min_rate_hz.is_finite() && min_rate_hz > 0.0) {
            bail!("--min-rate-hz: must be a positive number of Hz, got {min_rate_hz}");
        }
        if !(max_dropout_ms.is_finite() && max_dropout_ms > 0.0) {
            bail!("--max-dropout-ms: must be a positive number of ms, got {max_dropout_ms}");
        }
        let lo = robot.frame_min_m;
        let hi = robot.frame_max_m;
        Ok(Self {
            min_rate_hz,
            max_dropout_ms,
            frame_min_m: [0, 1, 2].map(|i| lo[i] - FRAME_MARGIN_M),
            frame_max_m: [0, 1, 2].map(|i| hi[i] + FRAME_MARGIN_M),
        })
    }
}

/// What a watch runs: checked, ready to start.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The source as the user gave it (for the messages).
    pub given: String,
    /// The source mocap reads (`sim` resolved to its server).
    pub spec: SourceSpec,
    /// mocap's command line.
    pub mocap: MocapArgs,
    pub seconds: f64,
    pub log: PathBuf,
    pub limits: Limits,
    /// The robot the pose must be holdable by.
    pub robot: Robot,
}

/// mocap's command line: the source, the silence rule always on (a real camera streams
/// all the time), the rate and the camera frame; every other flag at mocap's default.
pub fn mocap_args(a: &TrackArgs, spec: &str) -> Result<MocapArgs> {
    let mut m = MocapArgs::defaults()?;
    m.common.rate = a.rate;
    m.common.robot = a.robot.clone();
    m.source = spec.to_string();
    m.watch_always = true;
    m.units.clone_from(&a.units);
    m.axes.clone_from(&a.axes);
    m.offset_m.clone_from(&a.offset_m);
    Ok(m)
}

/// A replay's file is read as mocap will read it: not there, not MCAP, no camera
/// frames are refused now.
fn check_replay(spec: &SourceSpec, given: &str) -> Result<()> {
    if let SourceSpec::Replay { path, pacing } = spec {
        ReplaySource::open(path, *pacing).map_err(|e| anyhow!("{given}: {e}"))?;
    }
    Ok(())
}

/// Every check `taut track` makes before it starts anything; `resolve` turns `sim` into
/// the running sim's server (a look-up on the prefix).
pub fn check(a: &TrackArgs, resolve: impl FnOnce() -> Result<SourceSpec>) -> Result<Plan> {
    if !(a.seconds.is_finite() && a.seconds > 0.0 && a.seconds <= 86_400.0) {
        bail!("--seconds: must be a positive number of seconds up to a day");
    }
    taut::service::check_rate(a.rate).map_err(|why| anyhow!("--rate: {why}"))?;
    let robot = crate::sim::load_robot(&a.robot).context("--robot")?;
    let limits = Limits::new(&robot, a.min_rate_hz, a.max_dropout_ms)?;
    let given = a.source.trim().to_string();
    let parsed = SourceSpec::parse(&given).context("SOURCE")?;
    // The frame flags through mocap's own parser: the same refusal, now.
    mocap_args(a, &given)?
        .frame_transform()
        .map_err(anyhow::Error::msg)?;
    check_replay(&parsed, &given)?;
    let spec = match parsed {
        SourceSpec::Sim => resolve()?,
        s => s,
    };
    let log = match &a.log {
        Some(p) => p.clone(),
        None => PathBuf::from("logs").join(format!("track-{}.mcap", crate::preflight::utc_stamp())),
    };
    crate::preflight::check_log_path(&log)?;
    let mocap = mocap_args(a, &spec.to_string())?;
    let _ = mocap.to_args();
    Ok(Plan {
        given,
        spec,
        mocap,
        seconds: a.seconds,
        log,
        limits,
        robot,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        a: TrackArgs,
    }

    fn args(line: &[&str]) -> TrackArgs {
        let mut v = vec!["track"];
        v.extend_from_slice(line);
        Cli::parse_from(v).a
    }

    fn refused(line: &[&str]) -> String {
        let a = args(line);
        check(&a, || bail!("no sim here"))
            .err()
            .map(|e| format!("{e:#}"))
            .unwrap_or_default()
    }

    /// Contract: every bad flag is refused before anything starts, with its reason (the
    /// check takes no time: no process, no wait). A regression: `--units cm`, `--axes
    /// x,x,y`, `--offset-m 1,2`, `--offset-m nan,0,0` or a replay of a file that is not
    /// MCAP waiting the whole `--seconds`, then "no data from the source".
    #[test]
    fn bad_flags_are_refused_at_once_with_the_reason() {
        let dir = std::env::temp_dir().join(format!("taut-track-checks-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let not_mcap = dir.join("notes.mcap");
        let _ = std::fs::write(&not_mcap, b"these are notes, not a log\n");
        let not_mcap = format!("replay:{}", not_mcap.display());
        let missing = format!("replay:{}", dir.join("gone.mcap").display());
        let v = "vrpn:Platform@127.0.0.1:3883";
        let t0 = std::time::Instant::now();
        let cases: [(&[&str], &str); 10] = [
            (&[v, "--units", "cm"], "--units: must be `m` or `mm`"),
            (
                &[v, "--axes", "x,x,y"],
                "--axes: camera axis x is used twice",
            ),
            (&[v, "--offset-m", "1,2"], "--offset-m: must be three"),
            (
                &[v, "--offset-m", "nan,0,0"],
                "--offset-m: must be a finite number",
            ),
            (&[v, "--offset-m", "1e9,0,0"], "farther than 100 m"),
            (&[v, "--seconds", "0"], "--seconds"),
            (&[v, "--min-rate-hz", "0"], "--min-rate-hz"),
            (&[v, "--max-dropout-ms", "nan"], "--max-dropout-ms"),
            (&[&not_mcap], "not an MCAP file"),
            (&[&missing], "gone.mcap"),
        ];
        for (line, want) in cases {
            let e = refused(line);
            assert!(e.contains(want), "{line:?}: {e:?}");
        }
        assert!(t0.elapsed().as_secs_f64() < 5.0, "the checks waited");
        let e = refused(&["vrpn:Platform"]);
        assert!(e.starts_with("SOURCE"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn good_flags_pass_and_the_bounds_are_the_robots_frame_with_a_margin() {
        let log = std::env::temp_dir().join(format!("taut-track-ok-{}.mcap", std::process::id()));
        let a = args(&[
            "vrpn:Platform@127.0.0.1",
            "--units",
            "mm",
            "--axes",
            "x,-z,y",
            "--log",
            &log.display().to_string(),
        ]);
        let p = check(&a, || bail!("no sim")).map_err(|e| format!("{e:#}"));
        let p = p.unwrap_or_else(|e| panic!("{e}"));
        let near = |a: [f64; 3], b: [f64; 3]| (0..3).all(|i| (a[i] - b[i]).abs() < 1e-12);
        assert!(
            near(p.limits.frame_min_m, [-0.75, -0.75, -0.05]),
            "{:?}",
            p.limits
        );
        assert!(
            near(p.limits.frame_max_m, [0.75, 0.75, 1.25]),
            "{:?}",
            p.limits
        );
        assert_eq!(p.mocap.units.as_deref(), Some("mm"));
    }
}
