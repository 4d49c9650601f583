//! Dashboards and exporters of the observer's residuals, all subscribers outside the frame loop.
//!
//! - [`buckets`]: at 1200 Hz no browser draws every sample; each channel is sent as its minimum,
//!   maximum and last value per time bucket (about 30 a second), so that a one-frame spike is
//!   never lost while full resolution stays in the recordings;
//! - [`plotjuggler`]: a residual as the JSON datagram PlotJuggler's UDP server reads.

pub mod buckets;
pub mod plotjuggler;
