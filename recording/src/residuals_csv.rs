//! `residuals.csv`, the service's answer to every frame of a run, written by [`ResidualsCsv`]
//! and read back by [`read`] by column name: `time_us`, `status`, `alarms`, and the `y_*` and
//! `r_*` columns of each channel. The reader keeps only the frames the observer took (status
//! `ok`) and leaves out a channel that is NaN throughout (not measured).

use std::io::{self, BufRead, BufReader, Write};
use std::path::Path;

use observer::output::Output;
use observer::state::State;
use wire::{Alarm, Residual};

use crate::error::RecordingError;
use crate::interval::Interval;

/// `residuals.csv`: `time_us,frame_count,status,alarms` (the alarms standing, `gps+baro`, `-`
/// for none), `alarm_*` (1 where that class stands, 0 otherwise), then `xhat_*` over the 12
/// states, `y_*` and `r_*` over the 28 output channels (NaN where a channel is not measured).
pub struct ResidualsCsv<W: Write>(pub(crate) W);

impl<W: Write> ResidualsCsv<W> {
    /// Starts the file with its header.
    pub fn new(mut w: W) -> io::Result<Self> {
        write!(w, "time_us,frame_count,status,alarms")?;
        for class in Alarm::ALL {
            write!(w, ",alarm_{class}")?;
        }
        for c in State::ALL {
            write!(w, ",xhat_{}", c.name())?;
        }
        for prefix in ["y", "r"] {
            for c in Output::ALL {
                write!(w, ",{prefix}_{}", c.name())?;
            }
        }
        writeln!(w)?;
        Ok(ResidualsCsv(w))
    }

    /// One row.
    pub fn write(&mut self, r: &Residual) -> io::Result<()> {
        write!(
            self.0,
            "{},{},{},{}",
            r.time_us,
            r.frame_count,
            r.status_text(),
            Alarm::names(r.alarms)
        )?;
        for class in Alarm::ALL {
            write!(self.0, ",{}", u8::from(r.alarms & class.bit() != 0))?;
        }
        for values in [&r.xhat[..], &r.y, &r.r] {
            write_values(&mut self.0, values, ',')?;
        }
        writeln!(self.0)
    }

    /// Flushes and returns the writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.0.flush()?;
        Ok(self.0)
    }
}

/// Writes each value after `separator`, in Rust's shortest round-trip form.
pub(crate) fn write_values(w: &mut impl Write, values: &[f64], separator: char) -> io::Result<()> {
    for v in values {
        write!(w, "{separator}{v}")?;
    }
    Ok(())
}

/// One measured channel's columns.
#[derive(Debug, Clone)]
pub struct Channel {
    /// The channel.
    pub channel: Output,
    /// Measurements.
    pub y: Vec<f64>,
    /// Residuals.
    pub r: Vec<f64>,
}

/// A recording's residuals.
#[derive(Debug, Clone)]
pub struct Recording {
    /// What to call it in titles (its directory's name).
    pub name: String,
    /// Physics time of each kept frame, s.
    pub time_s: Vec<f64>,
    /// The measured channels.
    pub channels: Vec<Channel>,
    /// Where each class of alarm stood.
    pub alarms: Vec<Interval>,
}

