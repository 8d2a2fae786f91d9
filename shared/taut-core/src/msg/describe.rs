//! Faults in a person's words.

use super::FaultKind;

impl FaultKind {
    /// A person's words for the fault and its value, e.g. "no setpoint for 52 ms".
    pub fn describe(&self, value: f64) -> String {
        match self {
            Self::None => "no fault".into(),
            Self::DriveWatchdog => format!("drive watchdog: no setpoint for {value:.0} ms"),
            Self::LostTracking => format!("lost tracking: no valid pose for {value:.0} ms"),
            Self::HoldTimeout => {
                format!("hold timeout: no active controller command for {value:.0} ticks")
            }
            Self::TensionLimit => format!("tension limit: a cable measured {value:.1} N"),
            Self::Saturation => {
                format!("saturation: {value:.1} % of ticks saturated or infeasible")
            }
            Self::DriveLink => match super::DriveLinkFault::from_value(value) {
                Some(f) => f.describe(),
                None => format!("drive link failed (value {value})"),
            },
            Self::CrashLoop => format!("crash loop: given up after {value:.0} restarts"),
            Self::StageError => "stage error".into(),
            Self::Relayed => "fault relayed from another node".into(),
            Self::Restarted => {
                "restarted while the set was armed: safe until an operator re-arms".into()
            }
            Self::FkDivergence => match super::FkDivergenceFault::from_value(value) {
                Some(f) => f.describe(),
                None => format!("fk divergence (value {value})"),
            },
        }
    }
}
