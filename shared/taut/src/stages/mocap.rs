//! The mocap stage: a camera source in, validated poses out, lost tracking latched.
//!
//! **One boundary for every source.** The stage owns its camera source
//! ([`taut_io::camera::source::CameraSource`]: VRPN, NatNet, a replay; the sim's camera is
//! VRPN too) and reads it in [`Stage::poll_inputs`] on every wake of the driver (the
//! source's epoll fd wakes it; its timers are the stage's deadline). Each frame goes
//! through [`Ingest`]: the camera transform, the control tick from the camera's own time,
//! and [`taut_io::mocap::PoseValidator`]; a valid frame becomes a `pose` with that tick and
//! the receive time as `t_meas`; a bad measurement of a new tick (non-finite, a jump, the
//! protocol's tracking flag) publishes a Stale pose at the last valid position, so the
//! chain still gets the tick; a duplicate or out-of-order frame publishes nothing. Every
//! frame the source delivered is also published on `camera` as it entered the chain
//! (robot frame, tick, camera time, receive time, velocity): the raw record the log keeps
//! and `replay:` reads. Frames of the `camera` topic ([`MocapIn::Frame`], a simulator that
//! publishes its camera itself) take the same path, without the record.
//!
//! **A burst is not replayed.** Of the frames one wake brings from the own source, only
//! the newest [`BURST_KEEP`] become poses; the older ones (a backlog after a stall: a
//! stopped process, a loaded machine) are recorded and counted as `overtaken`, and move
//! the validator on, but a pose of a measurement that a newer one has already overtaken
//! would only make the chain work through stale ticks. The iceoryx2 path behaves the
//! same way through its newest-wins subscriber buffer.
//!
//! **Silence: one rule.** While armed (or always, with [`Watch::Always`], as `taut track`
//! runs it) no frame for the staleness bound makes the pose stale. In real time the
//! bound is [`taut_core::timing::CAMERA_STALE_NS`] and a Stale pose goes out for every tick of
//! silence (the ticks go on at the camera's period), counted as lost; in lockstep, where
//! time stands still between ticks, the bound is [`LOCKSTEP_STALE_NS`] and the silence
//! itself latches the loss (nothing else can come of it).
//!
//! **Lost tracking** (FAULTS 8) is latched here and nowhere else, while armed: once the
//! pose has been stale for [`taut_core::timing::LOST_TRACKING_S`] since the last valid one
//! (silence included), every pose goes out as [`PoseStatus::Lost`] (the planner stops,
//! tension holds) and a `LostTracking` fault is latched, until an operator's re-arm.
//! Fresh frames do not clear it. Before the Arm nothing moves: stale poses are counted,
//! not latched.
//!
//! **Forward kinematics** ([`fk`], with [`MocapStage::with_fk`]): on every pose it
//! publishes, mocap solves the newest drive lengths of `drive/feedback` (read when it
//! wakes for a frame, never waited for) into a pose and publishes the comparison with
//! the camera on `mocap/fk`, after the pose (off the camera → pose hop). A divergence
//! beyond the threshold latches `fk-divergence` while armed.
//!
//! **Counts** go out on `mocap/stats` every [`MOCAP_STATS_PERIOD_NS`]: the source's
//! (received, malformed, other bodies, sessions), the validation's by kind, the frame
//! rate, the newest position, the link's state and why it delivers nothing, if it does
//! not.

use taut_core::msg::{
    CameraFrame, Command, DriveFeedback, FaultKind, FkCheck, FkDivergenceFault, MocapStats,
    NodeState, Pose, PoseSource, PoseStatus,
};
use taut_core::timing::{period_ns, CAMERA_STALE_NS, LOCKSTEP_STALE_NS, MOCAP_STATS_PERIOD_NS};
use taut_io::camera::ingest::{Ingest, IngestSettings, Ingested, Outcome};
use taut_io::camera::source::CameraSource;
use taut_io::camera::transform::FrameTransform;
use taut_io::camera::{LinkProblem, LinkState, ProblemKind, SourceFrame};
use taut_io::mocap::{TrackingWatch, ValidatorSettings};
use taut_runtime::stage::{Context, Order, Polled, Stage, StageError};

