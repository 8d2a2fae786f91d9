//! The ADS drive backend as a user runs it: `taut drives probe` (the real binary
//! against the project's fake ADS server, started in this test process, on the
//! loopback), and `taut up --drives ads:...`: the whole process set with driveio
//! talking ADS to the simulator serving its drives (`taut-sim --drives`), real time.

use serde_json::Value;
use taut::drive::ads_server::{AdsServer, Fault};
use taut::drive::plc_type::{Elem, PlcType};
use taut::drive::symbols::{Role, SymbolMap};
use taut::msg::{Command, DriveLinkKind, DriveState};
use taut::realtime::{permitted, Policy};
use taut::topics;
use taut_tests::{
    free_port, launch_file, run_taut, run_to_end, thread_policies, Ended, Scratch, TautRun,
};

/// A fake PLC with the default symbols for the lab robot's 6 cables.
fn fake_plc() -> AdsServer {
    let s = AdsServer::loopback(&[]).unwrap_or_else(|e| panic!("fake PLC: {e}"));
    let m = SymbolMap::default();
    for r in Role::ALL {
        s.set_type(m.name(r), m.expected(r, 6));
    }
    s.set_f64s("GVL_Taut.tension_n", &[5.0, 6.0, 7.0, 8.0, 9.0, 10.5]);
    s.set_f64s("GVL_Taut.cable_length_m", &[1.0; 6]);
    s.set_u32("GVL_Taut.plc_heartbeat", 1234);
    s
}

fn probe(spec: &str, extra: &[&str], scratch: &Scratch) -> TautRun {
    let mut args: Vec<String> = vec!["drives".into(), "probe".into(), spec.into()];
    args.extend(extra.iter().map(|s| s.to_string()));
    run_taut(&args, &scratch.dir).unwrap_or_else(|e| panic!("{e}"))
}

