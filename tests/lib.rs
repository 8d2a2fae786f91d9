//! The one harness of the integration tests (`up.rs`, `faults.rs`, `chain.rs`, and every
//! test file added beside them): it builds the taut binaries, gives each test its own
//! topic prefix and scratch folder, starts `taut up` (or single services) and cleans up
//! the processes it started, watches a running set through its own iceoryx2 node, and
//! reads a run's MCAP back through [`taut::runlog`], the same reader `taut report` uses.
//!
//! - [`bins`]: [`ensure_built`], [`bin_dir`];
//! - [`files`]: [`Scratch`], [`launch_file`], [`repo_file`], [`fixture`];
//! - [`procs`]: [`signal`], [`unique_prefix`], [`heavy`], [`alive`], processes on a
//!   prefix, [`ProcessSet`] of single services;
//! - [`taut_cmd`]: [`spawn_taut`], [`run_taut`], [`up_args`], [`TautRun`];
//! - [`observe`]: [`Observer`], the heartbeats of a running set;
//! - [`run`]: [`run_to_end`] (and [`run_on_prefix`]), the start / act / wait /
//!   read-the-log of a fault test;
//! - [`logs`]: what tests compute from a [`taut::runlog::RunLog`] on their own.

#[path = "harness/bins.rs"]
pub mod bins;
#[path = "harness/files.rs"]
pub mod files;
#[path = "harness/logs.rs"]
pub mod logs;
#[path = "harness/observe.rs"]
pub mod observe;
#[path = "harness/procs.rs"]
pub mod procs;
#[path = "harness/run.rs"]
pub mod run;
#[path = "harness/taut.rs"]
pub mod taut_cmd;

pub use bins::{bin_dir, ensure_built, BINARIES};
pub use files::{fixture, launch_file, repo_file, Scratch};
pub use logs::{axes, cable_tensions, published_after, rmse_mm, ticks_in_phase, Actual};
pub use observe::Observer;
pub use procs::{
    alive, free_port, heavy, policy, processes_with_prefix, signal, thread_policies, unique_prefix,
    wait_prefix_gone, ProcessSet,
};
pub use run::{run_on_prefix, run_to_end, Ended, Live};
pub use taut_cmd::{run_taut, spawn_taut, up_args, TautChild, TautRun, HANG_GUARD};
