//! How a run's processes end: a child's exit or restart (a critical one gone for good
//! latches a fault), the settling after a stop, and the ordered stop itself.

use super::{End, Note, Run};
use crate::run::supervisor::{failure, Event, Supervisor};
use anyhow::Result;
use std::time::{Duration, Instant};
use taut::msg::{Command, FaultKind, PlanPhase};
use taut::timing;

impl Run<'_, '_, '_> {
    /// Reports a child's exit or restart; a critical process gone for good latches a
    /// fault (a crash loop, or a stage that died) and ends the run.
    pub(super) fn on_child(&mut self, sup: &Supervisor, ev: Event) -> Result<Option<End>> {
        match ev {
            Event::Exited {
                name,
                ended,
                restart_in_s,
            } => {
                eprintln!(
                    "\ntaut up: `{name}` exited ({ended}); restarting in {restart_in_s:.1} s"
                );
            }
            Event::Restarted { name, count, .. } => {
                eprintln!("taut up: `{name}` restarted ({count})")
            }
            Event::Gone {
                name,
                ended,
                budget,
                critical,
            } => {
                let why = Event::why_gone(&ended, &budget);
                let log = sup
                    .procs
                    .iter()
                    .find(|p| p.spec.name == name)
                    .map(|p| failure(&p.log, 8))
                    .unwrap_or_default();
                if !critical {
                    eprintln!(
                        "\ntaut up: warning: process `{name}` is gone for good ({why}); the run goes on without it. Its output:\n{log}"
                    );
                    return Ok(None);
                }
                eprintln!(
                    "\ntaut up: process `{name}` is gone for good ({why}); its output:\n{log}"
                );
                let (kind, value) = match budget {
                    Some(b) => (FaultKind::CrashLoop, f64::from(b.restarts)),
                    None => (FaultKind::StageError, 0.0),
                };
                self.latch_own(kind, value, format!("process `{name}` ({why})"))?;
                return Ok(Some(End::Fault));
            }
        }
        Ok(None)
    }

    /// Waits, at most `limit`, until the reference is at rest after a stop (the
    /// controlled stop has run). A new Ctrl-C cuts it short.
    pub fn settle(&mut self, sup: &mut Supervisor, limit: Duration) -> Result<()> {
        let deadline = Instant::now() + limit;
        loop {
            let stopped = matches!(self.phase, Some(PlanPhase::Stopped | PlanPhase::Finished));
            // In the ordered stop, the Stop must also have taken effect (its tick passed),
            // so every node applies it before the Shutdown: a set whose path had finished
            // was otherwise shut down before driveio disabled the drives in the Stop,
            // while a sim serving the drives was already closing.
            let applied = !self.stopping || self.clock.newest() >= self.stop_tick;
            if stopped && self.at_rest && applied {
                return Ok(());
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(());
            }
            let notes = self.step(sup, left)?;
            for n in notes {
                match n {
                    Note::Interrupt => return Ok(()),
                    Note::Child(ev) => {
                        self.on_child(sup, ev)?;
                    }
                    Note::Fault | Note::StopRequest => {}
                }
            }
        }
    }

    /// Keeps the set running and supervised for `for_`, or until a new Ctrl-C.
    pub(super) fn linger(&mut self, sup: &mut Supervisor, for_: Duration) -> Result<()> {
        let until = Instant::now() + for_;
        loop {
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(());
            }
            for n in self.step(sup, left)? {
                match n {
                    Note::Interrupt => return Ok(()),
                    Note::Child(ev) => {
                        self.on_child(sup, ev)?;
                    }
                    Note::Fault | Note::StopRequest => {}
                }
            }
        }
    }

    /// The ordered stop: (after a fault, its controlled stop first) Stop, settle,
    /// Shutdown, then every process in reverse start order.
    pub fn ordered_stop(
        &mut self,
        sup: &mut Supervisor,
        end: &End,
        grace: Duration,
    ) -> Vec<(String, crate::run::supervisor::Ended)> {
        let settle = Duration::from_secs_f64(timing::STOP_SETTLE_S);
        if let Some(standing) = self.swap_standing() {
            let why = format!("the run ended ({}) during the swap ({standing})", end.key());
            let _ = self.finish_swap(sup, Some(why));
        }
        if *end == End::Fault {
            let _ = self.settle(sup, settle);
            // The aftermath goes into the log too: the set holds, supervised, for a while
            // after the controlled stop (a restarted process shows how it came back).
            let _ = self.linger(sup, Duration::from_secs_f64(timing::FAULT_RECORD_S));
        }
        self.stopping = true;
        if let Ok(t) = self.send(Command::Stop) {
            self.stop_tick = t;
        }
        if self.armed.is_some() {
            let _ = self.settle(sup, settle);
        }
        let _ = self.send(Command::Shutdown);
        if self.tty && self.s.progress {
            eprintln!();
        }
        sup.stop_all(grace)
    }
}