pub mod fk;
use fk::{CrossCheck, FkSetup};

/// What the mocap stage takes.
#[derive(Debug, Clone, Copy)]
pub enum MocapIn {
    /// A frame of the `camera` topic (a simulator that publishes its camera itself).
    Frame(CameraFrame),
    /// A frame of the stage's own source, through the boundary.
    Source(Ingested),
    /// A frame of the stage's own source that a newer one of the same wake overtook
    /// (a burst after a stall, beyond the newest [`BURST_KEEP`]): recorded and
    /// counted (it moves the validator on), no pose (a stale backlog is useless, as on
    /// a topic, whose subscriber buffer keeps only the newest).
    Overtaken(Ingested),
    /// driveio's feedback: the drives' lengths for the forward kinematics (newest wins).
    Feedback(DriveFeedback),
}

/// Of the frames one wake brings from the own source, only the newest this many become
/// poses: the same newest-wins depth as a stream topic's subscriber buffer, so the VRPN
/// path does not replay a backlog the direct iceoryx2 path would have dropped.
pub const BURST_KEEP: usize = 2;

/// What the mocap stage publishes.
#[derive(Debug, Clone, PartialEq)]
pub enum MocapOut {
    /// `pose`.
    Pose(Pose),
    /// `camera`: a frame of the stage's own source as it entered the chain.
    Camera(CameraFrame),
    /// `mocap/stats` (boxed: five a second, and far larger than a pose).
    Stats(Box<MocapStats>),
    /// `mocap/fk`: the forward kinematics of this pose's tick.
    Fk(Box<FkCheck>),
}

/// When the silence rule applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Watch {
    /// Only while armed (the process set: before the Arm a sim idles at a slow rate).
    Armed,
    /// Always (`taut track`: a real camera streams all the time).
    Always,
}

/// Settings of the mocap stage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MocapSettings {
    /// Jump and order checks.
    pub validator: ValidatorSettings,
    /// Camera frame → robot frame (the identity for the `camera` topic and replays).
    pub transform: FrameTransform,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// Lockstep: the staleness bound is [`LOCKSTEP_STALE_NS`], and silence latches.
    pub lockstep: bool,
    /// When the silence rule applies.
    pub watch: Watch,
}

/// The counters behind `mocap/stats`.
#[derive(Debug, Clone, Copy, Default)]
struct Counts {
    frames: u64,
    /// Overtaken frames (no pose).
    overtaken: u64,
    /// Overtaken frames the boundary counted as published (a pose withheld).
    withheld: u64,
    /// Of those, the valid ones.
    withheld_valid: u64,
    /// Valid poses published, and Stale or Lost ones.
    valid: u64,
    stale: u64,
    next_ns: u64,
    last_ns: u64,
    frames_then: u64,
    rate_hz: f64,
    last: Option<CameraFrame>,
}

/// The mocap stage.
pub struct MocapStage {
    source: Option<Box<dyn CameraSource>>,
    ingest: Ingest,
    watch: TrackingWatch,
    settings: MocapSettings,
    armed: bool,
    frames: Vec<SourceFrame>,
    counts: Counts,
    fk: Option<CrossCheck>,
}

impl std::fmt::Debug for MocapStage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MocapStage")
            .field("source", &self.source.as_ref().map(|s| s.describe()))
            .field("armed", &self.armed)
            .finish_non_exhaustive()
    }
}

impl MocapStage {
    /// A stage reading `source` (`None`: frames come from the `camera` topic).
    pub fn new(settings: MocapSettings, source: Option<Box<dyn CameraSource>>) -> Self {
        let stale_after_ns = if settings.lockstep {
            LOCKSTEP_STALE_NS
        } else {
            CAMERA_STALE_NS
        };
        Self {
            source,
            ingest: Ingest::new(IngestSettings {
                period_ns: period_ns(settings.rate_hz),
                stale_after_ns,
                validator: settings.validator,
                transform: settings.transform,
            }),
            watch: TrackingWatch::new(settings.rate_hz),
            settings,
            armed: false,
            frames: Vec::with_capacity(64),
            counts: Counts::default(),
            fk: None,
        }
    }

