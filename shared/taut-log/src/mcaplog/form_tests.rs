//! The log form of every topic's samples ([`taut_core::msg::log_form`]): each reads back
//! exactly, the JSON has names, strings and cut arrays and no padding, the JSON Schema
//! says so, and the wire form of older logs still reads.

use super::*;
use crate::runlog::RunLog;
use serde_json::Value;
use std::any::Any;
use taut_core::msg::*;
use taut_core::topics::{self, for_each_topic, Topic, TopicVisitor};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("taut-form-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&d);
    d
}

/// Floats JSON must carry exactly: extremes, a subnormal, a negative zero, values with no
/// short decimal form.
const ODD: [f64; 8] = [
    f64::MAX,
    -f64::MIN_POSITIVE,
    5e-324,
    -0.0,
    0.1 + 0.2,
    std::f64::consts::PI * 1e-300,
    -123_456_789.987_654_32,
    1.0 / 3.0,
];

fn odd(i: usize) -> f64 {
    ODD[i % ODD.len()]
}

fn odd_array<const N: usize>(from: usize) -> [f64; N] {
    std::array::from_fn(|i| odd(from + i))
}

/// `n` odd values, then zeros (unused cable slots are zero by contract).
fn cables(n: usize, from: usize) -> [f64; MAX_CABLES] {
    std::array::from_fn(|i| if i < n { odd(from + i) } else { 0.0 })
}

fn header(k: u64) -> Header {
    Header {
        seq: u64::MAX - k,
        tick: (1 << 53) + 1 + k,
        t_meas_ns: 1_700_000_000_123_456_789 + k,
        t_pub_ns: u64::MAX / 3 + k,
    }
}

fn law_state() -> LawState {
    LawState {
        integral_ms: odd_array(0),
        filt_position_m: odd_array(1),
        filt_velocity_mps: odd_array(2),
        filt_acceleration_mps2: odd_array(3),
        last_measured_m: odd_array(4),
        last_velocity_mps: odd_array(5),
        last_ref_position_m: odd_array(6),
        last_ref_velocity_mps: odd_array(7),
        last_ref_acceleration_mps2: odd_array(0),
        est_mass_kg: odd(1),
        est_viscous_ns_per_m: odd_array(2),
        est_coulomb_n: odd_array(3),
        est_bias_n: odd_array(4),
        filt_orientation_xyzw: odd_array(5),
        filt_angular_velocity_rps: odd_array(6),
        filt_angular_acceleration_rps2: odd_array(7),
        last_measured_orientation_xyzw: odd_array(0),
        last_angular_velocity_rps: odd_array(1),
        last_ref_orientation_xyzw: odd_array(2),
        last_ref_angular_velocity_rps: odd_array(3),
        last_ref_angular_acceleration_rps2: odd_array(4),
        integral_rad_s: odd_array(5),
        est_rot_viscous_nms_per_rad: odd_array(6),
        est_torque_bias_nm: odd_array(7),
        transfer_offset_n: odd_array(5),
        transfer_offset_nm: odd_array(0),
        transfer_age_s: odd(6),
        initialized: 1,
        _pad: 0,
    }
}

