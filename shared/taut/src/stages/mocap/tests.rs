//! The mocap stage through `stage::testing::Harness`, with an in-memory camera source:
//! no sockets, time chosen by the test.

use super::*;
use std::collections::VecDeque;
use std::os::fd::RawFd;
use taut_core::msg::Slot;
use taut_io::camera::{LinkProblem, SourceCounters};
use taut_runtime::stage::testing::Harness;
use taut_runtime::stage::Clock;

const MS: u64 = 1_000_000;

/// A camera source whose frames the test queues, each due at a time.
#[derive(Default)]
struct Fake {
    queue: VecDeque<(u64, SourceFrame)>,
    counters: SourceCounters,
    problem: Option<LinkProblem>,
    polls: u64,
}

impl CameraSource for Fake {
    fn poll(
        &mut self,
        now_ns: u64,
        out: &mut Vec<SourceFrame>,
    ) -> Result<(), taut_io::camera::source::SourceError> {
        self.polls += 1;
        while self.queue.front().is_some_and(|(due, _)| *due <= now_ns) {
            if let Some((_, mut f)) = self.queue.pop_front() {
                f.t_recv_ns = now_ns;
                self.counters.received += 1;
                out.push(f);
            }
        }
        Ok(())
    }
    fn fd(&self) -> Option<RawFd> {
        None
    }
    fn next_deadline_ns(&self) -> Option<u64> {
        self.queue.front().map(|(due, _)| *due)
    }
    fn counters(&self) -> SourceCounters {
        self.counters
    }
    fn link(&self, _now_ns: u64) -> LinkState {
        LinkState::Streaming
    }
    fn problem(&self, _now_ns: u64) -> Option<LinkProblem> {
        self.problem.clone()
    }
    fn take_log(&mut self) -> Vec<String> {
        Vec::new()
    }
    fn describe(&self) -> String {
        "fake".into()
    }
}

/// A frame of camera tick `k` (camera time k ms), at x.
fn frame(k: u64, x: f64, tracked: bool) -> SourceFrame {
    SourceFrame {
        position: [x, 0.0, 0.0],
        orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
        t_frame_ns: Some(k * MS),
        frame_seq: None,
        tick: None,
        t_recv_ns: 0,
        velocity: None,
        angular_velocity: None,
        tracked,
        epoch: 1,
    }
}

fn settings(lockstep: bool, watch: Watch) -> MocapSettings {
    MocapSettings {
        validator: ValidatorSettings::default(),
        transform: FrameTransform::identity(),
        rate_hz: 1000.0,
        lockstep,
        watch,
    }
}

fn stage_with(
    lockstep: bool,
    watch: Watch,
    frames: Vec<(u64, SourceFrame)>,
) -> Result<Harness<MocapStage>, StageError> {
    let fake = Fake {
        queue: frames.into(),
        ..Fake::default()
    };
    Harness::with_clock(
        MocapStage::new(settings(lockstep, watch), Some(Box::new(fake))),
        Clock {
            rate_hz: 1000.0,
            lockstep,
            started_ns: 0,
        },
    )
}

/// Frame k due at k ms (plus `at` ms).
fn stream(
    ticks: std::ops::Range<u64>,
    at: u64,
    tracked: impl Fn(u64) -> bool,
) -> Vec<(u64, SourceFrame)> {
    ticks
        .map(|k| ((k + at) * MS, frame(k, 0.0, tracked(k))))
        .collect()
}

fn poses(out: &[MocapOut]) -> Vec<(u64, PoseStatus)> {
    out.iter()
        .filter_map(|o| match o {
            MocapOut::Pose(p) => p.status().ok().map(|s| (p.header.tick, s)),
            _ => None,
        })
        .collect()
}

fn statuses(out: &[MocapOut]) -> Vec<PoseStatus> {
    poses(out).into_iter().map(|(_, s)| s).collect()
}

fn recorded(out: &[MocapOut]) -> Vec<u64> {
    out.iter()
        .filter_map(|o| match o {
            MocapOut::Camera(c) => Some(c.header.tick),
            _ => None,
        })
        .collect()
}

/// Polls every ms from `from` to `to` (inclusive), as the source's fd would wake it.
fn run(h: &mut Harness<MocapStage>, from: u64, to: u64) -> Result<Vec<MocapOut>, StageError> {
    let mut out = Vec::new();
    for t in from..=to {
        out.extend(h.poll(t * MS)?);
    }
    Ok(out)
}

