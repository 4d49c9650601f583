//! The whole run into one MCAP file (`run.mcap`, [`recording::run_mcap`]), written from a
//! thread of its own: the frame path only copies the frame and its residual into a preallocated
//! queue, and never waits ([`WhenFull::Drop`]). A frame the queue has no room for (the disk or the
//! machine is a whole queue, [`QUEUE_S`] of flight, behind) is dropped, counted, and its gap
//! written into the file with the next frame that fits, so that a reader sees the hole. A run
//! faster than real time (the demo's simulator, a replay) has no deadline to keep, and waits for
//! the disk instead ([`WhenFull::Wait`]): nothing is dropped. When a write fails (the disk is
//! full, a size limit is reached) the recorder says why once and stops, the file keeps the whole
//! chunks written before (`sitl-observer recover` indexes them), and the service runs on.

use std::path::Path;
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::Duration;

use recording::run_mcap::{McapError, McapRun, RunInfo};
use wire::{AlarmEvent, Frame, Gap, Residual};

use crate::answer::Answer;
use crate::sinks::Sink;

/// Frames the recorder's queue holds.
const QUEUE: usize = 8192;
/// What the queue holds, in seconds of flight at SITL's 1200 Hz.
pub const QUEUE_S: f64 = QUEUE as f64 / 1200.0;
/// How often the recorder's thread looks at its queue.
const POLL: Duration = Duration::from_millis(5);

/// What the frame path does with a frame the recorder's queue has no room for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WhenFull {
    /// Drops it, counts it, and marks the gap in the file: the frame loop never waits.
    Drop,
    /// Waits for room (counted as a stall): for runs without a real-time deadline.
    Wait,
}

impl WhenFull {
    /// The flag's value.
    pub fn name(self) -> &'static str {
        match self {
            WhenFull::Drop => "drop",
            WhenFull::Wait => "wait",
        }
    }
}

impl std::str::FromStr for WhenFull {
    type Err = String;

    fn from_str(s: &str) -> Result<WhenFull, String> {
        match s {
            "drop" => Ok(WhenFull::Drop),
            "wait" => Ok(WhenFull::Wait),
            other => Err(format!("{other:?}: drop or wait")),
        }
    }
}

/// What a recording wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordSummary {
    /// Frames written, each with its residual.
    pub written: u64,
    /// Frames dropped because the writer was a whole queue behind, or had stopped.
    pub dropped: u64,
    /// Frames the frame path waited to queue ([`WhenFull::Wait`]).
    pub stalls: u64,
    /// Gaps those drops left, each marked in the file (while the writer ran).
    pub gaps: u64,
    /// Why the writer stopped before the end of the run, if it did.
    pub stopped: Option<String>,
}

/// What the frame path hands the writer.
#[allow(
    clippy::large_enum_variant,
    reason = "boxed, a frame would cost an allocation"
)]
enum Item {
    /// A frame, its residual, the gap before it if frames were dropped, and its alarm raise.
    Frame(Frame, Residual, Option<Gap>, Option<AlarmEvent>),
    /// The run's end, after a last gap if frames were dropped there.
    End(Option<Gap>),
}

/// What the writer's thread ends with: the frames written, and the error that stopped it.
type WriterEnd = (u64, Option<McapError>);

/// Records every frame and residual of a run into an MCAP file, from its own thread.
pub struct Recorder {
    queue: SyncSender<Item>,
    when_full: WhenFull,
    dropped: u64,
    stalls: u64,
    gaps: u64,
    /// The last frame queued: its count and time.
    last: Option<(u32, u64)>,
    /// The gap under way: frames dropped since the last frame queued.
    gap: Option<Gap>,
    worker: Option<JoinHandle<WriterEnd>>,
}

impl Recorder {
    /// Creates `path` for the run `info` describes (failing now, not later) and starts the
    /// writer; a frame that finds the queue full is handled as `when_full` says.
    pub fn create(path: &Path, info: &RunInfo, when_full: WhenFull) -> Result<Recorder, McapError> {
        Self::with_queue(path, info, when_full, QUEUE)
    }

    fn with_queue(
        path: &Path,
        info: &RunInfo,
        when_full: WhenFull,
        queue: usize,
    ) -> Result<Recorder, McapError> {
        let run = McapRun::create(path, info)?;
        let (tx, rx) = sync_channel(queue);
        let shown = path.display().to_string();
        let worker = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || write_all(&rx, run, &shown))?;
        Ok(Recorder {
            queue: tx,
            when_full,
            dropped: 0,
            stalls: 0,
            gaps: 0,
            last: None,
            gap: None,
            worker: Some(worker),
        })
    }

    /// Queues one frame, its residual and the alarm it raised (with its evidence). A frame the
    /// queue has no room for is dropped, counted, and marked as a gap before the next one queued;
    /// or, with [`WhenFull::Wait`], waited for.
    pub fn push(&mut self, frame: &Frame, residual: &Residual, raise: Option<AlarmEvent>) {
        let gap = self.gap.map(|g| Gap {
            before_frame: frame.frame_count,
            to_us: frame.time_us,
            ..g
        });
        let sent = match self
            .queue
            .try_send(Item::Frame(*frame, *residual, gap, raise))
        {
            Err(TrySendError::Full(item)) if self.when_full == WhenFull::Wait => {
                self.stalls += 1;
                self.queue
                    .send(item)
                    .map_err(|e| TrySendError::Disconnected(e.0))
            }
            other => other,
        };
        match sent {
            Ok(()) => {
                self.gap = None;
                self.last = Some((frame.frame_count, frame.time_us));
            }
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.dropped += 1;
                // until a frame is kept after it, the gap ends one past this frame
                let (next, to_us) = (frame.frame_count.wrapping_add(1), frame.time_us);
                match &mut self.gap {
                    Some(g) => (g.frames, g.before_frame, g.to_us) = (g.frames + 1, next, to_us),
                    None => {
                        self.gaps += 1;
                        let (after, from) = self.last.unwrap_or((0, 0));
                        self.gap = Some(Gap {
                            instance: frame.instance,
                            after_frame: after,
                            before_frame: next,
                            frames: 1,
                            from_us: from,
                            to_us,
                        });
                    }
                }
            }
        }
    }

    /// Writes what is queued, closes the file with its index and summary, and says what was
    /// written; an error only if the writer's thread died.
    pub fn finish(mut self) -> std::io::Result<RecordSummary> {
        let _ = self.queue.send(Item::End(self.gap.take()));
        let (written, error) = match self.worker.take().map(JoinHandle::join) {
            Some(Ok(end)) => end,
            Some(Err(_)) => return Err(std::io::Error::other("the recorder thread panicked")),
            None => (0, None),
        };
        Ok(RecordSummary {
            written,
            dropped: self.dropped,
            stalls: self.stalls,
            gaps: self.gaps,
            stopped: error.map(|e| e.to_string()),
        })
    }
}

