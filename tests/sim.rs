//! `taut sim` as a user runs it: the real binary, its exit status, its words and its JSON.
//! Everything here runs in one process and in seconds (no process set).

use serde_json::Value;
use taut_tests::{axes, run_taut, Scratch, TautRun};

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

fn sim(args: &[&str], dir: &Scratch) -> Result<TautRun, String> {
    let mut a = s(&["sim"]);
    a.extend(s(args));
    run_taut(&a, &dir.dir)
}

/// `--compare --json`: one JSON object per line, one line per law.
fn per_law(run: &TautRun) -> Result<Vec<Value>, String> {
    run.stdout
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).map_err(|e| format!("not JSON ({e}): {l}\n{run}")))
        .collect()
}

fn rmse(v: &Value, key: &str) -> Result<[f64; 3], String> {
    axes(&v[key]).ok_or(format!("no `{key}` in {v}"))
}

fn law<'a>(runs: &'a [Value], name: &str) -> Result<&'a Value, String> {
    runs.iter()
        .find(|v| v["law"] == name)
        .ok_or(format!("no run of {name}"))
}

/// Contract (the paper's own conditions): `taut sim --world paper --rate 40 --compare
/// --json` prints one object per law, each naming the world; against truth, per axis,
/// SMC-HT < PID < OLC with SMC-HT at least 50 % below PID, and smc-ht-dob below SMC-HT.
/// A regression: a world that is not the paper's co-simulation, or the velocity source
/// not reaching the laws.
#[test]
fn paper_world_at_40_hz_ranks_the_laws_as_table_i_does_with_smc_ht_half_of_pid(
) -> Result<(), String> {
    let dir = Scratch::new("sim-paper")?;
    let run = sim(
        &["--world", "paper", "--rate", "40", "--compare", "--json"],
        &dir,
    )?;
    assert!(run.status.success(), "{run}");
    let runs = per_law(&run)?;
    assert_eq!(runs.len(), 4, "{run}");
    for v in &runs {
        assert_eq!(v["world"], "paper", "{v}");
        assert_eq!(v["velocity_source"], "measured", "{v}");
        assert_eq!(v["rate_hz"].as_f64(), Some(40.0), "{v}");
    }
    let [dob, smc, pid, olc] = [
        rmse(law(&runs, "smc-ht-dob")?, "rmse_truth_mm")?,
        rmse(law(&runs, "smc-ht")?, "rmse_truth_mm")?,
        rmse(law(&runs, "pid")?, "rmse_truth_mm")?,
        rmse(law(&runs, "olc")?, "rmse_truth_mm")?,
    ];
    eprintln!("truth mm: dob {dob:.3?} smc-ht {smc:.3?} pid {pid:.3?} olc {olc:.3?}");
    for i in 0..3 {
        assert!(
            dob[i] < smc[i] && smc[i] < pid[i] && pid[i] < olc[i],
            "axis {i}: {run}"
        );
        assert!(
            1.0 - smc[i] / pid[i] >= 0.5,
            "axis {i}: SMC-HT vs PID {}",
            smc[i] / pid[i]
        );
    }
    let vs = &law(&runs, "smc-ht")?["vs_pid_truth_pct"];
    assert!(
        axes(vs).is_some_and(|v| v.iter().all(|p| *p >= 50.0)),
        "{vs}"
    );
    Ok(())
}

/// Contract: `taut sim --json` is one object with a `world` key (and the figures the
/// process-set tests compare with). A regression: scripts that cannot tell which world
/// a number came from.
#[test]
fn sim_json_names_the_world_it_ran_in() -> Result<(), String> {
    let dir = Scratch::new("sim-json")?;
    let run = sim(&["--json"], &dir)?;
    assert!(run.status.success(), "{run}");
    let v = run.json()?;
    assert_eq!(v["world"], "lab", "{v}");
    assert_eq!(v["law"], "smc-ht", "{v}");
    assert!(v["ticks"].as_u64().is_some_and(|t| t > 0), "{v}");
    rmse(&v, "rmse_mm")?;
    rmse(&v, "rmse_truth_mm")?;
    Ok(())
}

