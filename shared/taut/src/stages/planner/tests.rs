//! The planner stage's unit tests: phases, goals, re-arms.

use super::*;
use taut_core::msg::Slot;
use taut_domain::robot::Robot;
use taut_runtime::stage::testing::Harness;

fn planner() -> Result<Harness<PlannerStage>, StageError> {
    let robot = Robot::lab_default().map_err(|e| StageError::Failed(e.to_string()))?;
    let traj =
        Trajectory::preset("spiral-sim", &robot).map_err(|e| StageError::Failed(e.to_string()))?;
    Harness::new(PlannerStage::new(traj, robot, 0.001))
}

/// A pose of tick `k` at the lab robot's home (where the trajectories start).
fn pose(k: u64, status: PoseStatus) -> Pose {
    let mut p = Pose {
        status: status.wire(),
        position_m: [0.0, 0.0, 0.45],
        ..Pose::default()
    };
    p.header.tick = k;
    p
}

fn run(
    h: &mut Harness<PlannerStage>,
    ticks: std::ops::Range<u64>,
) -> Result<Vec<Reference>, StageError> {
    let mut out = Vec::new();
    for k in ticks {
        out.extend(h.step(PlannerIn::Pose(pose(k, PoseStatus::Valid)), k, 0)?);
    }
    Ok(out)
}

#[test]
fn references_run_one_tick_ahead_and_the_arm_tick_is_the_first_running_one(
) -> Result<(), StageError> {
    let mut h = planner()?;
    h.command(Command::Arm, Slot::A, 5);
    let out = run(&mut h, 0..8)?;
    let ticks: Vec<u64> = out.iter().map(|r| r.header.tick).collect();
    assert_eq!(ticks, (0..=8).collect::<Vec<_>>());
    let phases: Vec<_> = out.iter().filter_map(|r| r.phase().ok()).collect();
    assert_eq!(phases[4], PlanPhase::Waiting);
    assert_eq!(phases[5], PlanPhase::Running);
    assert_eq!(out[5].t_traj_s, 0.0);
    assert!((out[8].t_traj_s - 0.003).abs() < 1e-12);
    Ok(())
}

#[test]
fn stop_is_a_controlled_stop_without_a_velocity_step() -> Result<(), StageError> {
    let mut h = planner()?;
    h.command(Command::Arm, Slot::A, 1);
    run(&mut h, 0..3000)?;
    h.command(Command::Stop, Slot::A, 0);
    let out = run(&mut h, 3000..3400)?;
    let speeds: Vec<f64> = out
        .iter()
        .map(|r| nalgebra::Vector3::from(r.velocity_mps).norm())
        .collect();
    assert!(speeds[0] > 0.05, "moving when stopped: {}", speeds[0]);
    for w in speeds.windows(2) {
        assert!((w[1] - w[0]).abs() < 0.01, "velocity step {w:?}");
    }
    assert_eq!(speeds.last().copied(), Some(0.0));
    assert_eq!(
        out.last().and_then(|r| r.phase().ok()),
        Some(PlanPhase::Stopped)
    );
    Ok(())
}

#[test]
fn lost_tracking_stops_and_a_rearm_does_not_restart_the_path() -> Result<(), StageError> {
    let mut h = planner()?;
    h.command(Command::Arm, Slot::A, 1);
    run(&mut h, 0..1000)?;
    let out = h.step(PlannerIn::Pose(pose(1000, PoseStatus::Lost)), 1000, 0)?;
    assert_eq!(out[0].phase(), Ok(PlanPhase::Stopped));
    h.command(Command::Arm, Slot::A, 1500);
    let out = run(&mut h, 1001..2000)?;
    assert!(out.iter().all(|r| r.phase() == Ok(PlanPhase::Stopped)));
    Ok(())
}

#[test]
fn a_planner_restarted_into_an_armed_run_holds_where_the_platform_is() -> Result<(), StageError> {
    let mut h = planner()?;
    h.history(Command::Arm, Slot::A);
    let mut p = pose(500, PoseStatus::Valid);
    p.position_m = [0.01, 0.02, 0.03];
    let out = h.step(PlannerIn::Pose(p), 500, 0)?;
    assert!(out.iter().all(|r| r.position_m == [0.01, 0.02, 0.03]
        && r.velocity_mps == [0.0; 3]
        && r.phase() == Ok(PlanPhase::Stopped)));
    Ok(())
}

