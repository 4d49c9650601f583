//! The observer service as a library: one frame loop from sources through the pipeline to
//! sinks, what `sitl-observer serve`, `replay`, `calibrate` and the campaigns run.
//!
//! ```text
//! sources::sitl ───────┐                                ┌──▶ sinks::publisher  (iceoryx2)
//! sources::recording ──┼──▶ frame_loop ─▶ pipeline ─────┼──▶ sinks::alarm_log  (log)
//! (campaign: simulator)┘   (timing, re-linearising)     ├──▶ sinks::recorder   (run directory)
//!                                                       ├──▶ sinks::residuals_file
//!                                                       └──▶ any FnMut(&Answer) (scoring, calibration)
//! ```
//!
//! - [`settings`]: the configuration file (`[vehicle]`, `[observer]`, `[detection]`, `[frames]`,
//!   `[service]`);
//! - [`measurement`]: what each output channel reads in a frame;
//! - [`validate`]: frame validation and continuity, the one memory of the frames before;
//! - [`pipeline`]: frame in, residual out (validation, PWM mapping, the yaw-scheduled observer,
//!   detection, the frame's alarm events);
//! - [`frame_loop`]: the loop itself;
//! - [`instance`]: one SITL instance served from its claim to its report (`serve` runs one per
//!   instance, each on its own thread);
//! - [`answer`]: what each sink takes, one frame and what became of it;
//! - [`sources`] and [`sinks`]: the traits, one file per kind;
//! - [`timing`]: HDR histograms of compute time and latency, and the run's counters;
//! - [`wait`]: spin, block and hybrid waiting for the next frame;
//! - [`sched`]: pinning the frame loop to CPUs, and precise timers;
//! - [`calibrate`]: the detector's calibration from fault-free flights, in two passes.

pub mod answer;
pub mod calibrate;
pub mod frame_loop;
pub mod instance;
pub mod measurement;
pub mod pipeline;
pub mod sched;
pub mod settings;
pub mod sinks;
pub mod sources;
pub mod timing;
pub mod validate;
pub mod wait;
