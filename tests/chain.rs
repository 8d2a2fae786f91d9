//! The process chain sim → mocap → planner → controller → tension → driveio → sim in
//! lockstep: after Arm the sim advances, every stage carries the tick, the drives are
//! armed and the platform follows the reference.
//!
//! The harness builds the service binaries first if they are missing or stale.

use std::process::{Child, Command};
use std::time::Duration;
use taut::msg::{self, SystemCommand};
use taut::node::{NodeBuilder, Wake};
use taut::topics;

struct Procs(Vec<Child>);
impl Drop for Procs {
    fn drop(&mut self) {
        for c in &mut self.0 {
            taut_tests::signal(c.id(), libc::SIGTERM);
        }
        for c in &mut self.0 {
            let _ = c.wait();
        }
    }
}

fn spawn(prefix: &str, name: &str, extra: &[&str]) -> Result<Child, String> {
    let path = taut_tests::ensure_built()?.join(format!("taut-{name}"));
    Command::new(&path)
        .args(["--lockstep"])
        .args(extra)
        .env("TAUT_PREFIX", prefix)
        .spawn()
        .map_err(|e| {
            format!(
                "cannot start {}: {e} (build the services first)",
                path.display()
            )
        })
}

#[test]
fn lockstep_chain_arms_and_closes_the_loop() -> Result<(), String> {
    let prefix = format!("chain{}", std::process::id());
    let node = NodeBuilder::new("test")
        .prefix(&prefix)
        .create()
        .map_err(|e| e.to_string())?;
    let feedback = node
        .subscriber(&topics::DRIVE_FEEDBACK)
        .map_err(|e| e.to_string())?;
    let truth = node
        .subscriber(&topics::SIM_TRUTH)
        .map_err(|e| e.to_string())?;
    let wrench = node
        .subscriber(&topics::WRENCH_A)
        .map_err(|e| e.to_string())?;
    let system = node
        .publisher(&topics::SYSTEM_COMMAND)
        .map_err(|e| e.to_string())?;
    let mut procs = Procs(Vec::new());
    for (name, extra) in [
        ("driveio", &[][..]),
        ("tension", &[][..]),
        ("controller", &["--law", "smc-ht"][..]),
        ("planner", &["--trajectory", "spiral-sim"][..]),
        ("mocap", &[][..]),
        ("sim", &["--duration", "2.0"][..]),
    ] {
        procs.0.push(spawn(&prefix, name, extra)?);
    }
    // Let every stage come up (the sim sends idle frames at 10 Hz meanwhile).
    std::thread::sleep(Duration::from_secs(2));
    let arm = SystemCommand {
        command: msg::Command::Arm as u32,
        epoch: 1,
        ..Default::default()
    };
    system.publish(arm).map_err(|e| e.to_string())?;
    let ws = node.waitset().map_err(|e| e.to_string())?;
    let mut w = node
        .waiter(&ws, &[&feedback, &truth])
        .map_err(|e| e.to_string())?;
    let (mut armed_fb, mut last_truth) = (None, None);
    let (mut max_err, mut first_tick) = (0.0f64, None::<u64>);
    for _ in 0..200_000 {
        if w.wait(Duration::from_secs(5)).map_err(|e| e.to_string())? == Wake::Shutdown {
            break;
        }
        while let Some(f) = feedback.receive().map_err(|e| e.to_string())? {
            if f.state == msg::DriveState::Armed as u32 {
                armed_fb = Some(f);
            }
        }
        if let Some(c) = wrench.latest().map_err(|e| e.to_string())? {
            let e = c.error_m.iter().map(|x| x * x).sum::<f64>().sqrt();
            max_err = max_err.max(if c.header.tick > 500 + first_tick.unwrap_or(u64::MAX) {
                e
            } else {
                0.0
            });
            first_tick.get_or_insert(c.header.tick);
        }
        if let Some(t) = truth.latest().map_err(|e| e.to_string())? {
            last_truth = Some(t);
        }
        if procs
            .0
            .last_mut()
            .and_then(|c| c.try_wait().ok().flatten())
            .is_some()
        {
            break; // the sim ended after --duration
        }
    }
    let fb = armed_fb.ok_or("drives never reported Armed")?;
    let t = last_truth.ok_or("no truth")?;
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
    // The loop is closed: SMC-HT tracks the spiral within 10 mm once settled.
    assert!(max_err < 0.01, "tracking error {max_err} m");
    Ok(())
}
