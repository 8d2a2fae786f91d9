//! `taut bench`: the control loop's latency per hop and end to end, against baselines.

pub mod chain;
