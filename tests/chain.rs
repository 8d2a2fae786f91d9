//! The process chain sim → mocap → planner → controller → tension → driveio → sim in
//! lockstep, started service by service without the launcher: after Arm the sim
//! advances, every stage carries the tick, the drives are armed and the platform
//! follows the reference.

use std::time::Duration;
use taut::msg::{self, DriveState, SystemCommand};
use taut::node::{NodeBuilder, Wake};
use taut::topics;
use taut_tests::{unique_prefix, ProcessSet};

/// Guarantee: six services started by hand on one prefix close the loop in lockstep:
/// after one Arm on `system/command` the drives report Armed, the sim steps ~2000 ticks
/// in its 2 s, and SMC-HT tracks the spiral within 10 mm once settled (0.5 s). A
/// regression looks like: a service that needs the launcher to work, a chain that never
/// arms, or a loop that does not close.
#[test]
fn lockstep_chain_arms_and_closes_the_loop() {
    let prefix = unique_prefix("chain");
    let node = NodeBuilder::new("test").prefix(&prefix).create().unwrap();
    let feedback = node.subscriber(&topics::DRIVE_FEEDBACK).unwrap();
    let truth = node.subscriber(&topics::SIM_TRUTH).unwrap();
    let wrench = node.subscriber(&topics::WRENCH_A).unwrap();
    let system = node.publisher(&topics::SYSTEM_COMMAND).unwrap();
    let mut set = ProcessSet::new(&prefix);
    for (name, extra) in [
        ("driveio", &[][..]),
        ("tension", &[][..]),
        ("controller", &["--law", "smc-ht"][..]),
        ("planner", &["--trajectory", "spiral-sim"][..]),
        ("mocap", &[][..]),
        ("sim", &["--duration", "2.0"][..]),
    ] {
        let args: Vec<&str> = ["--lockstep"]
            .into_iter()
            .chain(extra.iter().copied())
            .collect();
        set.start(name, &args).unwrap();
    }
    // Let every stage come up (the sim sends idle frames at 10 Hz meanwhile).
    std::thread::sleep(Duration::from_secs(2));
    let arm = SystemCommand {
        command: msg::Command::Arm.wire(),
        epoch: 1,
        ..Default::default()
    };
    system.publish(arm).unwrap();
    let ws = node.waitset().unwrap();
    let mut w = node.waiter(&ws, &[&feedback, &truth]).unwrap();
    let (mut armed_fb, mut last_truth) = (None, None);
    let (mut max_err, mut first_tick) = (0.0f64, None::<u64>);
    for _ in 0..200_000 {
        if w.wait(Duration::from_secs(5)).unwrap() == Wake::Shutdown {
            break;
        }
        while let Some(f) = feedback.receive().unwrap() {
            if f.state() == Ok(DriveState::Armed) {
                armed_fb = Some(f);
            }
        }
        if let Some(c) = wrench.latest().unwrap() {
            let e = c.error_m.iter().map(|x| x * x).sum::<f64>().sqrt();
            let settled = c.header.tick > 500 + first_tick.unwrap_or(u64::MAX);
            max_err = max_err.max(if settled { e } else { 0.0 });
            first_tick.get_or_insert(c.header.tick);
        }
        if let Some(t) = truth.latest().unwrap() {
            last_truth = Some(t);
        }
        if set.exited("sim") {
            break; // the sim ended after --duration
        }
    }
    let fb = armed_fb.expect("drives never reported Armed");
    let t = last_truth.expect("no truth");
    eprintln!("max tracking error after 0.5 s: {max_err:.5} m");
    eprintln!(
        "last truth {:?} tick {}, feedback tick {} clamped {} misses {}",
        t.position_m, t.header.tick, fb.header.tick, fb.clamped_total, fb.deadline_misses
    );
    // 2 s of simulated time at 1 kHz after Arm: the sim stepped ~2000 ticks.
    assert!(
        t.header.tick > 1500,
        "sim only reached tick {}",
        t.header.tick
    );
    assert!(max_err < 0.01, "tracking error {max_err} m");
}
