//! One test per way `taut track` used to say yes when the answer was no (issue 22).

use super::*;
use taut::msg::PoseStatus;

const S: u64 = 1_000_000_000;

fn limits() -> Limits {
    let robot = taut::robot::Robot::lab_default().unwrap_or_else(|e| panic!("{e}"));
    Limits::new(&robot, 50.0, 100.0).unwrap_or_else(|e| panic!("{e}"))
}

/// Frames at `hz` from t = 1 s for `secs`, each received at its camera time.
fn frames(hz: u64, secs: f64) -> Vec<CameraFrame> {
    let n = (secs * hz as f64) as u64;
    (0..n)
        .map(|k| {
            let t = S + k * S / hz;
            let mut f = CameraFrame {
                t_frame_ns: t,
                has_frame_time: 1,
                epoch: 1,
                position_m: [0.0, 0.0, 0.45],
                ..CameraFrame::default()
            };
            f.header.t_meas_ns = t;
            f
        })
        .collect()
}

fn poses_of(frames: &[CameraFrame], at: [f64; 3]) -> Vec<Pose> {
    frames
        .iter()
        .map(|f| {
            let mut p = Pose {
                position_m: at,
                orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
                status: PoseStatus::Valid.wire(),
                ..Pose::default()
            };
            p.header = f.header;
            p
        })
        .collect()
}

/// Stats of `n` frames, all valid and published.
fn stats(n: u64) -> MocapStats {
    MocapStats {
        received: n,
        published_valid: n,
        published: n,
        sessions: 1,
        link: LinkState::Streaming.wire(),
        ..MocapStats::default()
    }
}

fn judge(st: MocapStats, fr: &[CameraFrame], po: &[Pose], seconds: f64, chosen: bool) -> Verdict {
    let end_ns = S + (seconds * 1e9) as u64;
    let seen = Seen {
        source: "vrpn:Platform@10.0.0.2",
        seconds,
        end_ns,
        stats: Some(st),
        frames: fr,
        poses: po,
        sensor_chosen: chosen,
        robot: None,
    };
    verdict(&seen, &limits(), "t.mcap")
}

#[test]
fn a_good_link_is_ok_with_no_problem_and_its_counts_add_up() {
    let fr = frames(200, 2.0);
    let v = judge(
        stats(400),
        &fr,
        &poses_of(&fr, [0.0, 0.0, 0.45]),
        2.0,
        false,
    );
    assert!(v.ok && v.problem.is_none() && v.reason.is_none(), "{v:?}");
    assert_eq!(
        v.received,
        v.published_valid + v.rejected.total() + v.overtaken
    );
}

/// A regression: 1620 frames of a 3-sensor tracker, 0 published, exit 0.
#[test]
fn several_sensors_without_a_choice_fail_naming_them_and_how_to_choose() {
    let fr = frames(200, 2.0);
    let mut st = stats(400);
    st.sensors_seen = 0b111;
    st.sensor = 0;
    st.other_sensors = 800;
    let v = judge(st, &fr, &poses_of(&fr, [0.0, 0.0, 0.45]), 2.0, false);
    assert_eq!(v.problem.as_deref(), Some("several_sensors"), "{v:?}");
    let why = v.reason.unwrap_or_default();
    assert!(
        why.contains("3 sensors") && why.contains("0, 1, 2") && why.contains("?sensor=0"),
        "{why}"
    );
    assert_eq!(v.sensors_seen, [0, 1, 2]);
    let v = judge(st, &fr, &poses_of(&fr, [0.0, 0.0, 0.45]), 2.0, true);
    assert!(v.ok, "a chosen sensor is fine: {v:?}");
}

/// A regression: a stream in mm read as m, poses at x = +99.95 m, exit 0.
#[test]
fn a_pose_outside_the_robots_frame_fails_pointing_at_units_axes_offset() {
    let fr = frames(200, 1.0);
    let v = judge(
        stats(200),
        &fr,
        &poses_of(&fr, [99.95, 0.0, 0.45]),
        1.0,
        false,
    );
    assert_eq!(v.problem.as_deref(), Some("outside_frame"), "{v:?}");
    let why = v.reason.unwrap_or_default();
    assert!(why.contains("+99.950") && why.contains("--units"), "{why}");
}

