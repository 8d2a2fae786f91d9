//! `taut arm`, `taut go`, `taut hold`: operate the `taut up` running on a prefix
//! through its request channel (`docs/operate.md`). Each prints the launcher's answer
//! and exits non-zero when it was refused, with the reason.
//!
//! Both halves live here: this module is the clients; [`server`] (arm) and `goal` (go,
//! hold) are the launcher's side.

mod goal;
pub mod server;

use crate::preflight::resolve_prefix;
use crate::status::plan_of;
use anyhow::{bail, Context, Result};
use clap::Args;
use std::time::{Duration, Instant};
use taut::msg::{LauncherRequest, LauncherResponse, PlanPhase, RequestKind, ResponseStatus};
use taut::trajectory::PRESETS;

/// Clear a latched fault of a running `taut up` and re-arm it at a tick.
#[derive(Debug, Args)]
pub struct ArmArgs {
    /// Topic prefix of the run. Default: $TAUT_PREFIX, else `taut`.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Print the answer as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Start a trajectory on a running, armed `taut up`.
#[derive(Debug, Args)]
pub struct GoArgs {
    /// Trajectory: a preset (spiral-sim, spiral-exp, triangle, hold: hold where you are)
    /// or a waypoint file. Checked by the launcher before anything moves.
    #[arg(value_name = "TRAJECTORY", required_unless_present = "trajectory")]
    pub name: Option<String>,
    /// The trajectory, as a flag (the same as the positional argument).
    #[arg(long, conflicts_with = "name")]
    pub trajectory: Option<String>,
    /// Wait until the trajectory has finished and the platform is at rest, printing
    /// progress; non-zero when it stops early (a hold, a fault) or the run ends.
    #[arg(long)]
    pub wait: bool,
    /// Topic prefix of the run. Default: $TAUT_PREFIX, else `taut`.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Print the answer as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Controlled stop of the current trajectory of a running `taut up`; the set stays armed.
#[derive(Debug, Args)]
pub struct HoldArgs {
    /// Topic prefix of the run. Default: $TAUT_PREFIX, else `taut`.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Print the answer as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// The longest a command waits for the final answer after an `Accepted`, s.
const MAX_WAIT_S: f64 = 60.0;
/// `taut go --wait` asks the launcher for the plan this often, s.
const WAIT_POLL_S: f64 = 0.25;
/// `taut go --wait` prints its progress this often, s.
const WAIT_PRINT_S: f64 = 1.0;
/// `taut go --wait` gives up this long after the trajectory should have ended, s.
const WAIT_MARGIN_S: f64 = 60.0;

/// Sends `req`, prints the answer; the last answer if it is `Done`, else the error.
fn ask(
    what: &str,
    prefix: &str,
    req: LauncherRequest,
    json: bool,
) -> Result<(LauncherResponse, serde_json::Value)> {
    let last = taut::request::ask_until_done(prefix, req, MAX_WAIT_S, |first| {
        if !json {
            eprintln!("taut {what}: prefix `{prefix}`: {}", first.text());
        }
    })?;
    let status = last
        .status()
        .map_or_else(|e| e.to_string(), |s| format!("{s:?}").to_lowercase());
    let v = serde_json::json!({
        "prefix": prefix,
        "status": status,
        "at_tick": last.at_tick,
        "answer": last.text(),
    });
    let done = last.status() == Ok(ResponseStatus::Done);
    if !json {
        let head = if done { "" } else { "refused: " };
        println!("taut {what}: prefix `{prefix}`: {head}{}", last.text());
    }
    if !done {
        if json {
            crate::out::json_pretty(&v)?;
        }
        bail!("`taut {what}` was not carried out: {}", last.text());
    }
    Ok((last, v))
}

pub fn run_arm(a: ArmArgs) -> Result<()> {
    let prefix = resolve_prefix(a.prefix.as_deref())?;
    let (_, v) = ask(
        "arm",
        &prefix,
        LauncherRequest::new(RequestKind::Arm, 1),
        a.json,
    )?;
    if a.json {
        crate::out::json_pretty(&v)?;
    }
    Ok(())
}

pub fn run_hold(a: HoldArgs) -> Result<()> {
    let prefix = resolve_prefix(a.prefix.as_deref())?;
    let (_, v) = ask(
        "hold",
        &prefix,
        LauncherRequest::new(RequestKind::Hold, 1),
        a.json,
    )?;
    if a.json {
        crate::out::json_pretty(&v)?;
    }
    Ok(())
}

/// The trajectory as the launcher must read it: a file becomes an absolute path (the
/// launcher may run in another folder); a preset or a missing file goes as given (the
/// launcher's check names it).
fn trajectory_arg(t: &str) -> Result<String> {
    if PRESETS.contains(&t) || !std::path::Path::new(t).exists() {
        return Ok(t.to_string());
    }
    let abs = std::fs::canonicalize(t).with_context(|| format!("--trajectory {t}"))?;
    Ok(abs.display().to_string())
}

pub fn run_go(a: GoArgs) -> Result<()> {
    let prefix = resolve_prefix(a.prefix.as_deref())?;
    let t = a.name.clone().or(a.trajectory.clone()).unwrap_or_default();
    let mut req = LauncherRequest::new(RequestKind::Go, 1);
    req.set_text(0, &trajectory_arg(&t)?)
        .context("--trajectory")?;
    let (last, mut v) = ask("go", &prefix, req, a.json)?;
    v["duration_s"] = serde_json::json!(last.value);
    if a.wait {
        let r = wait_finished(&prefix, last.value, a.json);
        v["finished"] = serde_json::json!(r.is_ok());
        if a.json {
            crate::out::json_pretty(&v)?;
        }
        return r;
    }
    if a.json {
        crate::out::json_pretty(&v)?;
    }
    Ok(())
}

/// Waits until the planner reports Finished at rest; an error when it stops early, a
/// fault latches or the run ends.
fn wait_finished(prefix: &str, duration_s: f64, json: bool) -> Result<()> {
    let t0 = Instant::now();
    let give_up = Duration::from_secs_f64(duration_s.max(0.0) + WAIT_MARGIN_S);
    let mut printed = Instant::now();
    loop {
        let (plan, armed) = plan_of(prefix).context("the run ended before the trajectory did")?;
        let Some(p) = plan else {
            bail!("the launcher on prefix `{prefix}` reports no plan");
        };
        if p.faulted || !armed {
            bail!(
                "a fault latched at t = {:.1} s of `{}` (`taut status` says which)",
                p.t_traj_s,
                p.trajectory
            );
        }
        match p.phase {
            Some(PlanPhase::Finished) if p.at_rest => {
                if !json {
                    println!(
                        "taut go: `{}` finished ({:.1} s), at rest",
                        p.trajectory, p.t_traj_s
                    );
                }
                return Ok(());
            }
            Some(PlanPhase::Stopped) => bail!(
                "`{}` stopped at t = {:.1} of {:.1} s (`taut hold`, or a fault)",
                p.trajectory,
                p.t_traj_s,
                p.duration_s
            ),
            _ => {}
        }
        if t0.elapsed() > give_up {
            bail!(
                "`{}` did not finish within {:.0} s",
                p.trajectory,
                give_up.as_secs_f64()
            );
        }
        if !json && printed.elapsed().as_secs_f64() >= WAIT_PRINT_S {
            eprintln!(
                "taut go: `{}` {} {:.1}/{:.1} s",
                p.trajectory,
                p.phase_word(),
                p.t_traj_s,
                p.duration_s
            );
            printed = Instant::now();
        }
        std::thread::sleep(Duration::from_secs_f64(WAIT_POLL_S));
    }
}
