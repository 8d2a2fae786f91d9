//! What every service's command line has in common, parsed and checked once.

use crate::config::ConfigError;
use crate::robot::Robot;
use std::path::PathBuf;

/// The flags every service takes (flatten into a service's clap `Args`).
#[derive(Debug, Clone, clap::Args)]
pub struct CommonArgs {
    /// Robot file (TOML). Default: the built-in lab robot (shared/builtin/robots/lab-6c3d.toml).
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// Control rate, Hz. Default 1000.
    #[arg(long, default_value_t = 1000.0)]
    pub rate: f64,
    /// Lockstep mode: the sim advances one tick only once that tick's drive command has
    /// arrived; deadlines are not counted.
    #[arg(long)]
    pub lockstep: bool,
}

impl CommonArgs {
    /// Checks the rate and loads the robot. Errors name the flag, or the file and key.
    pub fn robot(&self) -> Result<Robot, ConfigError> {
        if !(self.rate.is_finite() && self.rate > 0.0) {
            return Err(ConfigError::new(
                "command line",
                "--rate",
                format!("must be a finite number > 0 Hz, got {}", self.rate),
            ));
        }
        match &self.robot {
            Some(p) => Robot::load(p),
            None => Robot::lab_default(),
        }
    }

    /// The run's clock: this rate, lockstep or not, started now.
    pub fn clock(&self) -> crate::stage::Clock {
        crate::stage::Clock {
            rate_hz: self.rate,
            lockstep: self.lockstep,
            started_ns: crate::node::now_ns(),
        }
    }

    /// The control period, s.
    pub fn dt_s(&self) -> f64 {
        1.0 / self.rate
    }

    /// The control period, ns (at least 1).
    pub fn period_ns(&self) -> u64 {
        ((1e9 / self.rate) as u64).max(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_or_nan_rate_is_refused_naming_the_flag() {
        for rate in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let a = CommonArgs {
                robot: None,
                rate,
                lockstep: false,
            };
            assert_eq!(
                a.robot().err().map(|e| e.key),
                Some("--rate".to_string()),
                "{rate}"
            );
        }
        let a = CommonArgs {
            robot: None,
            rate: 500.0,
            lockstep: false,
        };
        assert!(a.robot().is_ok());
        assert_eq!(a.period_ns(), 2_000_000);
    }

    #[test]
    fn missing_robot_file_names_the_file() {
        let a = CommonArgs {
            robot: Some(PathBuf::from("no-such-robot.toml")),
            rate: 1000.0,
            lockstep: false,
        };
        let e = a.robot().err();
        assert_eq!(
            e.as_ref().map(|e| e.file.as_str()),
            Some("no-such-robot.toml")
        );
    }
}
