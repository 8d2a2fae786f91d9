//! `taut workspace`: where the platform can go with every cable taut and below its
//! limit, carrying its weight and a disturbance box, without cables touching each
//! other or the platform, and with the platform inside the frame.
//!
//! The domain does the work (`taut::workspace`: the capacity margin by hyperplane
//! shifting, the interference checks, the grid); this verb reads the arguments, sweeps
//! on one thread with progress on stderr, and prints the summary (a table, or JSON),
//! the heat maps (`plot`) and the verdicts of a points file.

mod plot;

use anyhow::{bail, Context, Result};
use clap::Args;
use serde_json::{json, Value};
use std::io::IsTerminal;
use std::path::PathBuf;
use taut::robot::Robot;
use taut::workspace::{
    from_rpy_deg, parse_points, slice, sweep, Analyzer, Grid, Limit, Plane, PointResult, Settings,
    Sweep, WrenchSet,
};

/// Where the platform can go: wrench-feasible (every vertex of weight + a disturbance
/// box realisable with tensions in [f_min, f_max]) and free of interference
/// (cable–cable, cable–platform, platform–frame, within the robot file's
/// `clearance_mm`), on a grid filling the frame.
///
/// Prints the feasible volume and its share of the frame, the capacity margin's
/// statistics over the feasible points (N: how far the worst disturbance vertex is from
/// needing a tension out of bounds), the margin at home, and the speed (points per
/// second, one thread).
#[derive(Debug, Args)]
#[command(after_help = AFTER_HELP)]
pub struct WorkspaceArgs {
    /// Robot: a built-in's name or a robot file (default: the built-in lab robot).
    #[arg(long)]
    pub robot: Option<String>,
    /// Grid step, mm (cell centres filling the frame; the volume is cells × step³).
    #[arg(long, default_value_t = 10.0)]
    pub grid_mm: f64,
    /// The platform's orientation at every point, `roll,pitch,yaw` in degrees
    /// (R = Rz(yaw) Ry(pitch) Rx(roll)); 6-DOF robots only. Default 0,0,0.
    #[arg(long, allow_hyphen_values = true)]
    pub orientation: Option<String>,
    /// Disturbance box file (TOML: `force_n = 2.0` or `[fx, fy, fz]`, `moment_nm = 0.1`
    /// or `[mx, my, mz]`). Default ±2 N, and ±0.1 N·m for a 6-DOF robot.
    #[arg(long)]
    pub wrench_set: Option<PathBuf>,
    /// Write SVG heat maps of the margin on the xy, xz and yz planes through home into
    /// this directory (created if needed).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Judge the poses of this CSV file too (`x_mm,y_mm,z_mm`, and for a 6-DOF robot
    /// optionally `,roll_deg,pitch_deg,yaw_deg`; `#` starts a comment), in its order.
    #[arg(long)]
    pub points: Option<PathBuf>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

const AFTER_HELP: &str = "\
JSON keys: points, feasible, volume_m3, fraction, frame_m3, margin_n {min, p5, median,
mean, max}, points_per_s (per second of the sweep thread's CPU time: one core),
points_per_s_wall, cpu_s, elapsed_s, home {feasible, margin_n, limit}, limits {feasible,
frame, wrench, cable-cable, cable-platform}, and with --points a list results of
{feasible, margin_n, limit, x_mm, y_mm, z_mm}, one per point in the file's order.

A 6-DOF robot's margin is in N with moments scaled by the box's force over its moment
half-width (the box then is a cube): a moment counts as the force of the same share of
its box. Example: taut workspace --robot lab-8c6d --grid-mm 20 --orientation 0,0,10";

/// The calling thread's CPU time, s (what "points per second on one core" divides by:
/// on a shared machine the wall time also counts other processes' turns).
pub fn thread_cpu_s() -> f64 {
    let t = rustix::time::clock_gettime(rustix::time::ClockId::ThreadCPUTime);
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

/// The sweep's speed on one core.
struct Rate {
    cpu_s: f64,
    points_per_s: f64,
}

/// Parses `roll,pitch,yaw` in degrees.
fn parse_rpy(s: &str) -> Result<[f64; 3]> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--orientation `{s}`: expected roll,pitch,yaw in degrees"))?;
    match v.as_slice() {
        [r, p, y] if v.iter().all(|x| x.is_finite()) => Ok([*r, *p, *y]),
        _ => bail!("--orientation `{s}`: expected three finite numbers roll,pitch,yaw in degrees"),
    }
}

pub fn run_workspace(a: WorkspaceArgs) -> Result<()> {
    let robot = match &a.robot {
        Some(r) => Robot::from_arg(r)?,
        None => Robot::lab_default()?,
    };
    let wrench_set = match &a.wrench_set {
        Some(p) => WrenchSet::load(p)?,
        None => WrenchSet::default(),
    };
    let rpy = match &a.orientation {
        Some(s) => parse_rpy(s)?,
        None => [0.0; 3],
    };
    if robot.control_dof == 3 && rpy != [0.0; 3] {
        bail!(
            "--orientation: `{}` controls only its translation (control_dof = 3); its \
             workspace is at the orientation its model assumes, 0,0,0",
            robot.name
        );
    }
    let grid =
        Grid::new(&robot.frame_min_m, &robot.frame_max_m, a.grid_mm).map_err(anyhow::Error::msg)?;
    let settings = Settings {
        wrench_set,
        rotation: from_rpy_deg(rpy),
    };
    let mut an = Analyzer::new(&robot, settings);
    let points = match &a.points {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read the points file", p.display()))?;
            let file = p.display().to_string();
            Some(parse_points(
                &file,
                &text,
                robot.control_dof,
                settings.rotation,
            )?)
        }
        None => None,
    };
    if let Some(dir) = &a.plot {
        plot::check_dir(dir)?;
    }
    let tty = std::io::stderr().is_terminal();
    let cpu0 = thread_cpu_s();
    let mut last = 0usize;
    let s = sweep(&mut an, &grid, |done, total| {
        let pct = done * 100 / total.max(1);
        if pct >= last + 10 || (tty && pct > last) {
            last = pct;
            eprint!("\rtaut workspace: {pct:>3} % of {total} points");
            if !tty {
                eprintln!();
            }
        }
    });
    if tty {
        eprintln!();
    }
    let cpu_s = thread_cpu_s() - cpu0;
    let rate = Rate {
        cpu_s,
        points_per_s: s.points as f64 / cpu_s.max(1e-9),
    };
    let home = an.evaluate(&an.pose(robot.home_m));
    let results: Option<Vec<(taut::kinematics::PlatformPose, PointResult)>> =
        points.map(|ps| ps.into_iter().map(|p| (p, an.evaluate(&p))).collect());
    let plots = match &a.plot {
        Some(dir) => {
            let slices: Vec<_> = Plane::ALL
                .iter()
                .map(|&pl| slice(&mut an, &plot::slice_grid(&robot, &grid), pl, &robot.home_m))
                .collect();
            plot::write(dir, &robot, &slices)?
        }
        None => Vec::new(),
    };
    if a.json {
        let v = to_json(&robot, &a, &settings, &s, &rate, &home, results.as_deref());
        crate::out::json_line(&v)?;
    } else {
        print_table(&robot, &a, &settings, &s, &rate, &home, results.as_deref());
        for p in &plots {
            println!("plot: {}", p.display());
        }
    }
    Ok(())
}

