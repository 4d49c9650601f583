//! A run's directory, each file's writer beside its reader: what `serve --record` and
//! `demo --record` leave, and what `replay`, `plot` and `calibrate` read back.
//!
//! | file | written by | read by |
//! | --- | --- | --- |
//! | `frames.csv` | [`frames_csv::FramesCsv`] | [`frames_csv::FramesReader`] ([`RunDir::frames`]) |
//! | `residuals.csv` | [`residuals_csv::ResidualsCsv`] | [`residuals_csv::read`] ([`RunDir::residuals`]) |
//! | `Observer state.txt`, `Sensor state.txt`, `Error.txt` | [`files::RunFiles`] (the report's text logs) | the report's own tools |
//! | `settings.toml` | [`RunDir::write_settings`] | the service's settings (`Settings::recorded`), at [`RunDir::settings_path`] |
//! | `scenario.toml` | [`RunDir::write_scenario`] | [`RunDir::scenario`], [`RunDir::fault_windows`] |
//!
//! Numbers are written in Rust's shortest round-trip form, so a replay reads back exactly the
//! values the service used. [`files::RunFiles`] writes the five per-frame files together, in whole
//! rows, so that a recording cut short by a full disk is still whole.

mod cdr;
mod error;
pub mod export;
pub mod files;
pub mod frames_csv;
mod interval;
mod report_logs;
pub mod residuals_csv;
mod row_file;
mod run_dir;
pub mod run_mcap;

pub use error::RecordingError;
pub use interval::Interval;
pub use run_dir::{FramesFile, RunDir};
