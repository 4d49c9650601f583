//! `residuals.csv` written as the frames come, on the loop's own thread: what `replay` writes, as
//! fast as its frames read. (A live run records through [`crate::sinks::recorder`] instead, which
//! never makes the frame path wait for a disk.)

use std::io::{self, Write};

use recording::residuals_csv::ResidualsCsv;

use crate::answer::Answer;
use crate::sinks::Sink;

/// The residual of every answer, one row each.
pub struct ResidualsFile<W: Write>(pub ResidualsCsv<W>);

impl<W: Write> Sink for ResidualsFile<W> {
    fn take(&mut self, answer: &Answer<'_>) -> io::Result<()> {
        self.0.write(&answer.processed.residual)
    }
}
