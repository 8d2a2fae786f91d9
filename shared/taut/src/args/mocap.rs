//! taut-mocap's command line.

use super::{CommonArgs, Line, ServiceArgs};
use taut_io::camera::transform::{FrameConfig, FrameTransform, Units};

/// Motion capture: reads a camera source and validates its frames into poses.
#[derive(Debug, Clone, PartialEq, clap::Parser)]
#[command(
    name = "taut-mocap",
    about = "Motion capture: reads a camera source (sim, vrpn:, natnet:, replay:) and validates its frames into poses."
)]
pub struct MocapArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Camera source: sim | sim:topic | vrpn:NAME@HOST[:PORT] | vrpn:NAME@tcp://HOST[:PORT]
    /// | natnet:ID@HOST[...] | replay:LOG.mcap[?pace=recorded|lockstep]. Default sim.
    #[arg(long, default_value = "sim")]
    pub source: String,
    /// Robot x, y, z as signed camera axes, comma-separated (e.g. `x,-z,y`). Default x,y,z.
    #[arg(long, value_name = "A,B,C")]
    pub axes: Option<String>,
    /// Unit of the camera's positions: m or mm. Default m.
    #[arg(long)]
    pub units: Option<String>,
    /// Camera origin in the robot frame, m, comma-separated. Default 0,0,0.
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    pub offset_m: Option<String>,
    /// Apply the silence rule (no frame for the staleness bound: a stale pose) always,
    /// not only while armed (`taut track`: a real camera streams all the time).
    #[arg(long)]
    pub watch_always: bool,
    /// Fastest plausible platform speed, m/s.
    #[arg(long, default_value_t = 2.0)]
    pub v_max: f64,
    /// Extra jump allowance for camera noise, m.
    #[arg(long, default_value_t = 0.002)]
    pub noise_margin: f64,
    /// Fastest plausible platform rotation, rad/s (a faster turn is refused, FAULTS 27).
    #[arg(long, default_value_t = 10.0)]
    pub w_max: f64,
    /// Extra turn allowance for camera noise, rad.
    #[arg(long, default_value_t = 0.01)]
    pub noise_margin_rad: f64,
    /// Divergence between the camera pose and the pose from the drives' cable lengths
    /// that latches the `fk-divergence` fault while armed, mm (0 = never; the
    /// cross-check is still logged). The launch file's `run.fk_divergence_fault_mm`.
    #[arg(long, default_value_t = crate::stages::mocap::fk::DEFAULT_THRESHOLD_MM)]
    pub fk_fault_mm: f64,
    /// The drives' lengths are paid-out cable: add the elastic stretch at the measured
    /// tension before the forward kinematics (the simulator's encoders report the
    /// stretched, geometric length: off).
    #[arg(long)]
    pub fk_stretch: bool,
}

impl MocapArgs {
    /// The camera transform from `--axes`, `--units` and `--offset-m` (the identity, in
    /// metres, when none is given); each error names its flag and the reason.
    pub fn frame_transform(&self) -> Result<FrameTransform, String> {
        let axes = match &self.axes {
            None => None,
            Some(s) => {
                let v: Vec<String> = s.split(',').map(|x| x.trim().to_string()).collect();
                match <[String; 3]>::try_from(v) {
                    Ok(axes) => Some(axes),
                    Err(_) => {
                        return Err(format!(
                            "--axes: must be three comma-separated axes such as x,-z,y, got {s:?}"
                        ))
                    }
                }
            }
        };
        let offset_m = match &self.offset_m {
            None => None,
            Some(s) => {
                let v: Result<Vec<f64>, _> =
                    s.split(',').map(|x| x.trim().parse::<f64>()).collect();
                match v.ok().and_then(|v| <[f64; 3]>::try_from(v).ok()) {
                    Some(o) => Some(o),
                    None => {
                        return Err(format!(
                            "--offset-m: must be three comma-separated numbers (m), got {s:?}"
                        ))
                    }
                }
            }
        };
        let units = self
            .units
            .as_deref()
            .map(Units::parse)
            .transpose()
            .map_err(|e| format!("--units: {}", e.reason))?;
        let c = FrameConfig {
            axes,
            offset_m,
            units,
        };
        FrameTransform::from_config(&c, "the command line")
            .map_err(|e| format!("--{}: {}", flag_of(&e.key), e.reason))
    }
}

