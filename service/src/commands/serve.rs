//! `sitl-observer serve`: answers every frame of one SITL instance with its residual.

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::ipc;
use service::pipeline::Pipeline;
use service::recording::Recorder;
use service::settings::Settings;
use service::timing::Timing;
use service::wait::{WaitStrategy, Waiter, precise_timers, published_at};
use wire::services::ServiceNames;
use wire::{Residual, Transport};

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
    #[arg(long, value_enum)]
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
    /// Record frames.csv, residuals.csv, the report's three logs and the settings used into DIR.
    #[arg(long, value_name = "DIR")]
    record: Option<PathBuf>,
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

/// The ports of the service.
struct Ports {
    frames: iceoryx2::port::subscriber::Subscriber<ipc::Service, wire::Frame, wire::FrameStamp>,
    frames_ready: iceoryx2::port::listener::Listener<ipc::Service>,
    residuals: Publisher<ipc::Service, Residual, ()>,
    residuals_ready: iceoryx2::port::notifier::Notifier<ipc::Service>,
    alarms: Publisher<ipc::Service, wire::AlarmEvent, ()>,
    /// Who sleeps on the two events.
    rendezvous: wire::rendezvous::Rendezvous,
}

impl Ports {
    fn open(transport: &Transport, instance: u32) -> Result<Ports> {
        let names = ServiceNames::for_instance(instance);
        Ok(Ports {
            frames: transport.frame_subscriber(instance)?,
            frames_ready: transport.listener(&names.frames_ready)?,
            residuals: transport.residual_publisher(instance)?,
            residuals_ready: transport.notifier(&names.residuals_ready)?,
            alarms: transport.alarm_publisher(instance)?,
            rendezvous: transport.rendezvous(instance)?,
        })
    }

    /// Publishes the answer to the frame stamped `stamp` and wakes its waiters if one may be
    /// asleep; false if it could not be sent.
    fn publish(&self, residual: &Residual, stamp: &wire::FrameStamp) -> bool {
        let Ok(sample) = self.residuals.loan_uninit() else {
            return false;
        };
        let sent = sample.write_payload(*residual).send().is_ok();
        let counted = stamp.flags & wire::FrameStamp::COUNTS_SLEEPS != 0;
        self.rendezvous
            .wake_subscribers(&self.residuals_ready, !counted);
        sent
    }

    /// Publishes an alarm event; false if it could not be sent.
    fn publish_alarm(&self, event: wire::AlarmEvent) -> bool {
        self.alarms
            .loan_uninit()
            .is_ok_and(|sample| sample.write_payload(event).send().is_ok())
    }
}

/// Logs an alarm raise or clear.
fn log_alarm(event: &wire::AlarmEvent) {
    let class = service::alarms::names(event.alarm);
    let t = event.time_us as f64 * 1e-6;
    if event.raised == 1 {
        tracing::warn!(
            "alarm raised: {class} at {t:.3} s (frame {})",
            event.frame_count
        );
    } else {
        tracing::info!(
            "alarm cleared: {class} at {t:.3} s (frame {})",
            event.frame_count
        );
    }
}

/// Says once, when most frames so far were read on the CPU that published them, that SITL and
/// the service take turns on one core, and what to do about it.
fn warn_of_shared_cpu(timing: &Timing, warned: &mut bool) {
    if !*warned && timing.frames >= 100 && timing.on_sitl_cpu * 2 > timing.frames {
        *warned = true;
        tracing::warn!(
            "{} of {} frames were read on the CPU SITL published them from: each answer waits \
             for SITL to give that core up; pin the two apart (`taskset -c 0` for SITL, \
             `serve --cpus 1`; README, Placement)",
            timing.on_sitl_cpu,
            timing.frames
        );
    }
}

