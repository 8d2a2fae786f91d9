//! What a command prints as JSON (`--json`), in one place: the answer, and a refusal.
//!
//! With `--json` stdout is one JSON value a script can parse. A command that fails
//! before it printed its answer prints the refusal as JSON instead of a bare line on
//! stderr: `{"ok": false, "error": "...", "reason": "..."}` (`error` the whole message
//! with its context, `reason` its innermost cause). A command that printed its answer
//! and then fails on it (a run that faulted, a refused swap: the answer says why) prints
//! nothing more, so stdout stays one value.

use std::sync::atomic::{AtomicBool, Ordering};

/// Whether this process printed its JSON answer.
static ANSWERED: AtomicBool = AtomicBool::new(false);

/// Prints `v` as one line of JSON.
pub fn json_line(v: &impl serde::Serialize) -> anyhow::Result<()> {
    println!("{}", serde_json::to_string(v)?);
    ANSWERED.store(true, Ordering::Relaxed);
    Ok(())
}

/// Prints `v` as indented JSON.
pub fn json_pretty(v: &impl serde::Serialize) -> anyhow::Result<()> {
    println!("{}", serde_json::to_string_pretty(v)?);
    ANSWERED.store(true, Ordering::Relaxed);
    Ok(())
}

/// The refusal of a `--json` command as its JSON value.
pub fn refusal(e: &anyhow::Error) -> serde_json::Value {
    serde_json::json!({
        "ok": false,
        "error": format!("{e:#}"),
        "reason": e.root_cause().to_string(),
    })
}

/// Prints the refusal as JSON on stdout unless the answer was printed already.
pub fn json_refusal(e: &anyhow::Error) {
    if !ANSWERED.load(Ordering::Relaxed) {
        println!("{}", refusal(e));
    }
}