#[test]
fn lost_tracking_latches_after_100_ms_and_fresh_frames_stay_lost_until_rearm(
) -> Result<(), StageError> {
    let mut h = stage_with(
        false,
        Watch::Armed,
        stream(1..104, 0, |k| k == 1 || k > 101),
    )?;
    h.command(Command::Arm, Slot::A, 1);
    let out = run(&mut h, 1, 101)?;
    let s = statuses(&out);
    assert_eq!(s[0], PoseStatus::Valid);
    assert!(s[1..100].iter().all(|s| *s == PoseStatus::Stale), "{s:?}");
    assert_eq!(s[100], PoseStatus::Lost, "the 100th stale tick latches");
    let f = h.cx.fault().map(|f| (f.kind, f.tick));
    assert_eq!(f, Some((FaultKind::LostTracking, 101)));
    assert_eq!(statuses(&h.poll(102 * MS)?), [PoseStatus::Lost]);
    h.command(Command::Arm, Slot::A, 103);
    assert_eq!(statuses(&h.poll(103 * MS)?), [PoseStatus::Valid]);
    assert_eq!(h.cx.fault(), None);
    assert_eq!(h.stage.ingest().counts().lost, 100);
    Ok(())
}

#[test]
fn a_command_takes_effect_at_its_frame_even_when_one_wake_brings_several_frames(
) -> Result<(), StageError> {
    // Tracking lost from tick 2 on, latched at 101; frames 200 and 201 come in one poll
    // and the re-arm is for tick 201: 200 is still Lost, 201 is Valid.
    let mut frames = stream(1..102, 0, |k| k == 1);
    frames.extend((200..202).map(|k| (300 * MS, frame(k, 0.0, true))));
    let mut h = stage_with(false, Watch::Armed, frames)?;
    h.command(Command::Arm, Slot::A, 1);
    run(&mut h, 1, 101)?;
    assert!(h.cx.fault().is_some());
    h.command(Command::Arm, Slot::A, 201);
    let p = poses(&h.poll(300 * MS)?);
    assert_eq!(p, [(200, PoseStatus::Lost), (201, PoseStatus::Valid)]);
    Ok(())
}

#[test]
fn a_burst_after_a_stall_is_recorded_whole_but_only_its_newest_frames_become_poses(
) -> Result<(), StageError> {
    // Frames 1..=3 in time, then 4..=12 all in one wake (the process was stopped).
    let mut frames = stream(1..4, 0, |_| true);
    frames.extend((4..13).map(|k| (50 * MS, frame(k, 0.0, true))));
    let mut h = stage_with(false, Watch::Armed, frames)?;
    h.command(Command::Arm, Slot::A, 1);
    run(&mut h, 1, 3)?;
    let out = h.poll(50 * MS)?;
    assert_eq!(
        poses(&out),
        [(11, PoseStatus::Valid), (12, PoseStatus::Valid)],
        "the newest BURST_KEEP"
    );
    let recorded: Vec<u64> = out
        .iter()
        .filter_map(|o| match o {
            MocapOut::Camera(f) => Some(f.header.tick),
            _ => None,
        })
        .collect();
    assert_eq!(
        recorded,
        (4..13).collect::<Vec<_>>(),
        "every frame recorded"
    );
    let s = h.stage.stats(60 * MS);
    assert_eq!((s.received, s.overtaken, s.published), (12, 7, 5));
    Ok(())
}

#[test]
fn silence_while_armed_publishes_stale_ticks_and_latches_100_ms_after_the_last_frame(
) -> Result<(), StageError> {
    let mut h = stage_with(false, Watch::Armed, stream(1..11, 0, |_| true))?;
    h.command(Command::Arm, Slot::A, 1);
    let out = run(&mut h, 1, 10)?;
    assert_eq!(statuses(&out).len(), 10);
    // No frame after tick 10 (received at 10 ms): nothing until the staleness bound.
    assert_eq!(h.wake(), Some(110 * MS));
    let mut out = Vec::new();
    let mut t = 10 * MS;
    while let Some(w) = h.wake().filter(|w| *w <= 115 * MS) {
        t = w.max(t + 1);
        out.extend(h.poll(t)?);
    }
    let p = poses(&out);
    // The first tick whose silence exceeds the bound, 101 ticks after the last valid one.
    assert_eq!(p.first(), Some(&(111, PoseStatus::Lost)), "{p:?}");
    assert!(p.iter().all(|(_, s)| *s == PoseStatus::Lost));
    assert!(
        p.windows(2).all(|w| w[1].0 == w[0].0 + 1),
        "one per tick: {p:?}"
    );
    assert_eq!(h.cx.fault().map(|f| f.kind), Some(FaultKind::LostTracking));
    Ok(())
}

