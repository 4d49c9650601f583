//! A window of a run's time.

/// A shaded interval of a run's time, s: a fault's true window, or where an alarm stood.
#[derive(Debug, Clone, PartialEq)]
pub struct Interval {
    /// What it is (`gps-glitch`, `alarm gps`).
    pub label: String,
    /// Start, s.
    pub start: f64,
    /// End, s.
    pub end: f64,
}
