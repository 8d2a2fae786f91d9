//! The live view (`taut-view`) with real processes and a real Foxglove WebSocket client
//! (tests/view/client.rs, the protocol the Foxglove app speaks): what it draws against
//! the run's own MCAP log, its rate, bad clients, a port in use, and operating the
//! robot from Foxglove. Nothing here asserts a time (the rate is a count over a
//! window); the figures (CPU, RSS) are printed for the record.

mod bad;
mod client;
mod node_client;
mod up;
mod workspace;

use client::{runtime, Client, Frame};
use std::path::Path;
use std::time::{Duration, Instant};
use taut::msg::{DriveFeedback, Pose};
use taut::robot::Robot;
use taut::topics;
use taut::view::foxglove::schemas::{SceneEntity, SceneUpdate};
use taut::view::foxglove::Decode;
use taut::view::server::listening_url;
use taut_tests::{free_port, launch_file, run_to_end, Ended, Live, Scratch};

/// Cable end points must match the log within this, m (the brief's 1 mm; the view
/// draws from the very samples, so any miss is a wrong formula, not noise).
const END_TOL_M: f64 = 1e-3;

/// The view's resident memory must stay under this with every bad client at once, KiB:
/// 64 MiB, about three times what it uses with twenty clients (the per-client queue of
/// 64 messages of ~10 kB, the runtime, the iceoryx2 node), far below what an unbounded
/// queue for a client that never reads would reach in a run.
const RSS_BOUND_KIB: u64 = 64 * 1024;