#[test]
fn before_arm_silence_is_no_fault_and_taut_tracks_watch_counts_it_as_silence(
) -> Result<(), StageError> {
    for watch in [Watch::Armed, Watch::Always] {
        let mut h = stage_with(false, watch, stream(1..3, 0, |_| true))?;
        run(&mut h, 1, 400)?;
        let lost = h.stage.ingest().counts().silence;
        match watch {
            Watch::Armed => assert_eq!(lost, 0),
            Watch::Always => assert!(lost > 250, "{lost}"),
        }
        assert_eq!(h.cx.fault(), None, "{watch:?}: never latched unarmed");
    }
    Ok(())
}

#[test]
fn every_frame_is_recorded_on_camera_duplicates_publish_no_pose() -> Result<(), StageError> {
    let frames = vec![
        (MS, frame(1, 0.0, true)),
        (2 * MS, frame(1, 0.0, true)),
        (3 * MS, frame(2, f64::NAN, true)),
        (4 * MS, frame(3, 0.5, true)),
    ];
    let mut h = stage_with(false, Watch::Armed, frames)?;
    let out = run(&mut h, 1, 4)?;
    assert_eq!(recorded(&out), [1, 1, 2, 3], "the raw stream, every frame");
    assert_eq!(
        poses(&out),
        [
            (1, PoseStatus::Valid),
            (2, PoseStatus::Stale),
            (3, PoseStatus::Stale)
        ]
    );
    let c = h.stage.ingest().counts();
    assert_eq!((c.duplicate, c.non_finite, c.jump), (1, 1, 1));
    assert_eq!(h.cx.health().rejected, 3);
    Ok(())
}

#[test]
fn lockstep_silence_latches_after_the_lockstep_bound_without_stale_ticks() -> Result<(), StageError>
{
    let mut h = stage_with(true, Watch::Armed, stream(1..3, 0, |_| true))?;
    h.command(Command::Arm, Slot::A, 1);
    run(&mut h, 1, 2)?;
    let bound = 2 * MS + LOCKSTEP_STALE_NS;
    assert!(poses(&h.poll(bound - 1)?).is_empty());
    assert_eq!(h.cx.fault(), None);
    assert_eq!(h.wake(), Some(bound));
    assert!(poses(&h.poll(bound)?).is_empty(), "no tick is made up");
    assert_eq!(h.cx.fault().map(|f| f.kind), Some(FaultKind::LostTracking));
    Ok(())
}

#[test]
fn a_measured_velocity_reaches_the_pose_only_when_valid() -> Result<(), StageError> {
    let with_v = |k: u64, x: f64| SourceFrame {
        velocity: Some([0.1, 0.2, 0.3]),
        angular_velocity: Some([0.0; 3]),
        ..frame(k, x, true)
    };
    let mut h = stage_with(
        false,
        Watch::Armed,
        vec![(MS, with_v(1, 0.0)), (2 * MS, with_v(2, 9.0))],
    )?;
    let out = run(&mut h, 1, 2)?;
    let p: Vec<(PoseStatus, Option<[f64; 3]>)> = out
        .iter()
        .filter_map(|o| match o {
            MocapOut::Pose(p) => Some((p.status().ok()?, p.velocity())),
            _ => None,
        })
        .collect();
    assert_eq!(
        p,
        [
            (PoseStatus::Valid, Some([0.1, 0.2, 0.3])),
            (PoseStatus::Stale, None)
        ]
    );
    Ok(())
}

