//! The help and the README against the code: every command is listed by `taut --help`,
//! every `--law` lists every law, and the README's command table names exactly the
//! options clap defines, so neither can drift from the other. Runs `taut … --help` of
//! the real binary (no process set).

use std::collections::{BTreeMap, BTreeSet};
use taut::control::LawKind;
use taut_tests::{repo_file, run_taut, Scratch};

fn help(dir: &Scratch, path: &[&str]) -> Result<String, String> {
    let mut args: Vec<String> = path.iter().map(|s| s.to_string()).collect();
    args.push("--help".into());
    let r = run_taut(&args, &dir.dir)?;
    if !r.status.success() {
        return Err(format!("--help failed:\n{r}"));
    }
    Ok(r.stdout)
}

/// The names under `Commands:` of a help text (without `help`).
fn commands(help: &str) -> Vec<String> {
    help.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .map(str::to_string)
        .collect()
}

/// Every `--long` option word in `text` (`--law`, `--min-on-time`).
fn long_options(text: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let b = text.as_bytes();
    let mut i = 0;
    while let Some(at) = text[i..].find("--") {
        let start = i + at + 2;
        let mut end = start;
        while end < b.len()
            && (b[end].is_ascii_lowercase() || b[end].is_ascii_digit() || b[end] == b'-')
        {
            end += 1;
        }
        let before_ok = start < 3 || !b[start - 3].is_ascii_alphanumeric();
        if end > start && b[start].is_ascii_lowercase() && before_ok {
            out.insert(text[start - 2..end].to_string());
        }
        i = end.max(start);
    }
    out
}

/// The options a help text defines: its option lines' `--long` (not --help, --version).
fn defined_options(help: &str) -> BTreeSet<String> {
    // An option's line is indented 2 (`  -s, --long`) or 6 (`      --long`) columns;
    // descriptions and the text after the options are indented otherwise.
    help.lines()
        .filter(|l| {
            l.starts_with("      --") || (l.starts_with("  -") && l.get(4..6) == Some(", "))
        })
        .map(str::trim_start)
        .filter_map(|l| {
            long_options(
                l.split_whitespace()
                    .take(2)
                    .collect::<Vec<_>>()
                    .join(" ")
                    .as_str(),
            )
            .into_iter()
            .next()
        })
        .filter(|o| o != "--help" && o != "--version")
        .collect()
}

/// Every command path (`up`, `swap controller`) with its defined options.
fn clap_options(dir: &Scratch) -> Result<BTreeMap<String, BTreeSet<String>>, String> {
    let mut out = BTreeMap::new();
    for c in commands(&help(dir, &[])?) {
        let h = help(dir, &[&c])?;
        let subs = commands(&h);
        if subs.is_empty() {
            out.insert(c.clone(), defined_options(&h));
        }
        for s in subs {
            out.insert(format!("{c} {s}"), defined_options(&help(dir, &[&c, &s])?));
        }
    }
    Ok(out)
}

/// The README's command table: each `taut …` row's command path and the options of its
/// first cell, rows of one command joined.
fn readme_options() -> Result<BTreeMap<String, BTreeSet<String>>, String> {
    let path = repo_file("README.md");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut out: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for row in text.lines().filter(|l| l.starts_with("| `taut ")) {
        let cell = row[3..].split("` |").next().unwrap_or("");
        let words: Vec<&str> = cell
            .split_whitespace()
            .skip(1)
            .take_while(|w| w.chars().all(|c| c.is_ascii_lowercase()))
            .collect();
        out.entry(words.join(" "))
            .or_default()
            .extend(long_options(cell));
    }
    Ok(out)
}

