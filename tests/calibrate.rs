//! `taut calibrate` end to end: a simulator whose anchors are off the model's
//! (`taut up --sim-robot`), the calibration path (`taut calibrate --plan`), and the
//! anchors recovered from the run's log; and the inputs it refuses.

use std::path::Path;
use taut::robot::Robot;
use taut_tests::files::Scratch;
use taut_tests::procs::{heavy, unique_prefix};
use taut_tests::taut_cmd::{run_taut, up_args, TautRun};

const ROBOT: &str = "lab-6c3d";

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

/// A small deterministic generator in [-1, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

/// The built-in robot's text with the i-th `anchor_mm = [...]` line replaced, and the
/// frame grown by 25 mm each way (pulleys sit on the frame: a moved one may leave it).
fn with_anchors(text: &str, anchors_mm: &[[f64; 3]]) -> String {
    let mut i = 0;
    let mut out = String::new();
    for line in text.lines() {
        if line.trim_start().starts_with("anchor_mm") && i < anchors_mm.len() {
            let [x, y, z] = anchors_mm[i];
            out += &format!("anchor_mm = [{x:.4}, {y:.4}, {z:.4}]\n");
            i += 1;
        } else if line.starts_with("min_mm") {
            out += "min_mm = [-725.0, -725.0, -25.0]\n";
        } else if line.starts_with("max_mm") {
            out += "max_mm = [725.0, 725.0, 1225.0]\n";
        } else {
            out += line;
            out += "\n";
        }
    }
    out
}

/// Every anchor moved by up to 20 mm in a random direction.
fn perturbed_anchors_mm(robot: &Robot, rng: &mut Lcg) -> Vec<[f64; 3]> {
    robot
        .anchors_m
        .iter()
        .map(|b| {
            let d = loop {
                let d = [rng.next(), rng.next(), rng.next()];
                let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                if n > 0.1 && n <= 1.0 {
                    break d.map(|x| x / n);
                }
            };
            let r = 20.0 * rng.next().abs();
            [0, 1, 2].map(|a| b[a] * 1e3 + d[a] * r)
        })
        .collect()
}

fn ok(run: Result<TautRun, String>) -> Result<TautRun, String> {
    let run = run?;
    match run.status.success() {
        true => Ok(run),
        false => Err(format!("failed:\n{run}")),
    }
}

fn model() -> Result<(Robot, String), String> {
    let robot = Robot::builtin(ROBOT).map_err(|e| e.to_string())?;
    let text = Robot::builtin_text(ROBOT).ok_or("no built-in text")?;
    Ok((robot, text.to_string()))
}

/// The worst distance between the recovered and the physical anchors, mm.
fn worst_error_mm(out: &Path, physical: &[[f64; 3]]) -> Result<Vec<f64>, String> {
    let got = Robot::load(out).map_err(|e| e.to_string())?;
    Ok(got
        .anchors_m
        .iter()
        .zip(physical)
        .map(|(b, p)| {
            let d = [0, 1, 2].map(|a| b[a] * 1e3 - p[a]);
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
        })
        .collect())
}

