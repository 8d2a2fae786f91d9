//! `taut status`: every node of the set running on a prefix, with its pid, role, slot,
//! state, achieved tick rate, hop p99, step compute p99, deadline misses, late commands, restarts,
//! rejected inputs and latched fault; mocap's row also carries its pose source and the
//! newest camera vs cable-length divergence (`mocap/fk`: `fk` in `--json`). The processes come from the launcher (through
//! its request channel: what it supervises, pids and restarts), everything else from
//! each node's newest beat on `health` (read through our own node on the prefix).
//!
//! Both halves live here: this module is the client; [`text`] is the answer's format
//! (written by [`server`], the launcher's side, read here and by `taut go --wait`).

pub mod server;
mod table;
pub mod text;

use crate::preflight::resolve_prefix;
use anyhow::{anyhow, bail, Result};
use clap::Args;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};
use taut::msg::{FkCheck, Health, LauncherRequest, NodeState, RequestKind, ResponseStatus};
use taut::node::{NodeBuilder, Subscriber, TautNode};
use taut::timing;
use text::{Answer, Plan, Proc};

/// Show every node of a running `taut up`.
#[derive(Debug, Args)]
pub struct StatusArgs {
    /// Topic prefix of the run. Default: $TAUT_PREFIX, else `taut`.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Refresh every second until Ctrl-C (or the run ends).
    #[arg(long)]
    pub watch: bool,
}

/// The launcher's status answer for `prefix`: (the answer's text parsed, swap running).
fn ask_status(prefix: &str) -> Result<(Answer, bool)> {
    let r = taut::request::ask(
        prefix,
        LauncherRequest::new(RequestKind::Status, 1),
        Duration::from_secs_f64(timing::REQUEST_ANSWER_S),
    )?;
    if r.status() != Ok(ResponseStatus::Done) {
        bail!("`taut up` on prefix `{prefix}` answered: {}", r.text());
    }
    Ok((Answer::parse(&r.text())?, r.value != 0.0))
}

/// The planner of the `taut up` on `prefix` and whether the set is armed.
pub fn plan_of(prefix: &str) -> Result<(Option<Plan>, bool)> {
    let (a, _) = ask_status(prefix)?;
    Ok((a.plan, a.armed))
}

/// A node's state in the operator's words.
fn state_word(p: &Proc, h: Option<&Health>) -> String {
    if p.state != "running" {
        return p.state.clone();
    }
    let Some(h) = h else {
        return "starting".into();
    };
    let controller = h.controller_slot().is_some();
    match h.state() {
        Ok(NodeState::Starting) => "starting".into(),
        Ok(NodeState::Ready) => "ready".into(),
        Ok(NodeState::Running) if controller => "active".into(),
        Ok(NodeState::Running) => "running".into(),
        Ok(NodeState::Holding) if controller => "standby".into(),
        Ok(NodeState::Holding) => "holding".into(),
        Ok(NodeState::Fault) => "faulted".into(),
        Ok(NodeState::Stopping) => "stopping".into(),
        Err(e) => e.to_string(),
    }
}

/// mocap's forward kinematics as its row shows it.
fn fk_json(c: &FkCheck) -> serde_json::Value {
    serde_json::json!({
        "source": c.source().map(|s| s.name()).unwrap_or("unknown"),
        "divergence_mm": (c.compared != 0).then_some(c.divergence_mm),
        "rms_mm": c.rms_mm,
        "max_mm": c.max_mm,
        "compared": c.compared_total,
        "threshold_mm": c.threshold_mm,
        "ill_conditioned": c.ill_conditioned != 0,
    })
}

fn row(p: &Proc, h: Option<&Health>) -> serde_json::Value {
    let fault = h
        .and_then(|h| h.latched_fault())
        .map(|(k, tick, v)| serde_json::json!({"kind": k, "tick": tick, "why": k.describe(v)}));
    serde_json::json!({
        "name": p.name,
        "node": p.node,
        "role": p.role,
        "pid": p.pid,
        "slot": h.and_then(|h| h.controller_slot()).map(|s| s.letter()),
        "state": state_word(p, h),
        "rate_hz": h.map(|h| h.rate_hz),
        "hop_p99_us": h.map(|h| h.hop_p99_us),
        "step_p99_us": h.map(|h| h.step_p99_us),
        // The logger's beat counts the messages it wrote, not control ticks.
        "ticks": h.filter(|_| p.role != "logger").map(|h| h.ticks),
        "messages": h.filter(|_| p.role == "logger").map(|h| h.ticks),
        "deadline_misses": h.map(|h| h.deadline_misses),
        "late_commands": h.map(|h| h.late_commands),
        "rejected": h.map(|h| h.rejected),
        "restarts": p.restarts,
        "group": p.group,
        "fault": fault,
    })
}