/// Contract: gains the sampled loop cannot stand at the rate are refused before
/// anything runs, naming the file, the key and the reason (and the override);
/// `--allow-unstable-gains` runs them, saying so, and the saturation they cause latches a
/// fault (non-zero exit). A regression: absurd gains running silently to a 479 mm error.
#[test]
fn unstable_gains_are_refused_naming_file_key_and_reason_unless_overridden() -> Result<(), String> {
    let dir = Scratch::new("sim-unstable")?;
    let text = taut::control::GAINS_SIM.replace(
        "k_ns_per_m = [30.0, 30.0, 30.0]",
        "k_ns_per_m = [1e9, 1e9, 1e9]",
    );
    let file = dir.path("huge.toml");
    std::fs::write(&file, text).map_err(|e| e.to_string())?;
    let f = file.display().to_string();
    let run = sim(&["--gains", &f, "--json"], &dir)?;
    assert!(!run.status.success(), "accepted:\n{run}");
    for word in [
        f.as_str(),
        "smc_ht.k_ns_per_m",
        "unstable",
        "1000 Hz",
        "--allow-unstable-gains",
    ] {
        assert!(run.stderr.contains(word), "`{word}` missing:\n{run}");
    }
    assert!(run.printed_only_a_refusal(), "printed a result:\n{run}");
    // Run anyway, they saturate every tick: the run says so, latches what the process
    // set latches and exits non-zero (issue 7 §4).
    // On the equivalent-cable robot (one cable per drive): on the pairs robot a pair's
    // cable can go slack, so driveio's measured-tension latch may come first.
    let run = sim(
        &[
            "--gains",
            &f,
            "--json",
            "--allow-unstable-gains",
            "--robot",
            "lab-6c3d",
        ],
        &dir,
    )?;
    assert!(!run.status.success(), "{run}");
    let v = run.json()?;
    assert_eq!(v["fault"]["node"], "tension", "{v}");
    let notes = v["notices"].as_array().cloned().unwrap_or_default();
    assert!(
        notes
            .iter()
            .any(|n| n.as_str().is_some_and(|n| n.contains("running anyway"))),
        "{v}"
    );
    Ok(())
}

/// Contract: an observer cutoff the rate cannot carry (above rate/2π) is lowered to the
/// limit, and the run says so, naming the key. A regression: a 25 Hz pole run at a rate
/// whose Nyquist limit is below it.
#[test]
fn an_observer_cutoff_the_rate_cannot_carry_is_lowered_and_reported() -> Result<(), String> {
    let dir = Scratch::new("sim-cutoff")?;
    let run = sim(&["--rate", "100"], &dir)?;
    assert!(run.status.success(), "{run}");
    for word in [
        "note:",
        "velocity_filter.cutoff_hz",
        "25 Hz",
        "100 Hz",
        "15.915 Hz",
    ] {
        assert!(run.stderr.contains(word), "`{word}` missing:\n{run}");
    }
    let run = sim(&["--rate", "100", "--json"], &dir)?;
    let v = run.json()?;
    assert_eq!(v["notices"].as_array().map(Vec::len), Some(1), "{v}");
    Ok(())
}

/// Contract: smc-ht-dob rejects a 30 % heavier payload (`--plant` with mass_kg = 1.3)
/// to 0.5 mm per axis against truth, where SMC-HT sags by the payload over KΛ.
/// A regression: the estimate not reaching the law, or `--plant` replacing the world.
#[test]
fn smc_ht_dob_rejects_a_30_percent_heavier_payload_given_as_a_plant_file() -> Result<(), String> {
    let dir = Scratch::new("sim-heavy")?;
    let file = dir.path("heavy.toml");
    std::fs::write(&file, "mass_kg = 1.3\n").map_err(|e| e.to_string())?;
    let f = file.display().to_string();
    let run = sim(&["--plant", &f, "--compare", "--json"], &dir)?;
    assert!(run.status.success(), "{run}");
    let runs = per_law(&run)?;
    let (dob, smc) = (
        rmse(law(&runs, "smc-ht-dob")?, "rmse_truth_mm")?,
        rmse(law(&runs, "smc-ht")?, "rmse_truth_mm")?,
    );
    eprintln!("heavy payload, truth mm: dob {dob:.3?} smc-ht {smc:.3?}");
    assert!(dob.iter().all(|v| *v <= 0.5), "{dob:?}");
    assert!(smc[2] > 3.0, "{smc:?}");
    Ok(())
}

/// Contract: an unknown world is refused naming what was given and what exists.
#[test]
fn an_unknown_world_is_refused_naming_it() -> Result<(), String> {
    let dir = Scratch::new("sim-world")?;
    let run = sim(&["--world", "moon"], &dir)?;
    assert!(!run.status.success(), "{run}");
    for word in ["moon", "lab", "paper"] {
        assert!(run.stderr.contains(word), "`{word}` missing:\n{run}");
    }
    Ok(())
}

/// Contract: a reader that stops reading (`taut sim --json | head -1`) ends `taut sim`
/// quietly: no panic, no message, exit 0. Here the pipe is closed before anything is
/// printed. A regression: "failed printing to stdout: Broken pipe" as a panic, exit 101.
#[test]
fn a_closed_stdout_ends_taut_sim_quietly() -> Result<(), String> {
    use std::process::{Command, Stdio};
    let dir = Scratch::new("sim-pipe")?;
    let exe = taut_tests::ensure_built()?.join("taut");
    let mut child = Command::new(exe)
        .args(["sim", "--json", "--trajectory", "hold"])
        .current_dir(&dir.dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| e.to_string())?;
    drop(child.stdout.take());
    let out = child.wait_with_output().map_err(|e| e.to_string())?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!stderr.contains("Broken pipe"), "{stderr}");
    assert!(out.status.success(), "{:?}\n{stderr}", out.status);
    Ok(())
}