/// Runs `serve`.
pub fn run(args: &Args) -> Result<()> {
    let settings = args.settings()?;
    let instance = settings.service.instance;
    let mut pipeline = Pipeline::new(&settings).context("cannot design the observer")?;
    let transport = Transport::new(args.shm.iceoryx_prefix.as_deref())?;
    let _claim = transport.claim_instance(instance)?;
    let cleaned = transport.clean_up_dead_peers();
    if cleaned > 0 {
        tracing::info!("removed what {cleaned} crashed process(es) left in shared memory");
    }
    let ports = Ports::open(&transport, instance)?;
    let _serving = ports
        .rendezvous
        .serve(settings.service.wait == service::wait::WaitStrategy::Spin);
    let mut recorder = match &args.record {
        Some(dir) => {
            let recorder = Recorder::create(dir)
                .with_context(|| format!("cannot record into {}", dir.display()))?;
            std::fs::write(dir.join("settings.toml"), settings.to_toml())
                .with_context(|| format!("cannot write {}", dir.join("settings.toml").display()))?;
            Some(recorder)
        }
        None => None,
    };
    // after the recorder's thread has started: it writes files wherever the kernel likes
    service::cpu::pin_current_thread(&settings.service.cpus).context("service.cpus")?;
    let stop = super::stop_flag()?;
    precise_timers();
    let mut waiter = Waiter::new(settings.service.wait);
    let mut timing = Timing::default();
    let summary_every = Duration::from_secs_f64(settings.service.summary_interval_s);
    let mut next_summary = Instant::now() + summary_every;
    let mut previous: Option<(u32, u64)> = None;
    let mut warned = false;
    let placement = match settings.service.cpus.as_slice() {
        [] => String::new(),
        cpus => format!(", on CPU {}", service::cpu::list(cpus)),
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

    while !stop.load(Ordering::Relaxed) && args.frames.is_none_or(|n| timing.frames < n) {
        waiter
            .wait(&ports.frames_ready, &ports.frames, Some(&ports.rendezvous))
            .map_err(|e| anyhow!(e))?;
        while let Some(sample) = ports
            .frames
            .receive()
            .map_err(|e| anyhow!("cannot receive frames: {e:?}"))?
        {
            let arrived = Instant::now();
            let frame = *sample.payload();
            let stamp = *sample.user_header();
            let published_ns = stamp.published_ns;
            drop(sample);
            let mut processed = pipeline.process(&frame);
            processed.residual.answers(&stamp);
            processed.residual.compute_ns = arrived.elapsed().as_nanos() as u64;
            if !ports.publish(&processed.residual, &stamp) {
                timing.publish_failures += 1;
            }
            for event in service::alarms::events(&processed.residual, &processed.decision) {
                if !ports.publish_alarm(event) {
                    timing.publish_failures += 1;
                }
                log_alarm(&event);
            }
            timing.record_decision(&processed.decision);
            let now_ns = wire::clock::monotonic_ns();
            let deadline_ns = match (settings.service.deadline_us, previous) {
                (0, Some((_, t))) => frame.time_us.saturating_sub(t) * 1000,
                (0, None) => 0,
                (us, _) => us * 1000,
            };
            let latency =
                (published_ns > 0).then(|| (now_ns.saturating_sub(published_ns), deadline_ns));
            timing.record_frame(
                &processed.residual,
                processed.lost,
                processed.residual.compute_ns,
                latency,
            );
            let cpu = service::cpu::current();
            ports.rendezvous.set_service_cpu(cpu);
            if cpu == Some(stamp.publisher_cpu) {
                timing.on_sitl_cpu += 1;
            }
            let consecutive =
                previous.is_some_and(|(count, _)| frame.frame_count == count.wrapping_add(1));
            waiter.arrived(published_at(published_ns).unwrap_or(arrived), consecutive);
            previous = Some((frame.frame_count, frame.time_us));
            if let Some(recorder) = recorder.as_mut() {
                recorder.push(&frame, &processed);
            }
            let started = Instant::now();
            if let Some(done) = pipeline.relinearise_if_due() {
                let succeeded = matches!(done, observer::schedule::Relinearisation::Done(_));
                timing.record_relinearisation(started.elapsed().as_nanos() as u64, succeeded);
                if let observer::schedule::Relinearisation::Failed { yaw, error } = done {
                    tracing::warn!("cannot re-linearise at yaw {yaw:.4} rad: {error}");
                }
            }
            if args.frames.is_some_and(|n| timing.frames >= n) {
                break;
            }
        }
        if !summary_every.is_zero() && Instant::now() >= next_summary {
            next_summary += summary_every;
            tracing::info!("{}", timing.summary());
            warn_of_shared_cpu(&timing, &mut warned);
            transport.clean_up_dead_peers();
        }
    }
    warn_of_shared_cpu(&timing, &mut warned);

    println!("sitl-observer serve: instance {instance}");
    print!("{}", timing.report());
    println!(
        "linearised at psi0 {:.4} rad, {} discretisation(s) computed, frame period {}",
        pipeline.psi0(),
        pipeline.discretisations_computed(),
        waiter.period().map_or("unknown".to_owned(), |p| format!(
            "{:.1} us",
            p.as_secs_f64() * 1e6
        ))
    );
    if let (Some(recorder), Some(dir)) = (recorder, &args.record) {
        let summary = recorder
            .finish()
            .with_context(|| format!("recording into {} failed", dir.display()))?;
        println!(
            "recorded {} frame(s) into {} ({} stall(s) waiting for the disk, {} dropped)",
            summary.written,
            dir.display(),
            summary.stalls,
            summary.dropped
        );
        if let Some(reason) = summary.stopped {
            println!(
                "recording stopped early: {reason} (the files hold the first {} frame(s) whole)",
                summary.written
            );
        }
    }
    Ok(())
}