    /// With the forward kinematics of the drives' lengths (see the module docs).
    pub fn with_fk(mut self, setup: FkSetup) -> Self {
        self.fk = Some(CrossCheck::new(setup));
        self
    }

    /// The boundary (its counts by kind, its tick clock).
    pub fn ingest(&self) -> &Ingest {
        &self.ingest
    }

    fn watching(&self) -> bool {
        self.armed || self.settings.watch == Watch::Always
    }

    /// Publishes `p`, latching the loss while armed.
    fn publish(&mut self, mut p: Pose, cx: &mut Context<MocapOut>) {
        if self.armed {
            let was = self.watch.latched();
            if self.watch.on_pose(&p) {
                if !was {
                    let ms = self.watch.stale_ticks(p.header.tick) as f64 * cx.clock().dt_s() * 1e3;
                    cx.latch_fault(FaultKind::LostTracking, ms);
                }
                p.status = PoseStatus::Lost.wire();
                p.velocity_valid = 0;
                p.velocity_mps = [0.0; 3];
            }
        }
        if p.status() == Ok(PoseStatus::Valid) {
            self.counts.valid += 1;
        } else {
            self.counts.stale += 1;
        }
        cx.publish(MocapOut::Pose(p));
        self.cross_check(&p, PoseSource::Camera, cx);
    }

    /// The forward kinematics of the pose just published (see the module docs).
    fn cross_check(&mut self, p: &Pose, source: PoseSource, cx: &mut Context<MocapOut>) {
        let armed = self.armed;
        let Some(fk) = self.fk.as_mut() else {
            return;
        };
        if p.status() == Ok(PoseStatus::Valid) {
            fk.seed_with(&fk::pose_of(p));
        }
        let Some(s) = fk.solve() else {
            return;
        };
        let (c, tripped) = fk.check(p, &s, source, armed, cx.clock().dt_s());
        if let Some(d) = tripped {
            let f = FkDivergenceFault {
                divergence_mm: d,
                threshold_mm: fk.threshold_mm(),
            };
            cx.latch_fault(FaultKind::FkDivergence, f.value());
        }
        cx.publish(MocapOut::Fk(Box::new(c)));
    }

    /// One frame after the boundary; `record`: publish it on `camera` too.
    fn take(&mut self, ing: Ingested, record: bool, cx: &mut Context<MocapOut>) {
        cx.count_tick();
        self.counts.frames += 1;
        self.counts.last = Some(ing.frame);
        // The record first: the log's `camera->pose` hop is then mocap's own time.
        if record {
            cx.publish(MocapOut::Camera(ing.frame));
        }
        match ing.outcome {
            Outcome::Publish(p) => self.publish(p, cx),
            Outcome::Stale(p, _) => {
                cx.count_rejected(1);
                self.publish(p, cx);
            }
            Outcome::Drop(_) => cx.count_rejected(1),
        }
    }

    /// Fault while a loss is latched, Running while armed; before the Arm, Starting
    /// until the own source has delivered a frame (the set is not armed on a camera
    /// link that has not streamed yet), then Ready.
    fn set_state(&self, cx: &mut Context<MocapOut>) {
        let fk_latched = self.fk.as_ref().is_some_and(CrossCheck::latched);
        cx.set_state(if (self.watch.latched() || fk_latched) && self.armed {
            NodeState::Fault
        } else if self.armed {
            NodeState::Running
        } else if self.source.is_some() && self.counts.frames == 0 {
            NodeState::Starting
        } else {
            NodeState::Ready
        });
    }

    /// The silence rule (see the module docs).
    fn silence(&mut self, cx: &mut Context<MocapOut>) {
        if !self.watching() {
            return;
        }
        let now = cx.now_ns();
        if self.settings.lockstep {
            let quiet = self.ingest.last_frame_ns().map(|t| now.saturating_sub(t));
            if let Some(q) = quiet.filter(|q| *q >= LOCKSTEP_STALE_NS) {
                if self.armed && !self.watch.latched() {
                    let mut p = Pose {
                        status: PoseStatus::Lost.wire(),
                        ..Pose::default()
                    };
                    p.header.tick = cx.tick();
                    let _ = self.watch.on_pose(&p);
                    cx.latch_fault(FaultKind::LostTracking, q as f64 * 1e-6);
                }
            }
            return;
        }
        if let Some(p) = self.ingest.silence(now) {
            self.publish(p, cx);
        }
    }