struct Watcher {
    _node: TautNode,
    health: Subscriber<Health>,
    beats: BTreeMap<String, Health>,
    fk: Subscriber<FkCheck>,
    newest_fk: Option<FkCheck>,
}

impl Watcher {
    fn open(prefix: &str) -> Result<Self> {
        let node = NodeBuilder::new(&format!("status-{}", std::process::id()))
            .prefix(prefix)
            .handle_signals(false)
            .create()?;
        let health = node.subscriber_with_buffer(&taut::topics::HEALTH, 64)?;
        let fk = node.subscriber(&taut::topics::MOCAP_FK)?;
        Ok(Self {
            _node: node,
            health,
            beats: BTreeMap::new(),
            fk,
            newest_fk: None,
        })
    }

    /// Reads beats for `for_` (a heartbeat period and a half: every node beats once).
    fn pump(&mut self, for_: Duration) -> Result<()> {
        let t0 = Instant::now();
        loop {
            while let Some(h) = self.health.receive()? {
                self.beats.insert(h.name_str(), h);
            }
            while let Some(c) = self.fk.receive()? {
                self.newest_fk = Some(c);
            }
            if t0.elapsed() >= for_ {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// One snapshot of the set as JSON.
fn snapshot(prefix: &str, w: &mut Watcher) -> Result<serde_json::Value> {
    w.pump(Duration::from_nanos(timing::HEARTBEAT_PERIOD_NS * 3 / 2))?;
    let (a, swap) = ask_status(prefix)?;
    let Answer {
        active,
        armed,
        plan,
        procs,
    } = a;
    // A beat counts only if it is of this very process (a dead one's may linger).
    let nodes: Vec<serde_json::Value> = procs
        .iter()
        .map(|p| {
            let h = w.beats.get(&p.node).filter(|h| Some(h.pid) == p.pid);
            let mut r = row(p, h);
            if p.role == "mocap" {
                r["fk"] = w
                    .newest_fk
                    .as_ref()
                    .map_or(serde_json::Value::Null, fk_json);
            }
            r
        })
        .collect();
    Ok(serde_json::json!({
        "prefix": prefix,
        "active_slot": active,
        "armed": armed,
        "swap_in_progress": swap,
        "plan": plan.as_ref().map(Plan::json),
        "nodes": nodes,
    }))
}

pub fn run_status(a: StatusArgs) -> Result<()> {
    let prefix = resolve_prefix(a.prefix.as_deref())?;
    let mut w = Watcher::open(&prefix)?;
    loop {
        let v = snapshot(&prefix, &mut w).map_err(|e| anyhow!("{e:#}"))?;
        if a.json {
            crate::out::json_line(&v)?;
        } else {
            if a.watch {
                print!("\x1b[2J\x1b[H");
            }
            table::print_table(&v);
        }
        if !a.watch {
            return Ok(());
        }
        std::thread::sleep(Duration::from_secs(1));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_process_the_launcher_does_not_run_is_said_in_its_words_and_one_without_a_beat_is_starting()
    {
        let p = |state: &str| Proc {
            name: "sim".into(),
            node: "sim".into(),
            role: "sim".into(),
            pid: Some(1),
            restarts: 0,
            state: state.into(),
            group: None,
        };
        assert_eq!(state_word(&p("gone"), None), "gone");
        assert_eq!(state_word(&p("restarting"), None), "restarting");
        assert_eq!(state_word(&p("running"), None), "starting");
        let mut h = Health {
            state: NodeState::Holding.wire(),
            slot: taut::msg::NO_SLOT,
            ..Health::default()
        };
        assert_eq!(state_word(&p("running"), Some(&h)), "holding");
        h.slot = taut::msg::Slot::B.wire();
        assert_eq!(
            state_word(&p("running"), Some(&h)),
            "standby",
            "a controller"
        );
        h.state = NodeState::Running.wire();
        assert_eq!(
            state_word(&p("running"), Some(&h)),
            "active",
            "a controller"
        );
        h.state = NodeState::Fault.wire();
        assert_eq!(state_word(&p("running"), Some(&h)), "faulted");
    }
}
