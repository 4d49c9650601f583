//! The observer service: what `sitl-observer serve` and `replay` run, as a library so that tests
//! and benchmarks reach every piece.
//!
//! - [`settings`]: the configuration file (`[vehicle]`, `[observer]`, `[frames]`, `[service]`);
//! - [`measurement`]: where each measured state comes from in a frame;
//! - [`validate`]: frame validation and continuity;
//! - [`pipeline`]: frame in, residual out (validation, PWM mapping, the yaw-scheduled observer);
//! - [`timing`]: HDR histograms of compute time and latency, and the run's counters;
//! - [`recording`]: the CSV files and report logs, written from their own thread;
//! - [`wait`]: spin, block and hybrid waiting for the next frame;
//! - [`cpu`]: pinning the frame loop to CPUs;
//! - [`shim_link`]: the shim's C API from Rust, the SITL side of the built-in simulator.

pub mod cpu;
pub mod measurement;
pub mod pipeline;
pub mod recording;
pub mod settings;
pub mod shim_link;
pub mod timing;
pub mod validate;
pub mod wait;