/// One sample of every type of the topic table, every field set to an odd value that
/// keeps the wire contract (text NUL-padded UTF-8, unused cable slots and padding zero),
/// each enum field its last variant.
fn odd_samples() -> Vec<Box<dyn Any>> {
    let mut server = CameraServer {
        header: header(1),
        ipv4: 0x7f00_0001,
        port: 65535,
        ..CameraServer::default()
    };
    server.set_body("Platform-ü");
    let mut stats = MocapStats {
        header: header(2),
        received: u64::MAX,
        published: 1,
        non_finite: 2,
        duplicate: 3,
        out_of_order: 4,
        jump: 5,
        non_unit: 13,
        rotation_jump: 14,
        lost: 6,
        overtaken: 7,
        malformed: 8,
        unknown_sender: 9,
        other_bodies: 10,
        sessions: 11,
        disconnects: 12,
        rate_hz: odd(4),
        last_position_m: odd_array(5),
        link: LinkState::Finished.wire(),
        problem_kind: ProblemKind::Io.wire(),
        ..MocapStats::default()
    };
    stats.set_problem_message("no body `Platform` — the server offers: \"a\", \"b\"");
    let mut health = Health {
        header: header(3),
        pid: u32::MAX,
        state: NodeState::Stopping.wire(),
        ticks: 1,
        rejected: 2,
        deadline_misses: 3,
        dropped: 4,
        fault: FaultKind::Restarted.wire(),
        slot: Slot::B.wire(),
        fault_tick: u64::MAX,
        fault_time_ns: 5,
        fault_value: odd(0),
        rate_hz: odd(1),
        hop_p99_us: odd(2),
        late_commands: 6,
        step_p50_us: odd(3),
        step_p99_us: odd(4),
        step_max_us: odd(5),
        run_steps: 7,
        run_step_p50_us: odd(6),
        run_step_p99_us: odd(7),
        run_step_max_us: odd(0),
        ..Health::default()
    };
    health.set_name("controller-b");
    let goal = PlannerGoal::new(
        GoalKind::Hold,
        u64::MAX,
        1 << 60,
        "/lab/paths/ä-figure.toml",
    )
    .unwrap();
    vec![
        Box::new(CameraFrame {
            header: header(0),
            position_m: odd_array(0),
            orientation_xyzw: odd_array(1),
            velocity_mps: odd_array(2),
            angular_velocity_rps: odd_array(3),
            t_frame_ns: u64::MAX,
            frame_seq: 1 << 63,
            tracked: 1,
            velocity_valid: 1,
            has_frame_time: 1,
            has_frame_seq: 1,
            epoch: u32::MAX,
            _pad: 0,
        }),
        Box::new(server),
        Box::new(stats),
        Box::new(Pose {
            header: header(4),
            position_m: odd_array(3),
            orientation_xyzw: odd_array(4),
            velocity_mps: odd_array(5),
            angular_velocity_rps: odd_array(6),
            status: PoseStatus::Lost.wire(),
            velocity_valid: 1,
            rejected_total: u64::MAX,
        }),
        Box::new(Reference {
            header: header(5),
            position_m: odd_array(6),
            velocity_mps: odd_array(7),
            acceleration_mps2: odd_array(0),
            orientation_xyzw: odd_array(1),
            angular_velocity_rps: odd_array(2),
            angular_acceleration_rps2: odd_array(3),
            t_traj_s: odd(1),
            duration_s: odd(2),
            phase: PlanPhase::Stopped.wire(),
            _pad: 0,
        }),
        Box::new(WrenchCommand {
            header: header(6),
            controller_id: u64::MAX - 1,
            law: LawId::SmcHtDob.wire(),
            mode: ControllerMode::Active.wire(),
            wrench_n: odd_array(3),
            jacobian_position_m: odd_array(4),
            jacobian_orientation_xyzw: odd_array(5),
            error_m: odd_array(5),
            error_rad: odd_array(6),
            velocity_est_mps: odd_array(6),
            angular_velocity_est_rps: odd_array(7),
            state: law_state(),
        }),
        Box::new(TensionSetpoint {
            header: header(7),
            controller_id: 3,
            n_cables: 6,
            status: TensionStatus::Hold.wire(),
            tension_n: cables(6, 0),
            residual_n: odd(6),
            solve_time_us: odd(7),
        }),
        Box::new(DriveCommand {
            header: header(8),
            n_cables: 7,
            state: DriveState::Fault.wire(),
            tension_n: cables(7, 1),
        }),
        Box::new(SensorFrame {
            header: header(9),
            n_cables: MAX_CABLES as u32,
            _pad: 0,
            tension_n: cables(MAX_CABLES, 2),
            cable_length_m: cables(MAX_CABLES, 3),
        }),
        Box::new(DriveFeedback {
            header: header(10),
            n_cables: 6,
            state: DriveState::Armed.wire(),
            tension_n: cables(6, 4),
            cable_length_m: cables(6, 5),
            clamped_total: u64::MAX,
            deadline_misses: 1,
            link: DriveLinkKind::Ads.wire(),
            plc_status: 0b111,
            plc_heartbeat: u32::MAX,
            _pad: 0,
            read_rtt_us: odd(6),
            write_rtt_us: odd(7),
            link_overruns: 2,
        }),
        Box::new(Truth {
            header: header(11),
            position_m: odd_array(0),
            velocity_mps: odd_array(1),
            orientation_xyzw: odd_array(2),
            angular_velocity_rps: odd_array(3),
            n_cables: 9,
            _pad: 0,
            cable_tension_n: std::array::from_fn(|i| if i < 9 { odd(4 + i) } else { 0.0 }),
        }),
        Box::new(health),
        Box::new(SystemCommand {
            header: header(12),
            command: Command::Fault.wire(),
            active_slot: Slot::B.wire(),
            epoch: u64::MAX,
            at_tick: 1 << 62,
        }),
        Box::new(goal),
        Box::new(FkCheck {
            header: header(13),
            camera_position_m: odd_array(0),
            camera_orientation_xyzw: odd_array(1),
            fk_position_m: odd_array(2),
            fk_orientation_xyzw: odd_array(3),
            divergence_mm: odd(4),
            divergence_deg: odd(5),
            rms_mm: odd(6),
            max_mm: odd(7),
            compared_total: u64::MAX,
            threshold_mm: odd(8),
            residual_mm: odd(9),
            gain: odd(10),
            solve_us: odd(11),
            lengths_tick: 1 << 61,
            iterations: u32::MAX,
            ill_conditioned: 1,
            compared: 1,
            source: PoseSource::Encoders.wire(),
        }),
    ]
}

