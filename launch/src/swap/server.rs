//! `taut swap controller`, the launcher's side: it moves the swap's messages
//! (`docs/swap.md`). Its decisions are [`super::machine`]'s.
//!
//! A swap request is a [`Job`] that the run's loop advances at every wake (the loop
//! wakes at least every [`POLL_S`] while one is in progress), so the run goes on as
//! usual meanwhile (faults, `taut stop`, `--duration`):
//!
//! 1. **Checks**, before anything starts: the set is armed and not stopping, no other
//!    swap runs, the request reads ([`SwapRequest`]), the gains (a file too) load and
//!    suit the loop ([`Gains::for_loop`]), the active slot's controller is
//!    taut-controller and the free slot has none.
//! 2. **Start**: the successor ([`successor`]) is added to the supervisor (supervised
//!    from then on like any other, restarted in standby) in the free slot.
//! 3. **Shadow, switch, overlap**: both slots' commands and tension's setpoints go to
//!    the [`Machine`]; on its verdict the Select is sent, or the swap ends.
//! 4. **Answer** ([`super::answer`]); a refused new controller is retired, the old one
//!    was never touched; a done swap retires the old one.

use super::answer::{self, Side};
use super::machine::{Limits, Machine, Verdict, OVERLAP_S, SHADOW_TIMEOUT_S, SWITCH_TIMEOUT_S};
use super::request::SwapRequest;
use super::successor::{successor, Ctl};
use crate::run::supervisor::{failure, Event, Supervisor};
use crate::run::Run;
use anyhow::Result;
use std::time::Duration;
use taut::args::{ControllerArgs, ServiceArgs};
use taut::control::{Gains, LoopSpec};
use taut::msg::{Command, LauncherRequest, LauncherResponse, ResponseStatus, Slot};
use taut::request::Incoming;
use taut::timing;
use taut::timing::now_ns;

/// The run's loop wakes at least this often while a swap is in progress, s.
pub const POLL_S: f64 = 0.02;

/// What the swap needs to know of the run, fixed at start.
#[derive(Debug, Clone)]
pub struct SwapSettings {
    /// The robot the controllers run (for the gains' check and the gravity load).
    pub robot: taut::robot::Robot,
    /// The world's velocity source (for the gains' check).
    pub velocity: taut::control::VelocitySource,
    /// The stop grace of a process, s.
    pub grace_s: f64,
}

/// A swap in progress.
pub struct Job {
    inc: Incoming,
    req: LauncherRequest,
    old: Side,
    new: Side,
    /// The successor's command line (its [`Ctl`] once it drives).
    new_args: ControllerArgs,
    machine: Machine,
}

/// A swap that passed its checks: what to start.
struct Checked {
    req: SwapRequest,
    free: Slot,
    old: Ctl,
    old_args: ControllerArgs,
}

