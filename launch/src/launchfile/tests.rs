//! Tests of launch-file loading and argument expansion.
use super::*;

fn parse(text: &str) -> Result<Launch, ConfigError> {
    let file: LaunchFile = taut::config::parse_toml("t.toml", text)?;
    Launch::validate(PathBuf::from("t.toml"), file)
}

#[test]
fn shipped_launch_file_is_valid() {
    let l = Launch::builtin();
    assert!(l.is_ok(), "{l:?}");
}

#[test]
fn unknown_key_in_a_process_is_named() {
    let e = parse("[[process]]\nname = \"a\"\nbinary = \"b\"\nrestat = \"always\"\n").err();
    assert_eq!(e.map(|e| e.key), Some("process[0].restat".into()));
}

#[test]
fn bad_restart_policy_is_refused() {
    let e = parse("[[process]]\nname = \"a\"\nbinary = \"b\"\nrestart = \"sometimes\"\n").err();
    assert!(e.map(|e| e.reason.contains("sometimes")).unwrap_or(false));
}

#[test]
fn duplicate_name_and_unknown_placeholder_are_refused() {
    let e = parse(
        "[[process]]\nname = \"a\"\nbinary = \"b\"\n[[process]]\nname = \"a\"\nbinary = \"c\"\n",
    )
    .err();
    assert_eq!(e.map(|e| e.key), Some("process[1].name".into()));
    let e = parse("[[process]]\nname = \"a\"\nbinary = \"b\"\nargs = [\"{rat}\"]\n").err();
    assert_eq!(e.as_ref().map(|e| e.key.as_str()), Some("process[0].args"));
}

#[test]
fn a_rate_outside_the_design_range_is_refused_with_the_reason() {
    for rate in ["0.0", "1e9", "1.0"] {
        let e = parse(&format!(
            "[run]\nrate_hz = {rate}\n[[process]]\nname = \"a\"\nbinary = \"b\"\n"
        ))
        .err();
        assert_eq!(
            e.as_ref().map(|e| e.key.as_str()),
            Some("run.rate_hz"),
            "{rate}"
        );
        assert!(e.is_some_and(|e| e.reason.contains("from 10 to 10000")));
    }
}

#[test]
fn waits_of_the_launcher_are_bounded_in_the_file() {
    let e = parse("[run]\nstop_grace_s = 1e308\n[[process]]\nname = \"a\"\nbinary = \"b\"\n").err();
    assert_eq!(e.as_ref().map(|e| e.key.as_str()), Some("run.stop_grace_s"));
    assert!(e.is_some_and(|e| e.reason.contains("at most 60 s") && e.reason.contains("1e308")));
}

#[test]
fn standby_is_no_longer_a_placeholder() {
    let e = parse("[[process]]\nname = \"a\"\nbinary = \"b\"\nargs = [\"{standby}\"]\n").err();
    assert!(e.is_some_and(|e| e.reason.contains("unknown placeholder `{standby}`")));
    let e = parse("[[process]]\nname = \"a\"\nbinary = \"b\"\nargs = [\"x{rate}{bad}\"]\n").err();
    assert!(
        e.is_some_and(|e| e.reason.contains("`{bad}`")),
        "every placeholder is checked"
    );
}

#[test]
fn roles_come_from_the_key_the_binary_or_the_name_and_missing_ones_are_named() {
    let l = parse(
        "[[process]]\nname = \"a\"\nbinary = \"/x/taut-planner\"\n\
         [[process]]\nname = \"logger\"\nbinary = \"my-logger\"\n\
         [[process]]\nname = \"cam\"\nrole = \"mocap\"\nbinary = \"vrpn\"\n\
         [[process]]\nname = \"helper\"\nbinary = \"/bin/sh\"\n",
    );
    let l = match l {
        Ok(l) => l,
        Err(e) => panic!("{e}"),
    };
    let roles: Vec<_> = l.file.process.iter().map(|p| p.role()).collect();
    assert_eq!(
        roles,
        vec![
            Some(Role::Planner),
            Some(Role::Logger),
            Some(Role::Mocap),
            None
        ]
    );
    assert_eq!(
        l.missing_roles(),
        vec![Role::Controller, Role::Tension, Role::Driveio]
    );
    let shipped = Launch::builtin().map(|l| l.missing_roles());
    assert_eq!(shipped, Ok(vec![]));
}