/// The odd sample of type `T`.
fn odd_of<T: Sample>(samples: &[Box<dyn Any>]) -> Option<T> {
    samples.iter().find_map(|b| b.downcast_ref::<T>().copied())
}

/// Writes the odd sample of every topic of the table into one log.
fn write_odd_log(path: &Path) -> Vec<&'static str> {
    struct Write<'a>(&'a mut McapLog, Vec<Box<dyn Any>>, Vec<&'static str>);
    impl TopicVisitor for Write<'_> {
        fn visit<T: Sample>(&mut self, topic: &Topic<T>) {
            let Some(s) = odd_of::<T>(&self.1) else {
                self.2.push(topic.name);
                return;
            };
            let ch = self.0.channel::<T>(topic.name).unwrap();
            self.0.write(ch, &s, 1_000).unwrap();
        }
    }
    let mut log = McapLog::create(path, &[]).unwrap();
    let mut w = Write(&mut log, odd_samples(), Vec::new());
    for_each_topic(&mut w);
    let missing = w.2;
    log.finish().unwrap();
    missing
}

#[test]
fn every_topic_s_sample_reads_back_exactly_from_its_log_form() {
    let dir = scratch("exact");
    let path = dir.join("odd.mcap");
    let missing = write_odd_log(&path);
    assert!(missing.is_empty(), "no odd sample for {missing:?}");
    let log = RunLog::read(&path).unwrap();
    struct Check<'a>(&'a RunLog, Vec<Box<dyn Any>>);
    impl TopicVisitor for Check<'_> {
        fn visit<T: Sample>(&mut self, topic: &Topic<T>) {
            let want = odd_of::<T>(&self.1).unwrap();
            let got = self.0.samples(topic);
            assert_eq!(got.len(), 1, "{}", topic.name);
            // Every field (padding too), floats by their shortest exact form, so -0.0
            // and the subnormal must come back bit for bit.
            let fields = |s: &T| format!("{s:?}");
            assert_eq!(fields(&got[0].sample), fields(&want), "{}", topic.name);
        }
    }
    for_each_topic(&mut Check(&log, odd_samples()));
    let _ = fs::remove_dir_all(&dir);
}

