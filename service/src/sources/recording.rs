//! A recorded run's frames (the `run.mcap` of `serve --record`, or a `frames.csv`: `export`'s,
//! an earlier version's, or any file with its columns), as fast as they read: what `replay` and
//! `calibrate --recording` run through the loop.

use recording::{FramesFile, RecordingError};

use crate::sources::{Arrival, Next, Source};

/// The frames of one file, in order.
pub struct RecordedFrames(pub FramesFile);

impl Source for RecordedFrames {
    type Error = RecordingError;

    fn next(&mut self) -> Result<Next, RecordingError> {
        match self.0.next().transpose()? {
            None => Ok(Next::End),
            Some(frame) => Ok(Next::Frame(Arrival::offline(frame))),
        }
    }
}