    /// The counters as `mocap/stats` carries them.
    fn stats(&mut self, now_ns: u64) -> MocapStats {
        let c = &mut self.counts;
        let dt = now_ns.saturating_sub(c.last_ns);
        if dt > 0 {
            c.rate_hz = (c.frames - c.frames_then) as f64 * 1e9 / dt as f64;
        }
        c.frames_then = c.frames;
        c.last_ns = now_ns;
        let src = self
            .source
            .as_ref()
            .map(|s| s.counters())
            .unwrap_or_default();
        let r = self.ingest.counts();
        let link = match &self.source {
            Some(s) => s.link(now_ns),
            None => match self.ingest.last_frame_ns() {
                None => LinkState::Connecting,
                Some(t) if now_ns.saturating_sub(t) > self.ingest.settings().stale_after_ns => {
                    LinkState::Stale
                }
                Some(_) => LinkState::Streaming,
            },
        };
        let problem = self.source.as_ref().and_then(|s| s.problem(now_ns));
        let mut m = MocapStats {
            received: c.frames,
            published: self.ingest.published() - c.withheld,
            overtaken: c.overtaken,
            non_finite: r.non_finite,
            duplicate: r.duplicate,
            out_of_order: r.out_of_order,
            jump: r.jump,
            non_unit: r.non_unit,
            rotation_jump: r.rotation_jump,
            lost: r.lost,
            malformed: src.malformed,
            unknown_sender: src.unknown_sender,
            other_bodies: src.other_bodies,
            sessions: src.sessions,
            disconnects: src.disconnects,
            published_valid: c.valid,
            stale_published: c.stale,
            silence: r.silence,
            overtaken_valid: c.withheld_valid,
            sensors_seen: src.sensors_seen,
            sensor: src.sensor.map_or(-1, i64::from),
            other_sensors: src.other_sensors,
            rate_hz: c.rate_hz,
            last_position_m: c.last.map_or([0.0; 3], |f| f.position_m),
            link: link.wire(),
            problem_kind: problem
                .as_ref()
                .map_or(ProblemKind::None, LinkProblem::kind)
                .wire(),
            ..MocapStats::default()
        };
        if let Some(p) = &problem {
            m.set_problem_message(&p.to_string());
        }
        if let Some(f) = &c.last {
            m.header.tick = f.header.tick;
            m.header.t_meas_ns = f.header.t_meas_ns;
        }
        m
    }

    /// The stage's one deadline: the source's next timer, the silence rule's, the stats'.
    fn schedule(&self, cx: &mut Context<MocapOut>) {
        let now = cx.now_ns();
        if cx.deadline().is_some_and(|d| d <= now) {
            // Due and not yet fired: it fires on this wake (the driver clears it first).
            return;
        }
        let mut d = self.counts.next_ns;
        if let Some(t) = self.source.as_ref().and_then(|s| s.next_deadline_ns()) {
            d = d.min(t);
        }
        if self.watching() {
            let silence = if self.settings.lockstep {
                self.ingest
                    .last_frame_ns()
                    .filter(|_| self.armed && !self.watch.latched())
                    .map(|t| t + LOCKSTEP_STALE_NS)
            } else {
                self.ingest.next_silence_ns(now)
            };
            if let Some(t) = silence {
                d = d.min(t);
            }
        }
        cx.wake_at(d);
    }
}

/// A frame of the `camera` topic as a source frame: its tick and marks kept, received
/// when it was measured.
fn topic_frame(f: &CameraFrame) -> SourceFrame {
    SourceFrame {
        position: f.position_m,
        orientation_xyzw: f.orientation_xyzw,
        t_frame_ns: f.frame_time_ns(),
        frame_seq: f.frame_counter(),
        tick: Some(f.header.tick),
        t_recv_ns: f.header.t_meas_ns,
        velocity: f.velocity(),
        angular_velocity: f.angular_velocity(),
        tracked: f.tracked != 0,
        epoch: f.epoch,
    }
}

