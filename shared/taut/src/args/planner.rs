//! taut-planner's command line.

use super::{CommonArgs, Line, ServiceArgs};

/// Trajectory planner: checks the whole path, then publishes the reference per tick.
#[derive(Debug, Clone, PartialEq, clap::Parser)]
#[command(
    name = "taut-planner",
    about = "Trajectory planner: checks the whole path, then publishes the reference per tick."
)]
pub struct PlannerArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Trajectory preset name or TOML file.
    #[arg(long, default_value = "spiral-sim")]
    pub trajectory: String,
    /// The least capacity margin every sample of the path (and of a `taut go`) must
    /// keep, N, against the default disturbance box of `taut workspace` (the launch
    /// file's `run.workspace_margin_n`).
    #[arg(long, default_value_t = taut_domain::trajectory::DEFAULT_WORKSPACE_MARGIN_N, allow_hyphen_values = true)]
    pub workspace_margin_n: f64,
}

impl ServiceArgs for PlannerArgs {
    const BINARY: &'static str = "taut-planner";

    fn to_args(&self) -> Vec<String> {
        Line::new()
            .common(&self.common)
            .value("--trajectory", &self.trajectory)
            .value("--workspace-margin-n", self.workspace_margin_n)
            .done()
    }
}

#[cfg(test)]
mod tests {
    use super::super::{assert_round_trip, assert_writes_every_flag, defaults, full_common};
    use super::*;

    #[test]
    fn the_planners_command_line_parses_back_into_the_same_args() {
        let mut a: PlannerArgs = defaults(&[]);
        assert_round_trip(&a);
        a.common = full_common();
        a.trajectory = "-odd name.toml".into();
        a.common.rate = 40.0;
        a.workspace_margin_n = -2.5;
        assert_round_trip(&a);
        assert_writes_every_flag(&a);
    }
}