fn frame_m3(r: &Robot) -> f64 {
    (r.frame_max_m - r.frame_min_m).product()
}

fn limit_counts(s: &Sweep) -> Value {
    let mut m = serde_json::Map::new();
    for (l, n) in Limit::ALL.iter().zip(s.by_limit) {
        m.insert(l.name().into(), json!(n));
    }
    Value::Object(m)
}

fn result_json(p: &taut::kinematics::PlatformPose, r: &PointResult) -> Value {
    json!({
        "feasible": r.feasible,
        "margin_n": finite(r.margin_n),
        "limit": r.limit.name(),
        "x_mm": p.position.x * 1e3,
        "y_mm": p.position.y * 1e3,
        "z_mm": p.position.z * 1e3,
    })
}

/// JSON has no infinity: a margin of −∞ (no facet at all) is written as null.
fn finite(v: f64) -> Value {
    if v.is_finite() {
        json!(v)
    } else {
        Value::Null
    }
}

type Results<'a> = Option<&'a [(taut::kinematics::PlatformPose, PointResult)]>;

fn to_json(
    r: &Robot,
    a: &WorkspaceArgs,
    st: &Settings,
    s: &Sweep,
    rate: &Rate,
    home: &PointResult,
    results: Results<'_>,
) -> Value {
    let m = &s.margin;
    let mut v = json!({
        "robot": r.name,
        "control_dof": r.control_dof,
        "drives": r.n_drives(),
        "grid_mm": a.grid_mm,
        "orientation_rpy_deg": taut::so3::zyx(&st.rotation).map(f64::to_degrees).as_slice(),
        "wrench_set": {"force_n": &st.wrench_set.half[..3], "moment_nm": &st.wrench_set.half[3..]},
        "points": s.points,
        "feasible": s.feasible,
        "volume_m3": s.volume_m3,
        "frame_m3": frame_m3(r),
        "fraction": s.fraction,
        "margin_n": {"min": m.min, "p5": m.p5, "median": m.median, "mean": m.mean, "max": m.max},
        "points_per_s": rate.points_per_s,
        "points_per_s_wall": s.points_per_s,
        "cpu_s": rate.cpu_s,
        "elapsed_s": s.elapsed_s,
        "home": {"feasible": home.feasible, "margin_n": finite(home.margin_n), "limit": home.limit.name()},
        "home_margin_n": finite(home.margin_n),
        "limits": limit_counts(s),
    });
    if let Some(res) = results {
        v["results"] = res.iter().map(|(p, r)| result_json(p, r)).collect();
    }
    v
}

