//! The files a run leaves: `frames.csv` (the replay input), `residuals.csv`, and the report's
//! three text logs (`Observer state.txt`, `Sensor state.txt`, `Error.txt`: a timestamp in us, then
//! the 12 values, space-separated). Numbers are written in Rust's shortest round-trip form, so a
//! replay reads back exactly the values the service used.
//!
//! [`Recorder`] writes from its own thread: the frame path only moves the frame and its residual
//! into a preallocated queue, and never waits for a disk. The files grow in whole rows, all five
//! together: when a write fails (the disk is full, a size limit is reached) every file is cut back
//! to the last rows they all hold, the recorder says why once and stops, and the service runs on;
//! what was written stays a recording that `replay` reads.

use std::fs::File;
use std::io::{self, BufRead, Write};
use std::path::Path;
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::Duration;

use observer::state::Channel;
use wire::frame::{MAX_CHANNELS, VALID_TRUE_STATE};
use wire::{Frame, RejectReason, Residual, Status};

use crate::pipeline::Processed;

/// PWM channels `frames.csv` holds.
pub const RECORDED_CHANNELS: usize = 16;
/// Frames the recorder's queue holds before it drops (about 3 s at 1200 Hz).
const QUEUE: usize = 4096;
/// How often the recorder's thread looks at its queue.
const POLL: Duration = Duration::from_millis(5);

/// The name of a status, as `residuals.csv` writes it.
pub fn status_name(status: Status) -> &'static str {
    match status {
        Status::Initialising => "initialising",
        Status::Ok => "ok",
        Status::Rejected => "rejected",
        Status::Reinitialised => "reinitialised",
    }
}

/// The name of a reason, as `residuals.csv` and the report write it.
pub fn reason_name(reason: RejectReason) -> &'static str {
    match reason {
        RejectReason::None => "none",
        RejectReason::NonFinite => "non-finite",
        RejectReason::PwmOutOfRange => "pwm-out-of-range",
        RejectReason::UndrivenMotor => "undriven-motor",
        RejectReason::TimeBackwards => "time-backwards",
        RejectReason::FrameCountDecreased => "frame-count-decreased",
        RejectReason::FrameGap => "frame-gap",
        RejectReason::Repeated => "repeated",
    }
}

/// A residual's status column: the status, then `/reason` when there is one (`ok`,
/// `rejected/pwm-out-of-range`, `ok/frame-gap`).
pub fn status_text(residual: &Residual) -> String {
    let status = residual.status().map_or("unknown", status_name);
    match residual.reason() {
        Some(RejectReason::None) => status.to_owned(),
        Some(reason) => format!("{status}/{}", reason_name(reason)),
        None => format!("{status}/unknown"),
    }
}

fn write_values(w: &mut impl Write, values: &[f64], separator: char) -> io::Result<()> {
    for v in values {
        write!(w, "{separator}{v}")?;
    }
    Ok(())
}

/// `frames.csv`: `time_us,frame_count`, the 12 states, `pwm1`..`pwm16`.
pub struct FramesCsv<W: Write>(W);

impl<W: Write> FramesCsv<W> {
    /// Starts the file with its header.
    pub fn new(mut w: W) -> io::Result<Self> {
        write!(w, "time_us,frame_count")?;
        for c in Channel::ALL {
            write!(w, ",{}", c.name())?;
        }
        for i in 1..=RECORDED_CHANNELS {
            write!(w, ",pwm{i}")?;
        }
        writeln!(w)?;
        Ok(FramesCsv(w))
    }

    /// One row: the measurement taken from the frame (`y`, state order; NaN where the frame
    /// marked its source invalid) and the frame's first 16 channels (0 where it sent fewer).
    pub fn write(&mut self, frame: &Frame, y: &[f64; 12]) -> io::Result<()> {
        write!(self.0, "{},{}", frame.time_us, frame.frame_count)?;
        write_values(&mut self.0, y, ',')?;
        let channels = frame.channels();
        for i in 0..RECORDED_CHANNELS {
            write!(self.0, ",{}", channels.get(i).copied().unwrap_or(0))?;
        }
        writeln!(self.0)
    }