/// The flag a frame setting comes from (`axes[1]` → `axes`, `offset_m[0]` → `offset-m`).
fn flag_of(key: &str) -> String {
    key.split('[').next().unwrap_or(key).replace('_', "-")
}

impl ServiceArgs for MocapArgs {
    const BINARY: &'static str = "taut-mocap";

    fn to_args(&self) -> Vec<String> {
        Line::new()
            .common(&self.common)
            .value("--source", &self.source)
            .opt("--axes", self.axes.as_ref())
            .opt("--units", self.units.as_ref())
            .opt("--offset-m", self.offset_m.as_ref())
            .switch("--watch-always", self.watch_always)
            .value("--v-max", self.v_max)
            .value("--noise-margin", self.noise_margin)
            .value("--w-max", self.w_max)
            .value("--noise-margin-rad", self.noise_margin_rad)
            .value("--fk-fault-mm", self.fk_fault_mm)
            .switch("--fk-stretch", self.fk_stretch)
            .done()
    }
}

#[cfg(test)]
mod tests {
    use super::super::{assert_round_trip, assert_writes_every_flag, defaults, full_common};
    use super::*;

    #[test]
    fn the_mocap_command_line_parses_back_into_the_same_args() {
        let mut a: MocapArgs = defaults(&[]);
        assert_round_trip(&a);
        a.common = full_common();
        a.source = "vrpn:Platform@tcp://10.0.0.2:3883".into();
        a.axes = Some("x,-z,y".into());
        a.units = Some("mm".into());
        a.offset_m = Some("-0.5,0,1.25".into());
        a.watch_always = true;
        a.v_max = 0.1;
        a.noise_margin = 1e-9;
        a.w_max = 3.5;
        a.noise_margin_rad = 0.02;
        a.fk_fault_mm = 2.5;
        a.fk_stretch = true;
        assert_round_trip(&a);
        assert_writes_every_flag(&a);
    }

    /// Contract: every bad frame flag is refused with its flag and reason before
    /// anything runs (`taut track` checks them so); a regression: `--units cm` or
    /// `--offset-m nan,0,0` only failing inside mocap, after `taut track` waited.
    #[test]
    fn bad_frame_flags_are_refused_naming_the_flag() {
        let bad = [
            ("units", "cm", "--units: must be `m` or `mm`"),
            ("axes", "x,x,y", "--axes: camera axis x is used twice"),
            ("axes", "x,y", "--axes: must be three"),
            ("offset", "1,2", "--offset-m: must be three"),
            ("offset", "nan,0,0", "--offset-m: must be a finite number"),
            (
                "offset",
                "1e9,0,0",
                "--offset-m: 1000000000 m is farther than 100 m",
            ),
        ];
        for (which, value, want) in bad {
            let mut a: MocapArgs = defaults(&[]);
            match which {
                "units" => a.units = Some(value.into()),
                "axes" => a.axes = Some(value.into()),
                _ => a.offset_m = Some(value.into()),
            }
            let e = a.frame_transform().err();
            assert!(
                e.as_deref().is_some_and(|e| e.contains(want)),
                "{which}={value}: {e:?}"
            );
        }
        let mut a: MocapArgs = defaults(&[]);
        a.units = Some("mm".into());
        a.axes = Some("x,-z,y".into());
        a.offset_m = Some("-0.5,0,1.25".into());
        assert!(a.frame_transform().is_ok());
    }
}
