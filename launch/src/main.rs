//! `taut`: the lab's command-line tool.

use anyhow::Result;
use clap::{Parser, Subcommand};

mod bench;
mod calibrate;
mod drives;
mod lab;
mod launchfile;
mod operate;
mod out;
mod plot;
mod preflight;
mod report;
mod run;
mod sim;
mod status;
mod stop;
mod swap;
mod track;
mod workspace;

/// taut: real-time control of a cable-driven parallel robot (CDPR).
///
/// `taut up` launches the process set (on the built-in simulated robot by default);
/// `taut sim` runs the closed loop in one process, faster than real time;
/// `taut report` recomputes a run's summary from its MCAP log;
/// `taut drives probe` checks the link to real drives without moving anything.
/// `taut track SOURCE` checks a camera link before arming.
/// `taut stop` stops a running `taut up` in order; `taut swap controller` replaces its
/// controller while the robot moves; `taut status` shows every node of it;
/// `taut go`, `taut hold` and `taut arm` operate it (with `taut up --idle`: the lab's
/// working day, docs/operate.md).
#[derive(Debug, Parser)]
#[command(name = "taut", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Launch the process set, run a trajectory, stop in order, print the summary (the main job).
    Up(run::UpArgs),
    /// Closed loop in one process, faster than real time; prints the paper's Table I.
    Sim(sim::SimArgs),
    /// Summarise a run from its MCAP log: tracking error, tensions, latency, drops.
    Report(report::ReportArgs),
    /// Drive backends: `taut drives probe SPEC` checks an ADS target, writing nothing.
    Drives(drives::DrivesArgs),
    /// Stop a running `taut up` in order, as Ctrl-C does, and print its answer.
    Stop(stop::StopArgs),
    /// Measure the control loop's latency per hop and end to end, against a bare
    /// iceoryx2 chain, UDP sockets and busy polling, in one run.
    #[command(after_help = bench::AFTER_HELP)]
    Bench(bench::BenchArgs),
    /// One process of a `taut bench` baseline chain (started by `taut bench`).
    #[command(hide = true)]
    BenchChain(bench::chain::ChainArgs),
    /// Check a camera link before arming: rate, jitter, dropouts, the body's pose.
    Track(track::TrackArgs),
    /// Hot-swap the controller of a running `taut up` while the robot moves.
    Swap(swap::SwapArgs),
    /// Every node of a running `taut up`: pid, role, slot, state, rate, latency, faults.
    Status(status::StatusArgs),
    /// Clear a latched fault of a running `taut up` and re-arm it at a tick (refused,
    /// with the reason, while the cause is still there). Nothing moves until `taut go`.
    Arm(operate::ArmArgs),
    /// Start a trajectory on a running, armed `taut up` (from where the platform is,
    /// with an approach at the safe speed if needed); `--wait` until it has finished.
    Go(operate::GoArgs),
    /// Controlled stop of the current trajectory of a running `taut up`; it stays armed.
    Hold(operate::HoldArgs),
    /// Where the platform can go: wrench-feasible, interference-free points on a grid,
    /// the feasible volume, the capacity margin, heat maps.
    Workspace(workspace::WorkspaceArgs),
    /// Estimate the anchors (and drive length offsets) from a run's camera poses and
    /// measured cable lengths; or plan a calibration path (--plan).
    Calibrate(calibrate::CalibrateArgs),
}

/// A reader that stops reading (`taut sim --json | head`) ends the command quietly:
/// Rust ignores SIGPIPE, so printing to a closed pipe panics; the hook turns that panic
/// alone into a silent exit 0 (the output was cut by its reader, not by a failure). A
/// running set's processes get SIGTERM when the launcher goes (their parent-death
/// signal) and stop in order on their own.
fn quiet_on_broken_pipe() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let msg = info.payload_as_str().unwrap_or("");
        if msg.starts_with("failed printing to std") && msg.contains("Broken pipe") {
            std::process::exit(0);
        }
        default(info)
    }));
}

fn main() {
    quiet_on_broken_pipe();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if e.use_stderr() && std::env::args().any(|a| a == "--json") => {
            // A bad command line with --json: the refusal as JSON too.
            let text = e.to_string();
            let first = text
                .lines()
                .next()
                .unwrap_or("")
                .trim_start_matches("error: ");
            println!("{}", out::refusal(&anyhow::anyhow!("{first}")));
            e.exit()
        }
        Err(e) => e.exit(),
    };
    let json = wants_json(&cli.cmd);
    let res: Result<()> = match cli.cmd {
        Cmd::Up(a) => run::run_up(a),
        Cmd::Sim(a) => sim::run_sim(a),
        Cmd::Report(a) => report::run_report(a),
        Cmd::Drives(a) => drives::run_drives(a),
        Cmd::Stop(a) => stop::run_stop(a),
        Cmd::Bench(a) => bench::run_bench(a),
        Cmd::BenchChain(a) => bench::chain::run_chain(a),
        Cmd::Track(a) => track::run_track(a),
        Cmd::Swap(a) => swap::run_swap(a),
        Cmd::Status(a) => status::run_status(a),
        Cmd::Arm(a) => operate::run_arm(a),
        Cmd::Go(a) => operate::run_go(a),
        Cmd::Hold(a) => operate::run_hold(a),
        Cmd::Workspace(a) => workspace::run_workspace(a),
        Cmd::Calibrate(a) => calibrate::run_calibrate(a),
    };
    // Every node and port of this process is gone now: the prefix's last file goes too
    // if nobody else uses the prefix.
    taut::node::release_used();
    if let Err(e) = res {
        if json {
            out::json_refusal(&e);
        }
        eprintln!("taut: error: {e:#}");
        std::process::exit(1);
    }
}

/// Whether the command was asked for JSON (`--json`).
fn wants_json(cmd: &Cmd) -> bool {
    match cmd {
        Cmd::Up(a) => a.json,
        Cmd::Sim(a) => a.json,
        Cmd::Report(a) => a.json,
        Cmd::Drives(a) => match &a.cmd {
            drives::DrivesCmd::Probe(p) => p.json,
        },
        Cmd::Stop(a) => a.json,
        Cmd::Bench(a) => a.json,
        Cmd::BenchChain(_) => false,
        Cmd::Track(a) => a.json,
        Cmd::Swap(a) => match &a.what {
            swap::SwapWhat::Controller(c) => c.json,
        },
        Cmd::Status(a) => a.json,
        Cmd::Arm(a) => a.json,
        Cmd::Go(a) => a.json,
        Cmd::Hold(a) => a.json,
        Cmd::Workspace(a) => a.json,
        Cmd::Calibrate(a) => a.json,
    }
}