#[test]
fn stats_carry_the_counts_by_kind_the_rate_and_the_problem() -> Result<(), StageError> {
    let mut frames = stream(1..51, 0, |_| true);
    frames.push((60 * MS, frame(40, 0.0, true)));
    let fake = Fake {
        queue: frames.into(),
        problem: Some(LinkProblem::NoSuchBody {
            body: "Platform".into(),
            offered: vec!["Tracker0".into(), "Tracker1".into()],
        }),
        ..Fake::default()
    };
    let mut h = Harness::with_clock(
        MocapStage::new(settings(false, Watch::Armed), Some(Box::new(fake))),
        Clock {
            rate_hz: 1000.0,
            lockstep: false,
            started_ns: 0,
        },
    )?;
    let out = run(&mut h, 0, 200)?;
    let stats: Vec<MocapStats> = out
        .iter()
        .filter_map(|o| match o {
            MocapOut::Stats(s) => Some(**s),
            _ => None,
        })
        .collect();
    let s = stats.first().ok_or(StageError::Failed("no stats".into()))?;
    assert_eq!((s.received, s.published, s.out_of_order), (51, 50, 1));
    assert!((s.rate_hz - 51.0 / 0.2).abs() < 1e-9, "{}", s.rate_hz);
    assert_eq!(s.problem(), Ok(ProblemKind::NoSuchBody));
    assert!(
        s.problem_message().contains("Tracker1"),
        "{}",
        s.problem_message()
    );
    assert_eq!(s.link_state(), Ok(LinkState::Streaming));
    assert_eq!(s.header.tick, 40);
    Ok(())
}

#[test]
fn camera_topic_frames_take_the_same_boundary_and_are_not_recorded_again() -> Result<(), StageError>
{
    let mut h = Harness::new(MocapStage::new(settings(false, Watch::Armed), None))?;
    let mut f = CameraFrame {
        position_m: [0.1, 0.0, 0.0],
        orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
        tracked: 1,
        ..CameraFrame::default()
    };
    f.header.tick = 5;
    f.header.t_meas_ns = 5 * MS;
    let a = h.step(MocapIn::Frame(f), 5, 5 * MS)?;
    let b = h.step(MocapIn::Frame(f), 5, 6 * MS)?;
    assert_eq!(poses(&a), [(5, PoseStatus::Valid)]);
    assert!(poses(&b).is_empty() && recorded(&a).is_empty() && recorded(&b).is_empty());
    assert_eq!(h.stage.ingest().counts().duplicate, 1);
    Ok(())
}

/// Contract: `mocap/stats`' frame counts add up whatever the frames were:
/// `received = published_valid + rejected (by kind) + overtaken_valid`; poses for
/// rejected frames and for ticks of silence are counted apart as `stale_published`, so
/// silence never makes "published" exceed "received". A regression: "received 422,
/// published 701" from `taut track` with bad frames injected.
#[test]
fn the_frame_counts_add_up_with_bad_frames_a_burst_and_silence() -> Result<(), StageError> {
    let mut frames = stream(1..20, 0, |k| k != 7);
    frames[4].1.position[0] = f64::NAN; // tick 5: non-finite
    frames[9].1.position[0] = 5.0; // tick 10: a jump
    let dup = frames[11].clone(); // tick 12 again: a duplicate
    frames.insert(12, (dup.0, dup.1));
    // A burst: 30..=37 in one wake, then 400 ms of silence.
    frames.extend((30..38).map(|k| (60 * MS, frame(k, 0.0, true))));
    let mut h = stage_with(false, Watch::Always, frames)?;
    run(&mut h, 1, 500)?;
    let s = h.stage.stats(500 * MS);
    let rejected = s.non_finite + s.duplicate + s.out_of_order + s.jump + s.lost;
    assert_eq!(
        (s.non_finite, s.jump, s.duplicate, s.lost),
        (1, 1, 1, 1),
        "{s:?}"
    );
    assert!(s.silence > 300, "{s:?}");
    assert!(s.overtaken_valid > 0, "{s:?}");
    assert_eq!(
        s.received,
        s.published_valid + rejected + s.overtaken_valid,
        "{s:?}"
    );
    assert_eq!(s.published, s.published_valid + s.stale_published, "{s:?}");
    Ok(())
}

/// Drive feedback of `tick` whose lengths are those of the platform at `p`.
fn feedback_at(robot: &taut_domain::robot::Robot, p: [f64; 3], tick: u64) -> DriveFeedback {
    let pose = taut_domain::kinematics::PlatformPose::translation(p.into());
    let mut l = Vec::new();
    taut_domain::kinematics::drive_lengths(robot, &pose, &mut l);
    let mut f = DriveFeedback {
        n_cables: l.len() as u32,
        ..DriveFeedback::default()
    };
    f.cable_length_m[..l.len()].copy_from_slice(&l);
    f.header.tick = tick;
    f
}

