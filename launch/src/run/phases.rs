//! The phases of a run, each a loop that blocks in the [`super::reactor::Reactor`]
//! until something happens or its next deadline passes: ready (every process up),
//! armed (until the trajectory ends, `--duration`, a fault, Ctrl-C or `taut stop`),
//! and the progress line of the armed run.

use super::launcher::{Armed, Note, Run};
use super::state::End;
use super::supervisor::{failure, tail, Event, Supervisor};
use anyhow::{bail, Result};
use std::time::{Duration, Instant};
use taut::msg::{Command, PlanPhase};
use taut::timing;
use taut::timing::now_ns;

impl Run<'_, '_, '_> {
    /// Waits until every process that must be ready is, at most the ready timeout.
    /// `Ok(Some(end))` when Ctrl-C or `taut stop` came first.
    pub fn wait_ready(&mut self, sup: &mut Supervisor, stem: &str) -> Result<Option<End>> {
        let deadline = Instant::now() + self.s.ready_timeout;
        loop {
            let missing: Vec<&str> = self
                .s
                .wait_for
                .iter()
                .filter(|(_, node)| !self.is_ready(node))
                .map(|(name, _)| name.as_str())
                .collect();
            if missing.is_empty() {
                return Ok(None);
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                let each: Vec<String> = missing
                    .iter()
                    .map(|name| {
                        let log = format!("{stem}.{name}.log");
                        let last = tail(std::path::Path::new(&log), 1);
                        let last = if last.trim().is_empty() {
                            "it printed nothing".to_string()
                        } else {
                            format!("its last line: {}", last.trim())
                        };
                        format!("`{name}` ({last}; see {log})")
                    })
                    .collect();
                bail!(
                    "not ready after {:.0} s: {}",
                    self.s.ready_timeout.as_secs_f64(),
                    each.join("; ")
                );
            }
            let notes = self.step(sup, left)?;
            for n in notes {
                match n {
                    Note::Interrupt => return Ok(Some(End::Interrupted)),
                    Note::StopRequest => return Ok(Some(End::StopRequested)),
                    Note::Fault => {
                        let line = self.fault.as_ref().map(|f| f.line(None));
                        bail!("{} before the set armed", line.unwrap_or_default());
                    }
                    Note::Child(
                        Event::Exited { name, ended, .. } | Event::Gone { name, ended, .. },
                    ) => {
                        let log = sup
                            .procs
                            .iter()
                            .find(|p| p.spec.name == name)
                            .map(|p| failure(&p.log, 12))
                            .unwrap_or_default();
                        bail!("process `{name}` failed to start ({ended}); its output:\n{log}");
                    }
                    Note::Child(Event::Restarted { .. }) => {}
                }
            }
        }
    }

    /// Sends the Arm and starts counting the run.
    pub fn arm(&mut self) -> Result<()> {
        let at_tick = self.send(Command::Arm)?;
        self.armed = Some(Armed {
            at_tick,
            sent: Instant::now(),
            sent_ns: now_ns(),
            node_ticks: self
                .beats
                .iter()
                .map(|(n, h)| (n.clone(), h.ticks))
                .collect(),
            reached: None,
            ticked: false,
            first_frame: None,
            last_frame: None,
        });
        self.clock.restart_rate();
        self.last_progress = (0, Instant::now());
        Ok(())
    }

    /// Why no control tick came after the Arm.
    fn no_tick_reason(&self, a: &Armed) -> String {
        let since: Vec<String> = self
            .beats
            .iter()
            .map(|(n, h)| {
                let t0 = a.node_ticks.get(n).copied().unwrap_or(0);
                format!("{n} {}", h.ticks.saturating_sub(t0))
            })
            .collect();
        let where_ = if a.reached.is_none() {
            format!(
                "the camera never reached the Arm tick {} (newest tick {})",
                a.at_tick,
                self.clock.newest()
            )
        } else {
            format!(
                "the sim passed the Arm tick {}, but `{}` processed no setpoint since",
                a.at_tick, self.s.driveio
            )
        };
        format!(
            "no control tick within {:.0} s after Arm: {where_}; ticks since Arm: {}",
            timing::FIRST_TICK_TIMEOUT_S,
            since.join(", ")
        )
    }

    /// The armed run, until it ends.
    pub fn run(&mut self, sup: &mut Supervisor) -> Result<End> {
        let first_tick = Duration::from_secs_f64(timing::FIRST_TICK_TIMEOUT_S);
        loop {
            let Some(a) = self.armed.clone() else {
                bail!("the run was not armed");
            };
            if !a.ticked && a.sent.elapsed() >= first_tick {
                return Ok(End::Failed(self.no_tick_reason(&a)));
            }
            // A run that has not ticked yet waits for its first tick (bounded by the
            // first-tick timeout above), however short it was asked to be.
            if a.ticked && self.s.duration.is_some_and(|d| a.sent.elapsed() >= d) {
                return Ok(End::Duration);
            }
            let finished = !self.s.idle
                && self.seen_running
                && self.at_rest
                && self.phase == Some(PlanPhase::Finished);
            if finished {
                return Ok(End::Finished);
            }
            let mut deadlines = vec![Duration::from_secs_f64(timing::PROGRESS_PERIOD_S)];
            if !a.ticked {
                deadlines.push(first_tick.saturating_sub(a.sent.elapsed()));
            }
            if let Some(d) = self.s.duration.filter(|_| a.ticked) {
                deadlines.push(d.saturating_sub(a.sent.elapsed()));
            }
            if let Some(t) = sup.next_restart() {
                deadlines.push(t.saturating_duration_since(Instant::now()));
            }
            deadlines.extend(self.swap_poll());
            deadlines.extend(self.goal_poll());
            let timeout = deadlines.into_iter().min().unwrap_or_default();
            let notes = self.step(sup, timeout)?;
            if let Some(end) = self.react(sup, notes)? {
                return Ok(end);
            }
        }
    }

    /// What the armed run does with one wake's notes; `Some` when the run ends.
    fn react(&mut self, sup: &mut Supervisor, notes: Vec<Note>) -> Result<Option<End>> {
        for n in notes {
            match n {
                Note::Interrupt => {
                    eprintln!("\ntaut up: Ctrl-C: stopping in order");
                    return Ok(Some(End::Interrupted));
                }
                Note::StopRequest => return Ok(Some(End::StopRequested)),
                // Idle: the set holds and waits for `taut arm`.
                Note::Fault => {
                    self.relay_fault()?;
                    if !self.s.idle {
                        return Ok(Some(End::Fault));
                    }
                }
                Note::Child(ev) => match self.on_child(sup, ev)? {
                    Some(End::Fault) if self.s.idle => {}
                    Some(end) => return Ok(Some(end)),
                    None => {}
                },
            }
        }
        Ok(None)
    }

    /// The progress line of the armed run (every progress interval).
    pub(crate) fn progress_line(&mut self) {
        let Some(a) = &self.armed else { return };
        if !self.s.progress {
            return;
        }
        let ticks = self.clock.newest().saturating_sub(a.at_tick);
        let rate = ticks.saturating_sub(self.last_progress.0) as f64
            / self.last_progress.1.elapsed().as_secs_f64().max(1e-3);
        self.last_progress = (ticks, Instant::now());
        // Setpoints that reached the drives later than one period (as the summary counts).
        let misses = self
            .beats
            .get(&self.s.driveio)
            .map_or(0, |h| h.deadline_misses);
        let fault = match &self.fault {
            Some(f) if self.s.idle => format!("  FAULT {}: {} (`taut arm`)", f.node, f.why()),
            Some(f) => format!("  FAULT {}: {}", f.node, f.why()),
            None => String::new(),
        };
        let phase = match self.phase {
            Some(p) => format!("{p:?}").to_lowercase(),
            None => "-".into(),
        };
        // In idle mode, between goes, the set holds: no path has a time to count.
        let moving = matches!(self.phase, Some(PlanPhase::Running));
        let path = if self.s.idle && !moving {
            "idle, holding".to_string()
        } else {
            format!(
                "{} {phase} {:6.1}/{:.1} s",
                self.op.trajectory, self.t_traj_s, self.op.duration_s
            )
        };
        let line = format!(
            "[{:6.1} s] {path}  ticks {ticks:>8}  {rate:7.0} Hz  deadline misses {misses}{fault}",
            a.sent.elapsed().as_secs_f64(),
        );
        if self.tty {
            eprint!("\r{line}");
        } else {
            eprintln!("{line}");
        }
    }
}
