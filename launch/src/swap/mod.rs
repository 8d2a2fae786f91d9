//! `taut swap controller`: asks the `taut up` running on a prefix, through its request
//! channel, to replace the active controller while the robot moves (`docs/swap.md`),
//! and prints what the launcher measured. Exits non-zero when the swap is refused.
//!
//! Both halves live here: this module is the client; [`request`] is the message it
//! sends, [`server`] the launcher's side, which moves messages to and from
//! [`machine`] (the decisions: shadow, verdict, counting, refusals) and starts the
//! [`successor`]; [`answer`] is the reply.

pub mod answer;
pub mod machine;
pub mod request;
pub mod server;
pub mod successor;

use crate::preflight::resolve_prefix;
use anyhow::{anyhow, bail, Context, Result};
use clap::{Args, Subcommand};
use request::SwapRequest;
use std::path::{Path, PathBuf};
use taut::args::TestFault;
use taut::control::{Gains, LawKind};
use taut::msg::{LauncherResponse, ResponseStatus};

/// Hot-swap a running set's parts.
#[derive(Debug, Args)]
pub struct SwapArgs {
    #[command(subcommand)]
    pub what: SwapWhat,
}

#[derive(Debug, Subcommand)]
pub enum SwapWhat {
    /// Replace the active controller while the robot moves, with no jump in the wrench:
    /// start the new one in the free slot, shadow, switch at a tick, stop the old. On a
    /// loaded machine a swap can cost a few held ticks (counted in the answer).
    Controller(SwapControllerArgs),
}

#[derive(Debug, Args)]
pub struct SwapControllerArgs {
    /// The new controller's law: smc-ht, pid, olc, smc-ht-dob; on a 6-DOF robot also smc-ht-6d, pid-6d, olc-6d, smc-ht-dob-6d.
    #[arg(long)]
    pub law: String,
    /// Its gains: sim, exp or a file (checked here and by the launcher before anything
    /// starts).
    #[arg(long, default_value = "sim")]
    pub gains: String,
    /// The new controller's binary (a new build of `taut-controller`), instead of the
    /// one the run started with. Checked here (an executable file) before anything
    /// starts; the new process shadows first, so a build that misbehaves is refused.
    #[arg(long, value_name = "PATH")]
    pub binary: Option<PathBuf>,
    /// Topic prefix of the run. Default: $TAUT_PREFIX, else `taut`.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Print the answer as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// TEST ONLY: start the new controller with this injected fault (exit, nan,
    /// slow-start), to test the refusals.
    #[arg(long, hide = true, value_enum)]
    pub test_fault: Option<TestFault>,
}

/// The longest `taut swap` waits for the final answer after an `Accepted`, s.
const MAX_SWAP_WAIT_S: f64 = 120.0;

/// The gains argument as the launcher must read it: a file becomes an absolute path
/// (the launcher runs in another folder), after it loads here.
fn gains_arg(g: &str) -> Result<String> {
    Gains::from_arg(g).with_context(|| format!("--gains {g}"))?;
    if matches!(g, "sim" | "exp") {
        return Ok(g.to_string());
    }
    let abs = std::fs::canonicalize(g).with_context(|| format!("--gains {g}"))?;
    Ok(abs.display().to_string())
}

/// The binary argument as the launcher must read it: an absolute path to an executable
/// file.
fn binary_arg(b: &Path) -> Result<String> {
    use std::os::unix::fs::PermissionsExt;
    let abs = std::fs::canonicalize(b).with_context(|| format!("--binary {}", b.display()))?;
    let meta = std::fs::metadata(&abs).with_context(|| format!("--binary {}", b.display()))?;
    if !meta.is_file() || meta.permissions().mode() & 0o111 == 0 {
        bail!("--binary {}: not an executable file", b.display());
    }
    let mut head = [0u8; 20];
    let n = std::fs::File::open(&abs)
        .and_then(|mut f| std::io::Read::read(&mut f, &mut head))
        .with_context(|| format!("--binary {}", b.display()))?;
    if let Err(why) = native_elf(&head[..n]) {
        bail!("--binary {}: {why}", b.display());
    }
    Ok(abs.display().to_string())
}

