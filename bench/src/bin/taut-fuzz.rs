//! `taut-fuzz`: every decoder of outside input under one seeded mutation fuzzer (see
//! `taut_bench::fuzz`). Exit 1 when any decoder panicked; the inputs are kept.

use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use taut_bench::fuzz;

#[derive(Parser)]
#[command(
    name = "taut-fuzz",
    about = "Fuzz every decoder of outside input: VRPN, NatNet, ADS (client framing and entries, the project's server), the run log (MCAP) and the TOML files (robot, gains, world, symbol map). Prints cases, cases per second, panics and the slowest case per target; exit 1 when a decoder panicked."
)]
struct Args {
    /// Cases in all, shared evenly by the targets chosen.
    #[arg(long, default_value_t = 100_000)]
    cases: u64,
    /// Seed of the cases: the same seed runs the same cases.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Only these targets (repeatable); default every one.
    #[arg(long)]
    target: Vec<String>,
    /// Folder to keep each panicking input in (`<target>-<n>.bin`), and each target's
    /// slowest input (`<target>-slowest.bin`).
    #[arg(long)]
    keep: Option<PathBuf>,
}

fn main() -> ExitCode {
    let a = Args::parse();
    let all = fuzz::targets();
    let names: Vec<&str> = all.iter().map(|t| t.name).collect();
    if let Some(bad) = a.target.iter().find(|t| !names.contains(&t.as_str())) {
        eprintln!(
            "taut-fuzz: --target {bad}: no such target; the targets are {}",
            names.join(", ")
        );
        return ExitCode::from(2);
    }
    let chosen: Vec<_> = all
        .iter()
        .filter(|t| a.target.is_empty() || a.target.iter().any(|n| n == t.name))
        .collect();
    let each = (a.cases / chosen.len().max(1) as u64).max(1);
    std::panic::set_hook(Box::new(|_| {}));
    println!(
        "{:<14} {:>10} {:>12} {:>8} {:>12}",
        "target", "cases", "cases/s", "panics", "slowest ms"
    );
    let (mut total, mut secs, mut panics) = (0, 0.0, 0);
    for t in chosen {
        let o = fuzz::run(t, each, a.seed);
        println!(
            "{:<14} {:>10} {:>12.0} {:>8} {:>12.3}",
            o.target,
            o.cases,
            o.per_s(),
            o.panic_count,
            o.slowest.as_secs_f64() * 1e3
        );
        for (i, (input, msg)) in o.panics.iter().enumerate() {
            println!("  panic: {msg} ({} bytes)", input.len());
            if let Some(dir) = &a.keep {
                let p = dir.join(format!("{}-{i}.bin", o.target));
                if let Err(e) =
                    std::fs::create_dir_all(dir).and_then(|()| std::fs::write(&p, input))
                {
                    eprintln!("taut-fuzz: cannot keep {}: {e}", p.display());
                }
            }
        }
        if let Some(dir) = &a.keep {
            let p = dir.join(format!("{}-slowest.bin", o.target));
            if let Err(e) =
                std::fs::create_dir_all(dir).and_then(|()| std::fs::write(&p, &o.slowest_input))
            {
                eprintln!("taut-fuzz: cannot keep {}: {e}", p.display());
            }
        }
        total += o.cases;
        secs += o.seconds;
        panics += o.panic_count;
    }
    println!(
        "all            {total:>10} {:>12.0} {panics:>8}   ({secs:.1} s, seed {})",
        total as f64 / secs.max(1e-9),
        a.seed
    );
    if panics > 0 {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}