    /// Flushes and returns the writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.0.flush()?;
        Ok(self.0)
    }
}

/// `residuals.csv`: `time_us,frame_count,status`, then `xhat_*`, `y_*`, `r_*` over the 12 states.
pub struct ResidualsCsv<W: Write>(W);

impl<W: Write> ResidualsCsv<W> {
    /// Starts the file with its header.
    pub fn new(mut w: W) -> io::Result<Self> {
        write!(w, "time_us,frame_count,status")?;
        for prefix in ["xhat", "y", "r"] {
            for c in Channel::ALL {
                write!(w, ",{prefix}_{}", c.name())?;
            }
        }
        writeln!(w)?;
        Ok(ResidualsCsv(w))
    }

    /// One row.
    pub fn write(&mut self, r: &Residual) -> io::Result<()> {
        write!(self.0, "{},{},{}", r.time_us, r.frame_count, status_text(r))?;
        for values in [&r.xhat, &r.y, &r.r] {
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

/// Why a `frames.csv` cannot be replayed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FramesCsvError {
    /// Reading failed.
    #[error("cannot read: {0}")]
    Read(String),
    /// The header lacks a column, repeats one, or has one that is not a frames column.
    #[error("header: {0}")]
    Header(String),
    /// A row is malformed.
    #[error("line {line}: {message}")]
    Row {
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

/// Reads `frames.csv` row by row as frames (all groups valid, `pwm_count` the number of pwm
/// columns). `pwm5`..`pwm16` are optional.
pub struct FramesReader<R: BufRead> {
    lines: io::Lines<R>,
    line: usize,
    /// Column of each of time_us, frame_count, the 12 states, then pwm1.. in order.
    columns: Vec<usize>,
    width: usize,
    pwm_count: usize,
}

impl<R: BufRead> FramesReader<R> {
    /// Reads and checks the header.
    pub fn new(input: R) -> Result<Self, FramesCsvError> {
        let mut lines = input.lines();
        let header = lines
            .next()
            .ok_or_else(|| FramesCsvError::Header("the file is empty".into()))?
            .map_err(|e| FramesCsvError::Read(e.to_string()))?;
        let names: Vec<&str> = header.trim_end().split(',').map(str::trim).collect();
        let mut wanted: Vec<String> = ["time_us", "frame_count"].map(String::from).to_vec();
        wanted.extend(Channel::ALL.iter().map(|c| c.name().to_owned()));
        let required = wanted.len() + 4;
        wanted.extend((1..=RECORDED_CHANNELS).map(|i| format!("pwm{i}")));
        if let Some(unknown) = names.iter().find(|n| !wanted.iter().any(|w| w == *n)) {
            return Err(FramesCsvError::Header(format!(
                "unknown column `{unknown}` (expected time_us, frame_count, n ... yaw, pwm1 ... pwm16)"
            )));
        }
        let mut columns = Vec::new();
        for (k, want) in wanted.iter().enumerate() {
            let found: Vec<usize> = (0..names.len()).filter(|&i| names[i] == want).collect();
            match found[..] {
                [i] => columns.push(i),
                [] if k < required => {
                    return Err(FramesCsvError::Header(format!("missing column `{want}`")));
                }
                [] => break,
                _ => {
                    return Err(FramesCsvError::Header(format!(
                        "column `{want}` appears twice"
                    )));
                }
            }
        }
        let pwm_count = columns.len() + 4 - required;
        if columns.len() < wanted.len() && names.len() != columns.len() {
            return Err(FramesCsvError::Header(format!(
                "pwm columns must run pwm1 ... pwmN without a hole (pwm{} is missing)",
                pwm_count + 1
            )));
        }
        Ok(FramesReader {
            lines,
            line: 1,
            width: names.len(),
            columns,
            pwm_count,
        })
    }

    fn parse(&self, text: &str) -> Result<Frame, String> {
        let cells: Vec<&str> = text.split(',').map(str::trim).collect();
        if cells.len() != self.width {
            return Err(format!(
                "{} cells where the header has {}",
                cells.len(),
                self.width
            ));
        }
        let cell = |k: usize| cells[self.columns[k]];
        let integer = |k: usize, name: &str| {
            cell(k)
                .parse::<u64>()
                .map_err(|_| format!("{name} `{}` is not a whole number", cell(k)))
        };
        let mut frame = Frame {
            time_us: integer(0, "time_us")?,
            frame_count: u32::try_from(integer(1, "frame_count")?)
                .map_err(|_| format!("frame_count `{}` is above 2^32 - 1", cell(1)))?,
            valid: VALID_TRUE_STATE,
            pwm_count: self.pwm_count as u32,
            ..Frame::EMPTY
        };
        let mut state = [0.0; 12];
        for (i, c) in Channel::ALL.iter().enumerate() {
            state[i] = cell(2 + i)
                .parse::<f64>()
                .map_err(|_| format!("{} `{}` is not a number", c.name(), cell(2 + i)))?;
        }
        frame.position_ned.copy_from_slice(&state[0..3]);
        frame.velocity_ned.copy_from_slice(&state[3..6]);
        frame.gyro.copy_from_slice(&state[6..9]);
        frame.attitude.copy_from_slice(&state[9..12]);
        for i in 0..self.pwm_count.min(MAX_CHANNELS) {
            let k = 14 + i;
            frame.pwm[i] = cell(k)
                .parse::<u16>()
                .map_err(|_| format!("pwm{} `{}` is not a PWM value 0..65535", i + 1, cell(k)))?;
        }
        Ok(frame)
    }
}

impl<R: BufRead> Iterator for FramesReader<R> {
    type Item = Result<Frame, FramesCsvError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let text = match self.lines.next()? {
                Ok(text) => text,
                Err(e) => return Some(Err(FramesCsvError::Read(e.to_string()))),
            };
            self.line += 1;
            if text.trim().is_empty() {
                continue;
            }
            return Some(self.parse(&text).map_err(|message| FramesCsvError::Row {
                line: self.line,
                message,
            }));
        }
    }
}

/// One file of a recording, grown in whole rows: writes gather in memory until
/// [`RowFile::commit`] writes them; [`Files::commit`] cuts every file back when one fails.
struct RowFile {
    file: File,
    rows: Vec<u8>,
    committed: u64,
}

impl RowFile {
    fn create(path: &Path) -> io::Result<Self> {
        Ok(RowFile {
            file: File::create(path)?,
            rows: Vec::with_capacity(COMMIT_BYTES),
            committed: 0,
        })
    }

    /// Writes the gathered rows.
    fn commit(&mut self) -> io::Result<()> {
        self.file.write_all(&self.rows)?;
        self.committed += self.rows.len() as u64;
        self.rows.clear();
        Ok(())
    }

    /// Cuts the file back to `length` bytes (best effort: the error being handled is the news).
    fn cut_back(&mut self, length: u64) {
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
const COMMIT_BYTES: usize = 64 << 10;

/// The report's three logs: estimate, measurement, residual, one line per frame taken.
struct ReportLogs {
    observer: RowFile,
    sensor: RowFile,
    error: RowFile,
}

impl ReportLogs {
    fn create(dir: &Path) -> io::Result<Self> {
        let open = |name: &str| RowFile::create(&dir.join(name));
        Ok(ReportLogs {
            observer: open("Observer state.txt")?,
            sensor: open("Sensor state.txt")?,
            error: open("Error.txt")?,
        })
    }

    fn write(&mut self, r: &Residual) -> io::Result<()> {
        if r.status() == Some(Status::Rejected) {
            return Ok(());
        }
        for (w, values) in [
            (&mut self.observer, &r.xhat),
            (&mut self.sensor, &r.y),
            (&mut self.error, &r.r),
        ] {
            write!(w, "{}", r.time_us)?;
            write_values(w, values, ' ')?;
            writeln!(w)?;
        }
        Ok(())
    }
}

/// The five files of a recording, committed together.
struct Files {
    frames: FramesCsv<RowFile>,
    residuals: ResidualsCsv<RowFile>,
    logs: ReportLogs,
}

impl Files {
    fn create(dir: &Path) -> io::Result<Self> {
        let mut files = Files {
            frames: FramesCsv::new(RowFile::create(&dir.join("frames.csv"))?)?,
            residuals: ResidualsCsv::new(RowFile::create(&dir.join("residuals.csv"))?)?,
            logs: ReportLogs::create(dir)?,
        };
        files.commit()?;
        Ok(files)
    }

    fn all(&mut self) -> [&mut RowFile; 5] {
        [
            &mut self.frames.0,
            &mut self.residuals.0,
            &mut self.logs.observer,
            &mut self.logs.sensor,
            &mut self.logs.error,
        ]
    }

    fn write(&mut self, frame: &Frame, processed: &Processed) -> io::Result<()> {
        self.frames.write(frame, &processed.measurement)?;
        self.residuals.write(&processed.residual)?;
        self.logs.write(&processed.residual)
    }

    /// The most bytes any file has gathered since the last commit.
    fn gathered(&mut self) -> usize {
        self.all().iter().map(|f| f.rows.len()).max().unwrap_or(0)
    }

    /// Writes every file's gathered rows; if any write fails, cuts every file back to the rows
    /// they held before, so that they stay whole and agree.
    fn commit(&mut self) -> io::Result<()> {
        let before = self.all().map(|f| f.committed);
        let failed = self.all().into_iter().find_map(|f| f.commit().err());
        match failed {
            None => Ok(()),
            Some(e) => {
                for (file, length) in self.all().into_iter().zip(before) {
                    file.cut_back(length);
                }
                Err(e)
            }
        }
    }
}

/// What a recording wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordSummary {
    /// Frames written (with their residuals), each as whole rows of every file.
    pub written: u64,
    /// Frames the frame path had to wait to queue, because the writer was a whole queue behind.
    pub stalls: u64,
    /// Frames not recorded because the writer had stopped.
    pub dropped: u64,
    /// Why the writer stopped before the end of the run, if it did.
    pub stopped: Option<String>,
}

/// What the writer's thread ends with: the frames written, and the error that stopped it.
type WriterEnd = (u64, Option<io::Error>);

/// Records every frame and residual of a run into a directory, from its own thread.
pub struct Recorder {
    queue: Option<SyncSender<(Frame, Processed)>>,
    stalls: u64,
    dropped: u64,
    worker: Option<JoinHandle<WriterEnd>>,
}

impl Recorder {
    /// Creates the directory and its five files (failing now, not later) and starts the writer.
    pub fn create(dir: &Path) -> io::Result<Recorder> {
        std::fs::create_dir_all(dir)?;
        let files = Files::create(dir)?;
        let (tx, rx) = sync_channel(QUEUE);
        let shown = dir.display().to_string();
        let worker = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || write_all(&rx, files, &shown))?;
        Ok(Recorder {
            queue: Some(tx),
            stalls: 0,
            dropped: 0,
            worker: Some(worker),
        })
    }

    /// Queues one frame and what the pipeline made of it. A recording loses nothing: when the
    /// writer is a whole queue (about 3 s at 1200 Hz) behind, this waits for room and counts a
    /// stall; only a writer stopped by an I/O error makes it drop (and count).
    pub fn push(&mut self, frame: &Frame, processed: &Processed) {
        let Some(queue) = &self.queue else {
            return;
        };
        match queue.try_send((*frame, *processed)) {
            Ok(()) => {}
            Err(TrySendError::Full(item)) => {
                self.stalls += 1;
                if queue.send(item).is_err() {
                    self.dropped += 1;
                }
            }
            Err(TrySendError::Disconnected(_)) => self.dropped += 1,
        }
    }

    /// Writes what is queued, closes the files, and says what was written; an error only if the
    /// writer's thread died.
    pub fn finish(mut self) -> io::Result<RecordSummary> {
        drop(self.queue.take());
        let (written, error) = match self.worker.take().map(JoinHandle::join) {
            Some(Ok(end)) => end,
            Some(Err(_)) => return Err(io::Error::other("the recorder thread panicked")),
            None => (0, None),
        };
        Ok(RecordSummary {
            written,
            stalls: self.stalls,
            dropped: self.dropped,
            stopped: error.map(|e| e.to_string()),
        })
    }
}

/// The writer thread: polls the queue (a blocked receiver would make every send wake it), writes,
/// and commits whenever the queue is empty or a file has gathered [`COMMIT_BYTES`]. On a failed
/// write it says so once and stops, leaving the files whole.
fn write_all(rx: &Receiver<(Frame, Processed)>, mut files: Files, dir: &str) -> WriterEnd {
    let (mut written, mut gathered) = (0, 0);
    let stopped = loop {
        let next = rx.try_recv();
        let commit = next.is_err() || files.gathered() >= COMMIT_BYTES;
        if let Ok((frame, processed)) = &next {
            if let Err(e) = files.write(frame, processed) {
                break e;
            }
            gathered += 1;
        }
        if commit {
            if let Err(e) = files.commit() {
                break e;
            }
            written += std::mem::take(&mut gathered);
        }
        match next {
            Err(TryRecvError::Empty) => std::thread::sleep(POLL),
            Err(TryRecvError::Disconnected) => return (written, None),
            Ok(_) => {}
        }
    };
    tracing::error!(
        "recording into {dir} stopped after {written} frame(s): {stopped}; the service runs on, \
         and the files hold those frames whole"
    );
    (written, Some(stopped))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_round_trip_through_the_csv() {
        let mut f = Frame {
            frame_count: 7,
            time_us: 1_644_230_077_096_643,
            pwm_count: 16,
            valid: VALID_TRUE_STATE,
            position_ned: [0.1, -1e-300, 123456.789],
            velocity_ned: [f64::NAN, f64::INFINITY, -0.0],
            gyro: [1.0 / 3.0, 2e-17, -5.5],
            attitude: [0.01, -0.02, std::f64::consts::PI],
            ..Frame::EMPTY
        };
        f.pwm[..4].copy_from_slice(&[1000, 1500, 2000, 1234]);
        let mut csv = FramesCsv::new(Vec::new()).unwrap();
        let y = crate::measurement::Sources::default().measure(&f);
        csv.write(&f, &y.into()).unwrap();
        let bytes = csv.finish().unwrap();
        let back: Vec<Frame> = FramesReader::new(bytes.as_slice())
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(back.len(), 1);
        let g = back[0];
        assert_eq!(
            (g.time_us, g.frame_count, g.pwm, g.pwm_count),
            (f.time_us, 7, f.pwm, 16)
        );
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&g.position_ned), bits(&f.position_ned));
        assert_eq!(bits(&g.velocity_ned[1..]), bits(&f.velocity_ned[1..]));
        assert!(g.velocity_ned[0].is_nan());
        assert_eq!(bits(&g.gyro), bits(&f.gyro));
        assert_eq!(bits(&g.attitude), bits(&f.attitude));
    }

