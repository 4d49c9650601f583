//! What the frame loop hands every sink, and every source back: one frame and what became of it.

use wire::{Frame, FrameStamp};

use crate::pipeline::Processed;

/// One frame and what became of it: what every sink takes.
#[derive(Debug, Clone, Copy)]
pub struct Answer<'a> {
    /// The frame, as it arrived.
    pub frame: &'a Frame,
    /// Its publisher's stamp (zero for a frame that was not published: a file, a simulation).
    pub stamp: &'a FrameStamp,
    /// The pipeline's answer: the residual (its compute time filled), the detector's decision,
    /// the frames lost before it.
    pub processed: &'a Processed,
}
