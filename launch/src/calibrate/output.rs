//! `taut calibrate`'s outputs: the table or JSON, the corrected robot file, the plan.

use super::CalibrateArgs;
use anyhow::{Context, Result};
use serde_json::{json, Value};
use std::path::Path;
use taut::calibrate::Calibration;
use taut::robot::Robot;

fn mm(v: &nalgebra::Vector3<f64>) -> [f64; 3] {
    [v.x * 1e3, v.y * 1e3, v.z * 1e3]
}

fn round3(x: f64) -> f64 {
    (x * 1e3).round() / 1e3
}

/// The robot file's text with every cable's `anchor_mm` replaced by the estimate
/// (rounded to 1 µm), and a comment saying where it came from. The file is rewritten
/// from its parsed form: its comments are not kept.
pub fn corrected_file(text: &str, robot: &Robot, c: &Calibration, log: &Path) -> Result<String> {
    let mut v: toml::Table = toml::from_str(text).context("the model's robot file")?;
    let cables = v
        .get_mut("cable")
        .and_then(|c| c.as_array_mut())
        .context("the model's robot file has no [[cable]] array")?;
    for (cable, b) in cables.iter_mut().zip(&c.anchors_m) {
        let anchor: Vec<toml::Value> = mm(b)
            .iter()
            .map(|x| toml::Value::Float(round3(*x)))
            .collect();
        if let Some(t) = cable.as_table_mut() {
            t.insert("anchor_mm".into(), toml::Value::Array(anchor));
        }
    }
    let grown = grow_frame(&mut v, c)?;
    let mut out = format!(
        "# `{}` with its anchors estimated by `taut calibrate` from the run log {}\n\
         # (residual RMS {:.3} mm before, {:.3} mm after; condition number {:.3e}).\n",
        robot.name,
        log.file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
        c.before.rms_m * 1e3,
        c.after.rms_m * 1e3,
        c.condition
    );
    if c.offsets_m.iter().any(|o| *o != 0.0) {
        let o: Vec<String> = c
            .offsets_m
            .iter()
            .map(|o| format!("{:.3}", o * 1e3))
            .collect();
        out += &format!(
            "# Length offsets per drive (measured − geometric), mm: [{}]; taut has no key for \
             them: zero the encoders by these.\n",
            o.join(", ")
        );
    }
    if grown {
        out +=
            "# Its frame box was grown to hold the estimated anchors (pulleys sit on the frame).\n";
    }
    out += &toml::to_string(&v).context("serialising the corrected robot file")?;
    Robot::from_toml("the corrected robot file", &out)
        .context("the corrected robot file would not load (nothing was written)")?;
    Ok(out)
}

/// Grows `[frame]` to hold every estimated anchor (an anchor found a few mm outside the
/// modelled box would make the file invalid); whether it did.
fn grow_frame(v: &mut toml::Table, c: &Calibration) -> Result<bool> {
    let frame = v
        .get_mut("frame")
        .and_then(|f| f.as_table_mut())
        .context("the model's robot file has no [frame]")?;
    let mut grown = false;
    for (key, lower) in [("min_mm", true), ("max_mm", false)] {
        let Some(arr) = frame.get_mut(key).and_then(|a| a.as_array_mut()) else {
            continue;
        };
        for (axis, x) in arr.iter_mut().enumerate().take(3) {
            let cur = x.as_float().or_else(|| x.as_integer().map(|i| i as f64));
            let Some(cur) = cur else { continue };
            let ends = c.anchors_m.iter().map(|b| b[axis] * 1e3);
            let want = match lower {
                true => ends.fold(cur, f64::min),
                false => ends.fold(cur, f64::max),
            };
            if want != cur {
                let r = if lower {
                    (want * 1e3).floor()
                } else {
                    (want * 1e3).ceil()
                };
                *x = toml::Value::Float(r / 1e3);
                grown = true;
            }
        }
    }
    Ok(grown)
}