impl Stage for MocapStage {
    type In = MocapIn;
    type Out = MocapOut;

    fn start(&mut self, cx: &mut Context<MocapOut>) -> Result<(), StageError> {
        let now = cx.now_ns();
        self.counts.last_ns = now;
        self.counts.next_ns = now + MOCAP_STATS_PERIOD_NS;
        self.set_state(cx);
        self.schedule(cx);
        Ok(())
    }

    fn poll_inputs(
        &mut self,
        cx: &mut Context<MocapOut>,
        out: &mut Vec<Polled<MocapIn>>,
    ) -> Result<(), StageError> {
        let Some(src) = self.source.as_mut() else {
            return Ok(());
        };
        self.frames.clear();
        src.poll(cx.now_ns(), &mut self.frames)
            .map_err(|e| StageError::Failed(e.to_string()))?;
        for line in src.take_log() {
            eprintln!("mocap: {line}");
        }
        let n = self.frames.len();
        for (i, f) in self.frames.iter().enumerate() {
            let ing = self.ingest.frame(f);
            let item = if i + BURST_KEEP < n {
                MocapIn::Overtaken(ing)
            } else {
                MocapIn::Source(ing)
            };
            out.push(Polled {
                tick: ing.frame.header.tick,
                t_recv_ns: f.t_recv_ns,
                item,
            });
        }
        self.schedule(cx);
        Ok(())
    }

    fn step(&mut self, input: MocapIn, cx: &mut Context<MocapOut>) -> Result<(), StageError> {
        match input {
            MocapIn::Source(ing) => self.take(ing, true, cx),
            MocapIn::Overtaken(ing) => {
                self.counts.frames += 1;
                self.counts.overtaken += 1;
                self.counts.last = Some(ing.frame);
                if matches!(ing.outcome, Outcome::Publish(_) | Outcome::Stale(..)) {
                    self.counts.withheld += 1;
                }
                if matches!(ing.outcome, Outcome::Publish(_)) {
                    self.counts.withheld_valid += 1;
                }
                cx.count_rejected(1);
                cx.publish(MocapOut::Camera(ing.frame));
            }
            MocapIn::Frame(f) => {
                let ing = self.ingest.frame(&topic_frame(&f));
                self.take(ing, false, cx);
            }
            MocapIn::Feedback(f) => {
                if let Some(fk) = self.fk.as_mut() {
                    fk.feedback(&f);
                }
                return Ok(());
            }
        }
        self.set_state(cx);
        self.schedule(cx);
        Ok(())
    }

    fn on_deadline(&mut self, cx: &mut Context<MocapOut>) -> Result<(), StageError> {
        self.silence(cx);
        let now = cx.now_ns();
        if now >= self.counts.next_ns {
            let s = self.stats(now);
            cx.publish(MocapOut::Stats(Box::new(s)));
            self.counts.next_ns = now + MOCAP_STATS_PERIOD_NS;
        }
        self.set_state(cx);
        self.schedule(cx);
        Ok(())
    }

    fn on_command(&mut self, o: &Order, cx: &mut Context<MocapOut>) -> Result<(), StageError> {
        match o.command {
            Command::Arm if !o.history => {
                // Only the operator clears a latched loss.
                self.watch.rearm();
                if let Some(fk) = self.fk.as_mut() {
                    fk.rearm();
                }
                cx.clear_fault();
                self.armed = true;
            }
            Command::Arm => self.armed = true,
            Command::Stop | Command::Standby => self.armed = false,
            _ => {}
        }
        self.set_state(cx);
        self.schedule(cx);
        Ok(())
    }

    fn stop(&mut self, cx: &mut Context<MocapOut>) {
        let s = self.stats(cx.now_ns());
        cx.publish(MocapOut::Stats(Box::new(s)));
    }
}

#[cfg(test)]
mod tests;