#[test]
fn a_relayed_fault_stops_the_trajectory() -> Result<(), StageError> {
    let mut h = planner()?;
    h.command(Command::Arm, Slot::A, 1);
    run(&mut h, 0..100)?;
    h.command(Command::Fault, Slot::A, 0);
    let out = run(&mut h, 100..101)?;
    assert_eq!(out[0].phase(), Ok(PlanPhase::Stopped));
    Ok(())
}

#[test]
fn a_platform_away_from_the_start_at_the_arm_is_approached_without_a_step() -> Result<(), StageError>
{
    let mut h = planner()?;
    let start: nalgebra::Vector3<f64> = h.stage.traj.sample(0.0).position;
    let away = start + nalgebra::Vector3::new(0.05, 0.0, 0.0);
    let mut p = pose(0, PoseStatus::Valid);
    p.position_m = away.into();
    h.step(PlannerIn::Pose(p), 0, 0)?;
    h.command(Command::Arm, Slot::A, 2);
    let mut out = Vec::new();
    for k in 1..4000 {
        let mut p = pose(k, PoseStatus::Valid);
        p.position_m = away.into();
        out.extend(h.step(PlannerIn::Pose(p), k, 0)?);
    }
    let ta = h.stage.traj.approach_s();
    let running: Vec<&Reference> = out
        .iter()
        .filter(|r| r.phase() == Ok(PlanPhase::Running) && r.t_traj_s <= ta)
        .collect();
    let first = running
        .first()
        .map(|r| nalgebra::Vector3::from(r.position_m));
    assert!(first.is_some_and(|f| (f - away).norm() < 1e-9), "{first:?}");
    for w in running.windows(2) {
        let d = (nalgebra::Vector3::from(w[1].position_m)
            - nalgebra::Vector3::from(w[0].position_m))
        .norm();
        assert!(
            d <= taut_domain::trajectory::APPROACH_SPEED_MPS * 0.001 + 1e-12,
            "step {d}"
        );
    }
    assert!(ta > 2.0 && running.len() > 2000, "approach of {ta} s");
    Ok(())
}

#[test]
fn a_platform_at_the_start_keeps_the_planned_trajectory() -> Result<(), StageError> {
    let mut h = planner()?;
    let before = h.stage.traj.clone();
    let mut p = pose(0, PoseStatus::Valid);
    p.position_m = (before.sample(0.0).position + nalgebra::Vector3::new(0.001, 0.0, 0.0)).into();
    h.step(PlannerIn::Pose(p), 0, 0)?;
    h.command(Command::Arm, Slot::A, 2);
    run(&mut h, 1..10)?;
    assert_eq!(h.stage.traj, before);
    Ok(())
}

fn goal(
    h: &mut Harness<PlannerStage>,
    kind: GoalKind,
    epoch: u64,
    at: u64,
    t: &str,
) -> Result<(), StageError> {
    let g = PlannerGoal::new(kind, epoch, at, t).map_err(|e| StageError::Failed(e.to_string()))?;
    let out = h.step(PlannerIn::Goal(g), 0, 0)?;
    assert!(out.is_empty(), "a goal publishes nothing by itself");
    Ok(())
}

fn hold_planner() -> Result<Harness<PlannerStage>, StageError> {
    let robot = Robot::lab_default().map_err(|e| StageError::Failed(e.to_string()))?;
    let traj = Trajectory::preset("hold", &robot).map_err(|e| StageError::Failed(e.to_string()))?;
    Harness::new(PlannerStage::new(traj, robot, 0.001))
}

fn speed(r: &Reference) -> f64 {
    nalgebra::Vector3::from(r.velocity_mps).norm()
}

#[test]
fn a_go_starts_its_trajectory_at_its_tick_without_a_step() -> Result<(), StageError> {
    let mut h = hold_planner()?;
    h.command(Command::Arm, Slot::A, 1);
    let before = run(&mut h, 0..100)?;
    assert!(before.iter().all(|r| speed(r) == 0.0), "the hold moved");
    goal(&mut h, GoalKind::Go, 1, 200, "triangle")?;
    let out = run(&mut h, 100..3000)?;
    let at = |k: u64| out.iter().find(|r| r.header.tick == k);
    assert_eq!(at(199).map(speed), Some(0.0));
    let first = at(200).ok_or_else(|| StageError::Failed("no tick 200".into()))?;
    assert_eq!(
        (first.phase(), first.t_traj_s),
        (Ok(PlanPhase::Running), 0.0)
    );
    assert_eq!(h.stage.trajectory().name(), "triangle");
    assert!(
        out.iter().any(|r| speed(r) > 0.005),
        "the triangle never moved"
    );
    for w in out.windows(2) {
        let d = (nalgebra::Vector3::from(w[1].position_m)
            - nalgebra::Vector3::from(w[0].position_m))
        .norm();
        assert!(d < 1e-4, "step of {d} m at tick {}", w[1].header.tick);
    }
    Ok(())
}

