//! taut against an ADS peer it did not write: pyads' own test server (pyads 3.6.0,
//! `AdsTestServer` with its `AdvancedHandler`), run by each test as a separate python
//! process (`tests/fixtures/pyads_plc.py`) holding the variables of
//! `launch/twincat/GVL_Taut.st`, with a PLC heartbeat and a record of every write.
//! Nothing of pyads' wire behaviour is changed: taut must talk to it as shipped. The
//! lab tests run `launch/lab.toml` (no sim) against it and a VRPN server in its own
//! process (this test binary again, `serve_vrpn_when_asked`).
//!
//! pyads must be importable by `python3` (or `$TAUT_PYTHON`); `.ci/run` installs the
//! pinned version. Without it these tests say so and pass, except under `CI=true`,
//! where they fail: a missing install step cannot pass silently.

use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use taut::msg::DriveLinkKind;
use taut::topics;
use taut_tests::{fixture, launch_file, repo_file, run_taut, run_to_end, signal, Scratch, TautRun};

/// The pyads version the tests pin (`.ci/run` installs it).
const PYADS: &str = "3.6.0";

fn python() -> String {
    std::env::var("TAUT_PYTHON").unwrap_or_else(|_| "python3".into())
}

/// Whether pyads can be used. Missing (or another version) under `CI=true`: a failure.
fn pyads_here() -> bool {
    let ci = std::env::var("CI").is_ok_and(|v| v == "true");
    let out = Command::new(python())
        .args(["-c", "import pyads; print(pyads.__version__)"])
        .output();
    let problem = match out {
        Ok(o) if o.status.success() => {
            let v = String::from_utf8_lossy(&o.stdout).trim().to_string();
            if v == PYADS {
                return true;
            }
            format!("pyads {v} is installed, these tests pin {PYADS}")
        }
        Ok(o) => format!(
            "`{} -c 'import pyads'` failed: {}",
            python(),
            String::from_utf8_lossy(&o.stderr).trim()
        ),
        Err(e) => format!("cannot run `{}`: {e}", python()),
    };
    let msg = format!(
        "{problem}: the tests against pyads' ADS server need `pip install pyads=={PYADS}` \
         (.ci/run does it)"
    );
    assert!(!ci, "CI=true: {msg}");
    eprintln!("SKIPPED (not under CI): {msg}");
    false
}

/// pyads' test server as a PLC, a separate process.
struct PyadsPlc {
    child: Child,
    spec: String,
    record: PathBuf,
}

impl PyadsPlc {
    /// Starts it with `extra` arguments of the fixture; waits for its READY line.
    fn start(scratch: &Scratch, name: &str, extra: &[&str]) -> Self {
        let record = scratch.path(&format!("{name}.record.jsonl"));
        let gvl = repo_file("launch/twincat/GVL_Taut.st");
        let mut child = Command::new(python())
            .arg(fixture("pyads_plc.py"))
            .arg("--gvl")
            .arg(&gvl)
            .arg("--record")
            .arg(&record)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("starting pyads_plc.py: {e}"));
        let out = child.stdout.take().unwrap_or_else(|| panic!("no stdout"));
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                if let Some(spec) = line.strip_prefix("READY ") {
                    let _ = tx.send(spec.to_string());
                }
            }
        });
        let spec = rx
            .recv_timeout(Duration::from_secs(20))
            .unwrap_or_else(|e| panic!("pyads_plc.py said no READY line: {e}"));
        Self {
            child,
            spec,
            record,
        }
    }

    /// Stops it (SIGTERM: it writes its exit record) and returns its record.
    fn stop(mut self) -> Vec<Value> {
        signal(self.child.id(), libc::SIGTERM);
        let until = Instant::now() + Duration::from_secs(10);
        while Instant::now() < until {
            if let Ok(Some(_)) = self.child.try_wait() {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let text = std::fs::read_to_string(&self.record).unwrap_or_default();
        text.lines()
            .filter_map(|l| serde_json::from_str(l).ok())
            .collect()
    }
}

impl Drop for PyadsPlc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn probe(spec: &str, scratch: &Scratch) -> TautRun {
    let args: Vec<String> = ["drives", "probe", spec, "--json"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    run_taut(&args, &scratch.dir).unwrap_or_else(|e| panic!("{e}"))
}

fn writes<'a>(record: &'a [Value], name: &str) -> Vec<&'a Value> {
    record
        .iter()
        .filter(|r| r["event"] == "write" && r["name"] == name)
        .map(|r| &r["value"])
        .collect()
}