/// Reads `path` (a `residuals.csv`) into the traces of the frames the observer took.
pub fn read(path: &Path) -> Result<Recording, RecordingError> {
    let file = std::fs::File::open(path).map_err(|source| RecordingError::Io {
        what: "read",
        path: path.to_owned(),
        source,
    })?;
    let bad = |line: usize, reason: String| RecordingError::Residuals {
        path: path.to_owned(),
        line,
        reason,
    };
    let mut lines = BufReader::new(file).lines();
    let header = lines
        .next()
        .ok_or_else(|| bad(1, "empty file: no header".into()))?
        .map_err(|e| bad(1, e.to_string()))?;
    let names: Vec<&str> = header.split(',').collect();
    let column = |name: &str| names.iter().position(|n| *n == name);
    let need = |name: &str| column(name).ok_or_else(|| bad(1, format!("no `{name}` column")));
    let (time, status, alarms) = (need("time_us")?, need("status")?, need("alarms")?);
    let wanted: Vec<(Output, usize, usize)> = Output::ALL
        .iter()
        .filter_map(|&c| Some((c, column(&format!("y_{c}"))?, column(&format!("r_{c}"))?)))
        .collect();
    let name = path
        .parent()
        .and_then(Path::file_name)
        .map_or_else(|| "a run".to_owned(), |n| n.to_string_lossy().into_owned());
    let mut traces = Traces::new(name, wanted.iter().map(|w| w.0).collect());
    let (mut y_row, mut r_row) = (Vec::new(), Vec::new());
    for (k, line) in lines.enumerate() {
        let number = k + 2;
        let line = line.map_err(|e| bad(number, e.to_string()))?;
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != names.len() {
            return Err(bad(
                number,
                format!(
                    "{} fields where the header has {}",
                    cells.len(),
                    names.len()
                ),
            ));
        }
        let number_at = |i: usize| {
            cells[i].parse::<f64>().map_err(|_| {
                bad(
                    number,
                    format!("`{}` is not a number ({})", cells[i], names[i]),
                )
            })
        };
        let t = number_at(time)? * 1e-6;
        let alarms = cells[alarms]
            .split('+')
            .filter_map(Alarm::named)
            .fold(0, |bits, a| bits | a.bit());
        let taken = cells[status].starts_with("ok");
        y_row.clear();
        r_row.clear();
        if taken {
            for &(_, y, r) in &wanted {
                y_row.push(number_at(y)?);
                r_row.push(number_at(r)?);
            }
        }
        traces.push(t, alarms, taken, &y_row, &r_row);
    }
    traces.finish().ok_or_else(|| RecordingError::Empty {
        path: path.to_owned(),
    })
}

/// A [`Recording`] gathered frame by frame, from whichever file holds the residuals.
pub(crate) struct Traces {
    recording: Recording,
    /// The alarms standing, each since when.
    open: Vec<(Alarm, f64)>,
    last_t: f64,
}

impl Traces {
    /// Traces of `channels`, under `name`.
    pub(crate) fn new(name: String, channels: Vec<Output>) -> Traces {
        Traces {
            recording: Recording {
                name,
                time_s: Vec::new(),
                channels: channels
                    .into_iter()
                    .map(|channel| Channel {
                        channel,
                        y: Vec::new(),
                        r: Vec::new(),
                    })
                    .collect(),
                alarms: Vec::new(),
            },
            open: Vec::new(),
            last_t: f64::NAN,
        }
    }

    /// One frame at `t` s with `alarms` standing; `taken` by the observer, its channels'
    /// measurements `y` and residuals `r` (in the channels' order) are kept.
    pub(crate) fn push(&mut self, t: f64, alarms: u64, taken: bool, y: &[f64], r: &[f64]) {
        // alarms stand per class: an interval opens where a class appears and closes where it goes
        let closed = &mut self.recording.alarms;
        self.open.retain(|&(class, start)| {
            let stays = alarms & class.bit() != 0;
            if !stays {
                closed.push(Interval {
                    label: format!("alarm {class}"),
                    start,
                    end: t,
                });
            }
            stays
        });
        for class in Alarm::in_bits(alarms) {
            if !self.open.iter().any(|(c, _)| *c == class) {
                self.open.push((class, t));
            }
        }
        self.last_t = t;
        if !taken {
            return;
        }
        self.recording.time_s.push(t);
        for ((c, &y), &r) in self.recording.channels.iter_mut().zip(y).zip(r) {
            c.y.push(y);
            c.r.push(r);
        }
    }

    /// The recording: the alarms still standing end at the last frame, the channels never
    /// measured are left out; none if no frame was taken.
    pub(crate) fn finish(mut self) -> Option<Recording> {
        for (class, start) in self.open {
            self.recording.alarms.push(Interval {
                label: format!("alarm {class}"),
                start,
                end: self.last_t,
            });
        }
        if self.recording.time_s.is_empty() {
            return None;
        }
        self.recording
            .channels
            .retain(|c| c.r.iter().any(|v| v.is_finite()));
        Some(self.recording)
    }
}
