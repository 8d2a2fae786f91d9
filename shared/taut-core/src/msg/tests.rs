//! The message contracts' own tests.
use super::*;

#[test]
fn health_name_round_trips_and_truncates() {
    let mut h = Health::default();
    h.set_name("controller");
    assert_eq!(h.name_str(), "controller");
    h.set_name("a-very-long-node-name-that-does-not-fit");
    assert_eq!(h.name_str().len(), NAME_LEN - 1);
}

#[test]
fn enums_decode_only_known_values() {
    assert_eq!(TensionStatus::from_u32(1), Some(TensionStatus::Fallback));
    assert_eq!(TensionStatus::from_u32(99), None);
    assert_eq!(Command::from_u32(3), Some(Command::Shutdown));
    let p = Pose {
        status: 7,
        ..Pose::default()
    };
    assert_eq!(
        p.status(),
        Err(Unknown {
            what: "PoseStatus",
            value: 7
        })
    );
    let c = SystemCommand {
        active_slot: 1,
        ..SystemCommand::default()
    };
    assert_eq!(c.active_slot(), Ok(Slot::B));
    assert_eq!(Slot::B.other(), Slot::A);
    let h = Health {
        slot: NO_SLOT,
        ..Health::default()
    };
    assert_eq!(h.controller_slot(), None);
    assert_eq!(h.latched_fault(), None);
}

#[test]
fn fault_descriptions_say_what_and_how_much() {
    assert_eq!(
        FaultKind::DriveWatchdog.describe(52.4),
        "drive watchdog: no setpoint for 52 ms"
    );
    assert_eq!(FaultKind::decode(3), Ok(FaultKind::HoldTimeout));
}

#[test]
fn request_texts_round_trip_and_refuse_what_does_not_fit() {
    let mut r = LauncherRequest::new(RequestKind::Swap, 7);
    assert_eq!(r.kind(), Ok(RequestKind::Swap));
    assert_eq!(r.slot, NO_SLOT);
    assert_eq!(r.set_text(0, "pid"), Ok(()));
    assert_eq!(r.text(0), "pid");
    assert_eq!(r.text(1), "");
    let long = "x".repeat(REQUEST_TEXT_LEN + 1);
    assert_eq!(
        r.set_text(1, &long),
        Err(TextError::TooLong {
            index: 1,
            len: REQUEST_TEXT_LEN + 1,
            max: REQUEST_TEXT_LEN
        })
    );
    assert_eq!(r.set_text(0, "a\0b"), Err(TextError::Nul { index: 0 }));
    assert_eq!(
        r.set_text(REQUEST_TEXTS, "a"),
        Err(TextError::NoSuchField {
            index: REQUEST_TEXTS
        })
    );
    assert_eq!(r.text(0), "pid", "a refused text leaves the field alone");
    assert_eq!(
        LauncherRequest::default().kind(),
        Err(Unknown {
            what: "RequestKind",
            value: 0
        })
    );
}

#[test]
fn a_goal_carries_its_trajectory_and_refuses_what_does_not_fit() {
    let g = PlannerGoal::new(GoalKind::Go, 3, 900, "triangle");
    assert_eq!(
        g.map(|g| (g.kind(), g.trajectory_text(), g.at_tick)),
        Ok((Ok(GoalKind::Go), "triangle".into(), 900))
    );
    let long = "x".repeat(GOAL_TEXT_LEN + 1);
    assert!(matches!(
        PlannerGoal::new(GoalKind::Go, 1, 1, &long),
        Err(TextError::TooLong { .. })
    ));
    assert_eq!(
        PlannerGoal::new(GoalKind::Go, 1, 1, "a\0b"),
        Err(TextError::Nul { index: 0 })
    );
    assert_eq!(
        PlannerGoal::default().kind(),
        Err(Unknown {
            what: "GoalKind",
            value: 0
        })
    );
}

#[test]
fn response_text_is_cut_at_a_character_boundary() {
    let req = LauncherRequest::new(RequestKind::Stop, 3);
    let long = "é".repeat(RESPONSE_TEXT_LEN);
    let r = LauncherResponse::to(&req, ResponseStatus::Done, &long);
    assert_eq!(
        (r.id, r.kind(), r.status()),
        (3, Ok(RequestKind::Stop), Ok(ResponseStatus::Done))
    );
    assert_eq!(r.text().len(), RESPONSE_TEXT_LEN);
    assert!(r.text().chars().all(|c| c == 'é'));
    assert_eq!(r.fault(), Ok(FaultKind::None));
}

#[test]
fn layouts_are_padding_free_multiples_of_eight() {
    // repr(C) with explicit padding: every type is a multiple of 8 bytes, so the
    // layout is the same on every target we build for.
    assert_eq!(core::mem::size_of::<Header>(), 32);
    assert_eq!(core::mem::size_of::<CameraFrame>() % 8, 0);
    assert_eq!(core::mem::size_of::<Pose>() % 8, 0);
    assert_eq!(core::mem::size_of::<CameraServer>() % 8, 0);
    assert_eq!(core::mem::size_of::<MocapStats>() % 8, 0);
    assert_eq!(core::mem::size_of::<WrenchCommand>() % 8, 0);
    assert_eq!(core::mem::size_of::<Health>() % 8, 0);
    assert_eq!(core::mem::size_of::<DriveFeedback>() % 8, 0);
    assert_eq!(core::mem::size_of::<LauncherRequest>() % 8, 0);
    assert_eq!(core::mem::size_of::<LauncherResponse>() % 8, 0);
    assert_eq!(core::mem::size_of::<PlannerGoal>() % 8, 0);
}

/// Contract: an `fk-divergence` fault's one number carries both the divergence and the
/// threshold, to 0.01 mm, and its text names both. A regression: a fault line that
/// says a divergence without the threshold it exceeded, or a packing that loses one.
#[test]
fn an_fk_divergence_fault_names_the_divergence_and_the_threshold() {
    let f = FkDivergenceFault {
        divergence_mm: 7.318,
        threshold_mm: 5.0,
    };
    let back = FkDivergenceFault::from_value(f.value());
    assert_eq!(
        back,
        Some(FkDivergenceFault {
            divergence_mm: 7.32,
            threshold_mm: 5.0
        })
    );
    let text = FaultKind::FkDivergence.describe(f.value());
    assert!(text.contains("7.32 mm apart"), "{text}");
    assert!(text.contains("threshold of 5.00 mm"), "{text}");
    assert_eq!(FaultKind::decode(11), Ok(FaultKind::FkDivergence));
    let huge = FkDivergenceFault {
        divergence_mm: 1e9,
        threshold_mm: 1000.0,
    };
    let back = FkDivergenceFault::from_value(huge.value()).map(|f| f.threshold_mm);
    assert_eq!(
        back,
        Some(1000.0),
        "a huge divergence must not spill into the threshold"
    );
}
