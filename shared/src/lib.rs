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
//! - [`node`]: the node runtime every service is built on (iceoryx2);
//! - [`mocap`], [`drive`]: the pure logic of the mocap and driveio services
//!   (pose validation; clamp, rate limit, watchdog, arming);
//! - [`mcaplog`], [`logsink`]: the MCAP run log (JSON samples with JSON Schemas) and
//!   the logger's writer thread;
//! - [`service`]: the command-line flags every service shares;
//! - [`request`]: the request channel into a running `taut up` (server and client);
//! - [`stats`]: the one percentile implementation (HDR histogram);
//! - [`timing`]: every timing contract between the processes, named once;
//! - [`config`]: TOML loading with errors that name file, key and reason.

pub mod closed_loop;
pub mod config;
pub mod control;
pub mod drive;
pub mod kinematics;
pub mod logsink;
pub mod mcaplog;
pub mod mocap;
pub mod msg;
pub mod node;
pub mod plant;
pub mod request;
pub mod robot;
pub mod service;
pub mod stats;
pub mod tension;
pub mod timing;
pub mod topics;
pub mod trajectory;
