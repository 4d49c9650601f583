//! `sitl-observer serve`: answers every frame of one SITL instance with its residual.

use std::path::PathBuf;
use std::sync::atomic::Ordering;

use anyhow::{Context, Result};
use recording::RunDir;
use recording::run_mcap::RunInfo;
use service::frame_loop::FrameLoop;
use service::pipeline::Pipeline;
use service::settings::Settings;
use service::sinks::Sink;
use service::sinks::alarm_log::AlarmLog;
use service::sinks::publisher::AnswerPublisher;
use service::sinks::recorder::{Recorder, WhenFull};
use service::sources::sitl::SitlSource;
use service::wait::WaitStrategy;
use wire::Transport;
use wire::departure::LastOut;

use super::Shm;

/// Arguments of `serve`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Configuration file (TOML): every key with its default and meaning is in
    /// `sitl-observer.example.toml` at the top of the repository. Flags override it.
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// SITL instance to observe (`-I N`) [config: service.instance, default 0].
    #[arg(long)]
    instance: Option<u32>,
    /// How to wait for frames [config: service.wait, default hybrid].
    #[arg(long, value_parser = super::wait_strategy())]
    wait: Option<WaitStrategy>,
    /// Re-linearise when the yaw leaves the linearisation point by more than this, degrees
    /// (0: never) [config: observer.relinearise_yaw_deg, default 10].
    #[arg(long, value_name = "DEG")]
    relinearise_yaw: Option<f64>,
    /// Seconds between summary lines (0: none) [config: service.summary_interval_s, default 5].
    #[arg(long, value_name = "SECONDS")]
    summary_every: Option<f64>,
    /// CPUs the frame loop may run on, e.g. `1` or `2,3` (none: the kernel's choice)
    /// [config: service.cpus, default none].
    #[arg(long, value_name = "LIST", value_delimiter = ',')]
    cpus: Option<Vec<usize>>,
    /// Record the run into DIR: `run.mcap` (every frame, residual, alarm and gap; `export` writes
    /// the CSV files and the report's logs from it) and the settings used.
    #[arg(long, value_name = "DIR")]
    record: Option<PathBuf>,
    /// What a frame the recorder's queue (6.8 s) has no room for gets: `drop` (counted and
    /// marked in the file; the frame loop never waits) or `wait` (for runs faster than real
    /// time, as the demo's: nothing is dropped).
    #[arg(long, value_name = "drop|wait", default_value = "drop")]
    record_full: WhenFull,
    /// Stop after this many frames (default: run until SIGINT or SIGTERM).
    #[arg(long, value_name = "N")]
    frames: Option<u64>,
    #[command(flatten)]
    shm: Shm,
}

impl Args {
    /// The settings file with this command's flags applied.
    fn settings(&self) -> Result<Settings> {
        let mut settings = Settings::load(self.config.as_deref())?;
        if let Some(instance) = self.instance {
            settings.service.instance = instance;
        }
        if let Some(wait) = self.wait {
            settings.service.wait = wait;
        }
        if let Some(angle) = self.relinearise_yaw {
            settings.observer.relinearise_yaw_deg = angle;
        }
        if let Some(cpus) = &self.cpus {
            settings.service.cpus = cpus.clone();
        }
        if let Some(seconds) = self.summary_every {
            settings.service.summary_interval_s = seconds;
        }
        settings.validate().context("invalid flag")?;
        Ok(settings)
    }
}