/// The schema of `schema` with `$ref`s resolved against `root`.
fn resolve<'a>(schema: &'a Value, root: &'a Value) -> &'a Value {
    match schema.get("$ref").and_then(Value::as_str) {
        Some(r) => &root["$defs"][r.rsplit('/').next().unwrap_or("")],
        None => schema,
    }
}

/// Walks a message and its schema together: every key is in the schema, no key is
/// padding, an enum field is one of its schema's names, a text field is a string, and an
/// array is no longer than its schema allows. Returns the per-cable arrays' lengths.
fn check_form(value: &Value, schema: &Value, root: &Value, at: &str, cable_lens: &mut Vec<usize>) {
    let schema = resolve(schema, root);
    match value {
        Value::Object(fields) => {
            for (k, v) in fields {
                assert!(!k.starts_with('_'), "{at}.{k}: padding in the log");
                let sub = &schema["properties"][k];
                assert!(!sub.is_null(), "{at}.{k}: not in the schema");
                check_form(v, sub, root, &format!("{at}.{k}"), cable_lens);
            }
            let props = schema["properties"].as_object().unwrap();
            assert!(
                props.keys().all(|k| !k.starts_with('_')),
                "{at}: padding in the schema"
            );
        }
        Value::String(s) => {
            assert_eq!(schema["type"], "string", "{at}: a string, schema {schema}");
            if let Some(names) = schema["enum"].as_array() {
                assert!(names.iter().any(|n| n == s), "{at}: `{s}` not in {names:?}");
            }
        }
        Value::Array(items) => {
            assert_eq!(schema["type"], "array", "{at}");
            if let Some(max) = schema["maxItems"].as_u64() {
                assert!(items.len() as u64 <= max, "{at}: {} > {max}", items.len());
            }
            if schema["minItems"].is_null() {
                cable_lens.push(items.len());
            }
            for (i, v) in items.iter().enumerate() {
                check_form(v, &schema["items"], root, &format!("{at}[{i}]"), cable_lens);
            }
        }
        Value::Number(_) => {
            let ty = schema["type"].as_str().unwrap_or("");
            assert!(
                ty == "number" || ty == "integer",
                "{at}: a number, schema {schema}"
            );
            assert!(schema["enum"].is_null(), "{at}: an enum as a number");
        }
        other => panic!("{at}: unexpected {other}"),
    }
}

#[test]
fn the_log_form_has_names_strings_cut_cable_arrays_and_no_padding_as_its_schema_says() {
    let dir = scratch("form");
    let path = dir.join("odd.mcap");
    write_odd_log(&path);
    let buf = fs::read(&path).unwrap();
    let mut topics_seen = 0;
    for m in mcap::MessageStream::new(&buf).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        let root: Value = serde_json::from_slice(&schema.data).unwrap();
        let v: Value = serde_json::from_slice(&m.data).unwrap();
        let mut lens = Vec::new();
        check_form(&v, &root, &root, &m.channel.topic, &mut lens);
        if let Some(n) = v.get("n_cables").and_then(Value::as_u64) {
            assert!(!lens.is_empty(), "{}: no per-cable array", m.channel.topic);
            assert!(
                lens.iter().all(|&l| l as u64 == n),
                "{}: arrays {lens:?} for {n} cables",
                m.channel.topic
            );
        } else {
            assert!(
                lens.is_empty(),
                "{}: cut arrays without n_cables",
                m.channel.topic
            );
        }
        topics_seen += 1;
    }
    assert_eq!(topics_seen, topics::all_names().len());
    let _ = fs::remove_dir_all(&dir);
}

