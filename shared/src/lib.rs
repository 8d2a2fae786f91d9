//! taut's common library: everything a taut process links.
//!
//! - [`msg`]: the sample type of every topic (one place for all of them);
//! - [`topics`]: topic names and their QoS;
//! - [`robot`], [`kinematics`]: the robot model, cable geometry, structure matrix, eq. 16;
//! - [`trajectory`]: the paper's reference paths, analytic x_d, ẋ_d, ẍ_d;
//! - [`control`]: SMC-HT, PID + gravity compensation, open loop, as pure steps;
//! - [`tension`]: tension distribution (QP with pseudoinverse fallback);
//! - [`plant`]: the simulated robot (cables, drives, friction, camera);
//! - [`closed_loop`]: the single-process closed loop behind `taut sim`;
//! - [`stage`]: what a process is: a stage with a small life cycle, pure logic;
//! - [`stages`]: the stage of each process (sim, mocap, planner, controller, tension,
//!   driveio);
//! - [`node`]: the node runtime every service is built on (iceoryx2), with the
//!   [`node::driver`] that runs a stage;
//! - [`mocap`], [`drive`]: the pure logic of the mocap and driveio services
//!   (pose validation; clamp, rate limit, watchdog, arming);
//! - [`camera`]: camera input: VRPN and NatNet clients, the project's VRPN server,
//!   replay of a recorded run, the camera → robot transform, the source string;
//! - [`mcaplog`], [`logsink`], [`logger`]: the MCAP run log (JSON samples with JSON
//!   Schemas, attachments), the logger's writer thread, and the logger service's logic;
//! - [`runlog`]: the one reader of a run log: typed samples by topic, attachments,
//!   completeness, and the views `taut report`, the tests and the bench share;
//! - [`service`]: the command-line flags every service shares;
//! - [`request`]: the request channel into a running `taut up` (server and client);
//! - [`stats`]: the one percentile implementation (HDR histogram);
//! - [`timing`]: every timing contract between the processes, named once;
//! - [`config`]: TOML loading with errors that name file, key and reason.

pub mod camera;
pub mod closed_loop;
pub mod config;
pub mod control;
pub mod drive;
pub mod kinematics;
pub mod logger;
pub mod logsink;
pub mod mcaplog;
pub mod mocap;
pub mod msg;
pub mod node;
pub mod plant;
pub mod request;
pub mod robot;
pub mod runlog;
pub mod service;
pub mod stage;
pub mod stages;
pub mod stats;
pub mod tension;
pub mod timing;
pub mod topics;
pub mod trajectory;
