//! A run's directory: where each of its files is, and its small files (the settings, the
//! scenario) read and written whole.

use std::fs::File;
use std::io::{self, BufReader};
use std::path::{Path, PathBuf};

use observer::output::Output;
use simulator::scenario::Scenario;
use wire::{Frame, Status};

use crate::error::RecordingError;
use crate::frames_csv::FramesReader;
use crate::interval::Interval;
use crate::residuals_csv::{self, Recording, Traces};
use crate::run_mcap::{McapReader, Recorded};

/// A run's directory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunDir {
    path: PathBuf,
}

impl RunDir {
    /// The whole run in one file: what `serve --record` writes.
    pub const MCAP: &str = "run.mcap";
    /// The frames: the replay input (of a recording of an earlier version, or `export`ed).
    pub const FRAMES: &str = "frames.csv";
    /// The residuals.
    pub const RESIDUALS: &str = "residuals.csv";
    /// The configuration the run was flown with.
    pub const SETTINGS: &str = "settings.toml";
    /// The faults injected, with their true windows.
    pub const SCENARIO: &str = "scenario.toml";

    /// The run in `path` (nothing is read or created).
    pub fn new(path: impl Into<PathBuf>) -> RunDir {
        RunDir { path: path.into() }
    }

    /// The run in `path`, its directory created if need be.
    pub fn create(path: impl Into<PathBuf>) -> Result<RunDir, RecordingError> {
        let run = RunDir::new(path);
        std::fs::create_dir_all(&run.path).map_err(|source| RecordingError::Io {
            what: "create",
            path: run.path.clone(),
            source,
        })?;
        Ok(run)
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// `run.mcap`'s path.
    pub fn mcap_path(&self) -> PathBuf {
        self.path.join(Self::MCAP)
    }

    /// `frames.csv`'s path.
    pub fn frames_path(&self) -> PathBuf {
        self.path.join(Self::FRAMES)
    }

    /// `residuals.csv`'s path.
    pub fn residuals_path(&self) -> PathBuf {
        self.path.join(Self::RESIDUALS)
    }

    /// `settings.toml`'s path.
    pub fn settings_path(&self) -> PathBuf {
        self.path.join(Self::SETTINGS)
    }

    /// The frames, read as they are needed: from `run.mcap`, or `frames.csv` without one.
    pub fn frames(&self) -> Result<FramesFile, RecordingError> {
        let mcap = self.mcap_path();
        FramesFile::open(&if mcap.exists() {
            mcap
        } else {
            self.frames_path()
        })
    }

    /// The frame rate, Hz: one over the median period of the first 2000 frames; `None` with
    /// fewer than two frames.
    pub fn frame_rate_hz(&self) -> Result<Option<f64>, RecordingError> {
        let first = self.frames()?.take(2000).collect::<Result<Vec<_>, _>>()?;
        let mut periods: Vec<u64> = first
            .windows(2)
            .filter_map(|w| w[1].time_us.checked_sub(w[0].time_us))
            .filter(|&dt| dt > 0)
            .collect();
        periods.sort_unstable();
        Ok(periods
            .get(periods.len() / 2)
            .map(|&dt| (1e6 / dt as f64).round()))
    }

    /// The residuals' traces (the frames the observer took): from `run.mcap`, or
    /// `residuals.csv` without one.
    pub fn residuals(&self) -> Result<Recording, RecordingError> {
        let path = self.mcap_path();
        if !path.exists() {
            return residuals_csv::read(&self.residuals_path());
        }
        let failed = |source| RecordingError::Mcap {
            path: path.clone(),
            source,
        };
        let name = self
            .path
            .file_name()
            .map_or_else(|| "a run".to_owned(), |n| n.to_string_lossy().into_owned());
        let mut traces = Traces::new(name, Output::ALL.to_vec());
        for item in McapReader::open(&path).map_err(failed)? {
            if let Recorded::Frame(pair) = item.map_err(failed)? {
                let r = &pair.1;
                let taken = r.status() == Some(Status::Ok);
                traces.push(r.time_us as f64 * 1e-6, r.alarms, taken, &r.y, &r.r);
            }
        }
        traces.finish().ok_or(RecordingError::Empty { path })
    }

    /// Writes `settings.toml`.
    pub fn write_settings(&self, text: &str) -> Result<(), RecordingError> {
        self.write(&self.settings_path(), text)
    }

    /// The faults of `scenario.toml`, if the run has one.
    pub fn scenario(&self) -> Result<Option<Scenario>, RecordingError> {
        let path = self.path.join(Self::SCENARIO);
        self.read_optional(&path)?
            .map(|text| {
                Scenario::from_toml_str(&text).map_err(|e| RecordingError::Scenario {
                    path: path.clone(),
                    reason: e.to_string(),
                })
            })
            .transpose()
    }

    /// Writes `scenario.toml`, for `plot` to shade the faults' windows.
    pub fn write_scenario(&self, scenario: &Scenario) -> Result<(), RecordingError> {
        let path = self.path.join(Self::SCENARIO);
        let text = toml::to_string(scenario).map_err(|e| RecordingError::Scenario {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        self.write(&path, &text)
    }

    /// The true windows of the scenario's faults (none without `scenario.toml`); a fault without
    /// an end lasts to `end_s`.
    pub fn fault_windows(&self, end_s: f64) -> Result<Vec<Interval>, RecordingError> {
        Ok(self
            .scenario()?
            .map(|s| {
                s.fault
                    .iter()
                    .map(|f| Interval {
                        label: f.kind.name().to_owned(),
                        start: f.start_s,
                        end: f.end_s.unwrap_or(end_s),
                    })
                    .collect()
            })
            .unwrap_or_default())
    }

    fn read_optional(&self, path: &Path) -> Result<Option<String>, RecordingError> {
        match std::fs::read_to_string(path) {
            Ok(text) => Ok(Some(text)),
            Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(None),
            Err(source) => Err(RecordingError::Io {
                what: "read",
                path: path.to_owned(),
                source,
            }),
        }
    }

    fn write(&self, path: &Path, text: &str) -> Result<(), RecordingError> {
        std::fs::write(path, text).map_err(|source| RecordingError::Io {
            what: "write",
            path: path.to_owned(),
            source,
        })
    }
}

/// A recording's frames read one by one (`run.mcap`, or a `frames.csv`), its errors naming the
/// file.
pub struct FramesFile {
    path: PathBuf,
    source: Source,
}

/// Where the frames come from.
enum Source {
    Csv(Box<FramesReader<BufReader<File>>>),
    Mcap(Box<McapReader>),
}

impl FramesFile {
    /// Opens `path` (an MCAP file if it ends in `.mcap`, a `frames.csv` otherwise) and reads its
    /// header.
    pub fn open(path: &Path) -> Result<FramesFile, RecordingError> {
        let mcap = path.extension().is_some_and(|e| e == "mcap");
        let source = if mcap {
            Source::Mcap(Box::new(McapReader::open(path).map_err(|source| {
                RecordingError::Mcap {
                    path: path.to_owned(),
                    source,
                }
            })?))
        } else {
            let input = File::open(path).map_err(|source| RecordingError::Io {
                what: "open",
                path: path.to_owned(),
                source,
            })?;
            Source::Csv(Box::new(FramesReader::new(BufReader::new(input)).map_err(
                |source| RecordingError::Frames {
                    path: path.to_owned(),
                    source,
                },
            )?))
        };
        Ok(FramesFile {
            path: path.to_owned(),
            source,
        })
    }

    /// Where an MCAP recording ended before its index (its recorder was killed, or its disk
    /// filled), once the frames have been read to there: every whole frame before it was read.
    pub fn cut_short(&self) -> Option<&str> {
        match &self.source {
            Source::Mcap(reader) => reader.cut_short(),
            Source::Csv(_) => None,
        }
    }
}

impl Iterator for FramesFile {
    type Item = Result<Frame, RecordingError>;

    fn next(&mut self) -> Option<Self::Item> {
        match &mut self.source {
            Source::Csv(frames) => Some(frames.next()?.map_err(|source| RecordingError::Frames {
                path: self.path.clone(),
                source,
            })),
            Source::Mcap(reader) => loop {
                match reader.next()? {
                    Ok(Recorded::Frame(pair)) => return Some(Ok(pair.0)),
                    Ok(_) => {}
                    Err(source) => {
                        return Some(Err(RecordingError::Mcap {
                            path: self.path.clone(),
                            source,
                        }));
                    }
                }
            },
        }
    }
}