#[test]
fn placeholders_expand_and_empty_ones_drop() {
    let v = vars();
    let a = expand(
        &[
            "--law".into(),
            "{law}".into(),
            "{lockstep}".into(),
            "--rate={rate}".into(),
        ],
        &v,
    );
    assert_eq!(a, vec!["--law", "pid", "--rate=500"]);
}

fn vars() -> Vars {
    Vars {
        robot: Some("r.toml".into()),
        sim_robot: None,
        law: "pid".into(),
        trajectory: "triangle".into(),
        world: "lab".into(),
        mocap: "sim".into(),
        gains: "sim".into(),
        rate: "500".into(),
        log: "x.mcap".into(),
        lockstep: false,
        drives: "sim".into(),
        fk_divergence_fault_mm: "5".into(),
        workspace_margin: "0".into(),
        attach: Attachments {
            robot: Some("builtin:lab-6c3d".into()),
            gains: Some("builtin:sim".into()),
            launch: Some("launch/sim.toml".into()),
            trajectory: None,
        },
    }
}

fn args(a: &[&str]) -> Vec<String> {
    a.iter().map(|s| s.to_string()).collect()
}

#[test]
fn the_built_in_robot_drops_the_robot_flag_so_each_process_uses_its_default() {
    let mut v = vars();
    v.robot = None;
    let a = expand(
        &args(&["--robot", "{robot}", "--rate", "{rate}", "{lockstep}"]),
        &v,
    );
    assert_eq!(a, vec!["--rate", "500"]);
    v.lockstep = true;
    let a = expand(
        &args(&["--rate", "{rate}", "{lockstep}", "--robot={robot}"]),
        &v,
    );
    assert_eq!(a, vec!["--rate", "500", "--lockstep"]);
}

#[test]
fn attachments_expand_after_an_attach_flag_or_alone_and_drop_without_a_file() {
    let v = vars();
    let a = expand(
        &args(&[
            "--out",
            "{log}",
            "--attach",
            "{robot_attach}",
            "{gains_attach}",
            "--attach",
            "{trajectory_attach}",
            "{launch_attach}",
        ]),
        &v,
    );
    assert_eq!(
        a,
        vec![
            "--out",
            "x.mcap",
            "--attach",
            "robot=builtin:lab-6c3d",
            "--attach=gains=builtin:sim",
            "--attach=launch=launch/sim.toml",
        ]
    );
}

#[test]
fn every_listed_placeholder_has_a_value_and_no_other_one_does() {
    let v = vars();
    for ph in PLACEHOLDERS {
        assert!(v.value(ph).is_some(), "{ph} is listed but has no value");
    }
    assert!(v.value("{standby}").is_none());
}

#[test]
fn bad_wake_and_real_time_settings_are_refused_naming_the_field() {
    for (line, key, why) in [
        ("wake = \"busy\"", "process[0].wake", "low-latency"),
        ("sched = \"fifo:0\"", "process[0].sched", "1..=99"),
        ("sched = \"deadline\"", "process[0].sched", "fifo:PRIO"),
        ("cpus = \"3-1\"", "process[0].cpus", "bad CPU range"),
    ] {
        let e = parse(&format!(
            "[[process]]\nname = \"a\"\nbinary = \"b\"\n{line}\n"
        ))
        .err();
        assert_eq!(e.as_ref().map(|e| e.key.as_str()), Some(key), "{line}");
        assert!(e.is_some_and(|e| e.reason.contains(why)), "{line}");
    }
    let e = parse("[run]\nwake = \"spin\"\n[[process]]\nname = \"a\"\nbinary = \"b\"\n").err();
    assert_eq!(e.map(|e| e.key), Some("run.wake".into()));
}