/// `Ok` when `head` (a file's first bytes) starts an ELF executable of this machine:
/// the magic, 64-bit, this byte order and this architecture. A script marked
/// executable, or a build for another machine, would only fail once started ("exited
/// (exit code 127)").
fn native_elf(head: &[u8]) -> Result<(), String> {
    if head.len() < 20 || &head[..4] != b"\x7fELF" {
        let what = if head.starts_with(b"#!") {
            "a script"
        } else {
            "not an ELF binary"
        };
        return Err(format!(
            "{what}; a controller build (an ELF executable of this machine) is needed"
        ));
    }
    let little = head[5] == 1;
    let machine = if little {
        u16::from_le_bytes([head[18], head[19]])
    } else {
        u16::from_be_bytes([head[18], head[19]])
    };
    // e_machine of this build's architecture.
    let (want, arch) = match std::env::consts::ARCH {
        "x86_64" => (62, "x86_64"),
        "aarch64" => (183, "aarch64"),
        "riscv64" => (243, "riscv64"),
        // Another architecture: the magic is all this check knows.
        _ => return Ok(()),
    };
    if head[4] != 2 || little != cfg!(target_endian = "little") || machine != want {
        return Err(format!(
            "an ELF binary for another machine (class {}, machine {machine}); this one is {arch}",
            head[4]
        ));
    }
    Ok(())
}

fn print(a: &SwapControllerArgs, prefix: &str, r: &LauncherResponse) -> Result<()> {
    let status = r.status().map(|s| format!("{s:?}").to_lowercase());
    let status = status.unwrap_or_else(|e| e.to_string());
    let text = r.text();
    let mut v: serde_json::Value =
        serde_json::from_str(&text).unwrap_or_else(|_| serde_json::json!({ "refused": text }));
    v["prefix"] = serde_json::json!(prefix);
    v["status"] = serde_json::json!(status);
    if a.json {
        crate::out::json_pretty(&v)?;
        return Ok(());
    }
    let side = |s: &serde_json::Value| {
        format!(
            "{} (pid {}, slot {}, gains {})",
            s["law"].as_str().unwrap_or("?"),
            s["pid"],
            s["slot"].as_str().unwrap_or("?"),
            s["gains"].as_str().unwrap_or("?")
        )
    };
    match v["refused"].as_str() {
        Some(why) => println!("taut swap: prefix `{prefix}`: refused: {why}"),
        None => {
            println!("taut swap: prefix `{prefix}`: done");
            println!("  old           {}", side(&v["old"]));
            println!("  new           {}", side(&v["new"]));
            println!("  switch tick   {}", v["switch_tick"]);
            println!(
                "  switch ms     {:.1}",
                v["switch_ms"].as_f64().unwrap_or(f64::NAN)
            );
            println!("  missed ticks  {}", v["missed_ticks"]);
            println!(
                "  wrench jump   {:.6} N",
                v["wrench_jump_n"].as_f64().unwrap_or(f64::NAN)
            );
        }
    }
    Ok(())
}

pub fn run_swap(a: SwapArgs) -> Result<()> {
    let SwapWhat::Controller(a) = a.what;
    let prefix = resolve_prefix(a.prefix.as_deref())?;
    let law: LawKind = a.law.parse().map_err(|e: String| anyhow!("--law: {e}"))?;
    let req = SwapRequest {
        law,
        gains: gains_arg(&a.gains)?,
        binary: a.binary.as_deref().map(binary_arg).transpose()?,
        test_fault: a.test_fault,
    }
    .to_request(1)?;
    let last = taut::request::ask_until_done(&prefix, req, MAX_SWAP_WAIT_S, |first| {
        if !a.json {
            eprintln!("taut swap: prefix `{prefix}`: {}", first.text());
        }
    })?;
    print(&a, &prefix, &last)?;
    match last.status() {
        Ok(ResponseStatus::Done) => Ok(()),
        Ok(s) => bail!("the swap was not done ({s:?})"),
        Err(e) => bail!("`taut up` on prefix `{prefix}` answered {e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::native_elf;

    #[test]
    fn only_an_elf_executable_of_this_machine_is_taken_as_a_binary() {
        // Contract: --binary refuses a script or text marked executable before the
        // swap. A regression: accepted, then "exited (exit code 127)".
        let own = std::fs::read(std::env::current_exe().unwrap_or_default()).unwrap_or_default();
        assert_eq!(native_elf(&own[..own.len().min(20)]), Ok(()));
        let e = native_elf(b"#!/bin/sh\necho hi\n")
            .err()
            .unwrap_or_default();
        assert!(e.contains("a script"), "{e}");
        let e = native_elf(b"just some text here!")
            .err()
            .unwrap_or_default();
        assert!(e.contains("not an ELF binary"), "{e}");
        let mut other = own[..20].to_vec();
        other[18] = 0x28; // ARM (32-bit)
        other[19] = 0;
        assert!(native_elf(&other).is_err());
    }
}
