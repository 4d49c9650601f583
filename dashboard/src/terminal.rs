//! The feed as lines on a terminal: what `sitl-observer watch` prints. Every tick with residuals
//! prints the latest one (its frame, time, status, the alarms that stood at any residual since
//! the line before, the chosen channels' residuals, and the residuals, refusals and
//! re-initialisations since the line before); each alarm event prints as it comes. When no
//! residual comes for [`SILENCE`], it says once, in the log, what it waits for, and again when
//! residuals are back.

use std::cell::Cell;
use std::io::Write;
use std::time::Duration;

use observer::output::Output;
use wire::{Alarm, AlarmEvent, Residual, Transport};

use crate::DashboardError;
use crate::feed::{self, Counts, Feed, Liveness, Outputs, SILENCE, Tick};
use crate::layout::Layout;
use wire::Gap;

/// What to watch, and how.
#[derive(Debug, Clone)]
pub struct Watch {
    /// The SITL instance.
    pub instance: u32,
    /// Whether each line starts with the instance (a watch of several).
    pub instance_column: bool,
    /// The channels whose residual each line prints.
    pub channels: Vec<Output>,
    /// Time between two lines.
    pub every: Duration,
    /// Stop after this many lines.
    pub lines: Option<u64>,
    /// What to tell a user who waits for residuals in vain (the command that serves them).
    pub hint: String,
}

/// The terminal's side of the feed.
struct Terminal<'a, W: Write> {
    out: W,
    watch: &'a Watch,
    /// The counts at the line before.
    counted: Counts,
    /// Whether the silence has been said.
    said: bool,
    /// Lines printed, and whether the output failed (either stops the feed).
    printed: &'a Cell<u64>,
    failed: &'a Cell<bool>,
}

impl<W: Write> Terminal<'_, W> {
    /// The instance column, if the lines have one.
    fn column(&self) -> String {
        match self.watch.instance_column {
            true => format!("{:>8} ", self.watch.instance),
            false => String::new(),
        }
    }

    fn print(&mut self, line: &str) {
        if writeln!(self.out, "{line}")
            .and_then(|()| self.out.flush())
            .is_err()
        {
            self.failed.set(true);
        }
    }
}

impl<W: Write> Outputs for Terminal<'_, W> {
    fn residual(&mut self, _residual: &Residual) {}

    /// The next line counts the residuals a gap missed.
    fn gap(&mut self, _gap: &Gap) {}

    fn event(&mut self, event: &AlarmEvent) {
        let line = self.column() + &alarm_line(event);
        self.print(&line);
    }

    fn tick(&mut self, tick: &Tick) {
        let silent = tick.liveness != Liveness::Live && tick.silent_s >= SILENCE.as_secs_f64();
        if silent && !self.said {
            self.said = true;
            tracing::warn!(
                "no residuals of SITL instance {} for {} s: {}",
                self.watch.instance,
                SILENCE.as_secs(),
                self.watch.hint
            );
        } else if tick.liveness == Liveness::Live && self.said {
            self.said = false;
            tracing::info!(
                "residuals of SITL instance {} are arriving again",
                self.watch.instance
            );
        }
        let (Some(_), Some(latest)) = (tick.bucket, tick.latest) else {
            return;
        };
        let since = Counts {
            frames: tick.counts.frames - self.counted.frames,
            lost: tick.counts.lost - self.counted.lost,
            rejected: tick.counts.rejected - self.counted.rejected,
            reinitialised: tick.counts.reinitialised - self.counted.reinitialised,
        };
        self.counted = tick.counts;
        let line = self.column() + &line(&latest, tick.alarms, &since, &self.watch.channels);
        self.print(&line);
        self.printed.set(self.printed.get() + 1);
    }
}

/// Prints the feed of `watch.instance` as lines into `out` (under [`header`]), until `stop` says
/// so, `watch.lines` are printed, or `out` fails; returns the feed's counts. Each line is one
/// write, so that the watches of several instances can share one output.
pub fn watch(
    transport: &Transport,
    watch: &Watch,
    out: impl Write,
    stop: &dyn Fn() -> bool,
) -> Result<Counts, DashboardError> {
    let (printed, failed) = (Cell::new(0), Cell::new(false));
    let mut terminal = Terminal {
        out,
        watch,
        counted: Counts::default(),
        said: false,
        printed: &printed,
        failed: &failed,
    };
    let feed = Feed::new(Layout::new(watch.instance, &watch.channels, |_| None));
    let done = || stop() || failed.get() || watch.lines.is_some_and(|n| printed.get() >= n);
    feed::run(transport, feed, watch.every, &mut terminal, &done)
}

/// An alarm event as `watch` prints it, between the residual lines.
fn alarm_line(event: &AlarmEvent) -> String {
    let why = event.evidence();
    format!(
        "{:>10} {:>11.3} alarm {} {}{}",
        event.frame_count,
        event.time_us as f64 * 1e-6,
        Alarm::names(event.alarm),
        if event.raised == 1 {
            "raised"
        } else {
            "cleared"
        },
        if why.is_empty() {
            String::new()
        } else {
            format!(" ({why})")
        }
    )
}

/// The line above the lines of [`watch`]: the columns' names (the instance's first, with
/// `instance_column`).
pub fn header(columns: &[Output], instance_column: bool) -> String {
    let mut s = match instance_column {
        true => format!("{:>8} ", "instance"),
        false => String::new(),
    };
    s += &format!(
        "{:>10} {:>11} {:<18} {:<12}",
        "frame", "time_s", "status", "alarms"
    );
    for c in columns {
        s += &format!(" {:>12}", format!("r_{}", c.name()));
    }
    s + "  (alarms: standing at any frame since the last line; frames/rejected/reinit since it)"
}

fn line(r: &Residual, alarms: u64, since: &Counts, columns: &[Output]) -> String {
    let mut s = format!(
        "{:>10} {:>11.3} {:<18} {:<12}",
        r.frame_count,
        r.time_us as f64 * 1e-6,
        r.status_text(),
        Alarm::names(alarms)
    );
    for c in columns {
        s += &format!(" {:>12.2e}", r.r[c.index()]);
    }
    s + &format!(
        "  ({}/{}/{})",
        since.frames, since.rejected, since.reinitialised
    )
}