/// A regression: "514 jump rejections yet 514 published", exit 0.
#[test]
fn only_rejected_frames_fail_as_no_valid_pose_with_the_kinds() {
    let fr = frames(200, 1.0);
    let st = MocapStats {
        received: 200,
        jump: 199,
        non_finite: 1,
        published: 200,
        stale_published: 200,
        ..stats(0)
    };
    let v = judge(st, &fr, &[], 1.0, false);
    assert_eq!(v.problem.as_deref(), Some("no_valid_pose"), "{v:?}");
    let why = v.reason.unwrap_or_default();
    assert!(
        why.contains("199 jump") && why.contains("1 non-finite") && why.contains("--units"),
        "{why}"
    );
    assert_eq!(
        v.received,
        v.published_valid + v.rejected.total() + v.overtaken
    );
}

/// A regression: a 200 Hz stream of 4 s tracked for 8 s reported 100 Hz; a server that
/// closed the link made `"ok": true` stand beside `"problem": "refused"`.
#[test]
fn the_rate_is_over_the_stream_and_a_closed_link_that_streamed_is_ok_with_ended() {
    let fr = frames(200, 4.0);
    let mut st = stats(800);
    st.disconnects = 1;
    st.problem_kind = ProblemKind::Refused.wire();
    st.set_problem_message("connection refused by 10.0.0.2:3883");
    let v = judge(st, &fr, &poses_of(&fr, [0.0, 0.0, 0.45]), 8.0, false);
    assert!((v.rate_hz - 200.0).abs() < 0.5, "{}", v.rate_hz);
    assert!((v.streaming_s - 4.0).abs() < 0.01, "{}", v.streaming_s);
    assert!(
        (v.silence_at_end_s - 4.0).abs() < 0.01,
        "{}",
        v.silence_at_end_s
    );
    assert!(v.ok && v.problem.is_none(), "{v:?}");
    assert!(
        v.ended
            .as_deref()
            .is_some_and(|e| e.starts_with("server closed")),
        "{v:?}"
    );
    // The same silence with the link still up: the stream stopped, a no-go.
    let v = judge(
        stats(800),
        &fr,
        &poses_of(&fr, [0.0, 0.0, 0.45]),
        8.0,
        false,
    );
    assert_eq!(v.problem.as_deref(), Some("dropout"), "{v:?}");
    assert_eq!(v.ok, v.problem.is_none());
}

#[test]
fn a_rate_below_the_bound_fails() {
    let fr = frames(20, 3.0);
    let v = judge(stats(60), &fr, &poses_of(&fr, [0.0, 0.0, 0.45]), 3.0, false);
    assert_eq!(v.problem.as_deref(), Some("rate"), "{v:?}");
    assert!(v.reason.unwrap_or_default().contains("--min-rate-hz"));
}

/// A regression: a 505 ms dropout exited 0.
#[test]
fn a_dropout_over_the_bound_fails() {
    let mut fr = frames(200, 3.0);
    // 101 frames (505 ms) missing in the middle.
    fr.drain(200..301);
    let v = judge(
        stats(499),
        &fr,
        &poses_of(&fr, [0.0, 0.0, 0.45]),
        3.0,
        false,
    );
    assert_eq!(v.problem.as_deref(), Some("dropout"), "{v:?}");
    let why = v.reason.unwrap_or_default();
    assert!(
        why.contains("510 ms") && why.contains("--max-dropout-ms"),
        "{why}"
    );
}

#[test]
fn nothing_received_fails_with_the_links_own_reason() {
    let mut st = MocapStats::default();
    st.problem_kind = ProblemKind::NoSuchBody.wire();
    st.set_problem_message("no such rigid body \"Nope\"; the server offered [\"Rig\"]");
    let v = judge(st, &[], &[], 2.0, false);
    assert_eq!(v.problem.as_deref(), Some("no_such_body"));
    assert!(v.reason.unwrap_or_default().contains("Rig"));
    let v = judge(MocapStats::default(), &[], &[], 2.0, false);
    assert_eq!(v.problem.as_deref(), Some("no_data"));
    assert!(!v.ok);
}