/// Contract: each pose mocap publishes is followed by its forward kinematics of the
/// newest drive lengths (`mocap/fk`) with the divergence from the camera; while armed,
/// a divergence beyond the threshold on 3 camera poses in a row latches
/// `fk-divergence` once (the node's state Fault), naming the divergence and the
/// threshold; a re-arm clears it. Before the Arm it is only measured. A regression:
/// the divergence of exact lengths not ~0, one glitch latching, or a latch that never
/// clears.
#[test]
fn a_divergence_beyond_the_threshold_latches_fk_divergence_on_three_poses_in_a_row(
) -> Result<(), StageError> {
    let robot =
        taut_domain::robot::Robot::lab_default().map_err(|e| StageError::Failed(e.to_string()))?;
    let home: [f64; 3] = robot.home_m.into();
    let setup = fk::FkSetup {
        robot: robot.clone(),
        settings: taut_domain::fk::FkSettings::default(),
        threshold_mm: 5.0,
        stretch: false,
    };
    let stage = MocapStage::new(settings(false, Watch::Armed), None).with_fk(setup);
    let mut h = Harness::new(stage)?;
    let camera = |k: u64| {
        let mut f = CameraFrame {
            position_m: home,
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            tracked: 1,
            ..CameraFrame::default()
        };
        f.header.tick = k;
        f.header.t_meas_ns = k * MS;
        f
    };
    // The camera stays at home; the lengths are those of a platform `dx` m off in x.
    let pose = |h: &mut Harness<MocapStage>, k: u64, dx: f64| {
        let at = [home[0] + dx, home[1], home[2]];
        h.step(
            MocapIn::Feedback(feedback_at(&robot, at, k - 1)),
            k - 1,
            k * MS,
        )?;
        h.step(MocapIn::Frame(camera(k)), k, k * MS)
    };
    let checks = |out: &[MocapOut]| -> Vec<FkCheck> {
        out.iter()
            .filter_map(|o| match o {
                MocapOut::Fk(c) => Some(**c),
                _ => None,
            })
            .collect()
    };
    // Exact lengths: the divergence is that of the solver alone.
    let out = pose(&mut h, 2, 0.0)?;
    let c = checks(&out);
    assert_eq!(c.len(), 1, "{out:?}");
    assert!(
        c[0].compared == 1 && c[0].divergence_mm < 1e-3,
        "{:?}",
        c[0]
    );
    assert_eq!(c[0].source(), Ok(PoseSource::Camera));
    assert_eq!(c[0].lengths_tick, 1);
    // 8 mm off before the Arm: measured, never latched.
    for k in 3..8 {
        let out = pose(&mut h, k, 0.008)?;
        let d = checks(&out)[0].divergence_mm;
        assert!((d - 8.0).abs() < 0.01, "{d}");
    }
    assert_eq!(h.cx.fault(), None);
    h.command(Command::Arm, Slot::A, 10);
    pose(&mut h, 10, 0.0)?;
    // One glitch, then three in a row: the third latches.
    pose(&mut h, 11, 0.008)?;
    pose(&mut h, 12, 0.0)?;
    for k in 13..15 {
        pose(&mut h, k, 0.008)?;
        assert_eq!(h.cx.fault(), None, "tick {k}");
    }
    pose(&mut h, 15, 0.008)?;
    let f = h.cx.fault().map(|f| (f.kind, f.tick, f.value));
    let Some((FaultKind::FkDivergence, 15, v)) = f else {
        panic!("no fk-divergence latched at tick 15: {f:?}");
    };
    let text = FaultKind::FkDivergence.describe(v);
    assert!(
        text.contains("8.00 mm apart") && text.contains("5.00 mm"),
        "{text}"
    );
    assert_eq!(h.cx.health().state, NodeState::Fault);
    h.command(Command::Arm, Slot::A, 20);
    pose(&mut h, 20, 0.0)?;
    assert_eq!(h.cx.fault(), None, "a re-arm clears it");
    // Lengths that stopped coming (driveio gone) are not compared: no divergence.
    h.step(
        MocapIn::Feedback(feedback_at(&robot, home, 21)),
        21,
        21 * MS,
    )?;
    for k in 22..40 {
        let out = h.step(MocapIn::Frame(camera(k)), k, k * MS)?;
        let c = checks(&out);
        assert_eq!(
            c[0].compared,
            u32::from(k <= 21 + fk::MAX_LENGTH_AGE_TICKS),
            "tick {k}"
        );
    }
    assert_eq!(
        h.cx.fault(),
        None,
        "stale lengths never latch: {:?}",
        h.cx.fault()
    );
    Ok(())
}
