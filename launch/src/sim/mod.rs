//! `taut sim`: the closed loop in one process, faster than real time.

use anyhow::{Context, Result};
use clap::Args;
use serde_json::{json, Value};
use std::path::PathBuf;
use taut::control::{Gains, LawKind, LoopSpec};
use taut::plant::World;
use taut::robot::Robot;
use taut::simulate::{run, RunReport, RunSetup};
use taut::trajectory::{check_feasible_with, CheckSettings, Trajectory};

/// Run the closed loop (law, tension distribution, drive limits, simulated robot) in one
/// process, faster than real time, and print the paper's Table I.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// Control law: the paper's 3-DOF laws smc-ht, pid, olc (rotation left open loop), or
    /// smc-ht-dob; on a 6-DOF robot also smc-ht-6d, pid-6d, olc-6d, smc-ht-dob-6d (the
    /// full pose).
    #[arg(long, default_value = "smc-ht")]
    pub law: LawKind,
    /// Trajectory preset (spiral-sim, spiral-exp, spiral-6d, triangle, hold) or a waypoint
    /// TOML file (waypoints may carry an orientation).
    #[arg(long, default_value = "spiral-sim")]
    pub trajectory: String,
    /// Gains: `sim` (paper section 4), `exp` (section 5.1) or a gains TOML file.
    #[arg(long, default_value = "sim")]
    pub gains: String,
    /// World: `lab` (the built-in lab robot: tension-loop drives, elastic cables, a camera
    /// with noise and delay), `paper` (stands in for the paper's co-simulation: ideal force
    /// drives, rigid cables, true velocity, 40 Hz) or a world TOML file.
    #[arg(long, default_value = "lab")]
    pub world: String,
    /// Control rate, Hz. Default: the world's (paper: 40), else 1000. The paper used 40
    /// (simulation) and 25 (hardware).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Robot: a built-in's name (lab-6c3d-pairs, the default: the paper's robot with its
    /// three parallel pairs; lab-6c3d, the pairs as equivalent single cables; lab-8c6d,
    /// 8 cables, 6-DOF) or a robot file (TOML).
    #[arg(long)]
    pub robot: Option<String>,
    /// Plant file: TOML whose keys (mass_kg, friction, camera noise, ...) override the
    /// world's plant.
    #[arg(long)]
    pub plant: Option<PathBuf>,
    /// Seed of the camera noise (default: the world's, 1 for the built-in ones).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run gains even when the sampled loop is unstable at this rate (expert override;
    /// the gains file's `allow_unstable = true` does the same).
    #[arg(long)]
    pub allow_unstable_gains: bool,
    /// The least capacity margin every sample of the path must keep, N, against the
    /// default disturbance box of `taut workspace` (±2 N, ±0.1 N·m), as
    /// `run.workspace_margin_n` of a launch file: a path that leaves that region is
    /// refused, naming the point, the time and the cable. -1000 ..= 1000.
    #[arg(long, default_value_t = taut::trajectory::DEFAULT_WORKSPACE_MARGIN_N, allow_hyphen_values = true)]
    pub workspace_margin_n: f64,
    /// Run every law the robot can run and print them side by side, with their ranking.
    #[arg(long)]
    pub compare: bool,
    /// Print JSON instead of the table: one object, or with --compare one object per law
    /// (one per line).
    #[arg(long)]
    pub json: bool,
}

/// The robot of a `--robot` flag: a built-in's name or a file; the default robot without.
pub fn load_robot<P: AsRef<std::path::Path>>(arg: &Option<P>) -> Result<Robot> {
    Ok(match arg {
        Some(p) => Robot::from_arg(&p.as_ref().to_string_lossy())?,
        None => Robot::lab_default()?,
    })
}