fn json(r: &TautRun) -> Value {
    r.json().unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn probe_reports_every_symbol_the_feedback_and_the_round_trip_and_writes_nothing() {
    let scratch = Scratch::new("drives-probe-ok").unwrap_or_else(|e| panic!("{e}"));
    let plc = fake_plc();
    let r = probe(&plc.spec(), &["--json"], &scratch);
    assert!(r.status.success(), "{r}");
    let v = json(&r);
    assert_eq!(v["ok"], Value::Bool(true), "{r}");
    let syms = v["symbols"].as_object().cloned().unwrap_or_default();
    assert_eq!(syms.len(), 8, "{r}");
    let sp = &syms["GVL_Taut.setpoint_n"];
    assert_eq!(sp["type"], "ARRAY [1..6] OF LREAL");
    assert_eq!(sp["size"], 48);
    assert_eq!(sp["ok"], true);
    assert_eq!(sp["reason"], Value::Null);
    assert_eq!(v["tension_n"][5], 10.5);
    assert_eq!(v["cable_length_m"][0], 1.0);
    assert_eq!(v["plc_heartbeat"], 1234);
    // Every read answered; one over the 10 ms timeout (a stall of a loaded machine) is
    // counted late, not in time.
    let (reads, late) = (v["reads"].as_u64(), v["late"].as_u64());
    assert_eq!(reads.zip(late).map(|(a, b)| a + b), Some(1000), "{r}");
    let p50 = v["rtt_us"]["p50"].as_f64().unwrap_or(-1.0);
    let p99 = v["rtt_us"]["p99"].as_f64().unwrap_or(-1.0);
    assert!(p50 > 0.0 && p99 >= p50, "{r}");
    println!("probe round trip on the loopback: p50 {p50:.1} µs, p99 {p99:.1} µs");
    let st = plc.stats();
    assert_eq!(st.var_writes, 0, "the probe writes no PLC variable");
    assert_eq!(st.sum_writes, 0);
    assert_eq!(st.sum_reads, 1000);
    // The table says the same.
    let r = probe(&plc.spec(), &["--reads", "10"], &scratch);
    assert!(r.status.success(), "{r}");
    assert!(r.stdout.contains("GVL_Taut.enable"), "{r}");
    assert!(r.stdout.contains("round trip µs"), "{r}");
    assert_eq!(plc.stats().var_writes, 0);
}

#[test]
fn probe_fails_naming_a_mistyped_symbol_with_both_types() {
    let scratch = Scratch::new("drives-probe-type").unwrap_or_else(|e| panic!("{e}"));
    let plc = fake_plc();
    plc.set_type(
        "GVL_Taut.cable_length_m",
        PlcType::array_1_based(6, Elem::Real),
    );
    let r = probe(&plc.spec(), &["--json"], &scratch);
    assert!(!r.status.success(), "{r}");
    let v = json(&r);
    assert_eq!(v["ok"], false);
    let c = &v["symbols"]["GVL_Taut.cable_length_m"];
    assert_eq!(c["ok"], false);
    assert_eq!(c["type"], "ARRAY [1..6] OF REAL");
    let why = c["reason"].as_str().unwrap_or_default();
    assert!(why.contains("expected ARRAY [1..6] OF LREAL"), "{why}");
    assert!(r.stderr.contains("GVL_Taut.cable_length_m"), "{r}");
    assert_eq!(plc.stats().var_writes, 0);
}

#[test]
fn probe_fails_with_the_reason_when_unreachable_without_route_or_not_running() {
    let scratch = Scratch::new("drives-probe-fail").unwrap_or_else(|e| panic!("{e}"));
    let gone = fake_plc().spec();
    let r = probe(&gone, &[], &scratch);
    assert!(!r.status.success(), "{r}");
    assert!(r.stderr.contains("unreachable"), "{r}");
    let plc = fake_plc();
    plc.inject(Fault::RefuseRoute);
    let r = probe(&plc.spec(), &[], &scratch);
    assert!(!r.status.success() && r.stderr.contains("no route"), "{r}");
    let plc = fake_plc();
    plc.set_state(taut::drive::ams::AdsState::Config);
    let r = probe(&plc.spec(), &["--json"], &scratch);
    assert!(!r.status.success() && r.stderr.contains("not RUN"), "{r}");
    assert_eq!(json(&r)["plc_state"], "Config");
    let r = probe("ads:127.0.0.1/1.2.3:851", &[], &scratch);
    assert!(
        !r.status.success() && r.stderr.contains("six numbers"),
        "{r}"
    );
}

/// A drive spec for the simulator serving ADS on a free loopback port.
fn sim_ads_spec() -> String {
    let port = free_port().unwrap_or_else(|e| panic!("{e}"));
    format!("ads:127.0.0.1:{port}/5.80.201.232.1.1:851")
}

/// The shipped launch file with the symbol map [`TEST_MAP`] for the sim and driveio, and
/// `extra` arguments for the sim.
///
/// The map keeps the default names but gives each cyclic call 200 ms (not 10) before
/// its answer is late, and the PLC heartbeat 1 s: these tests run real processes on a
/// loaded shared machine and test what happens around the link, not its jitter (the
/// README's run with the default map is the jitter's test; late answers latching a
/// fault is tested with a 500 ms stall, [`STALL_MAP`], and in the unit tests).
fn ads_launch(dir: &Scratch, extra: &str) -> String {
    ads_launch_with(dir, TEST_MAP, extra)
}

/// [`ads_launch`] with the symbol map `map_text`.
fn ads_launch_with(dir: &Scratch, map_text: &str, extra: &str) -> String {
    let map = dir.path("symbols.toml");
    std::fs::write(&map, map_text).unwrap_or_else(|e| panic!("{e}"));
    let map = map.display().to_string();
    let common = "\"--robot\", \"{robot}\", \"--rate\", \"{rate}\", \"{lockstep}\"";
    let drives = format!("\"--drives\", \"{{drives}}\", \"--drives-map\", \"{map}\"");
    let sim = format!("[{common}, \"--world\", \"{{world}}\", {drives}{extra}]");
    let driveio = format!("[{common}, {drives}]");
    launch_file(
        &dir.dir,
        &[("sim", "args", &sim), ("driveio", "args", &driveio)],
        "",
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

/// The symbol map of these tests (see [`ads_launch`]).
const TEST_MAP: &str = "[link]\ntimeout_ms = 200\nlate_for_ms = 2000\noverrun_us = 1000\n\
                        plc_heartbeat_timeout_ms = 1000\n";

/// The map of the stall test: the default link timing (a cyclic answer is late after
/// 10 ms, 5 in a row are a fault, within driveio's 50 ms watchdog; the sim's 500 ms
/// stall makes far more), the PLC heartbeat 1 s as in [`TEST_MAP`].
const STALL_MAP: &str = "[link]\nplc_heartbeat_timeout_ms = 1000\n";

/// The sim's output file of a run.
fn sim_output(end: &Ended) -> String {
    let log = end.log_path.with_extension("sim.log");
    std::fs::read_to_string(&log).unwrap_or_else(|e| panic!("{}: {e}", log.display()))
}

/// What the sim's ADS server says taut left `enable` at: (value at the end, the tick
/// it first fell from TRUE to FALSE).
fn enable_at_end(sim: &str) -> (Option<bool>, Option<u64>) {
    let Some(line) = sim.lines().find(|l| l.contains("ADS enable at the end")) else {
        return (None, None);
    };
    let value = line
        .contains("at the end: FALSE")
        .then_some(false)
        .or(line.contains("at the end: TRUE").then_some(true));
    let fell = line
        .split("first fell to FALSE: at tick ")
        .nth(1)
        .and_then(|t| t.trim_end_matches(')').trim().parse().ok());
    (value, fell)
}

/// Guarantee: `taut up --drives ads:...` runs the whole set in real time with driveio
/// talking ADS to the simulator: it completes (exit 0), every tick driveio handled
/// (every drive command before the stop) has a `drive/feedback` from the ADS backend
/// with both round trips measured (one sum-read, one sum-write), the sim's drives moved
/// the platform (it tracks: RMSE finite and bounded by the robot's workspace), and the
/// sim's server saw `enable` TRUE while armed and FALSE at the end. Figures printed:
/// the ADS round trips p50/p99 per tick (read, write) from the log.
#[test]
fn a_real_time_run_over_ads_against_the_sim_completes_with_every_tick_over_the_link() {
    let dir = Scratch::new("ads-rt-launch").unwrap_or_else(|e| panic!("{e}"));
    let launch = ads_launch(&dir, "");
    let spec = sim_ads_spec();
    let (mut threads, mut driveio_threads) = (Vec::new(), Vec::new());
    let end = run_to_end(
        "ads-rt",
        &[&launch, "--drives", &spec, "--duration", "3"],
        |live| {
            let sim = live.obs.armed_pid("sim")?;
            threads = thread_policies(u64::from(sim))?;
            let driveio = live.obs.armed_pid("driveio")?;
            driveio_threads = thread_policies(u64::from(driveio))?;
            Ok(())
        },
    )
    .unwrap_or_else(|e| panic!("{e}"));
    end.succeeded().unwrap_or_else(|e| panic!("{e}"));
    // The sim's ADS server and PLC task stand in for the PLC: the control path waits on
    // them every tick, so they run at its policy (SCHED_FIFO 50 where permitted), as
    // the sim's loop does; else every time-shared task of the machine delays driveio.
    let want = match permitted(Policy::Fifo(50)) {
        Ok(()) => (libc::SCHED_FIFO, 50),
        Err(_) => (libc::SCHED_OTHER, 0),
    };
    for name in ["taut-sim", "ads-accept", "ads-conn", "sim-plc"] {
        let seen: Vec<_> = threads.iter().filter(|t| t.0 == name).collect();
        assert!(!seen.is_empty(), "no sim thread `{name}`: {threads:?}");
        for t in seen {
            assert_eq!((t.1, t.2), want, "sim thread `{name}`: {threads:?}");
        }
    }
    // driveio waits for every answer on its loop's own thread (taut's ADS client has
    // no reader thread): every driveio thread runs at the loop's policy.
    assert!(!driveio_threads.is_empty(), "{driveio_threads:?}");
    for t in &driveio_threads {
        assert_eq!((t.1, t.2), want, "driveio thread: {driveio_threads:?}");
    }
    let log = end.log().unwrap_or_else(|e| panic!("{e}"));
    let fb = log.samples(&topics::DRIVE_FEEDBACK);
    assert!(fb.len() >= 1000, "only {} drive/feedback samples", fb.len());
    let by_tick = log.first_per_tick(&topics::DRIVE_FEEDBACK);
    let mut reads = Vec::new();
    let mut writes = Vec::new();
    let commands = log.samples(&topics::DRIVE_COMMAND);
    let armed: Vec<u64> = commands
        .iter()
        .filter(|c| c.sample.state() == Ok(DriveState::Armed))
        .map(|c| c.sample.header.tick)
        .collect();
    assert!(
        armed.len() >= 1000,
        "only {} armed drive commands",
        armed.len()
    );
    // A tick whose sum-read was late has no feedback, one whose sum-write was late no
    // write round trip; each late call is counted as an overrun.
    let mut unmeasured = 0u64;
    for k in &armed {
        let Some(f) = by_tick.get(k) else {
            unmeasured += 1;
            continue;
        };
        assert_eq!(f.link(), Ok(DriveLinkKind::Ads), "tick {k}");
        if f.read_rtt_us > 0.0 && f.write_rtt_us > 0.0 {
            reads.push(f.read_rtt_us);
            writes.push(f.write_rtt_us);
        } else {
            unmeasured += 1;
        }
    }
    let overruns = fb.last().map_or(0, |f| f.sample.link_overruns);
    assert!(
        unmeasured <= overruns,
        "{unmeasured} armed ticks without both round trips, only {overruns} overruns counted"
    );
    let rmse = taut_tests::axes(&end.json["rmse_mm"]).unwrap_or_else(|| panic!("{}", end.run));
    assert!(
        rmse.iter().all(|e| e.is_finite() && *e < 50.0),
        "rmse {rmse:?}"
    );
    let (value, fell) = enable_at_end(&sim_output(&end));
    assert_eq!(
        value,
        Some(false),
        "enable at the end:\n{}",
        sim_output(&end)
    );
    assert!(fell.is_some(), "enable never went TRUE then FALSE");
    let pct = |v: &mut Vec<f64>, q: f64| {
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * q) as usize]
    };
    eprintln!(
        "ADS per tick, {} ticks: sum-read p50 {:.0} p99 {:.0} µs, sum-write p50 {:.0} p99 {:.0} µs, \
         overruns {}, rmse {rmse:?} mm, latency {}",
        armed.len(),
        pct(&mut reads, 0.5),
        pct(&mut reads, 0.99),
        pct(&mut writes, 0.5),
        pct(&mut writes, 0.99),
        overruns,
        end.json["latency_us"]
    );
}

/// The tick of the launcher's first Stop command in the log.
fn stop_tick(end: &Ended) -> Option<u64> {
    let log = end.log().ok()?;
    log.samples(&topics::SYSTEM_COMMAND)
        .iter()
        .find(|c| c.sample.command() == Ok(Command::Stop))
        .map(|c| c.sample.header.tick.max(c.sample.at_tick))
}

/// Guarantee: when the ADS server stalls (an answer 500 ms late: with [`STALL_MAP`]
/// five cyclic answers in a row over 10 ms) or drops every connection mid-run,
/// driveio latches `DriveLink`, and the fault says what happened in words ("5 answers
/// over 10 ms in a row", "the PLC closed the connection"); the run ends non-zero with the
/// fault at the top of its summary, and the server saw `enable` fall to FALSE after the
/// fault and before the launcher's ordered stop: driveio wrote it on the fault path (on
/// a fresh connection), not only when the set stopped. No drive command after the
/// fault is Armed. A regression: a stall that only slows the loop, a fault that is not
/// latched or reads "code 2", or drives left enabled until shutdown.
#[test]
fn a_stalled_or_dropped_ads_server_latches_drive_link_and_enable_goes_false_at_once() {
    for (fault, says) in [
        ("stall", "drive link: 5 answers over 10 ms in a row ("),
        ("drop", "drive link: the PLC closed the connection"),
    ] {
        let dir = Scratch::new(&format!("ads-{fault}-launch")).unwrap_or_else(|e| panic!("{e}"));
        let launch = ads_launch_with(
            &dir,
            STALL_MAP,
            &format!(", \"--ads-fault\", \"{fault}\", \"--ads-fault-at\", \"1.0\""),
        );
        let spec = sim_ads_spec();
        let end = run_to_end(
            &format!("ads-{fault}"),
            &[&launch, "--drives", &spec, "--duration", "4"],
            |_| Ok(()),
        )
        .unwrap_or_else(|e| panic!("{e}"));
        end.faulted("driveio", says)
            .unwrap_or_else(|e| panic!("{fault}: {e}"));
        let sim = sim_output(&end);
        assert!(sim.contains("injecting the ADS fault"), "{fault}: {sim}");
        let fault_tick = end.json["faults"][0]["tick"]
            .as_u64()
            .unwrap_or_else(|| panic!("{fault}: no fault tick: {}", end.json));
        let (value, fell) = enable_at_end(&sim);
        assert_eq!(value, Some(false), "{fault}: {sim}");
        let fell = fell.unwrap_or_else(|| panic!("{fault}: enable never fell: {sim}"));
        let stop = stop_tick(&end).unwrap_or(u64::MAX);
        assert!(
            fell >= fault_tick && fell < stop,
            "{fault}: enable fell at tick {fell}, the fault at {fault_tick}, the stop at {stop}"
        );
        let log = end.log().unwrap_or_else(|e| panic!("{e}"));
        let armed_after = log
            .samples(&topics::DRIVE_COMMAND)
            .iter()
            .filter(|c| c.sample.header.tick > fault_tick)
            .filter(|c| c.sample.state() == Ok(DriveState::Armed))
            .count();
        assert_eq!(
            armed_after, 0,
            "{fault}: armed drive commands after the fault"
        );
        eprintln!("{fault}: DriveLink at tick {fault_tick}, enable FALSE seen at tick {fell}, stop at {stop}");
    }
}

/// Guarantee: a PLC variable of the wrong type (the sim serves `setpoint_n` as
/// ARRAY [1..6] OF REAL) refuses the start: `taut up` exits non-zero before the Arm,
/// driveio's error names the symbol, the expected and the actual type, and the map
/// file.
/// No setpoint was ever written.
#[test]
fn a_mistyped_plc_symbol_refuses_the_start_naming_symbol_types_and_file() {
    let dir = Scratch::new("ads-mistype-launch").unwrap_or_else(|e| panic!("{e}"));
    let launch = ads_launch(
        &dir,
        ", \"--ads-mistype\", \"GVL_Taut.setpoint_n=ARRAY [1..6] OF REAL\"",
    );
    let spec = sim_ads_spec();
    let end = run_to_end("ads-mistype", &[&launch, "--drives", &spec], |_| Ok(()))
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(!end.run.status.success(), "started:\n{}", end.run);
    assert!(
        end.run.stderr.contains("`driveio` failed to start"),
        "{}",
        end.run
    );
    // driveio's own output (the launcher shows only its tail).
    let out = end.log_path.with_extension("driveio.log");
    let said = std::fs::read_to_string(&out).unwrap_or_else(|e| panic!("{}: {e}", out.display()));
    for want in [
        "GVL_Taut.setpoint_n",
        "expected ARRAY [1..6] OF LREAL",
        "ARRAY [1..6] OF REAL",
        "symbols.toml",
    ] {
        assert!(said.contains(want), "`{want}` missing:\n{said}");
    }
    let (_, fell) = enable_at_end(&sim_output(&end));
    assert_eq!(fell, None, "enable was never TRUE");
}

/// Guarantee: in lockstep, the whole set with driveio over ADS to the simulator gives
/// the same run as on the simulator's topics: at every trajectory time both logs have,
/// the true platform position is the same to 1e-12 m (measured: identical), and so is the
/// summary's tracking error to 1e-9 mm; because each setpoint reaches the sim with its
/// tick over ADS and each tick's feedback is read before the sim steps. A regression: a
/// setpoint applied a tick late or early, or bytes mangled on the way.
#[test]
fn lockstep_over_ads_equals_the_run_on_the_sims_topics() {
    let dir = Scratch::new("ads-ls-launch").unwrap_or_else(|e| panic!("{e}"));
    let launch = ads_launch(&dir, "");
    let spec = sim_ads_spec();
    let ads = run_to_end(
        "ads-ls",
        &[&launch, "--drives", &spec, "--lockstep"],
        |_| Ok(()),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    ads.succeeded().unwrap_or_else(|e| panic!("{e}"));
    let sim = run_to_end("ads-ls-sim", &[&launch, "--lockstep"], |_| Ok(()))
        .unwrap_or_else(|e| panic!("{e}"));
    sim.succeeded().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(ads.json["drive_link"]["kind"], "ads", "{}", ads.json);
    assert_eq!(sim.json["drive_link"], Value::Null);
    // By time along the trajectory (µs): the two runs arm at different ticks.
    let truth = |e: &Ended| -> std::collections::BTreeMap<i64, [f64; 3]> {
        let log = e.log().unwrap_or_else(|e| panic!("{e}"));
        log.tracking()
            .iter()
            .filter_map(|p| Some(((p.t_traj_s * 1e6).round() as i64, p.truth_m?)))
            .collect()
    };
    let (a, b) = (truth(&ads), truth(&sim));
    let mut common = 0;
    let mut worst = 0.0f64;
    for (k, pa) in &a {
        let Some(pb) = b.get(k) else { continue };
        common += 1;
        for (x, y) in pa.iter().zip(pb) {
            worst = worst.max((x - y).abs());
        }
        assert!(
            pa.iter().zip(pb).all(|(x, y)| (x - y).abs() <= 1e-12),
            "t = {k} µs: over ADS {pa:?}, on topics {pb:?}"
        );
    }
    assert!(common >= 5000, "only {common} ticks in both logs");
    for key in ["rmse_mm", "rmse_truth_mm"] {
        let x = taut_tests::axes(&ads.json[key]).unwrap_or_else(|| panic!("{key}: {}", ads.json));
        let y = taut_tests::axes(&sim.json[key]).unwrap_or_else(|| panic!("{key}: {}", sim.json));
        assert!(
            x.iter().zip(&y).all(|(p, q)| (p - q).abs() <= 1e-9),
            "{key}: over ADS {x:?}, on topics {y:?}"
        );
    }
    eprintln!(
        "lockstep over ADS vs topics: {common} ticks compared, largest position difference \
         {worst:e} m, rmse {:?} mm",
        taut_tests::axes(&ads.json["rmse_mm"])
    );
}

/// Guarantee: when the ADS server dies mid-run (every connection closed, every new one
/// refused), driveio latches `DriveLink` ("the PLC closed the connection") and the run exits
/// non-zero naming it; taut can no longer write `enable` FALSE, and the PLC side's own
/// watchdog on taut's heartbeat (the requirement of `launch/twincat/README.md`) is
/// what trips: the sim's PLC task reports it. No drive command after the fault is
/// Armed. A regression: a dead link that does not latch, or a PLC stand-in without
/// its watchdog.
#[test]
fn a_killed_ads_server_latches_drive_link_and_the_plc_watchdog_trips() {
    let dir = Scratch::new("ads-kill-launch").unwrap_or_else(|e| panic!("{e}"));
    let launch = ads_launch(
        &dir,
        ", \"--ads-fault\", \"kill\", \"--ads-fault-at\", \"1.0\"",
    );
    let spec = sim_ads_spec();
    let end = run_to_end(
        "ads-kill",
        &[&launch, "--drives", &spec, "--duration", "4"],
        |_| Ok(()),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    end.faulted("driveio", "drive link: the PLC closed the connection")
        .unwrap_or_else(|e| panic!("{e}"));
    let sim = sim_output(&end);
    assert!(sim.contains("injecting the ADS fault Kill"), "{sim}");
    assert!(sim.contains("the PLC watchdog tripped"), "{sim}");
    let fault_tick = end.json["faults"][0]["tick"]
        .as_u64()
        .unwrap_or_else(|| panic!("no fault tick: {}", end.json));
    let log = end.log().unwrap_or_else(|e| panic!("{e}"));
    let armed_after = log
        .samples(&topics::DRIVE_COMMAND)
        .iter()
        .filter(|c| c.sample.header.tick > fault_tick)
        .filter(|c| c.sample.state() == Ok(DriveState::Armed))
        .count();
    assert_eq!(armed_after, 0, "armed drive commands after the fault");
}
