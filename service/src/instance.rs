//! One SITL instance served from its claim to its report: the instance's frames, its pipeline,
//! its sinks (the answer publisher, the alarm log, the recorder when asked) and the report printed
//! at its end. `sitl-observer serve` runs one per instance, each on a thread and an iceoryx2 node
//! of its own, so that one vehicle's failure (a bad configuration, a panic, a dead SITL) ends or
//! stalls only its own service.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

use recording::RecordingError;
use recording::RunDir;
use recording::run_mcap::{McapError, RunInfo};
use wire::claim::ClaimError;
use wire::{Transport, TransportError};

use crate::frame_loop::{FrameLoop, LoopError};
use crate::pipeline::{Pipeline, PipelineError};
use crate::sched::CpuError;
use crate::settings::Settings;
use crate::sinks::Sink;
use crate::sinks::alarm_log::AlarmLog;
use crate::sinks::publisher::AnswerPublisher;
use crate::sinks::recorder::{QUEUE_S, Recorder, WhenFull};
use crate::sources::sitl::SitlSource;

/// How an instance is served, besides its settings.
#[derive(Debug, Clone)]
pub struct Options {
    /// The iceoryx2 prefix of the setup (None: iceoryx2's default).
    pub prefix: Option<String>,
    /// Record the run into this new directory.
    pub record: Option<PathBuf>,
    /// What a frame the recorder's queue has no room for gets.
    pub record_full: WhenFull,
    /// Stop after this many frames (None: when told to stop).
    pub frames: Option<u64>,
}

/// Why an instance could not be served, or stopped early.
#[derive(Debug, thiserror::Error)]
pub enum InstanceError {
    /// The observer or its detector cannot be built from the instance's settings.
    #[error("cannot design the observer")]
    Design(#[from] PipelineError),
    /// A port of the instance cannot be opened.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// Another service observes the instance.
    #[error(transparent)]
    Claim(#[from] ClaimError),
    /// The recording cannot start.
    #[error("cannot record into {}", dir.display())]
    Record {
        /// The run directory asked for.
        dir: PathBuf,
        /// Why.
        source: RecordError,
    },
    /// `service.cpus` names CPUs the thread cannot be pinned to.
    #[error("service.cpus")]
    Cpus(#[from] CpuError),
    /// The frame source or a sink failed.
    #[error("the frame loop stopped")]
    Loop(#[from] LoopError<TransportError>),
    /// The recording could not be finished.
    #[error("recording into {} failed", dir.display())]
    Finish {
        /// The run directory.
        dir: PathBuf,
        /// What the writer said.
        source: std::io::Error,
    },
}

/// Why a recording cannot start.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The run directory or its settings file cannot be written.
    #[error(transparent)]
    Directory(#[from] RecordingError),
    /// The MCAP file cannot be created.
    #[error("cannot create {} (a recording goes into a new file)", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// Why.
        source: McapError,
    },
}

/// Serves the instance `settings.service.instance` names until `stop` is set (or
/// `options.frames` are answered), and returns its report, one `key: value` line each. `ready`
/// gets the line that says how it serves, once its ports are open and it waits for frames.
pub fn serve(
    settings: &Settings,
    options: &Options,
    stop: &AtomicBool,
    ready: impl FnOnce(String),
) -> Result<String, InstanceError> {
    let instance = settings.service.instance;
    // every line this instance logs says which it is
    let _span = tracing::info_span!("instance", n = instance).entered();
    let pipeline = Pipeline::new(settings)?;
    let transport = Transport::new(options.prefix.as_deref())?;
    let _claim = transport.claim_instance(instance)?;
    let mut source = SitlSource::open(&transport, instance, settings.service.wait)?;
    let mut publisher = AnswerPublisher::open(&transport, instance)?;
    let mut recorder = match &options.record {
        Some(dir) => Some(
            record(dir, settings, options.record_full).map_err(|source| InstanceError::Record {
                dir: dir.clone(),
                source,
            })?,
        ),
        None => None,
    };
    // after the recorder's thread has started: it writes files wherever the kernel likes
    crate::sched::pin_current_thread(&settings.service.cpus)?;
    crate::sched::precise_timers();
    let placement = match settings.service.cpus.as_slice() {
        [] => String::new(),
        cpus => format!(", on CPU {}", crate::sched::list(cpus)),
    };
    let detection = if pipeline.detects() {
        "fault detection on"
    } else {
        "fault detection off: no calibrated [detection] table (sitl-observer calibrate)"
    };
    ready(format!(
        "serving SITL instance {instance} ({} wait{placement}, psi0 {:.4} rad, {detection})",
        settings.service.wait.name(),
        pipeline.psi0()
    ));

    let mut frame_loop = FrameLoop::new(pipeline, &settings.service);
    let mut alarm_log = AlarmLog;
    let mut sinks: Vec<&mut dyn Sink> = vec![&mut publisher, &mut alarm_log];
    if let Some(recorder) = recorder.as_mut() {
        sinks.push(recorder);
    }
    let frames = options.frames;
    frame_loop.run(&mut source, &mut sinks, &|timing| {
        stop.load(Ordering::Relaxed) || frames.is_some_and(|n| timing.frames >= n)
    })?;

    let pipeline = frame_loop.pipeline();
    let mut report = format!("sitl-observer serve: instance {instance}\n");
    report += &frame_loop.timing().report();
    let _ = writeln!(report, "publish failures: {}", publisher.failures());
    let _ = writeln!(
        report,
        "frames of a second SITL, not answered: {}",
        source.other_link_frames()
    );
    let _ = writeln!(
        report,
        "linearised at psi0 {:.4} rad, {} discretisation(s) computed, {}",
        pipeline.psi0(),
        pipeline.discretisations_computed(),
        source
            .pace()
            .map_or("frame period unknown".to_owned(), |p| p.to_string())
    );
    if let (Some(recorder), Some(dir)) = (recorder, &options.record) {
        let summary = recorder.finish().map_err(|source| InstanceError::Finish {
            dir: dir.clone(),
            source,
        })?;
        let _ = writeln!(
            report,
            "recorded {} frame(s) into {} ({} dropped, in {} gap(s) marked in the file; {} stall(s) waiting for the disk; the queue holds {QUEUE_S:.1} s)",
            summary.written,
            RunDir::new(dir).mcap_path().display(),
            summary.dropped,
            summary.gaps,
            summary.stalls,
        );
        if let Some(reason) = summary.stopped {
            let _ = writeln!(
                report,
                "recording stopped early: {reason} (the file holds the first {} frame(s); `sitl-observer recover` indexes them)",
                summary.written
            );
        }
    }
    Ok(report)
}

/// Starts the recording of a run with `settings` into `dir`: its settings file, and the MCAP
/// file with the run's metadata (a scenario put beside it before the run, as the demo's, too).
fn record(
    dir: &PathBuf,
    settings: &Settings,
    when_full: WhenFull,
) -> Result<Recorder, RecordError> {
    let run = RunDir::create(dir)?;
    let text = settings.to_toml();
    run.write_settings(&text)?;
    let scenario = std::fs::read_to_string(dir.join(RunDir::SCENARIO)).ok();
    let info = RunInfo {
        instance: settings.service.instance,
        measured: settings.observer.measured.clone(),
        settings: text,
        scenario,
    };
    let path = run.mcap_path();
    Recorder::create(&path, &info, when_full).map_err(|source| RecordError::File { path, source })
}