/// Runs `serve`.
pub fn run(args: &Args) -> Result<()> {
    let settings = args.settings()?;
    let instance = settings.service.instance;
    let pipeline = Pipeline::new(&settings).context("cannot design the observer")?;
    // dropped after every port: the last process of the setup leaves no file behind
    let _last_out = LastOut::new(args.shm.iceoryx_prefix.as_deref())?;
    let transport = Transport::new(args.shm.iceoryx_prefix.as_deref())?;
    let _claim = transport.claim_instance(instance)?;
    let cleaned = transport.clean_up_dead_peers();
    if cleaned > 0 {
        tracing::info!("removed what {cleaned} crashed process(es) left in shared memory");
    }
    let mut source = SitlSource::open(&transport, instance, settings.service.wait)?;
    let mut publisher = AnswerPublisher::open(&transport, instance)?;
    let mut recorder = match &args.record {
        Some(dir) => {
            let recording = || -> Result<Recorder> {
                let run = RunDir::create(dir)?;
                let text = settings.to_toml();
                run.write_settings(&text)?;
                // a scenario put beside the recording before the run (the demo's) goes into it
                let scenario = std::fs::read_to_string(dir.join(RunDir::SCENARIO)).ok();
                let info = RunInfo {
                    instance,
                    measured: settings.observer.measured.clone(),
                    settings: text,
                    scenario,
                };
                let path = run.mcap_path();
                Recorder::create(&path, &info, args.record_full).with_context(|| {
                    format!(
                        "cannot create {} (a recording goes into a new file)",
                        path.display()
                    )
                })
            };
            Some(recording().with_context(|| format!("cannot record into {}", dir.display()))?)
        }
        None => None,
    };
    // after the recorder's thread has started: it writes files wherever the kernel likes
    service::sched::pin_current_thread(&settings.service.cpus).context("service.cpus")?;
    let stop = super::stop_flag()?;
    service::sched::precise_timers();
    let placement = match settings.service.cpus.as_slice() {
        [] => String::new(),
        cpus => format!(", on CPU {}", service::sched::list(cpus)),
    };
    let detection = if pipeline.detects() {
        "fault detection on"
    } else {
        "fault detection off: no calibrated [detection] table (sitl-observer calibrate)"
    };
    tracing::info!(
        "serving SITL instance {instance} ({} wait{placement}, psi0 {:.4} rad, {detection}): waiting for frames",
        settings.service.wait.name(),
        pipeline.psi0()
    );

    let mut frame_loop = FrameLoop::new(pipeline, &settings.service);
    let mut alarm_log = AlarmLog;
    let mut sinks: Vec<&mut dyn Sink> = vec![&mut publisher, &mut alarm_log];
    if let Some(recorder) = recorder.as_mut() {
        sinks.push(recorder);
    }
    let frames = args.frames;
    frame_loop.run(&mut source, &mut sinks, &|timing| {
        stop.load(Ordering::Relaxed) || frames.is_some_and(|n| timing.frames >= n)
    })?;

    let pipeline = frame_loop.pipeline();
    println!("sitl-observer serve: instance {instance}");
    print!("{}", frame_loop.timing().report());
    println!("publish failures: {}", publisher.failures());
    println!(
        "frames of a second SITL, not answered: {}",
        source.other_link_frames()
    );
    println!(
        "linearised at psi0 {:.4} rad, {} discretisation(s) computed, {}",
        pipeline.psi0(),
        pipeline.discretisations_computed(),
        source
            .pace()
            .map_or("frame period unknown".to_owned(), |p| p.to_string())
    );
    if let (Some(recorder), Some(dir)) = (recorder, &args.record) {
        let summary = recorder
            .finish()
            .with_context(|| format!("recording into {} failed", dir.display()))?;
        println!(
            "recorded {} frame(s) into {} ({} dropped, in {} gap(s) marked in the file; {} stall(s) waiting for the disk; the queue holds {:.1} s)",
            summary.written,
            RunDir::new(dir).mcap_path().display(),
            summary.dropped,
            summary.gaps,
            summary.stalls,
            service::sinks::recorder::QUEUE_S
        );
        if let Some(reason) = summary.stopped {
            println!(
                "recording stopped early: {reason} (the file holds the first {} frame(s); `sitl-observer recover` indexes them)",
                summary.written
            );
        }
    }
    Ok(())
}