/// The calibration path as a waypoint file.
pub fn plan_file(robot: &Robot, pts: &[[f64; 3]], half_mm: f64, speed_mm_s: f64) -> String {
    let mut s = format!(
        "# A calibration path for `{}` written by `taut calibrate --plan`: a box of ±{} mm\n\
         # around home (less below it where the frame is near), its corners and face\n\
         # centres, so every cable's direction swings both ways across it. Run it, then\n\
         # `taut calibrate LOG.mcap --out FILE`.\nwaypoints_mm = [\n",
        robot.name, half_mm
    );
    for p in pts {
        s += &format!("  [{:.1}, {:.1}, {:.1}],\n", p[0], p[1], p[2]);
    }
    s += &format!("]\nspeed_mm_s = {speed_mm_s}\nramp_s = 0.5\n");
    s
}

fn to_json(a: &CalibrateArgs, robot: &Robot, c: &Calibration) -> Value {
    let anchors: Vec<Value> = (0..robot.n_cables())
        .map(|i| {
            let d = c.anchors_m[i] - robot.anchors_m[i];
            json!({
                "cable": robot.cable_names[i],
                "model_mm": mm(&robot.anchors_m[i]),
                "estimate_mm": mm(&c.anchors_m[i]),
                "correction_mm": mm(&d),
                "correction_norm_mm": d.norm() * 1e3,
            })
        })
        .collect();
    let weak: Vec<Value> = c
        .weak
        .iter()
        .map(|w| json!({"excitation": w.excitation, "components": w.components}))
        .collect();
    json!({
        "observations": c.observations,
        "iterations": c.iterations,
        "converged": c.converged,
        "anchors": anchors,
        "offsets_mm": c.offsets_m.iter().map(|o| o * 1e3).collect::<Vec<_>>(),
        "residuals_mm": {
            "before": {"rms": c.before.rms_m * 1e3, "max": c.before.max_m * 1e3},
            "after": {"rms": c.after.rms_m * 1e3, "max": c.after.max_m * 1e3},
        },
        "singular_values": c.singular_values,
        "condition": c.condition,
        "weak": weak,
        "out": a.out.as_ref().map(|p| p.display().to_string()),
    })
}

pub fn print(a: &CalibrateArgs, robot: &Robot, c: &Calibration) {
    if a.json {
        // A closed stdout is the only failure here; the command's result stands.
        let _ = crate::out::json_line(&to_json(a, robot, c));
        return;
    }
    println!(
        "calibrated `{}` from {} observations ({} iterations{})",
        robot.name,
        c.observations,
        c.iterations,
        if c.converged { "" } else { ", NOT converged" }
    );
    println!(
        "{:<12} {:>28} {:>10}",
        "cable", "correction x, y, z mm", "|d| mm"
    );
    for i in 0..robot.n_cables() {
        let d = c.anchors_m[i] - robot.anchors_m[i];
        let [x, y, z] = mm(&d);
        println!(
            "{:<12} {:>8.3} {:>9.3} {:>9.3} {:>10.3}",
            robot.cable_names[i],
            x,
            y,
            z,
            d.norm() * 1e3
        );
    }
    if a.offsets {
        let o: Vec<String> = c
            .offsets_m
            .iter()
            .map(|o| format!("{:.3}", o * 1e3))
            .collect();
        println!("length offsets per drive, mm: {}", o.join(", "));
    }
    println!(
        "residuals: before RMS {:.3} mm, max {:.3} mm; after RMS {:.3} mm, max {:.3} mm",
        c.before.rms_m * 1e3,
        c.before.max_m * 1e3,
        c.after.rms_m * 1e3,
        c.after.max_m * 1e3
    );
    let sv: Vec<String> = c
        .singular_values
        .iter()
        .map(|s| format!("{s:.3}"))
        .collect();
    println!("singular values: {}", sv.join(" "));
    println!("condition number: {:.3e}", c.condition);
    for w in &c.weak {
        let comp: Vec<String> = w
            .components
            .iter()
            .map(|(n, x)| format!("{n} {x:+.2}"))
            .collect();
        eprintln!(
            "warning: poorly identified (excitation {:.4}, the run did not move the platform \
             enough across it): {}",
            w.excitation,
            comp.join(", ")
        );
    }
    if let Some(out) = &a.out {
        println!("wrote {}", out.display());
    }
}
