//! The trajectory pre-check uses the workspace code (`taut workspace`): through the real
//! `taut workspace`, `taut up`, `taut go` and `taut sim`, a path through a point the
//! workspace calls infeasible is refused, naming the first point, the time along the
//! path and the cable, and `[run] workspace_margin_n` sets the margin it must keep.

use std::time::{Duration, Instant};
use taut_tests::{launch_file, run_taut, run_to_end, unique_prefix, up_args, Live, Scratch};

/// A point of lab-6c3d's frame outside its wrench-feasible region (`taut workspace
/// --points` says so first), mm, and the same relative to home (450 mm up).
const OUTSIDE_MM: [f64; 3] = [300.0, 300.0, 800.0];
const OUTSIDE_REL_MM: [f64; 3] = [300.0, 300.0, 350.0];

fn taut(dir: &Scratch, args: &[&str]) -> taut_tests::TautRun {
    let v: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    run_taut(&v, &dir.dir).unwrap_or_else(|e| panic!("{e}"))
}

/// The waypoint file of a path from home through [`OUTSIDE_REL_MM`] and back.
fn path_through_the_outside(dir: &Scratch) -> String {
    let p = dir.path("through.toml");
    let [x, y, z] = OUTSIDE_REL_MM;
    std::fs::write(
        &p,
        format!("waypoints_mm = [[0, 0, 0], [{x}, {y}, {z}], [0, 0, 0]]\nspeed_mm_s = 50.0\nramp_s = 1.0\n"),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    p.display().to_string()
}

/// The refusal names the time, the point and a cable of lab-6c3d that goes slack or
/// over its limit.
fn names_time_point_and_cable(text: &str) -> Result<(), String> {
    let cable = [
        "lower-1", "lower-2", "lower-3", "upper-4", "upper-5", "upper-6",
    ]
    .iter()
    .any(|c| text.contains(&format!("cable `{c}`")));
    let how = text.contains("goes slack") || text.contains("goes over its limit");
    let says = text.contains("outside the workspace")
        && text.contains("workspace_margin_n")
        && text.contains("at t = ")
        && text.contains("point (");
    match cable && how && says {
        true => Ok(()),
        false => Err(format!(
            "the refusal does not name time, point and cable:\n{text}"
        )),
    }
}

/// Contract: a point `taut workspace --points` calls infeasible (wrench) makes a
/// `taut go` through it refused by the running set, with the point, the time along the
/// path and the cable that goes slack or over its limit; nothing moves, and the set
/// runs on (a later go of a preset inside the region is carried out). A regression:
/// a pre-check that only asks the tension QP for the path's own wrench, or that names
/// no cable.
#[test]
fn a_go_through_a_point_the_workspace_calls_infeasible_is_refused_naming_point_time_and_cable() {
    let dir = Scratch::new("ws-go").unwrap_or_else(|e| panic!("{e}"));
    let points = dir.path("points.csv");
    let [x, y, z] = OUTSIDE_MM;
    std::fs::write(
        &points,
        format!("# the far corner, high\n{x},{y},{z}\n0,0,450\n"),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let pts = points.display().to_string();
    let ws = taut(
        &dir,
        &[
            "workspace",
            "--robot",
            "lab-6c3d",
            "--grid-mm",
            "100",
            "--points",
            &pts,
            "--json",
        ],
    );
    assert!(ws.status.success(), "{ws}");
    let v = ws.json().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(v["results"][0]["feasible"], false, "{v}");
    assert_eq!(v["results"][0]["limit"], "wrench", "{v}");
    assert_eq!(v["results"][1]["feasible"], true, "{v}");
    let through = path_through_the_outside(&dir);
    let end = run_to_end(
        "wsgo",
        &["--robot", "lab-6c3d", "--idle"],
        |live: &mut Live| {
            live.obs.armed_pid("planner")?;
            let go = |arg: &str| {
                let v = vec![
                    "go".to_string(),
                    arg.to_string(),
                    "--prefix".to_string(),
                    live.prefix.to_string(),
                ];
                run_taut(&v, live.dir)
            };
            let r = go(&through)?;
            if r.status.success() {
                return Err(format!(
                    "a go through {OUTSIDE_MM:?} mm was carried out:\n{r}"
                ));
            }
            names_time_point_and_cable(&format!("{}{}", r.stdout, r.stderr))?;
            let t0 = Instant::now();
            loop {
                let r = go("hold")?;
                if r.status.success() {
                    break;
                }
                if t0.elapsed() > Duration::from_secs(10) {
                    return Err(format!("`taut go hold` after the refusal:\n{r}"));
                }
                std::thread::sleep(Duration::from_millis(200));
            }
            let v = vec![
                "stop".to_string(),
                "--prefix".to_string(),
                live.prefix.to_string(),
            ];
            run_taut(&v, live.dir).map(|_| ())
        },
    )
    .unwrap_or_else(|e| panic!("{e}"));
    end.succeeded().unwrap_or_else(|e| panic!("{e}"));
}

/// Contract: `taut up` and `taut sim` refuse the same path before anything starts,
/// with the same words; `[run] workspace_margin_n` is the margin they ask (the default
/// spiral, which keeps 128 N on lab-6c3d, is refused at 140 N); an out-of-range margin is refused naming the key. A regression:
/// a margin the launch file cannot set, or a check that `taut sim` skips.
#[test]
fn taut_up_and_taut_sim_refuse_the_path_and_the_launch_files_margin_is_the_one_asked() {
    let dir = Scratch::new("ws-up").unwrap_or_else(|e| panic!("{e}"));
    let through = path_through_the_outside(&dir);
    let sim = taut(
        &dir,
        &[
            "sim",
            "--robot",
            "lab-6c3d",
            "--trajectory",
            &through,
            "--json",
        ],
    );
    assert!(!sim.status.success(), "{sim}");
    names_time_point_and_cable(&sim.stderr).unwrap_or_else(|e| panic!("{e}"));
    let up = |tag: &str, args: &[&str]| {
        let log = dir.path(&format!("{tag}.mcap"));
        let mut v = up_args(&unique_prefix(tag), &log, args);
        v.extend(["--duration".to_string(), "0.5".to_string()]);
        run_taut(&v, &dir.dir).unwrap_or_else(|e| panic!("{e}"))
    };
    let r = up("wsup1", &["--robot", "lab-6c3d", "--trajectory", &through]);
    assert!(!r.status.success(), "{r}");
    names_time_point_and_cable(&r.stderr).unwrap_or_else(|e| panic!("{e}"));
    // The spiral's least margin on lab-6c3d is 128 N (its last turn, high up).
    let margin = |m: &str| {
        launch_file(&dir.dir, &[("run", "workspace_margin_n", m)], "")
            .unwrap_or_else(|e| panic!("{e}"))
    };
    let high = margin("140.0");
    let r = up("wsup2", &[&high, "--robot", "lab-6c3d"]);
    assert!(!r.status.success(), "{r}");
    assert!(
        r.stderr.contains("spiral-sim") && r.stderr.contains("below workspace_margin_n = 140 N"),
        "{r}"
    );
    let bad = margin("1e9");
    let r = up("wsup3", &[&bad]);
    assert!(!r.status.success(), "{r}");
    assert!(r.stderr.contains("run.workspace_margin_n"), "{r}");
    let sim = taut(
        &dir,
        &[
            "sim",
            "--robot",
            "lab-6c3d",
            "--trajectory",
            "hold",
            "--workspace-margin-n",
            "150",
        ],
    );
    assert!(
        !sim.status.success() && sim.stderr.contains("below workspace_margin_n = 150 N"),
        "{sim}"
    );
}