fn mm(v: f64) -> String {
    format!("{:.0}", v * 1e3)
}

fn print_table(
    r: &Robot,
    a: &WorkspaceArgs,
    st: &Settings,
    s: &Sweep,
    rate: &Rate,
    home: &PointResult,
    results: Results<'_>,
) {
    let h = &st.wrench_set.half;
    let moment = if r.control_dof == 6 {
        format!(", ±({}, {}, {}) N·m", h[3], h[4], h[5])
    } else {
        String::new()
    };
    println!(
        "taut workspace: {} ({}-DOF, {} drives, tensions {}..{} N, clearance {} mm)",
        r.name,
        r.control_dof,
        r.n_drives(),
        r.f_min_n,
        r.f_max_n,
        r.clearance_m * 1e3
    );
    println!(
        "  load: weight {:.2} N + box ±({}, {}, {}) N{moment}",
        r.mass_kg * r.gravity_mps2,
        h[0],
        h[1],
        h[2]
    );
    println!(
        "  grid {} mm: {} points in {:.2} s of one core's time ({:.2} s wall): {:.0} points/s",
        a.grid_mm, s.points, rate.cpu_s, s.elapsed_s, rate.points_per_s
    );
    println!(
        "  feasible: {} points, {:.3} m³, {:.1} % of the frame ({:.3} m³)",
        s.feasible,
        s.volume_m3,
        s.fraction * 100.0,
        frame_m3(r)
    );
    let share = |l: usize| 100.0 * s.by_limit[l] as f64 / s.points.max(1) as f64;
    println!(
        "  ruled out by: wrench {:.1} %, cable-cable {:.1} %, cable-platform {:.1} %, frame {:.1} %",
        share(2),
        share(3),
        share(4),
        share(1)
    );
    let m = &s.margin;
    println!(
        "  margin over the feasible points: min {:.2}, p5 {:.2}, median {:.2}, mean {:.2}, max {:.2} N",
        m.min, m.p5, m.median, m.mean, m.max
    );
    let c = &home.clearances;
    println!(
        "  home ({}, {}, {}) mm: {}, margin {:.2} N; cables ≥ {:.0} mm apart, ≥ {:.0} mm from the platform, body ≥ {:.0} mm from the frame",
        mm(r.home_m.x),
        mm(r.home_m.y),
        mm(r.home_m.z),
        if home.feasible { "feasible" } else { home.limit.name() },
        home.margin_n,
        c.cable_cable_m * 1e3,
        c.cable_body_m * 1e3,
        c.frame_m * 1e3
    );
    if let Some(res) = results {
        println!(
            "  points ({}):",
            a.points
                .as_ref()
                .map_or(String::new(), |p| p.display().to_string())
        );
        println!(
            "    {:>4}  {:>8} {:>8} {:>8}  {:<14} {:>9}",
            "#", "x mm", "y mm", "z mm", "verdict", "margin N"
        );
        for (i, (p, v)) in res.iter().enumerate() {
            println!(
                "    {:>4}  {:>8.1} {:>8.1} {:>8.1}  {:<14} {:>9.2}",
                i + 1,
                p.position.x * 1e3,
                p.position.y * 1e3,
                p.position.z * 1e3,
                if v.feasible {
                    "feasible"
                } else {
                    v.limit.name()
                },
                v.margin_n
            );
        }
    }
}