impl Run<'_, '_, '_> {
    /// Refuses `inc` at once, before anything started (nothing changed).
    fn refuse_now(&self, inc: &Incoming, why: &str) -> Result<()> {
        let text = answer::refused_at_once(why);
        let r = LauncherResponse::to(inc.request(), ResponseStatus::Refused, &text);
        self.ports.requests.respond(inc, r)?;
        eprintln!("\ntaut up: swap refused: {why}");
        Ok(())
    }

    /// Checks a swap request; `Err(why)` refuses it with nothing changed.
    fn check_swap(&self, req: &LauncherRequest) -> Result<Checked, String> {
        if self.armed.is_none() || self.stopping || self.fault.is_some() {
            return Err("the set is not running armed (swap needs a moving, armed set)".into());
        }
        if self.swap.is_some() {
            return Err("another swap is in progress".into());
        }
        let req = SwapRequest::from_request(req)?;
        let sw = &self.s.swap;
        let spec = LoopSpec {
            file: &Gains::file_for_arg(&req.gains),
            law: req.law,
            rate_hz: self.s.rate_hz,
            velocity: sw.velocity,
            allow_unstable: false,
        };
        Gains::from_arg(&req.gains)
            .map_err(|e| e.to_string())?
            .for_loop(&sw.robot, &spec)
            .map_err(|e| format!("refusing to run {} at {} Hz: {e}", req.law, self.s.rate_hz))?;
        let active = self.active_slot;
        let old = self.ctl[active.wire() as usize]
            .clone()
            .ok_or_else(|| format!("no controller in the active slot {active}"))?;
        if let Some(g) = &old.group {
            return Err(format!(
                "the active controller runs in group `{g}`, one process with other stages: a composed controller cannot be swapped alone (its successor would need a process of its own, and the group restarts as one); run it in its own process to swap it (docs/swap.md)"
            ));
        }
        let free = active.other();
        if let Some(c) = &self.ctl[free.wire() as usize] {
            return Err(format!(
                "slot {free} is taken by process #{} ({})",
                c.proc,
                c.law()
            ));
        }
        let old_args = old.args.clone().map_err(|why| {
            format!("the active controller's command line is not taut-controller's ({why}): no successor can be made from it")
        })?;
        Ok(Checked {
            req,
            free,
            old,
            old_args,
        })
    }

    /// Starts a swap for `inc` (or refuses it).
    pub(crate) fn start_swap(&mut self, sup: &mut Supervisor, inc: Incoming) -> Result<()> {
        let req = *inc.request();
        let c = match self.check_swap(&req) {
            Ok(c) => c,
            Err(why) => return self.refuse_now(&inc, &why),
        };
        self.swaps += 1;
        let old_proc = &sup.procs[c.old.proc];
        let (spec, new_args) =
            successor(&old_proc.spec, &c.old_args, self.swaps + 1, c.free, &c.req);
        let old = Side {
            proc: c.old.proc,
            pid: old_proc.pid().unwrap_or(0),
            law: c.old.law(),
            gains: c.old.gains(),
            slot: self.active_slot,
        };
        let name = spec.name.clone();
        let new_proc = match sup.add(spec, new_args.to_args()) {
            Ok(i) => i,
            Err(e) => return self.refuse_now(&inc, &format!("{e:#}")),
        };
        let new = Side {
            proc: new_proc,
            pid: sup.procs[new_proc].pid().unwrap_or(0),
            law: new_args.law.name().into(),
            gains: new_args.gains.clone(),
            slot: c.free,
        };
        // Drop what the subscribers hold from before the request.
        for s in &self.ports.wrench {
            while s.receive()?.is_some() {}
        }
        while self.ports.tension.receive()?.is_some() {}
        let mut accepted = LauncherResponse::to(
            &req,
            ResponseStatus::Accepted,
            &format!(
                "starting `{name}` ({}) in slot {}, shadowing the active controller",
                new.law, new.slot
            ),
        );
        accepted.value =
            SHADOW_TIMEOUT_S + SWITCH_TIMEOUT_S + OVERLAP_S + self.s.swap.grace_s + 1.0;
        self.ports.requests.respond(&inc, accepted)?;
        eprintln!(
            "\ntaut up: swap: `{name}` ({}, gains {}) started in slot {} (pid {}, {}), shadowing slot {} ({})",
            new.law, new.gains, new.slot, new.pid, sup.procs[new_proc].spec.binary, old.slot, old.law
        );
        let gravity = self.s.swap.robot.gravity_load().norm();
        let limits = Limits::new(self.s.rate_hz, self.s.lockstep, gravity);
        let machine = Machine::new(old.slot, new.slot, limits, self.clock.newest(), now_ns());
        self.swap = Some(Job {
            inc,
            req,
            old,
            new,
            new_args,
            machine,
        });
        Ok(())
    }

    /// A child event: the swap's new controller ending during the shadow refuses the
    /// swap (the event is consumed); every other event is passed on.
    pub(crate) fn swap_child(&mut self, sup: &mut Supervisor, ev: Event) -> Result<Option<Event>> {
        let Some(job) = &self.swap else {
            return Ok(Some(ev));
        };
        let name = &sup.procs[job.new.proc].spec.name;
        let why = match &ev {
            Event::Exited { name: n, ended, .. } | Event::Gone { name: n, ended, .. }
                if n == name =>
            {
                // What the binary said last: a build that fails at once (a wrong
                // binary, a bad argument) is told by its own words, not only its code.
                let said = failure(&sup.procs[job.new.proc].log, 6);
                let said = said.trim();
                job.machine
                    .new_process_ended(&ended.to_string())
                    .map(|why| {
                        if said.is_empty() {
                            format!("{why}; it printed nothing")
                        } else {
                            format!("{why}; its last output:\n{said}")
                        }
                    })
            }
            _ => None,
        };
        match why {
            Some(why) => {
                self.finish_swap(sup, Some(why))?;
                Ok(None)
            }
            None => Ok(Some(ev)),
        }
    }

    /// Advances the swap in progress with what arrived since the last wake.
    pub(crate) fn advance_swap(&mut self, sup: &mut Supervisor) -> Result<()> {
        let Some(job) = self.swap.as_mut() else {
            return Ok(());
        };
        for (s, slot) in self.ports.wrench.iter().zip([Slot::A, Slot::B]) {
            while let Some(c) = s.receive()? {
                job.machine.command(slot, c);
            }
        }
        while let Some(t) = self.ports.tension.receive()? {
            job.machine.setpoint(&t);
        }
        match job.machine.verdict(now_ns()) {
            Verdict::Wait => Ok(()),
            Verdict::Switch => {
                let new_slot = job.new.slot;
                self.active_slot = new_slot;
                let at_tick = self.send(Command::Select)?;
                if let Some(job) = self.swap.as_mut() {
                    job.machine.switching(at_tick, now_ns());
                }
                eprintln!("taut up: swap: the new controller is healthy; switching to slot {new_slot} at tick {at_tick}");
                Ok(())
            }
            Verdict::Refuse(why) => self.finish_swap(sup, Some(why)),
            Verdict::Done => self.finish_swap(sup, None),
        }
    }

    /// Ends the swap: `None` when it is done (the old controller is retired), else the
    /// reason it is refused (the new one is retired; before the switch the old one was
    /// never touched). Answers the client.
    pub(crate) fn finish_swap(
        &mut self,
        sup: &mut Supervisor,
        refused: Option<String>,
    ) -> Result<()> {
        let Some(job) = self.swap.take() else {
            return Ok(());
        };
        let grace = Duration::from_secs_f64(self.s.swap.grace_s);
        let o = job.machine.outcome();
        let switched = job.machine.switched();
        let (status, line) = match &refused {
            None => {
                sup.retire(job.old.proc, grace);
                self.ctl[job.old.slot.wire() as usize] = None;
                (ResponseStatus::Done, format!(
                    "swap done: slot {} ({}) drives since tick {}; {} ticks without an active command; wrench jump {:.4} N; {:.0} ms from the request",
                    job.new.slot, job.new.law, o.switch_tick.unwrap_or(0), o.missed,
                    o.jump.unwrap_or(f64::NAN), o.switch_ms.unwrap_or(f64::NAN)
                ))
            }
            Some(why) if !switched => {
                sup.retire(job.new.proc, grace);
                let line = format!(
                    "swap refused: {why}; slot {} ({}) stays in control",
                    job.old.slot, job.old.law
                );
                (ResponseStatus::Refused, line)
            }
            Some(why) => (
                ResponseStatus::Refused,
                format!("swap failed after the switch: {why}"),
            ),
        };
        if refused.is_none() || switched {
            self.ctl[job.new.slot.wire() as usize] = Some(Ctl {
                proc: job.new.proc,
                slot: job.new.slot,
                args: Ok(job.new_args.clone()),
                node: format!("controller-{}", job.new.slot),
                group: None,
            });
        }
        eprintln!("taut up: {line}");
        let text = answer::answer(&o, &job.old, &job.new, refused.as_deref());
        let mut r = LauncherResponse::to(&job.req, status, &text);
        r.at_tick = o.switch_tick.unwrap_or(0);
        if self.ports.requests.respond(&job.inc, r).is_ok() {
            self.ports
                .requests
                .linger(&job.inc, Duration::from_secs_f64(timing::REQUEST_ANSWER_S));
        }
        Ok(())
    }

    /// Where the swap in progress stands, for a person; `None` when none runs.
    pub(crate) fn swap_standing(&self) -> Option<String> {
        self.swap.as_ref().map(|j| j.machine.standing())
    }

    /// While a swap runs: the loop's longest wait.
    pub(crate) fn swap_poll(&self) -> Option<Duration> {
        self.swap.as_ref().map(|_| Duration::from_secs_f64(POLL_S))
    }
}
