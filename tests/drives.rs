//! `taut drives probe` as a user runs it: the real binary against the project's fake
//! ADS server (started in this test process, on the loopback).

use serde_json::Value;
use taut::drive::ads_server::{AdsServer, Fault};
use taut::drive::plc_type::{Elem, PlcType};
use taut::drive::symbols::{Role, SymbolMap};
use taut_tests::{run_taut, Scratch, TautRun};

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
    assert_eq!(v["reads"], 1000);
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
    plc.set_state(ads::AdsState::Config);
    let r = probe(&plc.spec(), &["--json"], &scratch);
    assert!(!r.status.success() && r.stderr.contains("not RUN"), "{r}");
    assert_eq!(json(&r)["plc_state"], "Config");
    let r = probe("ads:127.0.0.1/1.2.3:851", &[], &scratch);
    assert!(
        !r.status.success() && r.stderr.contains("six numbers"),
        "{r}"
    );
}