pub fn run_sim(a: SimArgs) -> Result<()> {
    let robot = load_robot(&a.robot)?;
    let gains = Gains::from_arg(&a.gains)?;
    let mut world = World::from_arg(&a.world)?;
    if let Some(p) = &a.plant {
        world = world.with_plant_file(p)?;
    }
    if let Some(s) = a.seed {
        world.plant.seed = s;
    }
    let rate = a.rate.or(world.rate_hz).unwrap_or(1000.0);
    let source = if a.rate.is_some() {
        "--rate".to_string()
    } else {
        format!("world `{}`: rate_hz", world.name)
    };
    taut::service::check_rate(rate).map_err(|why| anyhow::anyhow!("{source}: {why}"))?;
    let trajectory = Trajectory::from_arg(&a.trajectory, &robot)?;
    let ws = CheckSettings::with_margin(a.workspace_margin_n)
        .map_err(|why| anyhow::anyhow!("--workspace-margin-n: {why}"))?;
    check_feasible_with(&robot, &trajectory, 1.0 / rate.min(100.0), &ws)
        .context("refusing to run")?;
    let setups = fit_all(&a, &robot, &gains, &world, rate, &trajectory)?;
    if !a.json {
        let mut shown: Vec<&String> = Vec::new();
        for m in setups.iter().flat_map(|(_, n)| n) {
            if !shown.contains(&m) {
                eprintln!("note: {m}");
                shown.push(m);
            }
        }
    }
    let mut reports = Vec::new();
    for (setup, _) in &setups {
        if !a.json {
            eprintln!(
                "running {} on {} in world `{}` ({:.0} s simulated) ...",
                setup.law,
                trajectory.name(),
                world.name,
                trajectory.duration_s()
            );
        }
        reports.push(run(&robot, setup)?);
    }
    if a.json {
        print_json(&a, &robot, &world, &reports, &setups)?;
    } else {
        print_table(&robot, &a, &world, rate, &trajectory, &reports);
    }
    // A run the process set would have stopped on a latched fault ends non-zero here
    // too (FAULTS 21), after its figures (which cover the part that ran).
    let faulted: Vec<String> = reports
        .iter()
        .filter_map(|r| r.fault.as_ref().map(|f| format!("{}: {f}", r.law)))
        .collect();
    if !faulted.is_empty() {
        anyhow::bail!(
            "the run latched a fault and stopped: {}",
            faulted.join("; ")
        );
    }
    Ok(())
}

/// Every law's gains fitted to the loop and checked before anything runs.
fn fit_all(
    a: &SimArgs,
    robot: &Robot,
    gains: &Gains,
    world: &World,
    rate: f64,
    trajectory: &Trajectory,
) -> Result<Vec<(RunSetup, Vec<String>)>> {
    let laws: Vec<LawKind> = if a.compare {
        // Every law the robot can run (no 6-DOF law on a 3-DOF robot, no open rotation
        // where its pretension tips the platform over).
        LawKind::ALL
            .into_iter()
            .filter(|l| taut::workspace::rotation_open_loop_allowed(*l, robot).is_ok())
            .collect()
    } else {
        vec![a.law]
    };
    let file = Gains::file_for_arg(&a.gains);
    let mut setups = Vec::new();
    for law in laws {
        let spec = LoopSpec {
            file: &file,
            law,
            rate_hz: rate,
            velocity: world.velocity,
            allow_unstable: a.allow_unstable_gains,
        };
        let fitted = gains
            .for_loop(robot, &spec)
            .map_err(|e| taut::control::with_override_flag(e, "`--allow-unstable-gains`"))
            .with_context(|| format!("refusing to run {law} at {rate} Hz"))?;
        let setup = RunSetup::new(law, fitted.gains, trajectory.clone(), rate, world);
        setups.push((setup, fitted.notices));
    }
    Ok(setups)
}

/// One JSON object per run, one per line.
fn print_json(
    a: &SimArgs,
    robot: &Robot,
    world: &World,
    reports: &[RunReport],
    setups: &[(RunSetup, Vec<String>)],
) -> Result<()> {
    for (r, (_, n)) in reports.iter().zip(setups) {
        let mut v = serde_json::to_value(r)?;
        v["robot"] = json!(robot.name);
        v["gains"] = json!(a.gains);
        v["world"] = json!(world.name);
        v["notices"] = json!(n);
        if a.compare {
            v["vs_pid_pct"] = improvement(r, find(reports, "pid"), false);
            v["vs_olc_pct"] = improvement(r, find(reports, "olc"), false);
            v["vs_pid_truth_pct"] = improvement(r, find(reports, "pid"), true);
            v["vs_olc_truth_pct"] = improvement(r, find(reports, "olc"), true);
            v["vs_pid_6d_pct"] = improvement(r, find(reports, "pid-6d"), false);
            v["vs_pid_6d_truth_pct"] = improvement(r, find(reports, "pid-6d"), true);
        }
        crate::out::json_line(&v)?;
    }
    Ok(())
}

fn find<'a>(reports: &'a [RunReport], law: &str) -> Option<&'a RunReport> {
    reports.iter().find(|r| r.law == law)
}

/// The six RMSE columns: x, y, z (mm), α, β, γ (deg), against truth or measured.
fn six(r: &RunReport, truth: bool) -> [f64; 6] {
    let (m, d) = if truth {
        (r.rmse_truth_mm, r.rmse_rot_truth_deg)
    } else {
        (r.rmse_mm, r.rmse_rot_deg)
    };
    [m.x, m.y, m.z, d.alpha, d.beta, d.gamma]
}

/// The columns' names.
const COLUMNS: [&str; 6] = ["x", "y", "z", "alpha", "beta", "gamma"];

/// 100·(1 − a/b) per axis and angle: how much lower a's RMSE is than b's, %.
fn improvement(a: &RunReport, b: Option<&RunReport>, truth: bool) -> Value {
    let Some(b) = b else { return Value::Null };
    let (a, b) = (six(a, truth), six(b, truth));
    let mut o = serde_json::Map::new();
    for (i, k) in COLUMNS.iter().enumerate() {
        o.insert(k.to_string(), json!(100.0 * (1.0 - a[i] / b[i])));
    }
    Value::Object(o)
}