#[test]
fn wake_and_real_time_keys_reach_the_process_environment() {
    let l = parse(
        "[run]\nwake = \"low-latency\"\nrealtime_strict = true\n\
         [[process]]\nname = \"a\"\nbinary = \"b\"\nsched = \"fifo:50\"\ncpus = \"1\"\nmlockall = true\n\
         [[process]]\nname = \"c\"\nbinary = \"d\"\nwake = \"event\"\n",
    );
    let l = l.as_ref().map_err(|e| e.to_string());
    let env = |i: usize, wake: Option<&str>| -> Vec<(String, String)> {
        l.as_ref()
            .map(|l| {
                l.file.process[i].runtime_env(&l.file.run, wake.and_then(|w| w.parse().ok()), None)
            })
            .unwrap_or_default()
    };
    let pairs = |v: &[(&str, &str)]| -> Vec<(String, String)> {
        v.iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect()
    };
    assert_eq!(
        env(0, None),
        pairs(&[
            ("TAUT_WAKE", "low-latency"),
            ("TAUT_SCHED", "fifo:50"),
            ("TAUT_CPUS", "1"),
            ("TAUT_MLOCKALL", "1"),
            ("TAUT_RT_STRICT", "1"),
        ])
    );
    assert_eq!(env(1, None)[0], ("TAUT_WAKE".into(), "event".into()));
    assert_eq!(env(1, Some("low-latency"))[0].1, "low-latency");
}

#[test]
fn the_control_path_policy_reaches_every_process_but_the_logger_and_yields_to_its_own() {
    let l = parse(
        "[[process]]
name = \"log\"
binary = \"taut-logger\"
         [[process]]
name = \"ctl\"
binary = \"taut-controller\"
         [[process]]
name = \"ten\"
binary = \"taut-tension\"
sched = \"rr:20\"
",
    );
    let l = l.as_ref().map_err(|e| e.to_string());
    let sched = |i: usize, control: Option<&str>| -> Option<String> {
        l.as_ref().ok().and_then(|l| {
            l.file.process[i]
                .runtime_env(&l.file.run, None, control.and_then(|c| c.parse().ok()))
                .into_iter()
                .find(|(k, _)| k == "TAUT_SCHED")
                .map(|(_, v)| v)
        })
    };
    assert_eq!(
        l.as_ref().map(|l| l.file.run.control_sched.spelling()),
        Ok("fifo:50".to_string()),
        "the default"
    );
    assert_eq!(
        sched(0, Some("fifo:50")),
        None,
        "the logger keeps the normal policy"
    );
    assert_eq!(sched(1, Some("fifo:50")).as_deref(), Some("fifo:50"));
    assert_eq!(
        sched(1, None),
        None,
        "not resolved (lockstep, not permitted, off)"
    );
    assert_eq!(
        sched(2, Some("fifo:50")).as_deref(),
        Some("rr:20"),
        "its own wins"
    );
    let bad =
        parse("[run]\ncontrol_sched = \"fifo:0\"\n[[process]]\nname = \"a\"\nbinary = \"b\"\n")
            .err()
            .map(|e| e.to_string());
    assert!(
        bad.as_deref()
            .is_some_and(|e| e.contains("run.control_sched") && e.contains("1..=99")),
        "{bad:?}"
    );
}