/// The URL in the view's listening line of the run in `dir` (its output file
/// `run.view.log`), once it has printed it.
pub(crate) fn view_url(dir: &Path) -> Result<String, String> {
    let path = dir.join("run.view.log");
    let t0 = Instant::now();
    loop {
        let text = std::fs::read_to_string(&path).unwrap_or_default();
        if let Some(url) = text.lines().find_map(listening_url) {
            return Ok(url.to_string());
        }
        if t0.elapsed() > Duration::from_secs(30) {
            return Err(format!("no listening line in {}:\n{text}", path.display()));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// CPU time of every thread of `pid` so far, ns (`/proc/PID/task/*/schedstat`).
fn cpu_ns(pid: u32) -> u64 {
    let Ok(rd) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return 0;
    };
    rd.flatten()
        .filter_map(|t| std::fs::read_to_string(t.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .sum()
}

/// Resident memory of `pid`, KiB.
fn rss_kib(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        .unwrap_or(0)
}

/// The view's pid, from its beat.
fn view_pid(live: &mut Live) -> Result<u32, String> {
    live.obs
        .wait_for("the view's beat", Duration::from_secs(30), |o| {
            o.pid("view").is_some()
        })?;
    live.obs
        .pid("view")
        .ok_or_else(|| "no beat from `view`".into())
}

fn meta<'a>(e: &'a SceneEntity, key: &str) -> Option<&'a str> {
    e.metadata
        .iter()
        .find(|kv| kv.key == key)
        .map(|kv| kv.value.as_str())
}

/// Wall-clock ns since the epoch now.
fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Subscribes to the scene and collects `n` decoded scenes, each with its log time
/// and the wall clock at its arrival.
pub(crate) async fn scenes(
    c: &mut Client,
    n: usize,
) -> Result<Vec<(u64, u64, SceneUpdate)>, String> {
    let id = c.channel_by_schema("foxglove.SceneUpdate")?;
    c.subscribe(1, id).await?;
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let f = c.next(Duration::from_secs(10)).await?;
        if let Frame::Data {
            sub_id: 1,
            log_time,
            payload,
        } = f
        {
            let s = SceneUpdate::decode(payload.as_slice()).map_err(|e| e.to_string())?;
            out.push((log_time, wall_ns(), s));
        }
    }
    Ok(out)
}

/// `p + R(q) a` with the quaternion written out (not the library's kinematics).
fn attach_world(p: [f64; 3], q: [f64; 4], a: [f64; 3]) -> [f64; 3] {
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let [x, y, z, w] = if n > 0.0 {
        q.map(|v| v / n)
    } else {
        [0.0, 0.0, 0.0, 1.0]
    };
    let u = [x, y, z];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let c1 = cross(u, a);
    let c2 = cross(u, c1);
    [0, 1, 2].map(|k| p[k] + a[k] + 2.0 * (w * c1[k] + c2[k]))
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
}

/// Checks one scene against the log's pose and feedback of the ticks it names; the
/// number of cables checked.
fn check_scene(
    s: &SceneUpdate,
    robot: &Robot,
    poses: &std::collections::BTreeMap<u64, &Pose>,
    feedback: &std::collections::BTreeMap<u64, &DriveFeedback>,
) -> Result<usize, String> {
    let Some(platform) = s.entities.iter().find(|e| e.id == "platform") else {
        return Ok(0);
    };
    let tick: u64 = meta(platform, "tick")
        .and_then(|t| t.parse().ok())
        .ok_or("no tick")?;
    let pose = poses
        .get(&tick)
        .ok_or(format!("tick {tick} is not in the log"))?;
    let (lo, hi) = (robot.f_min_n, robot.f_max_n);
    for i in 0..robot.n_cables() {
        let e = s
            .entities
            .iter()
            .find(|e| e.id == format!("cable/{i}"))
            .ok_or(format!("no cable/{i}"))?;
        let pts = &e.lines[0].points;
        let (first, last) = (
            pts.first().ok_or("no points")?,
            pts.last().ok_or("no points")?,
        );
        let b = robot.anchors_m[i];
        let a = robot.attach_m[i];
        let want = attach_world(pose.position_m, pose.orientation_xyzw, [a.x, a.y, a.z]);
        let (d0, d1) = (
            dist([first.x, first.y, first.z], [b.x, b.y, b.z]),
            dist([last.x, last.y, last.z], want),
        );
        if d0 > END_TOL_M || d1 > END_TOL_M {
            return Err(format!(
                "tick {tick} cable {i}: anchor off by {d0} m, attachment by {d1} m"
            ));
        }
        // Before the first feedback a cable is drawn white, its state `unknown`.
        let Some(fb_tick) = meta(e, "feedback_tick").and_then(|t| t.parse::<u64>().ok()) else {
            if meta(e, "state") != Some("unknown") {
                let state = meta(e, "state");
                return Err(format!(
                    "tick {tick} cable {i}: no feedback, drawn {state:?}"
                ));
            }
            continue;
        };
        // A feedback older than the log's first was published before the logger had
        // subscribed (a start-up race under load, the view being the quicker): the
        // log cannot say what it held.
        if feedback.keys().next().is_some_and(|first| fb_tick < *first) {
            continue;
        }
        let fb = feedback
            .get(&fb_tick)
            .ok_or(format!("feedback tick {fb_tick} not logged"))?;
        // The drives feed back one tension per drive; a pair's two cables show theirs.
        let t = fb.tension_n[robot.cable_drive[i]];
        let slack = t <= lo + 0.02 * (hi - lo);
        let u = ((t - lo) / (hi - lo)).clamp(0.0, 1.0);
        let c = e.lines[0].color.unwrap_or_default();
        let ok = match slack {
            true => c.r == c.g && c.g == c.b,
            false => (c.r - u).abs() < 1e-9 && (c.b - (1.0 - u)).abs() < 1e-9 && c.g == 0.0,
        };
        if !ok {
            return Err(format!("tick {fb_tick} cable {i}: {t} N drawn {c:?}"));
        }
    }
    Ok(robot.n_cables())
}

/// Guarantee: a Foxglove client that connects during a `taut up` run finds the scene
/// by its schema name, and each scene draws every cable from the robot file's anchor to
/// its attachment at the pose the log holds for the tick the scene names (within 1 mm),
/// coloured blue (f_min) to red (f_max) by the tension the log holds, grey near slack;
/// without `--control` no service is advertised. A regression: a scene drawn from a
/// stale or other pose, a colour scale turned round, a view that offers services no one
/// asked for.
#[test]
fn a_client_sees_each_cable_from_its_anchor_to_the_logged_pose_coloured_by_its_tension(
) -> Result<(), String> {
    let robot = Robot::lab_default().map_err(|e| e.to_string())?;
    let mut got = Vec::new();
    let mut info = serde_json::Value::Null;
    let ended = run_to_end(
        "viewgeo",
        &["--lockstep", "--trajectory", "triangle"],
        |live| {
            let url = view_url(live.dir)?;
            runtime()?.block_on(async {
                let mut c = Client::connect(&url).await?;
                info = c.server_info.clone();
                got = scenes(&mut c, 90).await?;
                if !c.services.is_empty() {
                    return Err(format!("services without --control: {:?}", c.services));
                }
                Ok(())
            })
        },
    )?;
    ended.succeeded()?;
    let log = ended.log()?;
    let poses = log.first_per_tick(&topics::POSE);
    let feedback = log.first_per_tick(&topics::DRIVE_FEEDBACK);
    let mut cables = 0;
    let mut ticks = std::collections::BTreeSet::new();
    for (log_time, arrived, s) in &got {
        // Stamped on the wall clock (Foxglove's timeline shows the date), sent at once.
        let late_s = arrived.abs_diff(*log_time) as f64 * 1e-9;
        assert!(
            late_s < 5.0,
            "log time {log_time} is {late_s} s from the wall clock"
        );
        cables += check_scene(s, &robot, &poses, &feedback)?;
        if let Some(t) = s
            .entities
            .iter()
            .find(|e| e.id == "platform")
            .and_then(|p| meta(p, "tick"))
        {
            ticks.insert(t.to_string());
        }
    }
    let caps = info["capabilities"].as_array().cloned().unwrap_or_default();
    assert!(!caps.iter().any(|c| c == "services"), "{info}");
    eprintln!(
        "checked {cables} cables in {} scenes over {} ticks",
        got.len(),
        ticks.len()
    );
    assert!(
        ticks.len() >= 30,
        "only {} distinct ticks drawn",
        ticks.len()
    );
    Ok(())
}

/// Guarantee: in a real-time run the view sends the scene at its configured rate
/// (30 Hz by default) within 20 %, counted over 3 s by a client; its CPU with and
/// without the client is printed (the goal is ≤ 5 % of a core with one). A regression:
/// a view that sends per input sample, or stalls.
#[test]
fn the_scene_comes_at_the_configured_rate_in_real_time() -> Result<(), String> {
    let mut rate = 0.0;
    let ended = run_to_end("viewrate", &["--trajectory", "spiral-sim"], |live| {
        let url = view_url(live.dir)?;
        let pid = view_pid(live)?;
        live.obs.armed_pid("mocap")?;
        let (c0, t0) = (cpu_ns(pid), Instant::now());
        std::thread::sleep(Duration::from_secs(2));
        let idle = (cpu_ns(pid) - c0) as f64 / t0.elapsed().as_nanos() as f64;
        runtime()?.block_on(async {
            let mut c = Client::connect(&url).await?;
            for (k, topic) in ["transform", "view/error", "view/tensions", "view/latency", "view/nodes"]
                .iter()
                .enumerate()
            {
                let id = c.channel_by_topic(topic)?;
                c.subscribe(10 + k as u32, id).await?;
            }
            let _warm = scenes(&mut c, 5).await?;
            // Counted by the messages' own log times (stamped when the view built
            // them), over 3 s of arrivals: a client that is slow to read shifts the
            // arrivals, not the stamps.
            let (c1, t1) = (cpu_ns(pid), Instant::now());
            let mut stamps = Vec::new();
            while t1.elapsed() < Duration::from_secs(3) {
                let f = c.next(Duration::from_secs(5)).await?;
                if let Frame::Data { sub_id: 1, log_time, .. } = f {
                    stamps.push(log_time);
                }
            }
            let dt = t1.elapsed().as_secs_f64();
            let span_s = match (stamps.first(), stamps.last()) {
                (Some(a), Some(b)) if b > a => (b - a) as f64 * 1e-9,
                _ => return Err(format!("{} scenes in 3 s", stamps.len())),
            };
            rate = (stamps.len() - 1) as f64 / span_s;
            let busy = (cpu_ns(pid) - c1) as f64 / (dt * 1e9);
            eprintln!(
                "view at 30 Hz: {rate:.1} scenes/s; CPU {:.2} % of a core with a client on every channel, {:.2} % with none",
                busy * 100.0,
                idle * 100.0
            );
            Ok(())
        })
    })?;
    ended.succeeded()?;
    assert!(
        (rate - 30.0).abs() <= 0.2 * 30.0,
        "{rate} scenes/s against 30 Hz"
    );
    Ok(())
}

/// The deadline misses of a run (its JSON summary).
fn misses(e: &Ended) -> Result<u64, String> {
    e.json["deadline_misses"]
        .as_u64()
        .ok_or_else(|| format!("no deadline_misses in {}", e.json))
}

/// Guarantee: bad clients never reach the control loop: garbage before and after the
/// handshake, a subscription to a channel that does not exist, a client that never
/// reads, and 20 clients at once, all in one real-time run, leave its deadline misses
/// those of the same run without them (within noise: at most twice the baseline plus
/// 10), the view's memory under RSS_BOUND_KIB, and every reading client served. A
/// regression: a view whose queue for a stalled client grows, or whose load shows in
/// the loop.
#[test]
fn bad_clients_leave_the_control_loop_and_the_views_memory_alone() -> Result<(), String> {
    let args = ["--trajectory", "spiral-sim"];
    let base = run_to_end("viewbase", &args, |_| Ok(()))?;
    base.succeeded()?;
    let mut peak = 0u64;
    let mut served = Vec::new();
    let bad = run_to_end("viewbad", &args, |live| {
        let url = view_url(live.dir)?;
        let pid = view_pid(live)?;
        live.obs.armed_pid("mocap")?;
        runtime()?.block_on(async {
            let stalled = bad::never_reads(&url).await?;
            bad::garbage(&url).await?;
            let readers: Vec<_> = (0..20)
                .map(|_| tokio::spawn(bad::reader(url.clone(), Duration::from_secs(5))))
                .collect();
            let t0 = Instant::now();
            while t0.elapsed() < Duration::from_secs(5) {
                peak = peak.max(rss_kib(pid));
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            for r in readers {
                served.push(r.await.map_err(|e| e.to_string())??);
            }
            drop(stalled);
            Ok(())
        })
    })?;
    bad.succeeded()?;
    let (b, m) = (misses(&base)?, misses(&bad)?);
    eprintln!("deadline misses: {b} without clients, {m} with; view RSS peak {peak} KiB; scenes per reader {served:?}");
    assert!(
        m <= 2 * b + 10,
        "{m} deadline misses with bad clients, {b} without"
    );
    assert!(peak > 0 && peak < RSS_BOUND_KIB, "view RSS {peak} KiB");
    assert!(
        served.iter().all(|n| *n >= 30),
        "a reader was starved: {served:?}"
    );
    Ok(())
}

/// The view's output file of a run ended in `e`.
fn view_log(e: &Ended) -> String {
    std::fs::read_to_string(e.dir.path("run.view.log")).unwrap_or_default()
}

/// Guarantee: a view whose port (`[process.view] bind`) is in use, by another run's
/// view say, takes the next port up and says which, in its output and in the address
/// `taut up` prints and its JSON summary carries; with every port it tries in use it
/// says the run has no view (and `taut up` says so too) and the run goes on to its end
/// (exit 0). A regression: a second run that fails to start, a printed address that
/// names the port that was taken, or a view that silently serves nothing.
#[test]
fn a_view_whose_port_is_taken_moves_up_or_runs_without_a_view_saying_so() -> Result<(), String> {
    let port = free_port()?;
    let hold: Vec<_> = (0..10)
        .map(|k| std::net::TcpListener::bind(("127.0.0.1", port + k)))
        .collect::<Result<_, _>>()
        .map_err(|e| format!("cannot hold ports from {port}: {e}"))?;
    let dir = Scratch::new("view-port")?;
    let bind = format!(r#""127.0.0.1:{port}""#);
    let launch = launch_file(&dir.dir, &[("view", "bind", &bind)], "")?;
    let run = &[launch.as_str(), "--lockstep", "--trajectory", "spiral-sim"];
    let none = run_to_end("viewnone", run, |_| Ok(()))?;
    none.succeeded()?;
    let said = view_log(&none);
    assert!(
        said.contains("no view for this run")
            && said.contains(&format!("127.0.0.1:{port} is in use")),
        "{said}"
    );
    assert!(
        none.run
            .stderr
            .contains("taut up: view: no view for this run"),
        "{}",
        none.run
    );
    assert!(none.json["view"].is_null(), "{}", none.json);
    drop(hold);
    let _one = std::net::TcpListener::bind(("127.0.0.1", port)).map_err(|e| e.to_string())?;
    let moved = run_to_end("viewmoved", run, |live| {
        let url = view_url(live.dir)?;
        runtime()?.block_on(async { Client::connect(&url).await.map(|_| ()) })
    })?;
    moved.succeeded()?;
    let said = view_log(&moved);
    let next = format!("ws://127.0.0.1:{}", port + 1);
    assert!(
        said.contains(&format!("took port {}", port + 1)) && said.contains(&next),
        "{said}"
    );
    let printed = format!("taut up: view: {next} (127.0.0.1:{port} was in use)");
    assert!(moved.run.stderr.contains(&printed), "{}", moved.run);
    assert_eq!(moved.json["view"].as_str(), Some(next.as_str()));
    Ok(())
}

/// Guarantee: with `taut up --view-control` the view offers go, hold, arm, stop and swap, each
/// carried out by the launcher as its `taut` command is, and each refusal is the call's
/// error in the launcher's words (a trajectory that does not exist, a second go while
/// one runs); `stop` ends the run in order (exit 0). A regression: a call that is
/// answered done but never reaches the launcher, or a refusal shown as success.
#[test]
fn with_view_control_foxglove_services_operate_the_run_and_show_the_launchers_refusals(
) -> Result<(), String> {
    let dir = Scratch::new("view-control")?;
    let port = free_port()?;
    let bind = format!(r#""127.0.0.1:{port}""#);
    let launch = launch_file(&dir.dir, &[("view", "bind", &bind)], "")?;
    let mut answers = Vec::new();
    let ended = run_to_end("viewctl", &[&launch, "--idle", "--view-control"], |live| {
        let url = view_url(live.dir)?;
        live.obs.armed_pid("planner")?;
        runtime()?.block_on(async {
            let mut c = Client::connect(&url).await?;
            let t0 = Instant::now();
            while c.services.len() < 5 && t0.elapsed() < Duration::from_secs(5) {
                c.next(Duration::from_secs(5)).await?;
            }
            let mut names: Vec<_> = c
                .services
                .iter()
                .filter_map(|s| s["name"].as_str())
                .collect();
            names.sort_unstable();
            if names != ["arm", "go", "hold", "stop", "swap"] {
                return Err(format!("services: {names:?}"));
            }
            let calls = [
                ("go", r#"{"trajectory": "no-such-trajectory.csv"}"#),
                ("go", r#"{"trajectory": "triangle"}"#),
                ("go", r#"{"trajectory": "triangle"}"#),
                ("hold", "{}"),
                ("stop", r#"{"now": 1}"#),
                ("stop", ""),
            ];
            for (k, (name, payload)) in calls.iter().enumerate() {
                let r = c.call(name, k as u32 + 1, payload).await;
                eprintln!("{name} {payload}: {r:?}");
                answers.push((*name, r?));
            }
            let ok: Vec<bool> = answers.iter().map(|(_, r)| r.is_ok()).collect();
            match ok == [false, true, false, true, false, true] {
                true => Ok(()),
                false => Err(format!("answers: {answers:#?}")),
            }
        })
    })?;
    ended.succeeded()?;
    eprintln!("answers: {answers:#?}");
    let bad = answers[0].1.clone().err().unwrap_or_default();
    assert!(
        bad.starts_with("refused: ") && bad.contains("no-such-trajectory"),
        "{bad}"
    );
    let again = answers[2].1.clone().err().unwrap_or_default();
    assert!(again.starts_with("refused: "), "{again}");
    Ok(())
}

/// Guarantee: Foxglove's own client library (`@foxglove/ws-protocol`, from npm, in
/// tests/node) connects to the view, finds the scene and receives it. Needs
/// `tests/node/node_modules` (`npm ci --prefix tests/node`, which `.ci/run` does);
/// without it the test says so and passes, except under CI=true where it fails.
#[test]
fn foxglove_s_own_ws_protocol_client_receives_the_scene() -> Result<(), String> {
    let Some(script) = node_client::ready()? else {
        return Ok(());
    };
    let mut said = String::new();
    let ended = run_to_end(
        "viewnode",
        &["--lockstep", "--trajectory", "triangle"],
        |live| {
            let url = view_url(live.dir)?;
            said = node_client::run(&script, &url, 2)?;
            Ok(())
        },
    )?;
    ended.succeeded()?;
    eprintln!("{said}");
    assert!(said.contains("subscribed to scene"), "{said}");
    Ok(())
}

/// The panel ids a layout's mosaic places.
fn mosaic_ids(v: &serde_json::Value, out: &mut Vec<String>) {
    match v {
        serde_json::Value::String(s) => out.push(s.clone()),
        serde_json::Value::Object(o) => {
            for k in ["first", "second"] {
                if let Some(c) = o.get(k) {
                    mosaic_ids(c, out);
                }
            }
        }
        _ => {}
    }
}

/// Guarantee: the shipped layout (`launch/foxglove/taut.json`) places only panels it
/// configures, and every plot path, table path and 3D topic in it is a channel the view
/// serves, and a field its schema names. A regression: a renamed channel or field that
/// leaves a shipped panel empty.
#[test]
fn the_shipped_layout_shows_only_what_the_view_serves() -> Result<(), String> {
    use taut::view::Stream;
    let path = taut_tests::repo_file("launch/foxglove/taut.json");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
    let configs = v["configById"].as_object().ok_or("no configById")?;
    let mut placed = Vec::new();
    mosaic_ids(&v["layout"], &mut placed);
    assert!(
        placed.iter().all(|id| configs.contains_key(id)),
        "{placed:?}"
    );
    assert_eq!(
        placed.len(),
        configs.len(),
        "a configured panel is not placed"
    );
    let served = |topic: &str| Stream::ALL.into_iter().find(|s| s.spec().topic == topic);
    let mut checked = 0;
    for (id, c) in configs {
        let mut paths: Vec<String> = c["paths"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|p| p["value"].as_str().map(String::from))
            .collect();
        paths.extend(c["topicPath"].as_str().map(String::from));
        for p in paths {
            let (topic, rest) = p
                .split_once('.')
                .ok_or(format!("{id}: `{p}` has no field"))?;
            let stream = served(topic).ok_or(format!("{id}: `{topic}` is not served"))?;
            let schema: serde_json::Value =
                serde_json::from_slice(&stream.schema_data()).map_err(|e| e.to_string())?;
            let field = rest.split(['.', '[', '{']).next().unwrap_or_default();
            assert!(
                schema["properties"].get(field).is_some(),
                "{id}: `{p}`: no field `{field}`"
            );
            checked += 1;
        }
        for topic in c["topics"]
            .as_object()
            .into_iter()
            .flatten()
            .map(|(t, _)| t)
        {
            assert!(
                served(topic).is_some(),
                "{id}: 3D topic `{topic}` is not served"
            );
            checked += 1;
        }
    }
    assert!(checked >= 20, "only {checked} paths in the layout");
    Ok(())
}
