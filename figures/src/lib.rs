//! Figures of a recorded run like the report's: for each measured channel, its measurement and
//! the observer's estimate of it, and beside them its residual with the alarm band; the fault's
//! true window and the alarm intervals shaded. One figure per quantity (position, velocity,
//! rates, acceleration, attitude), as PNG or SVG.
//!
//! The font is embedded (DejaVu Sans, its licence in `fonts/`): no system font is looked up, so
//! figures render on a bare machine. Long runs are drawn as their envelope, the minimum and
//! maximum of each pixel column, so that a one-frame spike is never lost.
//!
//! A run's traces are read by the `recording` crate (its `residuals.csv`, and the true windows of
//! its faults from `scenario.toml`); [`figures`] lays them out and [`render`] draws them;
//! [`write_run`] does both for a run's directory.

pub mod render;

use std::path::{Path, PathBuf};

use observer::output::{Output, Quantity};
use recording::residuals_csv::Recording;
use recording::{RecordingError, RunDir};

pub use recording::Interval;
pub use render::{Format, render};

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
    /// The run's files cannot be read.
    #[error(transparent)]
    Recording(#[from] RecordingError),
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
                title: format!("{}: {}, {}", q.name(), recording.name, what_acted(faults)),
                name: q.name().to_owned(),
                time_s: recording.time_s.clone(),
                traces,
                faults: faults.to_vec(),
                alarms: recording.alarms.clone(),
            })
        })
        .collect()
}

/// The faults of a run as a title says them: `gps-glitch 60.0-90.0 s`, or `no fault`.
fn what_acted(faults: &[Interval]) -> String {
    if faults.is_empty() {
        return "no fault".to_owned();
    }
    let each: Vec<String> = faults
        .iter()
        .map(|f| format!("{} {:.1}-{:.1} s", f.label, f.start, f.end))
        .collect();
    each.join(", ")
}

/// Writes the figures of the run in `run` into `out` (created if need be), each channel's alarm
/// band from `band`, its faults' true windows shaded; returns the files' paths.
pub fn write_run(
    run: &RunDir,
    out: &Path,
    format: Format,
    band: impl Fn(Output) -> Option<[f64; 2]>,
) -> Result<Vec<PathBuf>, FigureError> {
    let recording = run.residuals()?;
    let faults = run.fault_windows(recording.time_s.last().copied().unwrap_or(0.0))?;
    std::fs::create_dir_all(out).map_err(|reason| FigureError::Io {
        what: "create",
        path: out.to_owned(),
        reason,
    })?;
    figures(&recording, band, &faults)
        .iter()
        .map(|f| render(f, out, format))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_title_says_the_faults_that_acted() {
        assert_eq!(what_acted(&[]), "no fault");
        let glitch = Interval {
            label: "gps-glitch".into(),
            start: 60.0,
            end: 90.0,
        };
        let drift = Interval {
            label: "baro-drift".into(),
            start: 10.0,
            end: 140.25,
        };
        assert_eq!(
            what_acted(&[glitch, drift]),
            "gps-glitch 60.0-90.0 s, baro-drift 10.0-140.2 s"
        );
    }
}