#[test]
fn a_hold_goal_stops_in_a_controlled_way_and_a_go_while_moving_is_ignored() -> Result<(), StageError>
{
    let mut h = planner()?;
    h.command(Command::Arm, Slot::A, 1);
    run(&mut h, 0..2000)?;
    goal(&mut h, GoalKind::Go, 1, 2100, "triangle")?;
    goal(&mut h, GoalKind::Hold, 2, 2500, "")?;
    goal(&mut h, GoalKind::Hold, 2, 2600, "")?; // re-sent epoch: ignored
    let out = run(&mut h, 2000..3500)?;
    assert_eq!(
        h.stage.trajectory().name(),
        "spiral-sim",
        "a go while moving took effect"
    );
    let stopped: Vec<&Reference> = out.iter().filter(|r| r.header.tick >= 2500).collect();
    assert!(stopped.iter().all(|r| r.phase() == Ok(PlanPhase::Stopped)));
    assert!(speed(stopped[0]) > 0.01 && stopped.last().map(|r| speed(r)) == Some(0.0));
    for w in out.windows(2) {
        assert!(
            (speed(&w[1]) - speed(&w[0])).abs() < 0.01,
            "velocity step at {}",
            w[1].header.tick
        );
    }
    Ok(())
}

#[test]
fn after_lost_tracking_and_a_rearm_only_a_go_moves_and_go_hold_holds_where_it_rests(
) -> Result<(), StageError> {
    let mut h = planner()?;
    h.command(Command::Arm, Slot::A, 1);
    run(&mut h, 0..1000)?;
    h.step(PlannerIn::Pose(pose(1000, PoseStatus::Lost)), 1000, 0)?;
    run(&mut h, 1001..1500)?;
    h.command(Command::Arm, Slot::A, 1600);
    let rearmed = run(&mut h, 1500..2000)?;
    let rest = rearmed.last().map(|r| r.position_m);
    assert!(rearmed
        .iter()
        .skip(400)
        .all(|r| speed(r) == 0.0 && Some(r.position_m) == rest));
    // The platform rests where the reference does.
    let at = rest.ok_or(StageError::Failed("no reference".into()))?;
    goal(&mut h, GoalKind::Go, 1, 2100, "hold")?;
    let mut held = Vec::new();
    for k in 2000..2500 {
        let mut p = pose(k, PoseStatus::Valid);
        p.position_m = at;
        held.extend(h.step(PlannerIn::Pose(p), k, 0)?);
    }
    assert!(held
        .iter()
        .all(|r| speed(r) == 0.0 && Some(r.position_m) == rest));
    assert_eq!(
        held.last().and_then(|r| r.phase().ok()),
        Some(PlanPhase::Running)
    );
    Ok(())
}

#[test]
fn a_goal_before_the_arm_is_ignored_and_a_bad_trajectory_latches_and_holds(
) -> Result<(), StageError> {
    let mut h = hold_planner()?;
    goal(&mut h, GoalKind::Go, 1, 10, "triangle")?;
    let out = run(&mut h, 0..50)?;
    assert!(out.iter().all(|r| r.phase() == Ok(PlanPhase::Waiting)));
    h.command(Command::Arm, Slot::A, 60);
    goal(&mut h, GoalKind::Go, 2, 100, "no-such-trajectory")?;
    let out = run(&mut h, 50..300)?;
    assert!(out.iter().all(|r| speed(r) == 0.0));
    assert_eq!(
        out.last().and_then(|r| r.phase().ok()),
        Some(PlanPhase::Stopped)
    );
    assert_eq!(h.cx.fault().map(|f| f.kind), Some(FaultKind::StageError));
    h.command(Command::Arm, Slot::A, 400);
    run(&mut h, 300..500)?;
    assert_eq!(
        h.cx.fault(),
        None,
        "the re-arm did not clear the planner's fault"
    );
    Ok(())
}

