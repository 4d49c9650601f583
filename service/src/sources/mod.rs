//! Where frames come from: the [`Source`] trait, and one file per kind of source.
//!
//! - [`sitl`]: a SITL instance's frames over iceoryx2, waited for as the settings say;
//! - [`recording`]: a run's `frames.csv`, as fast as it reads.
//!
//! The built-in simulator flown in-process is a source of the `campaign` crate, which holds the
//! simulator's flights. A new source (a DataFlash log, a network feed) is one more file: a type
//! that implements [`Source`].

pub mod recording;
pub mod sitl;

use std::time::Instant;

use wire::{Frame, FrameStamp};

use crate::answer::Answer;

/// A frame as it arrived.
#[derive(Debug, Clone, Copy)]
pub struct Arrival {
    /// The frame.
    pub frame: Frame,
    /// Its publisher's stamp (zero for a frame that was not published).
    pub stamp: FrameStamp,
    /// When it arrived, for a live source: the answer's compute time is measured from it, and
    /// the loop sums up on its clock. `None` for frames that are not live.
    pub at: Option<Instant>,
    /// Whether it was read on the CPU its publisher ran on (SITL and the service sharing a
    /// core).
    pub on_publisher_cpu: bool,
}

impl Arrival {
    /// A frame that was not published live (a file, a simulation).
    pub fn offline(frame: Frame) -> Arrival {
        Arrival {
            frame,
            stamp: FrameStamp::default(),
            at: None,
            on_publisher_cpu: false,
        }
    }
}

/// What a source has next.
// a frame moves by value, as the loop takes it: boxing it would allocate on every frame
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy)]
pub enum Next {
    /// A frame.
    Frame(Arrival),
    /// None yet: a live source waited its longest without one (the loop looks at its stop
    /// request and sums up, then asks again).
    Idle,
    /// The source has ended (the file's last frame, the flight's landing).
    End,
}

/// A source of frames for [`crate::frame_loop::FrameLoop`].
pub trait Source {
    /// Why the source failed.
    type Error: std::error::Error + Send + Sync + 'static;

    /// The next frame, waited for as this source waits (a live source at most a short while,
    /// then [`Next::Idle`]).
    fn next(&mut self) -> Result<Next, Self::Error>;

    /// What became of the frame it gave last, after every sink took it: a live source learns its
    /// pacing from it.
    fn answered(&mut self, _answer: &Answer<'_>) {}

    /// Now and then (every summary interval), off the frame's path: what a live source does
    /// between frames.
    fn housekeeping(&mut self) {}
}
