//! The observer service: what `sitl-observer serve` and `replay` run, as a library so that tests
//! and benchmarks reach every piece.
//!
//! - [`settings`]: the configuration file (`[vehicle]`, `[observer]`, `[frames]`, `[service]`);
//! - [`measurement`]: what each output channel reads in a frame;
//! - [`validate`]: frame validation and continuity;
//! - [`pipeline`]: frame in, residual out (validation, PWM mapping, the yaw-scheduled observer);
//! - [`flight`]: the built-in simulator flown through the pipeline in-process, and residual
//!   statistics per channel over a time window;
//! - [`timing`]: HDR histograms of compute time and latency, and the run's counters;
//! - [`frames_csv`]: `frames.csv`, the whole frames of a run, written and read back bit for bit;
//! - [`recording`]: the CSV files and report logs, written from their own thread;
//! - [`wait`]: spin, block and hybrid waiting for the next frame;
//! - [`cpu`]: pinning the frame loop to CPUs;
//! - [`shim_link`]: the shim's C API from Rust, the SITL side of the built-in simulator.

pub mod alarms;
pub mod calibrate;
pub mod cpu;
pub mod flight;
pub mod frames_csv;
pub mod measurement;
pub mod pipeline;
pub mod recording;
pub mod settings;
pub mod shim_link;
pub mod timing;
pub mod validate;
pub mod wait;