/// Contract: `taut drives probe` reads the whole map from pyads' test server as shipped
/// (its symbol entries lay out the strings differently, it serves sum-up reads only by
/// index group and offset), writes nothing, and measures; a symbol served at the wrong
/// type is refused by name with both types, the headline saying "of the wrong type";
/// a symbol pyads does not hold (pyads never answers such a lookup) is named "no answer
/// within 500 ms" and every other symbol is still checked. A regression: "inconsistent
/// lengths" for pyads' entries, a sum-read pyads cannot serve, or a headline that does
/// not say what failed.
#[test]
fn taut_drives_probe_reads_pyads_server_and_refuses_a_mistype_by_name() {
    if !pyads_here() {
        return;
    }
    let scratch = Scratch::new("pyads-probe").unwrap_or_else(|e| panic!("{e}"));
    let plc = PyadsPlc::start(&scratch, "ok", &[]);
    let r = probe(&plc.spec, &scratch);
    let record = plc.stop();
    assert!(r.status.success(), "{r}");
    let v = r.json().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(v["ok"], true, "{r}");
    let syms = v["symbols"].as_object().cloned().unwrap_or_default();
    assert_eq!(syms.len(), 8, "{r}");
    assert_eq!(syms["GVL_Taut.setpoint_n"]["type"], "ARRAY [1..6] OF LREAL");
    assert_eq!(syms["GVL_Taut.enable"]["type"], "BOOL");
    assert_eq!(v["reads"], 1000, "{r}");
    assert_eq!(v["cable_length_m"][0], 1.0, "{r}");
    assert!(v["plc_heartbeat"].as_u64().unwrap_or(0) > 0, "{r}");
    let ready = record.iter().find(|r| r["event"] == "ready");
    assert_eq!(ready.map(|r| &r["pyads"]), Some(&Value::from(PYADS)));
    assert!(
        !record.iter().any(|r| r["event"] == "write"),
        "the probe wrote to the PLC"
    );
    eprintln!(
        "probe against pyads {PYADS}: sum-read p50 {} µs, p99 {} µs",
        v["rtt_us"]["p50"], v["rtt_us"]["p99"]
    );

    let plc = PyadsPlc::start(&scratch, "mistype", &["--mistype", "GVL_Taut.enable=USINT"]);
    let r = probe(&plc.spec, &scratch);
    drop(plc);
    assert!(!r.status.success(), "{r}");
    let v = r.json().unwrap_or_else(|e| panic!("{e}"));
    let en = &v["symbols"]["GVL_Taut.enable"];
    assert_eq!(
        (&en["ok"], &en["type"]),
        (&Value::from(false), &Value::from("USINT"))
    );
    let why = en["reason"].as_str().unwrap_or_default();
    assert!(
        why.contains("expected BOOL (1 bytes), the PLC has USINT"),
        "{why}"
    );
    assert!(
        r.stderr.contains("1 symbol of the wrong type") && r.stderr.contains("`GVL_Taut.enable`"),
        "{r}"
    );

    let plc = PyadsPlc::start(&scratch, "omit", &["--omit", "GVL_Taut.status"]);
    let r = probe(&plc.spec, &scratch);
    drop(plc);
    assert!(!r.status.success(), "{r}");
    let v = r.json().unwrap_or_else(|e| panic!("{e}"));
    let st = &v["symbols"]["GVL_Taut.status"];
    let why = st["reason"].as_str().unwrap_or_default();
    assert!(why.starts_with("no answer within 500 ms"), "{why}");
    let ok = v["symbols"]
        .as_object()
        .map_or(0, |m| m.values().filter(|s| s["ok"] == true).count());
    assert_eq!(ok, 7, "every other symbol checked: {r}");
    assert!(r.stderr.contains("1 symbol not answered"), "{r}");
}