/// The writer thread: polls the queue (a blocked receiver would make every send wake it) and
/// writes; at the end, sums up and indexes the file. On a failed write it says so once and stops.
fn write_all(rx: &Receiver<Item>, mut run: McapRun, file: &str) -> WriterEnd {
    let mut written = 0u64;
    let stopped = loop {
        let item = match rx.try_recv() {
            Ok(item) => item,
            Err(TryRecvError::Empty) => {
                std::thread::sleep(POLL);
                continue;
            }
            // the service ended without a word: close what was written
            Err(TryRecvError::Disconnected) => Item::End(None),
        };
        let result = match item {
            Item::Frame(frame, residual, gap, raise) => gap
                .map_or(Ok(()), |g| run.gap(&g))
                .and_then(|()| run.write(&frame, &residual, raise.as_ref()))
                .map(|()| written += 1),
            Item::End(gap) => {
                let summary = [("frames", written.to_string())];
                return match gap
                    .map_or(Ok(()), |g| run.gap(&g))
                    .and_then(|()| run.finish(&summary))
                {
                    Ok(()) => (written, None),
                    Err(e) => (written, Some(e)),
                };
            }
        };
        if let Err(e) = result {
            break e;
        }
    };
    tracing::error!(
        "recording into {file} stopped after {written} frame(s): {stopped}; the service runs on, \
         and the file holds the chunks written before (`sitl-observer recover {file}`)"
    );
    (written, Some(stopped))
}

impl Sink for Recorder {
    fn take(&mut self, answer: &Answer<'_>) -> std::io::Result<()> {
        let raise = answer.processed.events().find(|e| e.raised == 1);
        self.push(answer.frame, &answer.processed.residual, raise);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use observer::output::Output;
    use recording::run_mcap::{McapReader, Recorded};

    fn info() -> RunInfo {
        RunInfo {
            instance: 0,
            measured: Output::SENSORS.to_vec(),
            settings: "[observer]\n".to_owned(),
            scenario: None,
        }
    }

    fn frame(k: u32) -> (Frame, Residual) {
        let mut f = Frame::EMPTY;
        (f.frame_count, f.time_us) = (k, u64::from(k) * 833);
        let mut r = Residual::pending(0, k, f.time_us);
        r.r[Output::GpsN.index()] = f64::from(k);
        (f, r)
    }

    #[test]
    fn a_queue_that_overflows_drops_frames_and_marks_every_hole_in_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        // a queue of 4 against a burst of 5000 frames: the writer cannot keep up
        let mut recorder = Recorder::with_queue(&path, &info(), WhenFull::Drop, 4).unwrap();
        for k in 1..=5000 {
            let (f, r) = frame(k);
            recorder.push(&f, &r, None);
        }
        let summary = recorder.finish().unwrap();
        assert!(summary.dropped > 0 && summary.gaps > 0, "{summary:?}");
        assert_eq!(summary.written + summary.dropped, 5000);
        // every frame is in the file or in a gap, once; each gap sits between its two frames
        let (mut seen, mut last) = (0u64, 0u32);
        for item in McapReader::open(&path).unwrap() {
            match item.unwrap() {
                Recorded::Frame(pair) => {
                    let k = pair.0.frame_count;
                    assert_eq!(k, last + 1, "no hole without its gap");
                    assert_eq!(pair.1.r[Output::GpsN.index()], f64::from(k));
                    (seen, last) = (seen + 1, k);
                }
                Recorded::Gap(g) => {
                    assert_eq!(g.after_frame, last, "{g:?}");
                    assert_eq!(u64::from(g.before_frame - g.after_frame - 1), g.frames);
                    last = g.before_frame - 1;
                }
                Recorded::Event(_) => {}
            }
        }
        assert_eq!((seen, last), (summary.written, 5000));
    }

    #[test]
    fn a_recorder_told_to_wait_keeps_every_frame() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        let mut recorder = Recorder::with_queue(&path, &info(), WhenFull::Wait, 4).unwrap();
        for k in 1..=5000 {
            let (f, r) = frame(k);
            recorder.push(&f, &r, None);
        }
        let summary = recorder.finish().unwrap();
        assert_eq!((summary.written, summary.dropped), (5000, 0));
        assert!(summary.stalls > 0, "{summary:?}");
    }
}
