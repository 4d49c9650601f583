//! Where answers go: the [`Sink`] trait, and one file per kind of sink.
//!
//! - [`publisher`]: each residual and alarm event on the instance's iceoryx2 services, waking a
//!   sleeping subscriber (the shim, `watch`, dashboards);
//! - [`alarm_log`]: each alarm's raise and clear in the log;
//! - [`recorder`]: the whole run into one MCAP file, from a thread of its own;
//! - [`residuals_file`]: `residuals.csv`, written as the frames come (what `replay` writes).
//!
//! Any closure `FnMut(&Answer)` is a sink too: a campaign's scoring, a calibration's learning.
//! A new sink (a network bridge, a ground station's link) is one more file: a type that implements
//! [`Sink`]. What a live sink cannot deliver it counts and reports; it never slows the frame
//! path, which is why the recorder writes from its own thread.

pub mod alarm_log;
pub mod publisher;
pub mod recorder;
pub mod residuals_file;

use std::io;

use crate::answer::Answer;

/// A taker of every answered frame.
pub trait Sink {
    /// Takes one answered frame. An error stops the loop (a file that cannot be written); what a
    /// live sink cannot deliver it counts instead.
    fn take(&mut self, answer: &Answer<'_>) -> io::Result<()>;
}

impl<F: FnMut(&Answer<'_>)> Sink for F {
    fn take(&mut self, answer: &Answer<'_>) -> io::Result<()> {
        self(answer);
        Ok(())
    }
}
