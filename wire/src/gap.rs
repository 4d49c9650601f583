//! A hole in what a subscriber kept: frames whose residuals it never received (or, for a
//! recorder, could not keep) between two it did. Dashboards and recorders write each one into
//! their output, so that a reader sees where the data is missing rather than a silent jump.

/// Frames missed between two kept ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Gap {
    /// The SITL instance.
    pub instance: u32,
    /// The frame kept before the gap.
    pub after_frame: u32,
    /// The frame kept after it (one past the last frame missed, when the run ended in the gap).
    pub before_frame: u32,
    /// Frames missed.
    pub frames: u64,
    /// Physics times of those two frames (of the last frame missed, when the run ended in the
    /// gap), us.
    pub from_us: u64,
    /// See `from_us`.
    pub to_us: u64,
}
