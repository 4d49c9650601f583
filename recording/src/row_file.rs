//! One file of a run grown in whole rows: rows gather in memory and reach the file only when
//! committed, so that a write that fails can be undone to the last whole row.

use std::fs::File;
use std::io::{self, Write};
use std::path::Path;

/// One file of a recording, grown in whole rows: writes gather in memory until
/// [`RowFile::commit`] writes them; `RunFiles::commit` cuts every file back when one fails.
pub(crate) struct RowFile {
    file: File,
    /// Rows gathered since the last commit.
    pub(crate) rows: Vec<u8>,
    /// Bytes the file holds.
    pub(crate) committed: u64,
}

impl RowFile {
    pub(crate) fn create(path: &Path) -> io::Result<Self> {
        Ok(RowFile {
            file: File::create(path)?,
            rows: Vec::with_capacity(COMMIT_BYTES),
            committed: 0,
        })
    }

    /// Writes the gathered rows.
    pub fn commit(&mut self) -> io::Result<()> {
        self.file.write_all(&self.rows)?;
        self.committed += self.rows.len() as u64;
        self.rows.clear();
        Ok(())
    }

    /// Cuts the file back to `length` bytes (best effort: the error being handled is the news).
    pub(crate) fn cut_back(&mut self, length: u64) {
        let _ = self.file.set_len(length);
        self.committed = length;
        self.rows.clear();
    }
}

impl Write for RowFile {
    fn write(&mut self, bytes: &[u8]) -> io::Result<usize> {
        self.rows.extend_from_slice(bytes);
        Ok(bytes.len())
    }

    /// Nothing: rows reach the file only through [`RowFile::commit`].
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// Bytes a file gathers before the rows are written, even while the queue is not empty: a write
/// that fails loses at most this much of each file.
pub const COMMIT_BYTES: usize = 64 << 10;
