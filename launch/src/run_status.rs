//! The launcher's answer to `taut status`: the processes of the set as the supervisor
//! knows them (the client joins each with its newest `health` beat).
//!
//! One response, its text in lines: `active <slot> armed <0|1>`, then one line per
//! process of the set (retired ones, the old controller after a swap, are no longer
//! part of it): `<name> <node> <role> <pid or -> <restarts> <running|restarting|gone>`.

use super::Run;
use crate::supervisor::Supervisor;
use anyhow::Result;
use taut::msg::{LauncherResponse, ResponseStatus};
use taut::request::Incoming;

/// The status text for the set.
pub fn status_text(sup: &Supervisor, active: taut::msg::Slot, armed: bool) -> String {
    let mut out = format!("active {} armed {}\n", active.letter(), u8::from(armed));
    for p in sup.procs.iter().filter(|p| !p.retired) {
        let role = p
            .spec
            .role()
            .map_or("-".to_string(), |r| format!("{r:?}").to_lowercase());
        let pid = p.pid().map_or("-".to_string(), |p| p.to_string());
        let state = if p.pid().is_some() {
            "running"
        } else if p.restarting() {
            "restarting"
        } else {
            "gone"
        };
        out.push_str(&format!(
            "{} {} {role} {pid} {} {state}\n",
            p.spec.name,
            p.spec.node_name(),
            p.restarts()
        ));
    }
    out
}

impl Run<'_, '_, '_> {
    pub(super) fn answer_status(&self, sup: &Supervisor, inc: &Incoming) -> Result<()> {
        let req = *inc.request();
        let text = status_text(sup, self.active_slot, self.armed.is_some());
        let mut r = LauncherResponse::to(&req, ResponseStatus::Done, &text);
        r.value = f64::from(u8::from(self.swap.is_some()));
        self.ports.requests.respond(inc, r)?;
        Ok(())
    }
}
