//! `taut report LOG --extract DIR`: the files the run was made from, stored in its
//! log, written out, and the `taut up` command that reruns it.

use anyhow::{bail, Context};
use std::path::{Path, PathBuf};
use taut::mcaplog::meta;
use taut::runlog::RunLog;

/// Writes every attachment of `log` into `dir` and prints how to rerun the run. A file
/// that already exists there refuses the whole extraction, before anything is written,
/// unless `force`.
pub fn extract(log: &RunLog, dir: &Path, json: bool, force: bool) -> anyhow::Result<()> {
    if log.attachments.is_empty() {
        bail!(
            "{} holds no attachments: it was written without the run's files (`taut-logger \
             --attach`), so it cannot be rerun from the log alone",
            log.path().display()
        );
    }
    let mut files: Vec<(&str, PathBuf)> = Vec::new();
    for a in &log.attachments {
        let mut f = dir.join(a.file_name());
        // A name stored twice keeps both files: the later one gets a number.
        for n in 2.. {
            if !files.iter().any(|(_, g)| *g == f) {
                break;
            }
            f = dir.join(format!("{n}.{}", a.file_name()));
        }
        files.push((a.name.as_str(), f));
    }
    let existing: Vec<String> = files
        .iter()
        .filter(|(_, f)| f.exists())
        .map(|(_, f)| f.display().to_string())
        .collect();
    if !force && !existing.is_empty() {
        bail!(
            "--extract {}: {} already exist{}: nothing written (--force overwrites)",
            dir.display(),
            existing.join(", "),
            if existing.len() == 1 { "s" } else { "" }
        );
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for (a, (_, f)) in log.attachments.iter().zip(&files) {
        std::fs::write(f, &a.data).with_context(|| format!("writing {}", f.display()))?;
    }
    let rerun = rerun_command(log, &files);
    if json {
        let files: serde_json::Map<String, serde_json::Value> = files
            .iter()
            .map(|(n, f)| (n.to_string(), f.display().to_string().into()))
            .collect();
        let v = serde_json::json!({ "log": log.path().display().to_string(), "files": files, "rerun": rerun });
        crate::out::json_pretty(&v)?;
    } else {
        for (name, f) in &files {
            println!("{name:<13}{}", f.display());
        }
        println!("rerun        {rerun}");
    }
    Ok(())
}

/// `taut up ...` with the extracted files and the run's law and rate.
pub fn rerun_command(log: &RunLog, files: &[(&str, PathBuf)]) -> String {
    let file = |n: &str| {
        files
            .iter()
            .find(|f| f.0 == n)
            .map(|f| f.1.display().to_string())
    };
    let mut cmd = vec!["taut".to_string(), "up".into()];
    cmd.extend(file("launch"));
    for (flag, name) in [("--robot", "robot"), ("--gains", "gains")] {
        if let Some(f) = file(name) {
            cmd.extend([flag.to_string(), f]);
        }
    }
    if let Some(t) = file("trajectory").or_else(|| log.run.get("trajectory").cloned()) {
        cmd.extend(["--trajectory".into(), t]);
    }
    for (flag, key) in [("--law", "law"), ("--rate", "rate_hz")] {
        if let Some(v) = log.run.get(key) {
            cmd.extend([flag.to_string(), v.clone()]);
        }
    }
    if log.run.get(meta::LOCKSTEP).is_some_and(|v| v == "true") {
        cmd.push("--lockstep".into());
    }
    cmd.join(" ")
}