/// Contract: a whole `taut up --idle` run with driveio talking ADS to pyads' test server
/// (the sim on its topics: pyads holds the PLC variables, its task follows the
/// setpoints) arms, holds and writes every tick: the record shows setpoints, a
/// heartbeat that counts up, the tick, and `enable` TRUE while armed and FALSE at the
/// end, written by taut's ordered stop; driveio published its feedback over the link.
/// A regression: a sum-write pyads cannot serve, drives left enabled, or a heartbeat
/// that does not move.
#[test]
fn an_idle_run_over_ads_to_pyads_writes_every_tick_and_leaves_enable_false() {
    if !pyads_here() {
        return;
    }
    let dir = Scratch::new("pyads-idle").unwrap_or_else(|e| panic!("{e}"));
    // pyads answers in Python: give each cyclic call 100 ms (this test is about talking
    // to it, not its jitter).
    let map = dir.path("symbols.toml");
    std::fs::write(
        &map,
        "[link]\ntimeout_ms = 100\nlate_for_ms = 1000\nplc_heartbeat_timeout_ms = 1000\n",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let map = map.display().to_string();
    let sim = "[\"--robot\", \"{robot}\", \"--rate\", \"{rate}\", \"{lockstep}\", \"--world\", \
               \"{world}\", \"--mocap\", \"{mocap}\", \"--drives\", \"sim\"]";
    let driveio = format!(
        "[\"--robot\", \"{{robot}}\", \"--rate\", \"{{rate}}\", \"--drives\", \"{{drives}}\", \
         \"--drives-map\", \"{map}\", \"{{lockstep}}\"]"
    );
    let launch = launch_file(
        &dir.dir,
        &[("sim", "args", sim), ("driveio", "args", &driveio)],
        "",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let plc = PyadsPlc::start(&dir, "idle", &[]);
    let spec = plc.spec.clone();
    let end = run_to_end(
        "pyads-idle",
        // The sim's camera and pyads' lengths belong to no one platform: no cross-check
        // fault.
        &[
            &launch,
            "--drives",
            &spec,
            "--idle",
            "--duration",
            "3",
            "--fk-fault-mm",
            "0",
        ],
        |_| Ok(()),
    );
    let record = plc.stop();
    let end = end.unwrap_or_else(|e| panic!("{e}"));
    end.succeeded().unwrap_or_else(|e| panic!("{e}"));
    let sp = writes(&record, "GVL_Taut.setpoint_n");
    let hb: Vec<u64> = writes(&record, "GVL_Taut.heartbeat")
        .iter()
        .filter_map(|v| v.as_u64())
        .collect();
    let en = writes(&record, "GVL_Taut.enable");
    let ticks = writes(&record, "GVL_Taut.tick");
    assert!(sp.len() >= 1000, "only {} setpoint writes", sp.len());
    assert!(
        sp.iter()
            .all(|v| v.as_array().is_some_and(|a| a.len() == 6)),
        "six setpoints each"
    );
    assert!(
        hb.len() >= 1000 && ticks.len() >= 1000,
        "{} / {}",
        hb.len(),
        ticks.len()
    );
    assert!(
        hb.windows(2).all(|w| w[1] > w[0]),
        "the heartbeat counts up at every write"
    );
    assert!(en.iter().any(|v| **v == true), "enable never TRUE");
    assert_eq!(
        en.last().copied(),
        Some(&Value::from(false)),
        "the last enable write"
    );
    let exit = record.iter().find(|r| r["event"] == "exit");
    assert_eq!(
        exit.map(|r| &r["final"]["GVL_Taut.enable"]),
        Some(&Value::from(false)),
        "enable at the end"
    );
    let log = end.log().unwrap_or_else(|e| panic!("{e}"));
    let fb = log.samples(&topics::DRIVE_FEEDBACK);
    assert!(fb.len() >= 1000, "only {} drive/feedback samples", fb.len());
    assert!(fb.iter().all(|f| f.sample.link() == Ok(DriveLinkKind::Ads)));
    let last = fb.last().map(|f| f.sample);
    eprintln!(
        "idle run over ADS to pyads {PYADS}: {} setpoint writes, heartbeat {}..{}, {} enable \
         writes, {} feedback samples, overruns {:?}, deadline misses {}",
        sp.len(),
        hb.first().unwrap_or(&0),
        hb.last().unwrap_or(&0),
        en.len(),
        fb.len(),
        last.map(|f| f.link_overruns),
        end.json["deadline_misses"]
    );
}

/// The env var that makes this test binary a VRPN server (see [`VrpnProcess`]).
const SERVE_VRPN: &str = "TAUT_TEST_SERVE_VRPN";

/// Not a test: the body of the separate VRPN server process. Run by [`VrpnProcess`]
/// (this test binary again, with [`SERVE_VRPN`] set to the port): taut's own VRPN
/// server streaming `Platform` at rest at the lab robot's home, 200 Hz, until killed.
#[test]
#[ignore = "the VRPN server process of the lab tests, started by them"]
fn serve_vrpn_when_asked() {
    use taut::camera::vrpn::codec::{PosQuat, Timestamp};
    let Some(port) = std::env::var(SERVE_VRPN)
        .ok()
        .and_then(|p| p.parse::<u16>().ok())
    else {
        return;
    };
    let at = std::net::SocketAddrV4::new(std::net::Ipv4Addr::LOCALHOST, port);
    let mut srv = taut::camera::vrpn::VrpnServer::bind(at, &["Platform"])
        .unwrap_or_else(|e| panic!("VRPN server on {port}: {e}"));
    let home = taut::robot::Robot::lab_default()
        .unwrap_or_else(|e| panic!("{e}"))
        .home_m;
    println!("SERVING {port}");
    let mut next = Instant::now();
    for k in 0u64.. {
        let _ = srv.poll(taut::timing::now_ns());
        if Instant::now() >= next {
            let r = PosQuat {
                sensor: 0,
                position: [home[0], home[1], home[2]],
                quat_xyzw: [0.0, 0.0, 0.0, 1.0],
            };
            srv.report(
                "Platform",
                &r,
                Timestamp::from_ns(1_000_000_000 + k * 5_000_000),
            );
            srv.flush();
            next += Duration::from_millis(5);
        }
        std::thread::sleep(Duration::from_micros(500));
    }
}

/// taut's VRPN server as a separate process (this test binary, [`serve_vrpn_when_asked`]).
struct VrpnProcess {
    child: Child,
    port: u16,
}

impl VrpnProcess {
    fn start() -> Self {
        let port = taut_tests::free_port().unwrap_or_else(|e| panic!("{e}"));
        let exe = std::env::current_exe().unwrap_or_else(|e| panic!("{e}"));
        let mut child = Command::new(exe)
            .args([
                "--exact",
                "serve_vrpn_when_asked",
                "--ignored",
                "--nocapture",
            ])
            .env(SERVE_VRPN, port.to_string())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("starting the VRPN process: {e}"));
        let out = child.stdout.take().unwrap_or_else(|| panic!("no stdout"));
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                if line.starts_with("SERVING ") {
                    let _ = tx.send(());
                }
            }
        });
        rx.recv_timeout(Duration::from_secs(20))
            .unwrap_or_else(|e| panic!("the VRPN process never served: {e}"));
        Self { child, port }
    }
}