/// Contract: for three seeded perturbations of up to 20 mm of every anchor, a lockstep
/// run of the calibration path on the perturbed simulator (the control robot the
/// model), then `taut calibrate LOG --out`, recovers every anchor within 0.5 mm of the
/// physical file. A regression: the sim ignoring `--sim-robot`, the log's lengths paired
/// with the wrong poses, or the fit stopping short.
#[test]
fn calibration_recovers_every_anchor_within_half_a_millimetre_of_the_simulated_robot() {
    let (robot, text) = model().unwrap_or_else(|e| panic!("{e}"));
    let dir = Scratch::new("calibrate-recover").unwrap_or_else(|e| panic!("{e}"));
    let control = dir.path("model.toml");
    std::fs::write(&control, &text).unwrap_or_else(|e| panic!("{e}"));
    let plan = dir.path("plan.toml");
    let c = control.display().to_string();
    let p = plan.display().to_string();
    // A short path for CI: ±60 mm at 80 mm/s, 26 s simulated, ~10 s of lockstep.
    let plan_args = [
        "calibrate",
        "--plan",
        &p,
        "--robot",
        &c,
        "--plan-half-mm",
        "60",
        "--plan-speed-mm-s",
        "80",
    ];
    ok(run_taut(&s(&plan_args), &dir.dir)).unwrap_or_else(|e| panic!("{e}"));
    let mut rng = Lcg(21);
    for k in 0..3 {
        let physical = perturbed_anchors_mm(&robot, &mut rng);
        let sim = dir.path(&format!("physical-{k}.toml"));
        std::fs::write(&sim, with_anchors(&text, &physical)).unwrap_or_else(|e| panic!("{e}"));
        let log = dir.path(&format!("run-{k}.mcap"));
        let sim_s = sim.display().to_string();
        // The anchors are known to be off: the cable-length cross-check's fault is off
        // (mocap would latch fk-divergence at the Arm, as it should on a lab robot).
        let extra = [
            "--lockstep",
            "--fk-fault-mm",
            "0",
            "--robot",
            &c,
            "--sim-robot",
            &sim_s,
            "--trajectory",
            &p,
        ];
        {
            let _heavy = heavy();
            let args = up_args(&unique_prefix("cal"), &log, &extra);
            ok(run_taut(&args, &dir.dir)).unwrap_or_else(|e| panic!("{e}"));
        }
        let out = dir.path(&format!("calibrated-{k}.toml"));
        let l = log.display().to_string();
        let o = out.display().to_string();
        let cal = ok(run_taut(
            &s(&["calibrate", &l, "--out", &o, "--json"]),
            &dir.dir,
        ))
        .unwrap_or_else(|e| panic!("{e}"));
        let errors = worst_error_mm(&out, &physical).unwrap_or_else(|e| panic!("{e}"));
        let moved: Vec<f64> = physical
            .iter()
            .zip(&robot.anchors_m)
            .map(|(p, b)| {
                let d = [0, 1, 2].map(|a| p[a] - b[a] * 1e3);
                (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
            })
            .collect();
        eprintln!("perturbation {k}: anchors moved mm {moved:.2?}, errors mm {errors:.3?}");
        let worst = errors.iter().fold(0.0, |m: f64, x| m.max(*x));
        assert!(
            worst < 0.5,
            "perturbation {k}: worst anchor error {worst:.3} mm:\n{cal}"
        );
    }
}

/// A log of `ticks` valid poses at home, with drive feedback of `n_cables` drives when
/// `Some`, and the model attached as its robot.
fn synthetic_log(path: &Path, feedback: Option<u32>, ticks: u64) -> Result<(), String> {
    use taut::mcaplog::McapLog;
    use taut::msg::{DriveFeedback, Header, Pose};
    use taut::topics;
    let (robot, text) = model()?;
    let e = |e: taut::mcaplog::LogError| e.to_string();
    let mut log = McapLog::create(path, &[("robot", ROBOT.to_string())]).map_err(e)?;
    log.attach("robot", "application/toml", text.as_bytes())
        .map_err(e)?;
    let p = log.channel::<Pose>(topics::POSE.name).map_err(e)?;
    let f = log
        .channel::<DriveFeedback>(topics::DRIVE_FEEDBACK.name)
        .map_err(e)?;
    for tick in 0..ticks {
        let t = 1_000_000 + tick * 1_000_000;
        let header = Header {
            seq: tick,
            tick,
            t_meas_ns: t,
            t_pub_ns: t,
        };
        let home = robot.home_m;
        let pose = Pose {
            header,
            position_m: [home.x, home.y, home.z],
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            ..Pose::default()
        };
        log.write(p, &pose, t).map_err(e)?;
        if let Some(n) = feedback {
            let mut fb = DriveFeedback {
                header,
                n_cables: n,
                ..DriveFeedback::default()
            };
            fb.cable_length_m[..n as usize].fill(0.8);
            log.write(f, &fb, t).map_err(e)?;
        }
    }
    log.finish().map(|_| ()).map_err(e)
}

fn refused(args: &[&str], dir: &Path, says: &[&str]) -> Result<(), String> {
    let run = run_taut(&s(args), dir)?;
    let all_said = says.iter().all(|w| run.stderr.contains(w));
    match (run.status.success(), all_said) {
        (false, true) => Ok(()),
        _ => Err(format!("expected a refusal saying {says:?}:\n{run}")),
    }
}

/// Contract: a log with no cable lengths, a log of another robot (its drive count), and
/// `--out` at an existing file without `--force` are refused with an error naming the
/// file and the field, and nothing is written. A regression: a fit on nothing, an index
/// panic, or an overwritten robot file.
#[test]
fn bad_calibration_inputs_are_refused_naming_file_and_field_and_write_nothing() {
    let dir = Scratch::new("calibrate-bad").unwrap_or_else(|e| panic!("{e}"));
    let out = dir.path("out.toml");
    let o = out.display().to_string();
    let no_lengths = dir.path("no-lengths.mcap");
    synthetic_log(&no_lengths, None, 50).unwrap_or_else(|e| panic!("{e}"));
    let l = no_lengths.display().to_string();
    refused(
        &["calibrate", &l, "--out", &o],
        &dir.dir,
        &[&l, "cable_length_m"],
    )
    .unwrap_or_else(|e| panic!("{e}"));
    assert!(!out.exists(), "{o} was written");

    let other = dir.path("eight-drives.mcap");
    synthetic_log(&other, Some(8), 50).unwrap_or_else(|e| panic!("{e}"));
    let l = other.display().to_string();
    refused(
        &["calibrate", &l, "--out", &o],
        &dir.dir,
        &[&l, "n_cables is 8", ROBOT, "another robot"],
    )
    .unwrap_or_else(|e| panic!("{e}"));
    assert!(!out.exists(), "{o} was written");

    std::fs::write(&out, "keep me").unwrap_or_else(|e| panic!("{e}"));
    let fine = dir.path("six-drives.mcap");
    synthetic_log(&fine, Some(6), 50).unwrap_or_else(|e| panic!("{e}"));
    let l = fine.display().to_string();
    refused(&["calibrate", &l, "--out", &o], &dir.dir, &[&o, "--force"])
        .unwrap_or_else(|e| panic!("{e}"));
    let kept = std::fs::read_to_string(&out).unwrap_or_default();
    assert_eq!(kept, "keep me", "the existing --out file was changed");
    let plan = dir.path("plan.toml");
    std::fs::write(&plan, "keep me").unwrap_or_else(|e| panic!("{e}"));
    let p = plan.display().to_string();
    refused(&["calibrate", "--plan", &p], &dir.dir, &[&p, "--force"])
        .unwrap_or_else(|e| panic!("{e}"));
}