    #[test]
    fn bad_files_name_the_problem() {
        let header = "time_us,frame_count,n,e,d,vn,ve,vd,p,q,r,roll,pitch,yaw,pwm1,pwm2,pwm3,pwm4";
        let row = "10,1,0,0,0,0,0,0,0,0,0,0,0,0,1500,1500,1500,1500";
        let ok = format!("{header}\n{row}\n\n{row}\n");
        assert_eq!(FramesReader::new(ok.as_bytes()).unwrap().count(), 2);
        let err = |text: String| match FramesReader::new(text.as_bytes()) {
            Err(e) => e.to_string(),
            Ok(mut r) => r.find_map(Result::err).expect("an error").to_string(),
        };
        assert!(err(format!("{header},pwm6\n")).contains("pwm5"));
        assert!(err(header.replace(",vn", ",speed")).contains("speed"));
        assert!(err(header.replace(",pwm4", "")).contains("pwm4"));
        assert!(err(format!("{header}\n{}\n", row.replace("10,1", "10,x"))).contains("line 2"));
        assert!(
            err(format!(
                "{header}\n{}\n",
                row.replace(",1500,1500,1500,1500", ",1500")
            ))
            .contains("cells")
        );
        assert!(err(format!("{header}\n{},7\n", row)).contains("cells"));
        assert!(err(String::new()).contains("empty"));
    }
}