/// Contract: the README's command table has a row for every command and names exactly
/// the options clap defines for it (none missing, none that does not exist). A
/// regression: eleven options missing from the table, and a table that could drift.
#[test]
fn the_readme_command_table_names_every_option_of_every_command() -> Result<(), String> {
    let dir = Scratch::new("help-readme")?;
    let clap = clap_options(&dir)?;
    let readme = readme_options()?;
    assert!(clap.len() >= 14, "too few commands read: {clap:?}");
    let mut wrong = Vec::new();
    for (cmd, defined) in &clap {
        let Some(listed) = readme.get(cmd) else {
            wrong.push(format!("`taut {cmd}`: no row in the README's table"));
            continue;
        };
        let missing: Vec<_> = defined.difference(listed).collect();
        let unknown: Vec<_> = listed.difference(defined).collect();
        if !missing.is_empty() {
            wrong.push(format!("`taut {cmd}`: not in the README: {missing:?}"));
        }
        if !unknown.is_empty() {
            wrong.push(format!(
                "`taut {cmd}`: in the README, not an option: {unknown:?}"
            ));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    Ok(())
}

/// Contract: `taut --help` lists every command, both in its command list and in its
/// description's first line (which names none in particular), and every `--law` help
/// names every law. A regression: "The taut command-line tool: sim, up, report, stop"
/// over twelve commands; `--law` listing three or four of eight laws.
#[test]
fn the_help_lists_every_command_and_every_law() -> Result<(), String> {
    let dir = Scratch::new("help-laws")?;
    let top = help(&dir, &[])?;
    for c in [
        "up",
        "sim",
        "report",
        "stop",
        "swap",
        "status",
        "go",
        "hold",
        "arm",
        "bench",
        "track",
        "drives",
        "workspace",
        "calibrate",
    ] {
        assert!(
            commands(&top).iter().any(|x| x == c),
            "`taut --help` lacks {c}:\n{top}"
        );
    }
    assert!(!top.contains("sim, up, report, stop."), "{top}");
    for path in [&["up"][..], &["sim"], &["swap", "controller"]] {
        let h = help(&dir, path)?;
        // The option's own lines (the usage line names --law too).
        let law = h
            .split("\n      --law ")
            .nth(1)
            .and_then(|t| t.split("\n      --").next())
            .unwrap_or("");
        for l in LawKind::ALL {
            assert!(
                law.contains(l.name()),
                "`taut {} --help`: --law does not name {}:\n{law}",
                path.join(" "),
                l.name()
            );
        }
    }
    Ok(())
}

/// Contract: the help promises only what the code does: `taut swap controller` does
/// not promise a swap without a missed tick (on a loaded machine it can cost a few),
/// and `taut bench` states the rate range its --rate takes. A regression: "without a
/// missed tick"; "1 kHz, 2 kHz and 5 kHz are supported".
#[test]
fn the_help_promises_only_what_the_code_does() -> Result<(), String> {
    let dir = Scratch::new("help-promises")?;
    let swap = help(&dir, &["swap", "controller"])?;
    assert!(!swap.contains("without a missed tick"), "{swap}");
    let bench = help(&dir, &["bench"])?;
    assert!(!bench.contains("2 kHz and 5 kHz"), "{bench}");
    assert!(bench.contains("10 to 10000 Hz"), "{bench}");
    Ok(())
}

/// Contract: every command that has `--json` gives its refusal as one JSON value on
/// stdout, `{"ok": false, "error": ..., "reason": ...}`, and exits non-zero; a bad
/// command line too. A regression: `--json` refusals as plain text on stderr only.
#[test]
fn every_json_command_refuses_in_json() -> Result<(), String> {
    let dir = Scratch::new("help-json-refusals")?;
    let prefix = taut_tests::unique_prefix("jsonref");
    let missing = dir.path("missing.toml").display().to_string();
    let missing_log = dir.path("missing.mcap").display().to_string();
    let p = prefix.as_str();
    let cases: Vec<Vec<&str>> = vec![
        vec!["status", "--prefix", p],
        vec!["stop", "--prefix", p],
        vec!["go", "hold", "--prefix", p],
        vec!["hold", "--prefix", p],
        vec!["arm", "--prefix", p],
        vec!["swap", "controller", "--law", "pid", "--prefix", p],
        vec!["report", &missing_log],
        vec!["calibrate", &missing_log],
        vec!["sim", "--world", &missing],
        vec!["sim", "--law", "no-such-law"],
        vec!["up", "--prefix", p, "--robot", &missing],
        vec!["workspace", "--robot", &missing],
        vec!["track", "nonsense:source", "--prefix", p],
        vec!["drives", "probe", "nonsense"],
        vec!["bench", "--rate", "1"],
    ];
    for case in cases {
        let mut args: Vec<String> = case.iter().map(|s| s.to_string()).collect();
        args.push("--json".into());
        let r = run_taut(&args, &dir.dir)?;
        assert!(!r.status.success(), "refused:\n{r}");
        let v = r.json()?;
        assert_eq!(v["ok"], false, "{r}");
        let error = v["error"].as_str().unwrap_or("");
        assert!(!error.is_empty() && v["reason"].is_string(), "{r}");
    }
    Ok(())
}
