//! `taut go` and `taut hold`, the launcher's side: the goals it sends the planner on
//! `planner/goal` for a tick, and their answers once the reference shows them (or the
//! goal failed). See [`super::server`] for when each is refused.

use super::server::{PendingGoal, GOAL_TIMEOUT_S};
use crate::run::Run;
use anyhow::Result;
use std::time::{Duration, Instant};
use taut::msg::{GoalKind, LauncherResponse, PlanPhase, PlannerGoal, ResponseStatus};
use taut::request::Incoming;
use taut::so3::from_xyzw_or_identity;
use taut::stages::planner::plan_go;
use taut::timing;
use taut::trajectory::Trajectory;

impl Run<'_, '_, '_> {
    /// `taut go`: checks the trajectory and sends it to the planner.
    pub(crate) fn serve_go(&mut self, inc: Incoming) -> Result<()> {
        if let Err(why) = self.check_armed() {
            return self.refuse(&inc, &why);
        }
        if !self.at_rest {
            let why = format!(
                "a trajectory is running (`{}`, {:.1} of {:.1} s): `taut hold` stops it",
                self.op.trajectory, self.t_traj_s, self.op.duration_s
            );
            return self.refuse(&inc, &why);
        }
        let arg = inc.request().text(0);
        let t0 = Instant::now();
        let checked = self.check_trajectory(&arg);
        let check_ms = t0.elapsed().as_secs_f64() * 1e3;
        let traj = match checked {
            Ok(t) => t,
            Err(why) => return self.refuse(&inc, &format!("--trajectory {arg}: {why}")),
        };
        let at = self.send_goal(GoalKind::Go, &arg)?;
        let mut r = LauncherResponse::to(
            inc.request(),
            ResponseStatus::Accepted,
            &format!(
                "`{}` checked ({check_ms:.1} ms): {:.1} s, {:.1} s of approach; starting at tick {at}",
                traj.name(),
                traj.duration_s(),
                traj.approach_s()
            ),
        );
        r.at_tick = at;
        r.value = GOAL_TIMEOUT_S;
        self.ports.requests.respond(&inc, r)?;
        eprintln!(
            "\ntaut up: `taut go {arg}` (pid {}): checked in {check_ms:.1} ms; starting at tick {at}",
            inc.request().client_pid
        );
        self.op.pending = Some(PendingGoal {
            req: *inc.request(),
            inc,
            kind: GoalKind::Go,
            at_tick: at,
            sent: Instant::now(),
            name: arg,
            duration_s: traj.duration_s(),
            approach_s: traj.approach_s(),
        });
        Ok(())
    }

    /// The trajectory `arg` as the planner will plan it from where the reference rests,
    /// checked with the planner's code; `Err` with the reason (file, field, why).
    fn check_trajectory(&self, arg: &str) -> Result<Trajectory, String> {
        let robot = &self.s.swap.robot;
        let rest = self.op.ref_position.map_or(robot.home_m, Into::into);
        let rest_q = from_xyzw_or_identity(&self.op.ref_orientation_xyzw);
        let pose = self
            .op
            .last_pose
            .map(|(p, q)| (p.into(), from_xyzw_or_identity(&q)));
        plan_go(
            robot,
            arg,
            (rest, rest_q),
            pose,
            1.0 / self.s.rate_hz,
            &self.s.workspace,
        )
    }

    /// Publishes a goal for the next command tick; returns the tick.
    fn send_goal(&mut self, kind: GoalKind, text: &str) -> Result<u64> {
        let at = self.command_tick()?;
        self.op.goal_epoch += 1;
        let g = PlannerGoal::new(kind, self.op.goal_epoch, at, text)?;
        self.ports.goal.publish(g)?;
        Ok(at)
    }

    /// `taut hold`.
    pub(crate) fn serve_hold(&mut self, inc: Incoming) -> Result<()> {
        if let Err(why) = self.check_armed() {
            return self.refuse(&inc, &why);
        }
        let at = self.send_goal(GoalKind::Hold, "")?;
        let mut r = LauncherResponse::to(
            inc.request(),
            ResponseStatus::Accepted,
            &format!("controlled stop from tick {at}; the set stays armed"),
        );
        r.at_tick = at;
        r.value = GOAL_TIMEOUT_S;
        self.ports.requests.respond(&inc, r)?;
        eprintln!(
            "\ntaut up: `taut hold` (pid {}): controlled stop from tick {at}",
            inc.request().client_pid
        );
        self.op.pending = Some(PendingGoal {
            req: *inc.request(),
            inc,
            kind: GoalKind::Hold,
            at_tick: at,
            sent: Instant::now(),
            name: self.op.trajectory.clone(),
            duration_s: 0.0,
            approach_s: 0.0,
        });
        Ok(())
    }

    /// Reads the newest reference: the plan's phase, time, rest, tick and position.
    pub(crate) fn read_reference(&mut self) -> Result<()> {
        if let Some(r) = self.ports.reference.latest()? {
            self.phase = r.phase().ok();
            self.t_traj_s = r.t_traj_s;
            self.at_rest = r.velocity_mps.iter().all(|v| *v == 0.0);
            self.seen_running |= self.phase == Some(PlanPhase::Running);
            self.op.ref_tick = r.header.tick;
            self.op.ref_position = Some(r.position_m);
            self.op.ref_orientation_xyzw = r.orientation_xyzw;
            self.op.duration_s = r.duration_s;
        }
        // The planner plans a go from the last valid pose when the platform is away
        // from the reference (`plan_go`): the launcher's answer reads the same pose.
        while let Some(p) = self.ports.pose.receive()? {
            if p.status() == Ok(taut::msg::PoseStatus::Valid)
                && taut::msg::all_finite(&p.position_m)
            {
                self.op.last_pose = Some((p.position_m, p.orientation_xyzw));
            }
        }
        Ok(())
    }

    /// Where the pending goal `g` stands: `None` while it is being carried out.
    fn goal_verdict(&self, g: &PendingGoal) -> Option<(ResponseStatus, String)> {
        let reached = self.op.ref_tick > g.at_tick;
        let dt = 1.0 / self.s.rate_hz;
        let since = (self.op.ref_tick.saturating_sub(g.at_tick) + 1) as f64 * dt;
        if let Some(f) = &self.fault {
            let line = f.line(self.arm_ns());
            return Some((ResponseStatus::Refused, format!("a fault latched: {line}")));
        }
        if self.stopping {
            return Some((ResponseStatus::Refused, "the run is stopping".into()));
        }
        // The new trajectory runs: its time counts from the goal's tick.
        let runs = self.phase == Some(PlanPhase::Running) && self.t_traj_s <= since + 1e-9;
        let rests = self.at_rest && self.phase == Some(PlanPhase::Stopped);
        match g.kind {
            GoalKind::Go if reached && runs => Some((
                ResponseStatus::Done,
                // The duration is the planner's own (its reference carries it).
                format!(
                    "started `{}` at tick {}: {:.1} s ({:.1} s of approach)",
                    g.name, g.at_tick, self.op.duration_s, g.approach_s
                ),
            )),
            GoalKind::Hold if reached && rests => Some((
                ResponseStatus::Done,
                format!("at rest (the controlled stop began at tick {})", g.at_tick),
            )),
            _ if g.sent.elapsed() > Duration::from_secs_f64(GOAL_TIMEOUT_S) => {
                let what = match g.kind {
                    GoalKind::Go => "run it",
                    GoalKind::Hold => "come to rest",
                };
                Some((
                    ResponseStatus::Refused,
                    format!("the planner did not {what} within {GOAL_TIMEOUT_S} s (see its log)"),
                ))
            }
            _ => None,
        }
    }

    /// Answers the pending goal once the reference shows it (or it failed).
    pub(crate) fn advance_goal(&mut self) -> Result<()> {
        let Some(verdict) = self.op.pending.as_ref().and_then(|g| self.goal_verdict(g)) else {
            return Ok(());
        };
        let Some(g) = self.op.pending.take() else {
            return Ok(());
        };
        let (status, text) = verdict;
        if status == ResponseStatus::Done && g.kind == GoalKind::Go {
            self.op.trajectory = g.name.clone();
        }
        let what = format!("{:?}", g.kind).to_lowercase();
        eprintln!("taut up: `taut {what}`: {text}");
        let mut r = LauncherResponse::to(&g.req, status, &text);
        r.at_tick = g.at_tick;
        r.value = if status == ResponseStatus::Done && g.kind == GoalKind::Go {
            self.op.duration_s
        } else {
            g.duration_s
        };
        if self.ports.requests.respond(&g.inc, r).is_ok() {
            self.ports
                .requests
                .linger(&g.inc, Duration::from_secs_f64(timing::REQUEST_ANSWER_S));
        }
        Ok(())
    }

    /// While a goal is pending: the loop's longest wait.
    pub(crate) fn goal_poll(&self) -> Option<Duration> {
        self.op
            .pending
            .as_ref()
            .map(|_| Duration::from_secs_f64(crate::swap::server::POLL_S))
    }
}