fn print_table(
    robot: &Robot,
    a: &SimArgs,
    world: &World,
    rate: f64,
    tr: &Trajectory,
    reports: &[RunReport],
) {
    println!(
        "\ntaut sim: {} ({:.1} s) at {} Hz, world `{}` (velocity {}), gains `{}`, robot `{}`",
        tr.name(),
        tr.duration_s(),
        rate,
        world.name,
        world.velocity,
        a.gains,
        robot.name
    );
    for r in reports {
        if let Some(f) = &r.fault {
            println!("FAULT          {}: {f}; the run stopped there", r.law);
        }
    }
    if let [r] = reports {
        // One run: the results block `taut up` and `taut report` print for the same
        // samples, line for line.
        for line in r.results.lines() {
            println!("{line}");
        }
        print_solve_line(robot, r, r.drive_limited);
        return;
    }
    compare_table(reports);
    let r = &reports[0];
    print_solve_line(robot, r, reports.iter().map(|r| r.drive_limited).sum());
}

/// The tension limits, ticks, drive-limited ticks and the solve time (wall time, so
/// not part of the results block).
fn print_solve_line(robot: &Robot, r: &RunReport, drive_limited: u64) {
    println!(
        "\ntension limits [{}, {}] N; {} ticks per run; drive-limited ticks {drive_limited}; tension solve p50 {:.2} µs, p99 {:.2} µs",
        robot.f_min_n, robot.f_max_n, r.ticks, r.solve_time_us_p50, r.solve_time_us_p99
    );
}

/// `--compare`: the laws side by side (the six RMSE columns of the paper's Table I),
/// their tensions, ranking and improvements.
fn compare_table(reports: &[RunReport]) {
    for (title, truth) in [("RMSE vs measured", false), ("RMSE vs truth", true)] {
        println!("{title:<16}  x (mm)  y (mm)  z (mm)  α (deg)  β (deg)  γ (deg)");
        for r in reports {
            let v = six(r, truth);
            println!(
                "{:<14} {:>7.3} {:>7.3} {:>7.3} {:>8.4} {:>8.4} {:>8.4}",
                r.law, v[0], v[1], v[2], v[3], v[4], v[5]
            );
        }
    }
    println!(
        "α, β, γ: the angles of R_dᵀ R about x, y, z, with R = Rz(γ) Ry(β) Rx(α) (the paper's eq. 2)"
    );
    println!("\nlaw            setpoint (N)    measured (N)    Δf rms  fallbacks  pair Δf rms (N)");
    println!("                min     max     min     max      (N)");
    for r in reports {
        let pairs: Vec<String> = r
            .pair_tension_diff_rms_n
            .iter()
            .map(|v| format!("{v:.3}"))
            .collect();
        println!(
            "{:<10} {:>7.2} {:>7.2} {:>7.2} {:>7.2} {:>8.4} {:>10}  {}",
            r.law,
            r.tension_n.min,
            r.tension_n.max,
            r.measured_tension_n.min,
            r.measured_tension_n.max,
            r.setpoint_step_rms_n,
            r.fallbacks,
            if pairs.is_empty() {
                "-".to_string()
            } else {
                pairs.join(" ")
            }
        );
    }
    println!("\nranking by RMSE vs truth (best first):");
    for (i, ax) in ["x", "y", "z", "α", "β", "γ"].iter().enumerate() {
        let mut order: Vec<&RunReport> = reports.iter().collect();
        order.sort_by(|p, q| six(p, true)[i].total_cmp(&six(q, true)[i]));
        let names: Vec<&str> = order.iter().map(|r| r.law.as_str()).collect();
        println!("  {ax}: {}", names.join(" < "));
    }
    println!("\nRMSE improvement (vs measured), %:");
    for (name, better, worse) in [
        ("smc-ht vs pid", "smc-ht", "pid"),
        ("smc-ht vs olc", "smc-ht", "olc"),
        ("pid vs olc", "pid", "olc"),
        ("smc-ht-dob vs smc-ht", "smc-ht-dob", "smc-ht"),
        ("smc-ht-6d vs pid-6d", "smc-ht-6d", "pid-6d"),
    ] {
        let Some(b) = find(reports, better) else {
            continue;
        };
        let v = improvement(b, find(reports, worse), false);
        if v.is_null() {
            continue;
        }
        let g = |ax: &str| v[ax].as_f64().unwrap_or(f64::NAN);
        println!(
            "  {name:<20} x {:>6.1}  y {:>6.1}  z {:>6.1}  α {:>6.1}  β {:>6.1}  γ {:>6.1}",
            g("x"),
            g("y"),
            g("z"),
            g("alpha"),
            g("beta"),
            g("gamma")
        );
    }
}
