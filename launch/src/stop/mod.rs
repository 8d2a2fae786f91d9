//! `taut stop`: asks the `taut up` running on a prefix for the same ordered stop as
//! Ctrl-C, through its request channel, and prints its answer once the stop is done
//! (the run's log is then complete and its summary printed by `taut up`).

pub mod server;

use crate::preflight::resolve_prefix;
use anyhow::{bail, Result};
use clap::Args;
use taut::msg::{LauncherRequest, LauncherResponse, RequestKind, ResponseStatus};

/// Stop the `taut up` running on a prefix, in order (as Ctrl-C does).
#[derive(Debug, Args)]
pub struct StopArgs {
    /// Topic prefix of the run. Default: $TAUT_PREFIX, else `taut`.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Print the answer as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// The longest `taut stop` waits for the `Done` after an `Accepted`, s: however long the
/// launcher says its stop may take, never more than this.
const MAX_STOP_WAIT_S: f64 = 600.0;

fn print(a: &StopArgs, prefix: &str, r: &LauncherResponse) -> Result<()> {
    let status = r.status().map(|s| format!("{s:?}").to_lowercase());
    let status = status.unwrap_or_else(|e| e.to_string());
    if a.json {
        let fault = r.fault().ok().filter(|f| *f != taut::msg::FaultKind::None);
        let v = serde_json::json!({
            "prefix": prefix,
            "status": status,
            "at_tick": r.at_tick,
            "exit_code": r.value as i64,
            "fault": fault,
            "fault_tick": fault.map(|_| r.fault_tick),
            "answer": r.text(),
        });
        crate::out::json_pretty(&v)?;
    } else {
        println!("taut stop: prefix `{prefix}`: {}", r.text());
    }
    Ok(())
}

pub fn run_stop(a: StopArgs) -> Result<()> {
    let prefix = resolve_prefix(a.prefix.as_deref())?;
    let last = taut::request::ask_until_done(
        &prefix,
        LauncherRequest::new(RequestKind::Stop, 1),
        MAX_STOP_WAIT_S,
        |first| {
            if !a.json {
                eprintln!("taut stop: prefix `{prefix}`: {}", first.text());
            }
        },
    )?;
    print(&a, &prefix, &last)?;
    match last.status() {
        Ok(ResponseStatus::Done) => Ok(()),
        Ok(s) => bail!(
            "`taut up` on prefix `{prefix}` answered {s:?}: {}",
            last.text()
        ),
        Err(e) => bail!("`taut up` on prefix `{prefix}` answered {e}"),
    }
}
