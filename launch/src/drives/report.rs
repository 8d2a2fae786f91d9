//! What `taut drives probe` found: one JSON object, or a table.

use serde_json::{json, Map, Value};
use taut::drive::ads::probe::ProbeReport;
use taut::drive::symbols::PlcStatus;

pub fn to_json(r: &ProbeReport) -> Value {
    let mut symbols = Map::new();
    for c in &r.symbols {
        symbols.insert(
            c.name.clone(),
            json!({
                "role": c.role.key(),
                "type": c.plc_type,
                "expected": c.expected.name(),
                "size": c.size,
                "ok": c.ok(),
                "reason": c.problem,
            }),
        );
    }
    json!({
        "target": r.target,
        "source": r.source,
        "plc_state": r.plc_state,
        "symbols": symbols,
        "tension_n": r.tension_n,
        "counts": r.counts,
        "cable_length_m": r.cable_length_m,
        "status": r.status,
        "plc_heartbeat": r.plc_heartbeat,
        "reads": r.reads,
        "late": r.late,
        "rtt_us": r.rtt_us.map(|t| json!({"p50": t.p50, "p99": t.p99, "max": t.max})),
        "ok": r.ok(),
        "failure": r.failure,
    })
}

pub fn print_table(r: &ProbeReport) {
    println!("target   {}", r.target);
    if let Some(s) = &r.source {
        println!("taut     {s} (the AMS address the PLC's route must name)");
    }
    if let Some(s) = &r.plc_state {
        println!("PLC      {s}");
    }
    if !r.symbols.is_empty() {
        println!();
        println!(
            "{:<30} {:<20} {:<24} {:>5}  check",
            "symbol", "role", "PLC type", "size"
        );
        for c in &r.symbols {
            let size = c.size.map_or("-".to_string(), |s| s.to_string());
            let check = c.check_text();
            println!(
                "{:<30} {:<20} {:<24} {:>5}  {check}",
                c.name,
                c.role.key(),
                c.plc_type.as_deref().unwrap_or("-"),
                size
            );
        }
    }
    if !r.tension_n.is_empty() {
        println!();
        let row = |v: &[f64], prec: usize| {
            v.iter()
                .map(|x| format!("{x:>9.prec$}"))
                .collect::<Vec<_>>()
                .join(" ")
        };
        println!("tension N        {}", row(&r.tension_n, 2));
        if let Some(c) = &r.counts {
            let c: Vec<String> = c.iter().map(|x| format!("{x:>9}")).collect();
            println!("  EL3064 counts  {}", c.join(" "));
        }
        println!("cable length m   {}", row(&r.cable_length_m, 4));
    }
    if let Some(s) = r.status {
        let st = PlcStatus::from_u32(s);
        println!(
            "status           {s:#x} (enabled {}, watchdog tripped {}, drive error {})",
            st.enabled, st.watchdog_tripped, st.drive_error
        );
    }
    if let Some(h) = r.plc_heartbeat {
        println!("PLC heartbeat    {h}");
    }
    if let Some(t) = r.rtt_us {
        println!(
            "round trip µs    p50 {:.1}  p99 {:.1}  max {:.1}  ({} sum-reads)",
            t.p50, t.p99, t.max, r.reads
        );
    }
    println!();
    println!("{}", if r.ok() { "ok" } else { "NOT OK" });
}
