//! The report's three text logs, as the report's own tools wrote them: `Observer state.txt` (a
//! timestamp in us, then the 12 estimated states), `Sensor state.txt` and `Error.txt` (the
//! timestamp, then the measurement and the residual of each measured channel in channel order),
//! space-separated, one line per frame the observer took.

use std::io::{self, Write};
use std::path::Path;

use wire::{Residual, Status};

use crate::residuals_csv::write_values;
use crate::row_file::RowFile;

/// The report's three logs: estimate, measurement, residual, one line per frame taken.
pub(crate) struct ReportLogs {
    pub(crate) observer: RowFile,
    pub(crate) sensor: RowFile,
    pub(crate) error: RowFile,
}

impl ReportLogs {
    /// Creates the three files in `dir`.
    pub(crate) fn create(dir: &Path) -> io::Result<Self> {
        let open = |name: &str| RowFile::create(&dir.join(name));
        Ok(ReportLogs {
            observer: open("Observer state.txt")?,
            sensor: open("Sensor state.txt")?,
            error: open("Error.txt")?,
        })
    }

    /// The lines of one answered frame (none for a refused one).
    pub(crate) fn write(&mut self, r: &Residual) -> io::Result<()> {
        if r.status() == Some(Status::Rejected) {
            return Ok(());
        }
        write!(self.observer, "{}", r.time_us)?;
        write_values(&mut self.observer, &r.xhat, ' ')?;
        writeln!(self.observer)?;
        // a frame taken has every measured channel finite, and NaN for the others
        for (w, values) in [(&mut self.sensor, &r.y), (&mut self.error, &r.r)] {
            write!(w, "{}", r.time_us)?;
            for (v, y) in values.iter().zip(&r.y) {
                if y.is_finite() {
                    write!(w, " {v}")?;
                }
            }
            writeln!(w)?;
        }
        Ok(())
    }
}