#[test]
fn names_and_text_are_written_as_people_read_them() {
    let samples = odd_samples();
    let h = json(&odd_of::<Health>(&samples).unwrap());
    assert_eq!(
        (&h["name"], &h["state"], &h["fault"], &h["slot"]),
        (
            &Value::from("controller-b"),
            &Value::from("stopping"),
            &Value::from("restarted"),
            &Value::from("b")
        )
    );
    let none = Health {
        slot: NO_SLOT,
        ..Health::default()
    };
    assert_eq!(json(&none)["slot"], "none");
    let s = json(&odd_of::<CameraServer>(&samples).unwrap());
    assert_eq!(s["body"], "Platform-ü");
    let w = json(&odd_of::<WrenchCommand>(&samples).unwrap());
    assert_eq!(
        (&w["law"], &w["mode"]),
        (&Value::from("smc-ht-dob"), &Value::from("active"))
    );
    let m = json(&odd_of::<MocapStats>(&samples).unwrap());
    assert_eq!(
        (&m["link"], &m["problem_kind"]),
        (&Value::from("finished"), &Value::from("io"))
    );
}

fn json<T: serde::Serialize>(v: &T) -> Value {
    serde_json::to_value(v).unwrap()
}

#[test]
fn an_enum_value_without_a_name_is_logged_as_its_number_and_reads_back() {
    let p = Pose {
        status: 77,
        ..Pose::default()
    };
    let text = serde_json::to_string(&p).unwrap();
    assert!(text.contains(r#""status":77"#), "{text}");
    let back: Pose = serde_json::from_str(&text).unwrap();
    assert_eq!(back.status, 77);
    let e = serde_json::from_str::<Pose>(&text.replace("77", r#""sideways""#)).unwrap_err();
    assert!(
        e.to_string()
            .contains("unknown PoseStatus `sideways` (known: valid, stale, lost)"),
        "{e}"
    );
}

#[test]
fn the_wire_form_of_older_logs_still_reads() {
    // What a log written before the log form held: enums as numbers, the name as bytes,
    // padding, full cable arrays.
    let mut name = vec![0u8; NAME_LEN];
    name[..5].copy_from_slice(b"mocap");
    let old = serde_json::json!({
        "header": {"seq": 1, "tick": 2, "t_meas_ns": 3, "t_pub_ns": 4},
        "name": name, "pid": 9, "state": 4, "ticks": 5, "rejected": 0,
        "deadline_misses": 0, "dropped": 0, "fault": 2, "slot": 4294967295u32,
        "fault_tick": 7, "fault_time_ns": 8, "fault_value": 1.5, "rate_hz": 10.0,
        "hop_p99_us": 0.0, "late_commands": 0
    });
    let h: Health = serde_json::from_value(old).unwrap();
    assert_eq!(
        (h.name_str(), h.state(), h.fault(), h.controller_slot()),
        (
            "mocap".to_string(),
            Ok(NodeState::Fault),
            Ok(FaultKind::LostTracking),
            None
        )
    );
    let old = serde_json::json!({
        "header": {"seq": 1, "tick": 2, "t_meas_ns": 3, "t_pub_ns": 4},
        "n_cables": 2, "_pad": 0,
        "tension_n": [1.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        "cable_length_m": [3.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    });
    let s: SensorFrame = serde_json::from_value(old).unwrap();
    assert_eq!(
        (s.n_cables, s.tension_n[1], s.cable_length_m[0]),
        (2, 2.0, 3.0)
    );
    let nine = serde_json::json!({
        "header": {"seq": 1, "tick": 2, "t_meas_ns": 3, "t_pub_ns": 4},
        "n_cables": 2, "tension_n": (vec![0.0f64; 9]), "cable_length_m": []
    });
    let e = serde_json::from_value::<SensorFrame>(nine).unwrap_err();
    assert!(e.to_string().contains("more than 8 cables"), "{e}");
}
