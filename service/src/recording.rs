//! The files a run leaves: `frames.csv` (the replay input, [`crate::frames_csv`]),
//! `residuals.csv`, and the report's three text logs (`Observer state.txt`: a timestamp in us,
//! then the 12 estimated states; `Sensor state.txt` and `Error.txt`: the timestamp, then the
//! measurement and the residual of each measured channel in channel order, space-separated).
//! Numbers are written in Rust's shortest round-trip form, so a replay reads back exactly the
//! values the service used.
//!
//! [`Recorder`] writes from its own thread: the frame path only moves the frame and its residual
//! into a preallocated queue, and never waits for a disk. The files grow in whole rows, all five
//! together: when a write fails (the disk is full, a size limit is reached) every file is cut back
//! to the last rows they all hold, the recorder says why once and stops, and the service runs on;
//! what was written stays a recording that `replay` reads.

use std::fs::File;
use std::io::{self, Write};
use std::path::Path;
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::Duration;

use observer::detection::FaultClass;
use observer::output::Output;
use observer::state::Channel;
use wire::{Frame, Residual, Status};

use crate::frames_csv::FramesCsv;
use crate::pipeline::Processed;
/// Frames the recorder's queue holds before it drops (about 3 s at 1200 Hz).
const QUEUE: usize = 4096;
/// How often the recorder's thread looks at its queue.
const POLL: Duration = Duration::from_millis(5);

fn write_values(w: &mut impl Write, values: &[f64], separator: char) -> io::Result<()> {
    for v in values {
        write!(w, "{separator}{v}")?;
    }
    Ok(())
}

/// `residuals.csv`: `time_us,frame_count,status,alarms` (the alarms standing, `gps+baro`, `-`
/// for none), `alarm_*` (1 where that class stands, 0 otherwise), then `xhat_*` over the 12
/// states, `y_*` and `r_*` over the 28 output channels (NaN where a channel is not measured).
pub struct ResidualsCsv<W: Write>(W);

impl<W: Write> ResidualsCsv<W> {
    /// Starts the file with its header.
    pub fn new(mut w: W) -> io::Result<Self> {
        write!(w, "time_us,frame_count,status,alarms")?;
        for class in FaultClass::ALL {
            write!(w, ",alarm_{class}")?;
        }
        for c in Channel::ALL {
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
            crate::alarms::names(r.alarms)
        )?;
        for class in FaultClass::ALL {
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
        write!(self.observer, "{}", r.time_us)?;
        write_values(&mut self.observer, &r.xhat, ' ')?;
        writeln!(self.observer)?;
        // a frame taken has every measured channel finite, and NaN for the others
        for (w, values) in [(&mut self.sensor, &r.y), (&mut self.error, &r.r)] {
            write!(w, "{}", r.time_us)?;
            for (v, y) in values.iter().zip(&r.y) {
                if y.is_finite() {
                    write!(w, " {v}")?;
                }
            }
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
        self.frames.write(frame)?;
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