/// A reconnect in the middle (a second session after 3 s of nothing) does not lower the
/// rate: the rate is over the time frames arrived.
#[test]
fn a_gap_in_the_middle_is_a_dropout_not_a_lower_rate() {
    let mut fr = frames(100, 1.0);
    let later: Vec<CameraFrame> = frames(100, 1.0)
        .into_iter()
        .map(|mut f| {
            f.header.t_meas_ns += 4 * S;
            f.t_frame_ns += 4 * S;
            f
        })
        .collect();
    fr.extend(later);
    let v = judge(
        stats(200),
        &fr,
        &poses_of(&fr, [0.0, 0.0, 0.45]),
        6.0,
        false,
    );
    assert!((v.rate_hz - 100.0).abs() < 1.0, "{}", v.rate_hz);
    assert!((v.streaming_s - 1.98).abs() < 0.02, "{}", v.streaming_s);
    assert_eq!(v.problem.as_deref(), Some("dropout"), "{v:?}");
}

fn judge_on(robot: &taut::robot::Robot, po: &[Pose], fr: &[CameraFrame]) -> Verdict {
    let seen = Seen {
        source: "vrpn:Platform@10.0.0.2",
        seconds: 1.0,
        end_ns: S + S,
        stats: Some(stats(fr.len() as u64)),
        frames: fr,
        poses: po,
        sensor_chosen: false,
        robot: Some(robot),
    };
    verdict(&seen, &limits(), "t.mcap")
}

/// A regression: a stream really in metres read with `--units mm` put the platform
/// (home at z = 0.45 m) at z = 0.45 mm, inside the frame's box, and `taut track` said
/// ok. Now the pose must be one the robot can hold, and the answer names --units.
#[test]
fn a_pose_the_robot_cannot_hold_fails_pointing_at_units() {
    let robot = taut::robot::Robot::lab_default().unwrap_or_else(|e| panic!("{e}"));
    let fr = frames(200, 1.0);
    let home = robot.home_m;
    let v = judge_on(&robot, &poses_of(&fr, [home.x, home.y, home.z]), &fr);
    assert!(v.ok, "home is holdable: {v:?}");
    let shrunk = [home.x * 1e-3, home.y * 1e-3, home.z * 1e-3];
    let v = judge_on(&robot, &poses_of(&fr, shrunk), &fr);
    assert_eq!(v.problem.as_deref(), Some("not_holdable"), "{v:?}");
    let why = v.reason.unwrap_or_default();
    assert!(
        why.contains("--units") && why.contains("workspace"),
        "{why}"
    );
}

/// A regression: the preflight and `taut track` checked the position only; a body
/// streamed with its z axis sideways (a swapped axis) passed.
#[test]
fn a_platform_tilted_past_the_bound_fails_pointing_at_axes() {
    let robot = taut::robot::Robot::lab_default().unwrap_or_else(|e| panic!("{e}"));
    let fr = frames(200, 1.0);
    let home = robot.home_m;
    let h = std::f64::consts::FRAC_1_SQRT_2;
    let mut po = poses_of(&fr, [home.x, home.y, home.z]);
    for p in &mut po {
        p.orientation_xyzw = [h, 0.0, 0.0, h]; // 90° about x
    }
    let v = judge_on(&robot, &po, &fr);
    assert_eq!(v.problem.as_deref(), Some("tilted"), "{v:?}");
    assert!(v.reason.unwrap_or_default().contains("--axes"));
    // A small tilt is a platform at rest.
    let s = (5f64.to_radians() / 2.0).sin();
    for p in &mut po {
        p.orientation_xyzw = [s, 0.0, 0.0, (1.0 - s * s).sqrt()];
    }
    let v = judge_on(&robot, &po, &fr);
    assert!(v.ok, "{v:?}");
}
