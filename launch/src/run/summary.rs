//! The end of `taut up`: the run's failures, the summary from its MCAP log (a table, or
//! one JSON object with `--json`; the latched fault and the faults `taut arm` cleared
//! at the top), the answer to every `taut stop`, and the exit status.

use super::args::UpArgs;
use super::plan::Plan;
use super::rate::RateHeld;
use super::supervisor::Ended;
use super::{End, Run};
use crate::report::{self, Summary};
use anyhow::{anyhow, Result};
use serde_json::{json, Value};

/// The rate a real-time run held after its Arm (`None` in lockstep, or too short).
fn rate_held(run: &Run) -> Option<RateHeld> {
    let a = run.armed.as_ref().filter(|_| !run.s.lockstep)?;
    let late = run
        .beats
        .get(&run.s.driveio)
        .map_or(0, |h| h.deadline_misses);
    RateHeld::new(run.s.rate_hz, a.first_frame?, a.last_frame?, late)
}

/// The run's failures, the first latched fault first.
fn failures(run: &Run, end: &End, ended: &[(String, Ended)]) -> Vec<String> {
    let mut f: Vec<String> = run
        .fault
        .iter()
        .map(|l| format!("fault: {}", l.line(run.arm_ns())))
        .collect();
    if let Some(why) = rate_held(run).and_then(|r| r.failure(run.s.min_on_time)) {
        f.push(why);
    }
    if let End::Failed(why) = end {
        f.push(why.clone());
    }
    for (name, how) in ended {
        if matches!(how, Ended::KilledAfterGrace { .. }) {
            f.push(format!("`{name}` {how}"));
        }
    }
    f
}

/// Prints the summary from the log (with the latched fault at the top), answers
/// `taut stop`, and fails if the run did.
pub fn finish(
    a: &UpArgs,
    plan: &Plan,
    run: &mut Run,
    end: &End,
    ended: &[(String, Ended)],
) -> Result<()> {
    let failures = failures(run, end, ended);
    let code = i32::from(!failures.is_empty());
    let answer = if run.armed.is_none() {
        // Stopped before the Arm: nothing moved, there is nothing to summarise.
        let msg = format!(
            "stopped before the set armed ({}); nothing moved",
            end.key()
        );
        if a.json {
            let v = json!({
                "log": plan.log.display().to_string(),
                "ended_by": end.key(),
                "armed": false,
                "failures": failures,
            });
            crate::out::json_pretty(&v)?;
        } else {
            eprintln!("taut up: {msg}");
        }
        msg
    } else {
        print_summary(a, plan, run, end, &failures)?;
        let how = match &run.fault {
            Some(l) => format!("after a latched fault: {}", l.line(run.arm_ns())),
            None => end.describe(),
        };
        let log = plan.log.display();
        format!("stopped in order {how}; exit status {code}; log {log}")
    };
    run.answer_stops(&answer, code);
    match failures.first() {
        Some(f) => Err(anyhow!("{f}")),
        None => Ok(()),
    }
}

/// The summary of an armed run: from its log, with what only the launcher knows.
fn print_summary(a: &UpArgs, plan: &Plan, run: &Run, end: &End, failures: &[String]) -> Result<()> {
    let summary = match report::summarize(&plan.log) {
        Ok(s) => Some(s),
        Err(e) => {
            let log = plan.log.display();
            eprintln!("taut up: cannot summarise the log {log}: {e:#}");
            None
        }
    };
    if a.json {
        let v = summary_json(summary.as_ref(), plan, run, end, failures)?;
        crate::out::json_pretty(&v)?;
        return Ok(());
    }
    if let Some(l) = &run.fault {
        println!("FAULT          {}", l.line(run.arm_ns()));
    }
    if let Some(r) = rate_held(run).filter(RateHeld::warns) {
        let below = r.on_time < run.s.min_on_time;
        let what = if below {
            "RATE NOT HELD"
        } else {
            "rate warning"
        };
        println!("{what:<15}{}", r.line());
    }
    for (tick, line) in &run.op.cleared {
        println!("cleared        by `taut arm` at tick {tick}: {line}");
    }
    if let Some(s) = &summary {
        report::print_summary(s);
    }
    Ok(())
}

/// `--json`: the log's summary (`taut report --json`) with the log, the failures, how
/// the run ended, its latched fault and the faults `taut arm` cleared.
fn summary_json(
    summary: Option<&Summary>,
    plan: &Plan,
    run: &Run,
    end: &End,
    failures: &[String],
) -> Result<Value> {
    let fault = run.fault.as_ref().map(|l| {
        json!({
            "node": l.node,
            "kind": l.kind,
            "tick": l.tick,
            "time_after_arm_s": run.arm_ns().map(|a| l.time_ns.saturating_sub(a) as f64 * 1e-9),
            "value": l.value,
            "why": l.why(),
        })
    });
    let mut v = summary
        .map(serde_json::to_value)
        .transpose()?
        .unwrap_or_else(|| json!({}));
    v["log"] = json!(plan.log.display().to_string());
    v["failures"] = json!(failures);
    v["lockstep"] = json!(plan.vars.lockstep);
    v["ended_by"] = json!(end.key());
    v["fault"] = fault.unwrap_or(Value::Null);
    v["rate_held"] = json!(rate_held(run));
    // The first live view's WebSocket address, as printed (null: none listened).
    v["view"] = json!(run.views.urls().into_values().next());
    // Only when there are any: the rest of the summary is the log's (`taut report`).
    if !run.op.cleared.is_empty() {
        let cleared: Vec<Value> = run
            .op
            .cleared
            .iter()
            .map(|(tick, line)| json!({"armed_at_tick": tick, "fault": line}))
            .collect();
        v["faults_cleared"] = json!(cleared);
    }
    Ok(v)
}
