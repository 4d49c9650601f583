//! What else a `run.mcap` can become: the CSV files and the report's three text logs of earlier
//! versions ([`export`]), and, for a file whose recorder was killed before it wrote its index, a
//! complete file with every whole frame it holds ([`recover`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use observer::output::Output;
use wire::{AlarmEvent, Frame, Residual};

use crate::error::RecordingError;
use crate::files::{COMMIT_BYTES, RunFiles};
use crate::run_dir::RunDir;
use crate::run_mcap::{McapError, McapReader, McapRun, Recorded, RunInfo};

/// What was read from a recording.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Read {
    /// Frames, each with its residual.
    pub frames: u64,
    /// Gaps: places where the recorder could not keep frames.
    pub gaps: u64,
    /// Frames those gaps lack.
    pub missing: u64,
    /// Where the file ended before its index, if it did.
    pub cut_short: Option<String>,
}

/// Reads every item of `path`, handing each frame and its residual to `take`.
fn read_all(
    path: &Path,
    mut take: impl FnMut(&McapReader, Recorded) -> Result<(), RecordingError>,
) -> Result<(Read, Option<BTreeMap<String, String>>), RecordingError> {
    let failed = |source| RecordingError::Mcap {
        path: path.to_owned(),
        source,
    };
    let mut reader = McapReader::open(path).map_err(failed)?;
    let mut read = Read::default();
    while let Some(item) = reader.next() {
        let item = item.map_err(failed)?;
        match &item {
            Recorded::Frame(_) => read.frames += 1,
            Recorded::Gap(g) => {
                (read.gaps, read.missing) = (read.gaps + 1, read.missing + g.frames)
            }
            Recorded::Event(_) => {}
        }
        take(&reader, item)?;
    }
    read.cut_short = reader.cut_short().map(str::to_owned);
    Ok((read, reader.run_metadata().cloned()))
}

/// Writes `frames.csv`, `residuals.csv`, the report's three logs, and `settings.toml` (from the
/// recording's attachment, unless `out` has one) into `out`, from the MCAP recording `mcap`.
pub fn export(mcap: &Path, out: &RunDir) -> Result<Read, RecordingError> {
    let io =
        |what: &'static str, path: PathBuf| move |source| RecordingError::Io { what, path, source };
    let mut files = RunFiles::create(out).map_err(io("create", out.path().to_owned()))?;
    let (read, metadata) = read_all(mcap, |_, item| {
        if let Recorded::Frame(pair) = item {
            let (frame, residual): &(Frame, Residual) = &pair;
            files
                .write(frame, residual)
                .map_err(io("write", out.path().to_owned()))?;
            if files.gathered() >= COMMIT_BYTES {
                files.commit().map_err(io("write", out.path().to_owned()))?;
            }
        }
        Ok(())
    })?;
    files.commit().map_err(io("write", out.path().to_owned()))?;
    if let Some(settings) = metadata.as_ref().and_then(|m| m.get("settings"))
        && !out.settings_path().exists()
    {
        out.write_settings(settings)?;
    }
    Ok(read)
}

/// Writes `to`, a complete MCAP file (with its index) holding every whole frame, gap and alarm
/// of `from`, a recording whose writer stopped before its index (`kill -9`, a full disk).
pub fn recover(from: &Path, to: &Path) -> Result<Read, RecordingError> {
    let failed = |path: &Path| {
        let path = path.to_owned();
        move |source: McapError| RecordingError::Mcap { path, source }
    };
    let mut out: Option<McapRun> = None;
    // a frame waits for the item after it: its raise, which the reader gives after the frame
    let mut pending: Option<Box<(Frame, Residual)>> = None;
    let (read, _) = read_all(from, |reader, item| {
        if out.is_none() {
            let info = run_info(reader.run_metadata()).ok_or_else(|| RecordingError::Mcap {
                path: from.to_owned(),
                source: McapError::Io(std::io::Error::other(
                    "no sitl_observer.run metadata before its first frame: not a recording of serve",
                )),
            })?;
            out = Some(McapRun::create(to, &info).map_err(failed(to))?);
        }
        let run = out.as_mut().expect("created above");
        // the events follow from the residuals' alarms, as the writer derives them; a raise
        // gives its frame's its evidence (a clear of the same frame may come before it)
        let of_pending = |e: &AlarmEvent| {
            pending
                .as_ref()
                .is_some_and(|p| p.1.frame_count == e.frame_count)
        };
        match item {
            Recorded::Event(e) if of_pending(&e) && e.raised == 1 => {
                let p = pending.take().expect("pending");
                run.write(&p.0, &p.1, Some(&e)).map_err(failed(to))?;
            }
            Recorded::Event(e) if of_pending(&e) => {}
            other => {
                if let Some(p) = pending.take() {
                    run.write(&p.0, &p.1, None).map_err(failed(to))?;
                }
                match other {
                    Recorded::Frame(pair) => pending = Some(pair),
                    Recorded::Gap(g) => run.gap(&g).map_err(failed(to))?,
                    Recorded::Event(_) => {}
                }
            }
        }
        Ok(())
    })?;
    if let (Some(run), Some(p)) = (out.as_mut(), pending.take()) {
        run.write(&p.0, &p.1, None).map_err(failed(to))?;
    }
    let summary = [
        ("frames", read.frames.to_string()),
        ("recovered_from", from.display().to_string()),
        (
            "cut_short",
            read.cut_short.clone().unwrap_or_else(|| "no".to_owned()),
        ),
    ];
    match out {
        Some(run) => run.finish(&summary).map_err(failed(to))?,
        None => {
            return Err(RecordingError::Empty {
                path: from.to_owned(),
            });
        }
    }
    Ok(read)
}

/// The run a recording's `sitl_observer.run` metadata describes.
fn run_info(metadata: Option<&BTreeMap<String, String>>) -> Option<RunInfo> {
    let m = metadata?;
    Some(RunInfo {
        instance: m.get("instance")?.parse().ok()?,
        measured: m
            .get("measured")?
            .split(',')
            .filter(|n| !n.is_empty())
            .map(|n| n.parse::<Output>().ok())
            .collect::<Option<Vec<_>>>()?,
        settings: m.get("settings")?.clone(),
        scenario: m.get("scenario").cloned(),
    })
}
