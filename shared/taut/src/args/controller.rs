//! taut-controller's command line.

use super::{CommonArgs, Line, ServiceArgs};
use clap::ValueEnum;
use taut_core::msg::Slot;
use taut_domain::control::LawKind;

/// Controller: one control law (one of `taut up --help`'s --law) publishing wrench commands.
#[derive(Debug, Clone, PartialEq, clap::Parser)]
#[command(
    name = "taut-controller",
    about = "Controller: one control law (one of `taut up --help`'s --law) publishing wrench commands."
)]
pub struct ControllerArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Control law: smc-ht, pid, olc, smc-ht-dob; on a 6-DOF robot also smc-ht-6d, pid-6d, olc-6d, smc-ht-dob-6d.
    #[arg(long, default_value = "smc-ht")]
    pub law: LawKind,
    /// Gains: sim | exp | a TOML file.
    #[arg(long, default_value = "sim")]
    pub gains: String,
    /// The world the law runs in: lab | paper | a world file. It says where the law's
    /// velocity comes from and the measurement latency the law is told.
    #[arg(long, default_value = "lab")]
    pub world: String,
    /// Run gains whose sampled loop is unstable at this rate (an expert's override).
    #[arg(long)]
    pub allow_unstable_gains: bool,
    /// Controller slot: a (`wrench/a`) or b (`wrench/b`).
    #[arg(long, default_value = "a")]
    pub slot: Slot,
    /// Hot-swap: the law of the controller this one takes over from (in the other
    /// slot). While in standby it runs a replica of that law seeded from the active
    /// commands, and after the switch blends from it to its own law (docs/swap.md).
    #[arg(long)]
    pub follow_law: Option<LawKind>,
    /// Hot-swap: the gains of the controller this one takes over from (with
    /// --follow-law; default `sim`).
    #[arg(long, default_value = "sim")]
    pub follow_gains: String,
    /// TEST ONLY: inject a fault to test the hot-swap's refusals: `exit` (exit at once
    /// with code 3), `nan` (every wrench NaN from the 20th command on), `slow-start`
    /// (sleep 60 s before opening any port).
    #[arg(long, hide = true, value_enum)]
    pub test_fault: Option<TestFault>,
}

/// Test-only faults (`--test-fault`, hidden): never used outside the tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TestFault {
    /// Exit at once with code 3.
    Exit,
    /// Every wrench NaN from the 20th command on.
    Nan,
    /// Sleep 60 s before opening any port.
    SlowStart,
}

impl TestFault {
    /// The spelling clap reads (`exit`, `nan`, `slow-start`).
    pub fn name(self) -> String {
        self.to_possible_value()
            .map(|v| v.get_name().to_string())
            .unwrap_or_default()
    }
}

impl std::fmt::Display for TestFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name())
    }
}

impl ServiceArgs for ControllerArgs {
    const BINARY: &'static str = "taut-controller";

    fn to_args(&self) -> Vec<String> {
        Line::new()
            .common(&self.common)
            .value("--law", self.law)
            .value("--gains", &self.gains)
            .value("--world", &self.world)
            .switch("--allow-unstable-gains", self.allow_unstable_gains)
            .value("--slot", self.slot.letter())
            .opt("--follow-law", self.follow_law)
            .value("--follow-gains", &self.follow_gains)
            .opt("--test-fault", self.test_fault)
            .done()
    }
}

#[cfg(test)]
mod tests {
    use super::super::{assert_round_trip, assert_writes_every_flag, defaults};
    use super::*;

    #[test]
    fn the_controllers_command_line_parses_back_into_the_same_args() {
        let mut a: ControllerArgs = defaults(&[]);
        assert_eq!(
            (a.law, a.slot, a.gains.as_str(), a.follow_law),
            (LawKind::SmcHt, Slot::A, "sim", None)
        );
        assert_round_trip(&a);
        a.common.robot = Some("robots/wide robot.toml".into());
        a.common.rate = 2500.5;
        a.common.lockstep = true;
        a.law = LawKind::SmcHtDob;
        a.gains = "/tmp/g=1.toml".into();
        a.world = "paper".into();
        a.allow_unstable_gains = true;
        a.slot = Slot::B;
        a.follow_law = Some(LawKind::Pid);
        a.follow_gains = "exp".into();
        for f in TestFault::value_variants() {
            a.test_fault = Some(*f);
            assert_round_trip(&a);
            assert_writes_every_flag(&a);
        }
    }

    #[test]
    fn a_test_fault_is_spelled_as_clap_reads_it() {
        let names: Vec<String> = TestFault::value_variants()
            .iter()
            .map(|f| f.name())
            .collect();
        assert_eq!(names, ["exit", "nan", "slow-start"]);
    }
}
