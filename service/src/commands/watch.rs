//! `sitl-observer watch`: prints the residuals of one SITL instance at a readable rate.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow};
use observer::output::Output;
use wire::services::ServiceNames;
use wire::{Residual, Status, Transport};

use super::Shm;

/// Arguments of `watch`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// SITL instance whose residuals to print (`-I N`).
    #[arg(long, default_value_t = 0)]
    instance: u32,
    /// Seconds between two printed lines.
    #[arg(long, value_name = "SECONDS", default_value_t = 0.5)]
    every: f64,
    /// The channels whose residual to print: `sensors`, `truth`, or names separated by commas
    /// (gps_n, baro_alt, accel_z, ..., as `[observer] measured` names them).
    #[arg(long, value_name = "CHANNELS", default_value = "sensors", value_parser = channels)]
    channels: Channels,
    /// Stop after printing this many lines (default: run until SIGINT or SIGTERM).
    #[arg(long, value_name = "N")]
    lines: Option<u64>,
    #[command(flatten)]
    shm: Shm,
}

/// The channels `watch` prints.
#[derive(Debug, Clone)]
struct Channels(Vec<Output>);

/// `--channels`: a preset, or channel names separated by commas.
fn channels(text: &str) -> Result<Channels, String> {
    if let Some(preset) = Output::preset(text) {
        return Ok(Channels(preset.to_vec()));
    }
    text.split(',')
        .map(|name| name.trim().parse::<Output>().map_err(|e| e.to_string()))
        .collect::<Result<_, _>>()
        .map(Channels)
}

/// What arrived since the last printed line.
#[derive(Default)]
struct Window {
    latest: Option<Residual>,
    received: u64,
    rejected: u64,
    reinitialised: u64,
    /// Every alarm bit standing at any residual of the window.
    alarms: u64,
}

/// Runs `watch`.
pub fn run(args: &Args) -> Result<()> {
    if !(args.every.is_finite() && args.every > 0.0) {
        return Err(anyhow!(
            "--every {} must be a positive number of seconds",
            args.every
        ));
    }
    let every = Duration::from_secs_f64(args.every);
    let transport = Transport::new(args.shm.iceoryx_prefix.as_deref())?;
    transport.clean_up_dead_peers();
    let residuals = transport.residual_subscriber(args.instance)?;
    let alarms = transport.alarm_subscriber(args.instance)?;
    let ready = transport.listener(&ServiceNames::for_instance(args.instance).residuals_ready)?;
    let rendezvous = transport.rendezvous(args.instance)?;
    let stop = super::stop_flag()?;
    let columns = &args.channels.0;
    println!("{}", header(columns));
    let (mut printed, mut window) = (0u64, Window::default());
    let mut next = Instant::now() + every;
    let mut silence = Silence::new(args);
    while !stop.load(Ordering::Relaxed) && args.lines.is_none_or(|n| printed < n) {
        rendezvous
            .sleep(
                wire::rendezvous::Sleeper::Subscriber,
                &ready,
                next.saturating_duration_since(Instant::now()),
                || {
                    residuals
                        .has_samples()
                        .map_err(|e| wire::TransportError::Wait(format!("{e:?}")))
                },
            )
            .context("cannot wait for residuals")?;
        while let Some(sample) = residuals
            .receive()
            .map_err(|e| anyhow!("cannot receive residuals: {e:?}"))?
        {
            window.received += 1;
            match sample.status() {
                Some(Status::Rejected) => window.rejected += 1,
                Some(Status::Reinitialised) => window.reinitialised += 1,
                _ => {}
            }
            window.alarms |= sample.alarms;
            window.latest = Some(*sample);
            silence.heard();
        }
        while let Some(event) = alarms
            .receive()
            .map_err(|e| anyhow!("cannot receive alarm events: {e:?}"))?
        {
            println!("{}", alarm_line(&event));
        }
        silence.check();
        if Instant::now() >= next {
            next += every;
            if let Some(latest) = window.latest {
                println!("{}", line(&latest, &window, columns));
                printed += 1;
            }
            window = Window::default();
        }
    }
    Ok(())
}

/// How long without a residual before `watch` says what it is waiting for.
const SILENCE: Duration = Duration::from_secs(2);

/// Says once, on stderr, when no residual came for [`SILENCE`], what `watch` waits for; and
/// again when residuals come back.
struct Silence {
    since: Instant,
    said: bool,
    instance: u32,
    hint: String,
}

impl Silence {
    fn new(args: &Args) -> Silence {
        let prefix = args
            .shm
            .iceoryx_prefix
            .as_ref()
            .map_or(String::new(), |p| format!(" --iceoryx-prefix {p}"));
        Silence {
            since: Instant::now(),
            said: false,
            instance: args.instance,
            hint: format!(
                "is `sitl-observer serve --instance {}{prefix}` running, and SITL publishing frames?",
                args.instance
            ),
        }
    }

    fn heard(&mut self) {
        if self.said {
            tracing::info!(
                "residuals of SITL instance {} are arriving again",
                self.instance
            );
        }
        (self.since, self.said) = (Instant::now(), false);
    }

    fn check(&mut self) {
        if !self.said && self.since.elapsed() >= SILENCE {
            self.said = true;
            tracing::warn!(
                "no residuals of SITL instance {} for {} s: {}",
                self.instance,
                SILENCE.as_secs(),
                self.hint
            );
        }
    }
}

/// An alarm event as `watch` prints it, between the residual lines.
fn alarm_line(event: &wire::AlarmEvent) -> String {
    format!(
        "{:>10} {:>11.3} alarm {} {}",
        event.frame_count,
        event.time_us as f64 * 1e-6,
        service::alarms::names(event.alarm),
        if event.raised == 1 {
            "raised"
        } else {
            "cleared"
        }
    )
}

fn header(columns: &[Output]) -> String {
    let mut s = format!(
        "{:>10} {:>11} {:<18} {:<12}",
        "frame", "time_s", "status", "alarms"
    );
    for c in columns {
        s += &format!(" {:>12}", format!("r_{}", c.name()));
    }
    s + "  (alarms: standing at any frame since the last line; frames/rejected/reinit since it)"
}

fn line(r: &Residual, window: &Window, columns: &[Output]) -> String {
    let mut s = format!(
        "{:>10} {:>11.3} {:<18} {:<12}",
        r.frame_count,
        r.time_us as f64 * 1e-6,
        r.status_text(),
        service::alarms::names(window.alarms)
    );
    for c in columns {
        s += &format!(" {:>12.2e}", r.r[c.index()]);
    }
    s + &format!(
        "  ({}/{}/{})",
        window.received, window.rejected, window.reinitialised
    )
}
