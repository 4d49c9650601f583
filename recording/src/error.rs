//! Why a run's file cannot be read or written.

use std::io;
use std::path::PathBuf;

use crate::frames_csv::FramesCsvError;

/// Why a run's file cannot be read or written.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// A file could not be opened, read or written.
    #[error("cannot {what} {}", path.display())]
    Io {
        /// What was attempted.
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// What the system said.
        source: io::Error,
    },
    /// `frames.csv` is malformed.
    #[error("cannot read {}", path.display())]
    Frames {
        /// The file.
        path: PathBuf,
        /// What is wrong, and where.
        source: FramesCsvError,
    },
    /// An MCAP recording cannot be read.
    #[error("cannot read {}: {source}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        source: crate::run_mcap::McapError,
    },
    /// A line of `residuals.csv` is malformed.
    #[error("{}:{line}: {reason}", path.display())]
    Residuals {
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
    /// `scenario.toml` is not a scenario, or a scenario cannot be written as one.
    #[error("invalid {}: {reason}", path.display())]
    Scenario {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}