impl Drop for VrpnProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// launch/lab.toml with driveio reading `map` (pyads answers in Python: relaxed link
/// timing), written into the scratch folder.
fn lab_launch(dir: &Scratch) -> String {
    let map = dir.path("symbols.toml");
    std::fs::write(
        &map,
        "[link]\ntimeout_ms = 100\nlate_for_ms = 1000\nplc_heartbeat_timeout_ms = 1000\n",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let text =
        std::fs::read_to_string(repo_file("launch/lab.toml")).unwrap_or_else(|e| panic!("{e}"));
    let old = "\"--drives\", \"{drives}\", \"{lockstep}\"]";
    assert!(text.contains(old), "launch/lab.toml's driveio args changed");
    let text = text.replace(
        old,
        &format!(
            "\"--drives\", \"{{drives}}\", \"--drives-map\", \"{}\", \"{{lockstep}}\"]",
            map.display()
        ),
    );
    let out = dir.path("lab.toml");
    std::fs::write(&out, text).unwrap_or_else(|e| panic!("{e}"));
    out.display().to_string()
}

/// Contract (issue 22): `taut up launch/lab.toml --idle --duration 4` with no sim, the
/// camera a separate VRPN process and the PLC pyads' test server: the preflight
/// passes, the set arms, holds, and writes setpoints, heartbeat and enable, which the
/// PLC records; it stops in order with `enable` FALSE at the end. A regression: a lab
/// set that needs the sim, or a preflight that refuses good peers.
#[test]
fn the_lab_launch_file_runs_against_a_vrpn_process_and_pyads_with_no_sim() {
    if !pyads_here() {
        return;
    }
    let dir = Scratch::new("lab-up").unwrap_or_else(|e| panic!("{e}"));
    let launch = lab_launch(&dir);
    let cam = VrpnProcess::start();
    let plc = PyadsPlc::start(&dir, "lab", &[]);
    let mocap = format!("vrpn:Platform@127.0.0.1:{}", cam.port);
    let end = run_to_end(
        "lab-up",
        &[
            &launch,
            "--mocap",
            &mocap,
            "--drives",
            &plc.spec.clone(),
            "--idle",
            "--duration",
            "4",
        ],
        |_| Ok(()),
    );
    let record = plc.stop();
    drop(cam);
    let end = end.unwrap_or_else(|e| panic!("{e}"));
    end.succeeded().unwrap_or_else(|e| panic!("{e}"));
    let sp = writes(&record, "GVL_Taut.setpoint_n");
    let hb = writes(&record, "GVL_Taut.heartbeat");
    let en = writes(&record, "GVL_Taut.enable");
    // The chain ticks on the camera's frames: 200 Hz here, 800 ticks in 4 s (half of
    // them at least, on a loaded machine).
    assert!(
        sp.len() >= 400 && hb.len() >= 400,
        "{} / {}",
        sp.len(),
        hb.len()
    );
    let hb: Vec<u64> = hb.iter().filter_map(|v| v.as_u64()).collect();
    assert!(
        hb.windows(2).all(|w| w[1] > w[0]),
        "the heartbeat counts up"
    );
    assert!(en.iter().any(|v| **v == true), "enable never TRUE");
    let exit = record.iter().find(|r| r["event"] == "exit");
    assert_eq!(
        exit.map(|r| &r["final"]["GVL_Taut.enable"]),
        Some(&Value::from(false)),
        "enable at the end"
    );
    let log = end.log().unwrap_or_else(|e| panic!("{e}"));
    assert!(log.samples(&topics::SIM_TRUTH).is_empty(), "a sim ran");
    eprintln!(
        "lab run, no sim: {} setpoint writes, {} enable writes, deadline misses {}",
        sp.len(),
        en.len(),
        end.json["deadline_misses"]
    );
}

/// Contract: a failing preflight refuses to start, naming what failed and what to do,
/// and starts no process of the set: a mistyped PLC symbol (by name), a PLC heartbeat
/// that stands still, a body the camera does not stream (with the bodies it does); and
/// `--preflight-only` with good peers passes and starts nothing. A regression: a set
/// that arms on a PLC or camera it never checked.
#[test]
fn a_failing_lab_preflight_refuses_to_start_saying_what_failed() {
    if !pyads_here() {
        return;
    }
    let dir = Scratch::new("lab-preflight").unwrap_or_else(|e| panic!("{e}"));
    let launch = lab_launch(&dir);
    let cam = VrpnProcess::start();
    let good_cam = format!("vrpn:Platform@127.0.0.1:{}", cam.port);
    let up = |tag: &str, mocap: &str, drives: &str| {
        let log = dir.path(&format!("{tag}.mcap"));
        let mut args = taut_tests::up_args(&taut_tests::unique_prefix(tag), &log, &[]);
        args.retain(|a| a != "--quiet" && a != "--json");
        args.extend(
            [
                &launch,
                "--mocap",
                mocap,
                "--drives",
                drives,
                "--preflight-only",
            ]
            .iter()
            .map(|s| s.to_string()),
        );
        let r = run_taut(&args, &dir.dir).unwrap_or_else(|e| panic!("{e}"));
        let started: Vec<_> = ["driveio", "mocap", "controller", "logger"]
            .iter()
            .filter(|n| dir.path(&format!("{tag}.{n}.log")).exists())
            .collect();
        assert!(started.is_empty(), "{tag}: started {started:?}");
        r
    };
    let plc = PyadsPlc::start(&dir, "good", &[]);
    let r = up("good", &good_cam, &plc.spec);
    assert!(r.status.success(), "{r}");
    assert!(
        r.stderr.contains("preflight: PLC") && r.stderr.contains("preflight: camera"),
        "{r}"
    );
    let r = up(
        "nobody",
        &format!("vrpn:Nobody@127.0.0.1:{}", cam.port),
        &plc.spec,
    );
    drop(plc);
    assert!(!r.status.success(), "{r}");
    assert!(
        r.stderr.contains("the camera is not ready") && r.stderr.contains("Platform"),
        "{r}"
    );

    let plc = PyadsPlc::start(&dir, "mistype", &["--mistype", "GVL_Taut.enable=USINT"]);
    let r = up("mistype", &good_cam, &plc.spec);
    drop(plc);
    assert!(!r.status.success(), "{r}");
    assert!(
        r.stderr.contains("the PLC is not ready") && r.stderr.contains("GVL_Taut.enable"),
        "{r}"
    );

    let plc = PyadsPlc::start(&dir, "frozen", &["--frozen-heartbeat"]);
    let r = up("frozen", &good_cam, &plc.spec);
    drop(plc);
    assert!(!r.status.success(), "{r}");
    assert!(r.stderr.contains("stood still"), "{r}");
}