#[test]
fn a_rearm_holds_where_a_sagged_platform_is_without_pulling_it_back() -> Result<(), StageError> {
    let mut h = hold_planner()?;
    h.command(Command::Arm, Slot::A, 1);
    run(&mut h, 0..100)?;
    h.command(Command::Fault, Slot::A, 0);
    run(&mut h, 100..200)?;
    let mut sagged = pose(200, PoseStatus::Lost);
    sagged.position_m = [0.0, 0.0, 0.43];
    h.command(Command::Arm, Slot::A, 205);
    let mut out = Vec::new();
    for k in 200..300 {
        sagged.header.tick = k;
        out.extend(h.step(PlannerIn::Pose(sagged), k, 0)?);
    }
    let at = |k: u64| {
        out.iter()
            .find(|r| r.header.tick == k)
            .map(|r| r.position_m)
    };
    assert_eq!(at(204), Some([0.0, 0.0, 0.45]));
    assert_eq!(at(205), Some([0.0, 0.0, 0.43]));
    assert!(out
        .iter()
        .all(|r| speed(r) == 0.0 && r.phase() == Ok(PlanPhase::Stopped)));
    Ok(())
}

#[test]
fn a_go_is_planned_from_a_sagged_platform_with_its_approach_for_the_answer_too(
) -> Result<(), StageError> {
    // Contract: `plan_go` (the planner's go and the launcher's answer) plans from the
    // last pose when the platform is away from the resting reference. A regression:
    // the launcher planned from the reference alone and answered "200.0 s (0.0 s of
    // approach)" while the planner ran 202 s with a 2.0 s approach.
    let robot = Robot::lab_default().map_err(|e| StageError::Failed(e.to_string()))?;
    let rest = robot.home_m;
    let level = UnitQuaternion::identity();
    let sagged = rest - Vector3::new(0.0, 0.0, 0.010);
    let near = rest - Vector3::new(0.0, 0.0, 0.001);
    let at = |p: Option<Vector3<f64>>| {
        let pose = p.map(|p| (p, level));
        plan_go(
            &robot,
            "spiral-exp",
            (rest, level),
            pose,
            1e-3,
            &Default::default(),
        )
        .map(|t| t.approach_s())
    };
    assert_eq!(at(None), Ok(0.0));
    assert_eq!(at(Some(near)), Ok(0.0));
    let approach = at(Some(sagged)).map_err(StageError::Failed)?;
    assert!(approach > 0.5, "{approach}");
    let t = plan_go(
        &robot,
        "spiral-exp",
        (rest, level),
        Some((sagged, level)),
        1e-3,
        &Default::default(),
    )
    .map_err(StageError::Failed)?;
    assert!(
        (t.duration_s() - (200.0 + approach)).abs() < 1e-9,
        "{}",
        t.duration_s()
    );
    Ok(())
}

/// Contract: on a 3-DOF robot (its laws leave the rotation open) a platform that sagged
/// and tilted under the open-loop hold is re-armed and held where it is, and `go hold`
/// then holds there: no fault, every reference at the identity orientation, at rest.
/// A regression: the reference adopted the measured tilt, so the hold was a turning
/// path the 3-DOF check refuses, and `go hold` latched a stage error.
#[test]
fn on_a_3_dof_robot_a_tilted_platform_is_held_and_go_hold_holds_without_a_fault(
) -> Result<(), StageError> {
    let mut h = hold_planner()?;
    assert_eq!(h.stage.robot.control_dof, 3);
    h.command(Command::Arm, Slot::A, 1);
    run(&mut h, 0..100)?;
    h.command(Command::Fault, Slot::A, 0);
    run(&mut h, 100..200)?;
    let tilt = UnitQuaternion::from_euler_angles(0.02, -0.015, 0.0);
    let mut tilted = pose(200, PoseStatus::Valid);
    tilted.position_m = [0.0, 0.0, 0.43];
    tilted.orientation_xyzw = to_xyzw(&tilt);
    h.command(Command::Arm, Slot::A, 205);
    goal(&mut h, GoalKind::Go, 1, 400, "hold")?;
    let mut out = Vec::new();
    for k in 200..800 {
        tilted.header.tick = k;
        out.extend(h.step(PlannerIn::Pose(tilted), k, 0)?);
    }
    assert_eq!(h.cx.fault(), None, "go hold latched a fault");
    let last = out
        .last()
        .ok_or(StageError::Failed("no reference".into()))?;
    assert_eq!(last.phase(), Ok(PlanPhase::Running));
    assert!(out
        .iter()
        .filter(|r| r.header.tick >= 205)
        .all(|r| speed(r) == 0.0
            && r.position_m == [0.0, 0.0, 0.43]
            && r.orientation_xyzw == [0.0, 0.0, 0.0, 1.0]));
    Ok(())
}