/// Contract: a set whose roles are ambiguous is refused before anything starts, naming
/// the entries: two processes of one role, two controllers in one slot, a controller
/// node whose name says another slot than its `--slot`. A regression: such a file
/// passed the check and failed 20 s later with "not ready after 20 s".
#[test]
fn ambiguous_roles_and_slots_are_refused_naming_the_entries() {
    let two_mocap = "[[process]]\nname = \"mocap\"\nbinary = \"taut-mocap\"\n[[process]]\nname = \"mocap2\"\nbinary = \"taut-mocap\"\n";
    let e = parse(two_mocap).err();
    assert_eq!(e.as_ref().map(|e| e.key.as_str()), Some("process[1].role"));
    let why = e.map(|e| e.reason).unwrap_or_default();
    assert!(
        why.contains("`mocap2` and process[0] `mocap`") && why.contains("role mocap"),
        "{why}"
    );

    let ctl = |name: &str, node: &str, slot: &str| {
        format!("[[process]]\nname = \"{name}\"\nnode = \"{node}\"\nbinary = \"taut-controller\"\nargs = [\"--slot\", \"{slot}\"]\n")
    };
    let e = parse(&ctl("controller", "controller-a", "b")).err();
    assert_eq!(e.as_ref().map(|e| e.key.as_str()), Some("process[0].node"));
    assert!(e
        .map(|e| e.reason)
        .unwrap_or_default()
        .contains("node `controller-a` runs `--slot b`"));

    let two = ctl("c1", "controller-a", "a") + &ctl("c2", "c2", "a");
    let e = parse(&two).err();
    assert_eq!(e.as_ref().map(|e| e.key.as_str()), Some("process[1].args"));
    assert!(e
        .map(|e| e.reason)
        .unwrap_or_default()
        .contains("both controllers in slot a"));

    let ok = ctl("c1", "controller-a", "a") + &ctl("c2", "controller-b", "b");
    assert!(parse(&ok).is_ok());
    let lab: Result<Launch, ConfigError> =
        Launch::load(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/lab.toml")));
    assert!(lab.is_ok(), "launch/lab.toml: {lab:?}");
}

/// Three processes with the given restart policies, then `groups`.
fn grouped(restarts: [&str; 3], groups: &str) -> Result<Launch, ConfigError> {
    let names = [
        ("controller", "taut-controller"),
        ("tension", "taut-tension"),
        ("driveio", "taut-driveio"),
    ];
    let mut text = String::new();
    for ((name, bin), r) in names.iter().zip(restarts) {
        text.push_str(&format!(
            "[[process]]\nname = \"{name}\"\nbinary = \"{bin}\"\nrestart = \"{r}\"\n"
        ));
    }
    parse(&(text + groups))
}

#[test]
fn a_group_takes_the_most_careful_supervision_of_its_stages_unless_it_sets_its_own() {
    let g = "[[group]]\nname = \"control\"\nstages = [\"controller\", \"tension\", \"driveio\"]\n";
    let l = grouped(["on-failure", "always", "never"], g);
    let Ok(l) = l else {
        panic!("{l:?}");
    };
    let members: Vec<ProcessSpec> = l.file.process.clone();
    let p = group_process(&l.file.group[0], members.clone());
    assert_eq!(
        (p.restart, p.critical, p.binary.as_str()),
        (RestartPolicy::Never, true, "taut-group")
    );
    assert_eq!(p.role(), None, "a group has no role of its own");
    assert_eq!(p.stages().len(), 3);
    let mut own = l.file.group[0].clone();
    own.restart = Some(RestartPolicy::OnFailure);
    assert_eq!(
        group_process(&own, members).restart,
        RestartPolicy::OnFailure
    );
    assert_eq!(
        l.group_of("tension").map(|g| g.name.as_str()),
        Some("control")
    );
    assert!(l.group_of("sim").is_none());
}

#[test]
fn a_bad_group_is_refused_naming_the_key_and_the_reason() {
    let r = ["never"; 3];
    let why = |groups: &str| {
        let e = grouped(r, groups).err();
        e.map(|e| (e.key, e.reason)).unwrap_or_default()
    };
    let (key, reason) = why("[[group]]\nname = \"g\"\nstages = [\"controller\", \"nope\"]\n");
    assert_eq!(key, "group[0].stages");
    assert!(reason.contains("no process `nope`"), "{reason}");
    let (key, reason) = why("[[group]]\nname = \"tension\"\nstages = [\"controller\"]\n");
    assert_eq!(key, "group[0].name");
    assert!(reason.contains("already the name"), "{reason}");
    let (key, reason) = why(
        "[[group]]\nname = \"a\"\nstages = [\"controller\"]\n[[group]]\nname = \"b\"\nstages = [\"tension\", \"controller\"]\n",
    );
    assert_eq!(key, "group[1].stages");
    assert!(reason.contains("already in group `a`"), "{reason}");
    let (_, reason) = why("[[group]]\nname = \"g\"\nstages = []\n");
    assert!(reason.contains("no stage"), "{reason}");
    let (key, _) =
        why("[[group]]\nname = \"g\"\nstages = [\"tension\"]\nrestart_window_s = -1.0\n");
    assert_eq!(key, "group[0].restart_window_s");
    // A wrapper binary: the group would build the stage itself and ignore it.
    let e = parse("[[process]]\nname = \"tension\"\nbinary = \"my-tension\"\nrole = \"tension\"\n[[group]]\nname = \"g\"\nstages = [\"tension\"]\n").err();
    assert!(e.is_some_and(|e| e.reason.contains("not a wrapper")));
    let e = parse("[[process]]\nname = \"sim\"\nbinary = \"taut-sim\"\n[[group]]\nname = \"g\"\nstages = [\"sim\"]\n").err();
    assert!(e.is_some_and(|e| e.reason.contains("stands for the robot")));
}

#[test]
fn a_group_from_the_command_line_is_checked_as_the_files_and_named_by_the_flag() {
    let Ok(mut l) = grouped(["never"; 3], "") else {
        panic!("the set does not load");
    };
    assert!(l.add_groups(&["controller,tension".into()]).is_ok());
    assert_eq!(l.file.group[0].name, "group");
    let e = l.add_groups(&["ctl=tension,driveio".into()]).err();
    let e = e.map(|e| (e.file, e.key, e.reason)).unwrap_or_default();
    assert_eq!((e.0.as_str(), e.1.as_str()), ("taut up --group", "--group"));
    assert!(e.2.contains("already in group `group`"), "{}", e.2);
}

#[test]
fn a_view_table_is_read_on_the_view_and_refused_elsewhere_or_when_bad() {
    let view = "[[process]]\nname = \"view\"\nbinary = \"taut-view\"\n[process.view]\n";
    let l = parse(&format!("{view}bind = \"0.0.0.0:8765\"\nrate_hz = 10.0\n"));
    let keys = l.as_ref().ok().and_then(|l| l.file.process[0].view.clone());
    assert_eq!(
        keys,
        Some(ViewKeys {
            bind: Some("0.0.0.0:8765".into()),
            rate_hz: Some(10.0),
            control: None
        }),
        "{l:?}"
    );
    let e = parse(&format!("{view}bind = \"lab-pc\"\n")).err();
    assert_eq!(
        e.as_ref().map(|e| e.key.as_str()),
        Some("process[0].view.bind")
    );
    assert!(e.is_some_and(|e| e.reason.contains("an IP address and a port")));
    let e = parse(&format!("{view}rate_hz = 120.0\n")).err();
    assert_eq!(
        e.as_ref().map(|e| e.key.as_str()),
        Some("process[0].view.rate_hz")
    );
    let e = parse(
        "[[process]]\nname = \"a\"\nbinary = \"b\"\n[process.view]\nbind = \"127.0.0.1:1\"\n",
    )
    .err();
    assert_eq!(e.as_ref().map(|e| e.key.as_str()), Some("process[0].view"));
    let e = parse(&format!("{view}port = 1\n")).err();
    assert!(e.is_some_and(|e| e.key.contains("port")));
}

/// Contract: `run.fk_divergence_fault_mm` is 0 (off) or within 0.5 ..= 1000 mm, and a
/// value other than mocap's default must reach mocap through its placeholder; each
/// refusal names the key and the reason. A regression: a threshold of 0.1 mm that the
/// camera's noise trips at once, or a launch file whose threshold mocap never sees.
#[test]
fn the_fk_divergence_threshold_is_bounded_and_must_reach_mocap() {
    let mocap = |args: &str| {
        format!("[[process]]\nname = \"mocap\"\nrole = \"mocap\"\nbinary = \"taut-mocap\"\nargs = [{args}]\n")
    };
    for bad in ["0.1", "-1.0", "1e6", "nan"] {
        let e = parse(&format!(
            "[run]\nfk_divergence_fault_mm = {bad}\n{}",
            mocap("\"--fk-fault-mm\", \"{fk_divergence_fault_mm}\"")
        ))
        .err();
        assert_eq!(
            e.as_ref().map(|e| e.key.as_str()),
            Some("run.fk_divergence_fault_mm"),
            "{bad}"
        );
        assert!(e.is_some_and(|e| e.reason.contains("0 (off)")), "{bad}");
    }
    let e = parse(&format!(
        "[run]\nfk_divergence_fault_mm = 2.0\n{}",
        mocap("")
    ))
    .err();
    assert!(
        e.is_some_and(|e| e.key == "run.fk_divergence_fault_mm"
            && e.reason.contains("{fk_divergence_fault_mm}")),
        "a threshold mocap never sees must be refused"
    );
    for ok in ["0.0", "0.5", "2.0", "1000.0"] {
        let l = parse(&format!(
            "[run]\nfk_divergence_fault_mm = {ok}\n{}",
            mocap("\"--fk-fault-mm\", \"{fk_divergence_fault_mm}\"")
        ));
        assert!(l.is_ok(), "{ok}: {l:?}");
    }
    assert!(
        parse(&mocap("")).is_ok(),
        "the default needs no placeholder"
    );
    let mut v = vars();
    v.fk_divergence_fault_mm = "2.5".into();
    let a = expand(
        &["--fk-fault-mm".into(), "{fk_divergence_fault_mm}".into()],
        &v,
    );
    assert_eq!(a, vec!["--fk-fault-mm", "2.5"]);
}
