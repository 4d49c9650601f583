//! Figures of a recorded run like the report's: for each measured channel, its measurement and
//! the observer's estimate of it, and beside them its residual with the alarm band; the fault's
//! true window and the alarm intervals shaded. One figure per quantity (position, velocity,
//! rates, acceleration, attitude), as PNG or SVG.
//!
//! The font is embedded (DejaVu Sans, its licence in `fonts/`): no system font is looked up, so
//! figures render on a bare machine. Long runs are drawn as their envelope, the minimum and
//! maximum of each pixel column, so that a one-frame spike is never lost.
//!
//! - [`recording`]: reads `residuals.csv` into traces;
//! - [`render`]: draws a [`Figure`].

pub mod recording;
pub mod render;

use std::path::PathBuf;

use observer::output::{Output, Quantity};

pub use render::{Format, render};

use crate::recording::Recording;

/// Why a figure could not be made.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// A file could not be read or written.
    #[error("cannot {what} {}: {reason}", path.display())]
    Io {
        /// What was attempted.
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// What the system said.
        reason: std::io::Error,
    },
    /// A line of `residuals.csv` is malformed.
    #[error("{}:{line}: {reason}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// The line, from 1.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// The recording holds no frame that was taken.
    #[error("{} holds no frame the observer took: nothing to plot", path.display())]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// Drawing failed.
    #[error("cannot draw {}: {reason}", path.display())]
    Draw {
        /// The figure's file.
        path: PathBuf,
        /// What the plotting library said.
        reason: String,
    },
}

/// One measured channel over the run.
#[derive(Debug, Clone)]
pub struct Trace {
    /// The channel.
    pub channel: Output,
    /// Its measurement at each time.
    pub measurement: Vec<f64>,
    /// The observer's estimate of it (`measurement + residual`: the residual is what the
    /// model expected minus what was read).
    pub estimate: Vec<f64>,
    /// Its residual.
    pub residual: Vec<f64>,
    /// The alarm band of its residual, if the detector is calibrated.
    pub band: Option<[f64; 2]>,
}

/// A shaded interval of time, s.
#[derive(Debug, Clone, PartialEq)]
pub struct Interval {
    /// What it is (`gps glitch`, `alarm gps`).
    pub label: String,
    /// Start, s.
    pub start: f64,
    /// End, s.
    pub end: f64,
}

/// One figure: a row per channel, measurement and estimate on the left, residual on the right.
#[derive(Debug, Clone)]
pub struct Figure {
    /// Its title.
    pub title: String,
    /// The file's name, without extension.
    pub name: String,
    /// Physics time of each sample, s.
    pub time_s: Vec<f64>,
    /// The rows.
    pub traces: Vec<Trace>,
    /// The faults' true windows.
    pub faults: Vec<Interval>,
    /// The alarm intervals.
    pub alarms: Vec<Interval>,
}

/// The figures of `recording`, one per quantity it measured, with each channel's alarm band from
/// `band` and the faults' true windows `faults`.
pub fn figures(
    recording: &Recording,
    band: impl Fn(Output) -> Option<[f64; 2]>,
    faults: &[Interval],
) -> Vec<Figure> {
    Quantity::ALL
        .iter()
        .filter_map(|&q| {
            let traces: Vec<Trace> = recording
                .channels
                .iter()
                .filter(|c| c.channel.quantity() == q)
                .map(|c| Trace {
                    channel: c.channel,
                    measurement: c.y.clone(),
                    estimate: c.y.iter().zip(&c.r).map(|(y, r)| y + r).collect(),
                    residual: c.r.clone(),
                    band: band(c.channel),
                })
                .collect();
            (!traces.is_empty()).then(|| Figure {
                title: format!("{} of {}", q.name(), recording.name),
                name: q.name().to_owned(),
                time_s: recording.time_s.clone(),
                traces,
                faults: faults.to_vec(),
                alarms: recording.alarms.clone(),
            })
        })
        .collect()
}
