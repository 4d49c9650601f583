//! `sitl-observer watch`: prints the residuals of one SITL instance at a readable rate (the
//! dashboard's feed as terminal lines, `dashboard::terminal`).

use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::{Result, anyhow};
use dashboard::terminal::Watch;
use observer::output::Output;
use wire::Transport;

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

/// Runs `watch`.
pub fn run(args: &Args) -> Result<()> {
    if !(args.every.is_finite() && args.every > 0.0) {
        return Err(anyhow!(
            "--every {} must be a positive number of seconds",
            args.every
        ));
    }
    // dropped after every port: the last process of the setup leaves no file behind
    let _last_out = wire::departure::LastOut::new(args.shm.iceoryx_prefix.as_deref())?;
    let transport = Transport::new(args.shm.iceoryx_prefix.as_deref())?;
    let prefix = args
        .shm
        .iceoryx_prefix
        .as_ref()
        .map_or(String::new(), |p| format!(" --iceoryx-prefix {p}"));
    let watch = Watch {
        instance: args.instance,
        channels: args.channels.0.clone(),
        every: Duration::from_secs_f64(args.every),
        lines: args.lines,
        hint: format!(
            "is `sitl-observer serve --instance {}{prefix}` running, and SITL publishing frames?",
            args.instance
        ),
    };
    let stop = super::stop_flag()?;
    dashboard::terminal::watch(&transport, &watch, std::io::stdout().lock(), &|| {
        stop.load(Ordering::Relaxed)
    })?;
    Ok(())
}
