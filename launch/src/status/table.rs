//! `taut status`'s table (without `--json`).

pub fn print_table(v: &serde_json::Value) {
    println!(
        "prefix `{}`  active slot {}  {}",
        v["prefix"].as_str().unwrap_or(""),
        v["active_slot"].as_str().unwrap_or("?"),
        if v["armed"] == true {
            "armed"
        } else {
            "not armed"
        }
    );
    let p = &v["plan"];
    if p.is_object() {
        println!(
            "planner: {} {}  {:.1}/{:.1} s{}{}",
            p["trajectory"].as_str().unwrap_or("?"),
            p["phase"].as_str().unwrap_or("?"),
            p["t_traj_s"].as_f64().unwrap_or(f64::NAN),
            p["duration_s"].as_f64().unwrap_or(f64::NAN),
            if p["at_rest"] == true {
                "  at rest"
            } else {
                ""
            },
            if p["fault_latched"] == true {
                "  FAULT latched: `taut arm` re-arms"
            } else {
                ""
            }
        );
    }
    println!(
        "{:<18} {:<13} {:<10} {:>8} {:>4} {:<9} {:>8} {:>9} {:>10} {:>7} {:>5} {:>8} {:>8}  fault",
        "name",
        "node",
        "role",
        "pid",
        "slot",
        "state",
        "rate Hz",
        "hop p99µs",
        "step p99µs",
        "misses",
        "late",
        "restarts",
        "rejected"
    );
    let num =
        |x: &serde_json::Value, d: usize| x.as_f64().map_or("-".into(), |f| format!("{f:.d$}"));
    for n in v["nodes"].as_array().into_iter().flatten() {
        println!(
            "{:<18} {:<13} {:<10} {:>8} {:>4} {:<9} {:>8} {:>9} {:>10} {:>7} {:>5} {:>8} {:>8}  {}",
            match n["group"].as_str() {
                Some(g) => format!("{g}/{}", n["name"].as_str().unwrap_or("")),
                None => n["name"].as_str().unwrap_or("").to_string(),
            },
            n["node"].as_str().unwrap_or(""),
            n["role"].as_str().unwrap_or(""),
            n["pid"].as_u64().map_or("-".into(), |p| p.to_string()),
            n["slot"].as_str().unwrap_or("-"),
            n["state"].as_str().unwrap_or(""),
            num(&n["rate_hz"], 0),
            num(&n["hop_p99_us"], 0),
            num(&n["step_p99_us"], 1),
            num(&n["deadline_misses"], 0),
            num(&n["late_commands"], 0),
            n["restarts"],
            num(&n["rejected"], 0),
            n["fault"]["why"].as_str().unwrap_or("-"),
        );
        let fk = &n["fk"];
        if fk.is_object() {
            println!(
                "{:<18} pose from {}; camera vs cable lengths: now {} mm, rms {} mm, max {} mm over {} poses (fault at {}){}",
                "",
                fk["source"].as_str().unwrap_or("?"),
                num(&fk["divergence_mm"], 2),
                num(&fk["rms_mm"], 2),
                num(&fk["max_mm"], 2),
                num(&fk["compared"], 0),
                match fk["threshold_mm"].as_f64() {
                    Some(t) if t > 0.0 => format!("{t} mm"),
                    _ => "off".into(),
                },
                if fk["ill_conditioned"] == true {
                    "; ILL-CONDITIONED"
                } else {
                    ""
                }
            );
        }
    }
}
