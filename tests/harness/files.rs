//! Scratch folders, fixtures, and launch files made from the shipped one.

use std::path::{Path, PathBuf};

use crate::bins::bin_dir;

/// A fresh folder for one test's logs inside the target dir (beside the
/// binaries, under `test-scratch/`). Removed when the test passes, kept for
/// inspection when it fails.
pub struct Scratch {
    pub dir: PathBuf,
    keep: bool,
}

impl Scratch {
    /// `<target>/<profile>/test-scratch/<name>`, emptied first.
    pub fn new(name: &str) -> Result<Self, String> {
        let dir = bin_dir().join("test-scratch").join(name);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        Ok(Self { dir, keep: false })
    }

    /// Like [`Scratch::new`] but never removed (for runs shared by several tests).
    pub fn kept(name: &str) -> Result<Self, String> {
        let mut s = Self::new(name)?;
        s.keep = true;
        Ok(s)
    }

    /// A path inside the folder.
    pub fn path(&self, file: &str) -> PathBuf {
        self.dir.join(file)
    }

    /// Files in the folder whose name starts with `stem.` and ends with `.log`:
    /// the per-process output files `taut up` creates when it starts a process.
    pub fn process_logs(&self, stem: &str) -> Vec<String> {
        let Ok(rd) = std::fs::read_dir(&self.dir) else {
            return Vec::new();
        };
        let mut v: Vec<String> = rd
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with(&format!("{stem}.")) && n.ends_with(".log"))
            .collect();
        v.sort();
        v
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if !self.keep && !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
    }
}

/// A file of the repository, by its path from the repository's root.
pub fn repo_file(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel)
}

/// A fixture: `tests/fixtures/<rel>`, as a string for an argument list.
pub fn fixture(rel: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(rel)
        .display()
        .to_string()
}

/// Writes `dir/launch.toml`: the shipped `launch/sim.toml` with some keys set. `edits`
/// are (section, key, TOML value): section `run` or a process name. A key already
/// present is replaced, else added. `extra` is appended verbatim (more `[[process]]`
/// tables). Returns its path as a string for an argument list.
pub fn launch_file(
    dir: &Path,
    edits: &[(&str, &str, &str)],
    extra: &str,
) -> Result<String, String> {
    let src = repo_file("launch/sim.toml");
    let text = std::fs::read_to_string(&src).map_err(|e| format!("{}: {e}", src.display()))?;
    let mut sections: Vec<String> = text.split("[[process]]").map(str::to_string).collect();
    for (section, key, value) in edits {
        let target = sections.iter_mut().enumerate().find(|(i, s)| {
            if *section == "run" {
                *i == 0
            } else {
                s.contains(&format!("name = \"{section}\"\n"))
            }
        });
        let Some((_, s)) = target else {
            return Err(format!("no section `{section}` in the launch file"));
        };
        let mut lines: Vec<String> = s.lines().map(str::to_string).collect();
        let is_key = |l: &String| l.split('=').next().map(str::trim) == Some(key);
        let new = format!("{key} = {value}");
        match lines.iter_mut().find(|l| is_key(l)) {
            Some(l) => *l = new,
            None => {
                let at = lines
                    .iter()
                    .rposition(|l| !l.trim().is_empty())
                    .map_or(lines.len(), |p| p + 1);
                lines.insert(at, new);
            }
        }
        *s = lines.join("\n") + "\n\n";
    }
    let out = dir.join("launch.toml");
    let body = sections.join("[[process]]") + "\n" + extra;
    std::fs::write(&out, body).map_err(|e| format!("{}: {e}", out.display()))?;
    Ok(out.display().to_string())
}
