//! The five files of a run written together, in whole rows: `frames.csv`, `residuals.csv` and
//! the report's three logs. Each file gathers its rows in memory until [`RunFiles::commit`]
//! writes them all; when a write fails (the disk is full, a size limit is reached) every file is
//! cut back to the rows they all hold, so that what was written stays a recording that `replay`
//! reads.

use std::io;

use wire::{Frame, Residual};

use crate::frames_csv::FramesCsv;
use crate::report_logs::ReportLogs;
use crate::residuals_csv::ResidualsCsv;
use crate::row_file::RowFile;
use crate::run_dir::RunDir;

pub use crate::row_file::COMMIT_BYTES;

/// The five files of a recording, committed together.
pub struct RunFiles {
    frames: FramesCsv<RowFile>,
    residuals: ResidualsCsv<RowFile>,
    logs: ReportLogs,
}

impl RunFiles {
    /// Creates the five files of `run` (its directory must exist), with their headers.
    pub fn create(run: &RunDir) -> io::Result<Self> {
        let mut files = RunFiles {
            frames: FramesCsv::new(RowFile::create(&run.frames_path())?)?,
            residuals: ResidualsCsv::new(RowFile::create(&run.residuals_path())?)?,
            logs: ReportLogs::create(run.path())?,
        };
        files.commit()?;
        Ok(files)
    }

    fn all(&mut self) -> [&mut RowFile; 5] {
        [
            &mut self.frames.0,
            &mut self.residuals.0,
            &mut self.logs.observer,
            &mut self.logs.sensor,
            &mut self.logs.error,
        ]
    }

    /// Gathers the rows of one frame and its residual (written at the next commit).
    pub fn write(&mut self, frame: &Frame, residual: &Residual) -> io::Result<()> {
        self.frames.write(frame)?;
        self.residuals.write(residual)?;
        self.logs.write(residual)
    }

    /// The most bytes any file has gathered since the last commit.
    pub fn gathered(&mut self) -> usize {
        self.all().iter().map(|f| f.rows.len()).max().unwrap_or(0)
    }

    /// Writes every file's gathered rows; if any write fails, cuts every file back to the rows
    /// they held before, so that they stay whole and agree.
    pub fn commit(&mut self) -> io::Result<()> {
        let before = self.all().map(|f| f.committed);
        let failed = self.all().into_iter().find_map(|f| f.commit().err());
        match failed {
            None => Ok(()),
            Some(e) => {
                for (file, length) in self.all().into_iter().zip(before) {
                    file.cut_back(length);
                }
                Err(e)
            }
        }
    }
}
