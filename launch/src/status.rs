//! `taut status`: every node of the set running on a prefix, with its pid, role, slot,
//! state, achieved tick rate, hop p99, step compute p99, deadline misses, late commands, restarts,
//! rejected inputs and latched fault. The processes come from the launcher (through
//! its request channel: what it supervises, pids and restarts), everything else from
//! each node's newest beat on `health` (read through our own node on the prefix).

use crate::preflight::resolve_prefix;
use anyhow::{anyhow, bail, Result};
use clap::Args;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};
use taut::msg::{Health, LauncherRequest, NodeState, RequestKind, ResponseStatus};
use taut::node::{NodeBuilder, Subscriber, TautNode};
use taut::timing;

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

/// One process as the launcher reported it.
#[derive(Debug, Clone, PartialEq)]
struct Proc {
    name: String,
    node: String,
    role: String,
    pid: Option<u32>,
    restarts: u64,
    state: String,
}

/// The launcher's answer parsed (see `run_status.rs`): the active slot, armed, processes.
fn parse(text: &str) -> Result<(String, bool, Vec<Proc>)> {
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or("").split_whitespace().collect();
    let (active, armed) = match head.as_slice() {
        ["active", s, "armed", a] => (s.to_string(), *a == "1"),
        _ => bail!("the launcher's status answer is malformed: {text:?}"),
    };
    let mut procs = Vec::new();
    for l in lines.filter(|l| !l.trim().is_empty()) {
        let f: Vec<&str> = l.split_whitespace().collect();
        let [name, node, role, pid, restarts, state] = f.as_slice() else {
            bail!("the launcher's status line is malformed: {l:?}");
        };
        procs.push(Proc {
            name: name.to_string(),
            node: node.to_string(),
            role: role.to_string(),
            pid: pid.parse().ok(),
            restarts: restarts.parse().unwrap_or(0),
            state: state.to_string(),
        });
    }
    Ok((active, armed, procs))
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
        "ticks": h.map(|h| h.ticks),
        "deadline_misses": h.map(|h| h.deadline_misses),
        "late_commands": h.map(|h| h.late_commands),
        "rejected": h.map(|h| h.rejected),
        "restarts": p.restarts,
        "fault": fault,
    })
}

struct Watcher {
    _node: TautNode,
    health: Subscriber<Health>,
    beats: BTreeMap<String, Health>,
}

impl Watcher {
    fn open(prefix: &str) -> Result<Self> {
        let node = NodeBuilder::new(&format!("status-{}", std::process::id()))
            .prefix(prefix)
            .handle_signals(false)
            .create()?;
        let health = node.subscriber_with_buffer(&taut::topics::HEALTH, 64)?;
        Ok(Self {
            _node: node,
            health,
            beats: BTreeMap::new(),
        })
    }

    /// Reads beats for `for_` (a heartbeat period and a half: every node beats once).
    fn pump(&mut self, for_: Duration) -> Result<()> {
        let t0 = Instant::now();
        loop {
            while let Some(h) = self.health.receive()? {
                self.beats.insert(h.name_str(), h);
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
    let r = taut::request::ask(
        prefix,
        LauncherRequest::new(RequestKind::Status, 1),
        Duration::from_secs_f64(timing::REQUEST_ANSWER_S),
    )?;
    if r.status() != Ok(ResponseStatus::Done) {
        bail!("`taut up` on prefix `{prefix}` answered: {}", r.text());
    }
    let (active, armed, procs) = parse(&r.text())?;
    // A beat counts only if it is of this very process (a dead one's may linger).
    let nodes: Vec<serde_json::Value> = procs
        .iter()
        .map(|p| {
            let h = w.beats.get(&p.node).filter(|h| Some(h.pid) == p.pid);
            row(p, h)
        })
        .collect();
    Ok(serde_json::json!({
        "prefix": prefix,
        "active_slot": active,
        "armed": armed,
        "swap_in_progress": r.value != 0.0,
        "nodes": nodes,
    }))
}

fn print_table(v: &serde_json::Value) {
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
    println!(
        "{:<14} {:<13} {:<10} {:>8} {:>4} {:<9} {:>8} {:>9} {:>10} {:>7} {:>5} {:>8} {:>8}  fault",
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
            "{:<14} {:<13} {:<10} {:>8} {:>4} {:<9} {:>8} {:>9} {:>10} {:>7} {:>5} {:>8} {:>8}  {}",
            n["name"].as_str().unwrap_or(""),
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
    }
}

pub fn run_status(a: StatusArgs) -> Result<()> {
    let prefix = resolve_prefix(a.prefix.as_deref())?;
    let mut w = Watcher::open(&prefix)?;
    loop {
        let v = snapshot(&prefix, &mut w).map_err(|e| anyhow!("{e:#}"))?;
        if a.json {
            println!("{}", serde_json::to_string(&v)?);
        } else {
            if a.watch {
                print!("\x1b[2J\x1b[H");
            }
            print_table(&v);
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
    fn the_launchers_status_text_is_parsed_and_a_malformed_one_refused() -> Result<()> {
        let (active, armed, p) =
            parse("active b armed 1\ncontroller@2 controller-b controller 4242 1 running\nsim sim sim - 0 gone\n")?;
        assert_eq!((active.as_str(), armed), ("b", true));
        assert_eq!(p.len(), 2);
        assert_eq!(p[0].pid, Some(4242));
        assert_eq!(p[0].restarts, 1);
        assert_eq!(p[1].pid, None);
        assert_eq!(state_word(&p[1], None), "gone");
        assert_eq!(state_word(&p[0], None), "starting");
        assert!(parse("hello").is_err());
        assert!(parse("active a armed 0\nonly three fields").is_err());
        Ok(())
    }
}
