//! The whole run into its directory ([`recording::files::RunFiles`]: `frames.csv`,
//! `residuals.csv`, the report's three logs), written from a thread of its own: the frame path
//! only moves the frame and its residual into a preallocated queue, and never waits for a disk.
//! When a write fails (the disk is full, a size limit is reached) the files stay whole at the
//! last rows they all hold, the recorder says why once and stops, and the service runs on.

use std::io;
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::Duration;

use recording::RunDir;
use recording::files::{COMMIT_BYTES, RunFiles};
use wire::{Frame, Residual};

use crate::answer::Answer;
use crate::sinks::Sink;

/// Frames the recorder's queue holds before the frame path waits (about 3 s at 1200 Hz).
const QUEUE: usize = 4096;
/// How often the recorder's thread looks at its queue.
const POLL: Duration = Duration::from_millis(5);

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
    queue: Option<SyncSender<(Frame, Residual)>>,
    stalls: u64,
    dropped: u64,
    worker: Option<JoinHandle<WriterEnd>>,
}

impl Recorder {
    /// Creates the run's five files (failing now, not later) and starts the writer.
    pub fn create(run: &RunDir) -> io::Result<Recorder> {
        let files = RunFiles::create(run)?;
        let (tx, rx) = sync_channel(QUEUE);
        let shown = run.path().display().to_string();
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

    /// Queues one frame and its residual. A recording loses nothing: when the writer is a whole
    /// queue (about 3 s at 1200 Hz) behind, this waits for room and counts a stall; only a
    /// writer stopped by an I/O error makes it drop (and count).
    pub fn push(&mut self, frame: &Frame, residual: &Residual) {
        let Some(queue) = &self.queue else {
            return;
        };
        match queue.try_send((*frame, *residual)) {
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
fn write_all(rx: &Receiver<(Frame, Residual)>, mut files: RunFiles, dir: &str) -> WriterEnd {
    let (mut written, mut gathered) = (0, 0);
    let stopped = loop {
        let next = rx.try_recv();
        let commit = next.is_err() || files.gathered() >= COMMIT_BYTES;
        if let Ok((frame, residual)) = &next {
            if let Err(e) = files.write(frame, residual) {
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

impl Sink for Recorder {
    fn take(&mut self, answer: &Answer<'_>) -> io::Result<()> {
        self.push(answer.frame, &answer.processed.residual);
        Ok(())
    }
}
