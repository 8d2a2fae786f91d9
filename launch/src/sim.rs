//! `taut sim`: the closed loop in one process, faster than real time.

use anyhow::{Context, Result};
use clap::Args;
use serde_json::json;
use std::path::PathBuf;
use taut::closed_loop::{run, RunReport, RunSetup};
use taut::control::{Gains, LawKind};
use taut::plant::PlantParams;
use taut::robot::Robot;
use taut::trajectory::{check_feasible, Trajectory};

/// Run the closed loop (law, tension distribution, simulated robot) in one
/// process, faster than real time, and print the paper's Table I.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// Control law: smc-ht, pid or olc.
    #[arg(long, default_value = "smc-ht")]
    pub law: LawKind,
    /// Trajectory preset (spiral-sim, spiral-exp, triangle, hold) or a waypoint TOML file.
    #[arg(long, default_value = "spiral-sim")]
    pub trajectory: String,
    /// Gains: `sim` (paper section 4), `exp` (section 5.1) or a gains TOML file.
    #[arg(long, default_value = "sim")]
    pub gains: String,
    /// Control rate, Hz. The paper used 40 (simulation) and 25 (hardware).
    #[arg(long, default_value_t = 1000.0)]
    pub rate: f64,
    /// Robot file (default: the built-in shared/builtin/robots/lab-6c3d.toml).
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// True-world file: mass and stiffness mismatch, friction, camera noise and delay
    /// (TOML, every key optional; default: the built-in world).
    #[arg(long)]
    pub plant: Option<PathBuf>,
    /// Seed of the camera noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Run all three laws and print them side by side.
    #[arg(long)]
    pub compare: bool,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

pub fn load_robot(path: &Option<PathBuf>) -> Result<Robot> {
    Ok(match path {
        Some(p) => Robot::load(p)?,
        None => Robot::lab_default()?,
    })
}

pub fn run_sim(a: SimArgs) -> Result<()> {
    if !(a.rate.is_finite() && a.rate > 0.0) {
        anyhow::bail!("--rate: must be a positive number of Hz, got {}", a.rate);
    }
    let robot = load_robot(&a.robot)?;
    let gains = Gains::from_arg(&a.gains)?;
    let trajectory = Trajectory::from_arg(&a.trajectory, &robot)?;
    let mut plant = match &a.plant {
        Some(p) => PlantParams::load(p)?,
        None => PlantParams::lab_default(),
    };
    plant.seed = a.seed;
    check_feasible(&robot, &trajectory, 1.0 / a.rate.min(100.0)).context("refusing to run")?;
    let laws: Vec<LawKind> = if a.compare {
        LawKind::ALL.to_vec()
    } else {
        vec![a.law]
    };
    let mut reports = Vec::new();
    for law in laws {
        if !a.json {
            eprintln!(
                "running {law} on {} ({:.0} s simulated) ...",
                trajectory.name(),
                trajectory.duration_s()
            );
        }
        let setup = RunSetup {
            law,
            gains,
            trajectory: trajectory.clone(),
            rate_hz: a.rate,
            plant,
        };
        reports.push(run(&robot, &setup)?);
    }
    if a.json {
        let v = if a.compare {
            let runs: serde_json::Map<String, serde_json::Value> = reports
                .iter()
                .map(|r| (r.law.clone(), serde_json::to_value(r).unwrap_or_default()))
                .collect();
            json!({ "robot": robot.name, "gains": a.gains, "runs": runs, "improvement_pct": improvements(&reports) })
        } else {
            let mut v = serde_json::to_value(&reports[0])?;
            v["robot"] = json!(robot.name);
            v["gains"] = json!(a.gains);
            v
        };
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print_table(&robot, &a, &trajectory, &reports);
    }
    Ok(())
}

fn improvements(reports: &[RunReport]) -> serde_json::Value {
    let find = |n: &str| reports.iter().find(|r| r.law == n);
    let (Some(s), Some(p), Some(o)) = (find("smc-ht"), find("pid"), find("olc")) else {
        return serde_json::Value::Null;
    };
    let pct = |a: &RunReport, b: &RunReport| {
        let (a, b) = (a.rmse_mm.as_array(), b.rmse_mm.as_array());
        json!({ "x": 100.0 * (1.0 - a[0] / b[0]), "y": 100.0 * (1.0 - a[1] / b[1]), "z": 100.0 * (1.0 - a[2] / b[2]) })
    };
    json!({ "smc_ht_vs_pid": pct(s, p), "smc_ht_vs_olc": pct(s, o), "pid_vs_olc": pct(p, o) })
}

fn print_table(robot: &Robot, a: &SimArgs, tr: &Trajectory, reports: &[RunReport]) {
    println!(
        "\ntaut sim: {} ({:.1} s) at {} Hz, gains `{}`, robot `{}`",
        tr.name(),
        tr.duration_s(),
        a.rate,
        a.gains,
        robot.name
    );
    println!("          RMSE vs measured (mm)   RMSE vs truth (mm)      setpoint (N)    measured (N)   fallbacks");
    println!(
        "law          x       y       z       x       y       z     min     max     min     max"
    );
    for r in reports {
        let (m, t) = (r.rmse_mm, r.rmse_truth_mm);
        println!(
            "{:<8} {:>7.3} {:>7.3} {:>7.3} {:>7.3} {:>7.3} {:>7.3} {:>7.2} {:>7.2} {:>7.2} {:>7.2} {:>7}",
            r.law, m.x, m.y, m.z, t.x, t.y, t.z, r.tension_n.min, r.tension_n.max,
            r.measured_tension_n.min, r.measured_tension_n.max, r.fallbacks
        );
    }
    if let serde_json::Value::Object(imp) = improvements(reports) {
        println!("\nRMSE improvement (vs measured), %:");
        for (k, v) in imp {
            let g = |ax: &str| v[ax].as_f64().unwrap_or(f64::NAN);
            println!(
                "  {k:<14} x {:>6.1}  y {:>6.1}  z {:>6.1}",
                g("x"),
                g("y"),
                g("z")
            );
        }
    }
    let r = &reports[0];
    println!(
        "\ntension limits [{}, {}] N; {} ticks per run; tension solve p50 {:.2} µs, p99 {:.2} µs",
        robot.f_min_n, robot.f_max_n, r.ticks, r.solve_time_us_p50, r.solve_time_us_p99
    );
}
