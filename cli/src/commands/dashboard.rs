//! `sitl-observer dashboard`: a subscriber process serving the live web page of one SITL
//! instance or of several (an overview of them all, each one's plots on demand), and optionally
//! Foxglove, an MCAP recording and PlotJuggler of one (the `dashboard` crate).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use dashboard::layout::Layout;
use observer::output::Output;

use super::{Remote, Shm};

/// Arguments of `dashboard`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Address of the web page (loopback unless told otherwise; port 0 picks a free one).
    #[arg(long, value_name = "ADDR:PORT", default_value = "127.0.0.1:8080")]
    bind: SocketAddr,
    /// SITL instance whose residuals to show (`-I N`).
    #[arg(long, default_value_t = 0, conflicts_with = "instances")]
    instance: u32,
    /// SITL instances to show, `0-7` or `0,2,5`: the page lists them all with their alarms and
    /// shows one's plots at a time (`?instance=N`); Foxglove and the MCAP recording carry them
    /// all (`/sitl/N/...`).
    #[arg(long, value_name = "LIST", value_parser = wire::services::parse_instances, conflicts_with = "plotjuggler")]
    instances: Option<wire::services::InstanceList>,
    /// The service's configuration: its measured channels and, from its `[detection]` table,
    /// each channel's alarm band (default: the shipped calibration of the built-in simulator).
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Also stream every frame to the Foxglove app (Foxglove WebSocket protocol) on this address.
    #[arg(long, value_name = "ADDR:PORT", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    foxglove: Option<SocketAddr>,
    /// Also record every frame as MCAP into this new file (Foxglove and PlotJuggler open it).
    #[arg(long, value_name = "FILE.mcap")]
    mcap: Option<PathBuf>,
    /// The clock that stamps Foxglove's messages and the MCAP recording's: the frame's physics
    /// time (from SITL's start, near 1970 on a timeline), or the wall clock when received.
    #[arg(long, value_name = "physics|wall", default_value = "physics")]
    clock: dashboard::foxglove::Clock,
    /// Messages a second on Foxglove's thinned channels (`/sitl/N/thin/...`), for slow links.
    #[arg(long, value_name = "HZ", default_value_t = 30.0)]
    foxglove_thin: f64,
    /// Also send residuals to PlotJuggler's UDP server (JSON, one object per datagram).
    #[arg(long, value_name = "ADDR:PORT", num_args = 0..=1, default_missing_value = "127.0.0.1:9870")]
    plotjuggler: Option<SocketAddr>,
    /// Datagrams a second to PlotJuggler, at most (0: every frame).
    #[arg(long, value_name = "HZ", default_value_t = 100.0)]
    plotjuggler_rate: f64,
    /// Seconds of physics time a new viewer sees at once.
    #[arg(long, value_name = "S", default_value_t = 60.0)]
    history: f64,
    /// Updates a second sent to each viewer.
    #[arg(long, value_name = "HZ", default_value_t = 30.0)]
    rate: f64,
    /// Viewers served at once.
    #[arg(long, value_name = "N", default_value_t = 32)]
    max_viewers: usize,
    #[command(flatten)]
    shm: Shm,
    #[command(flatten)]
    remote: Remote,
}

/// Runs `dashboard`.
pub fn run(args: &Args) -> Result<()> {
    for (name, v) in [
        ("--history", args.history),
        ("--rate", args.rate),
        ("--foxglove-thin", args.foxglove_thin),
    ] {
        if !(v.is_finite() && v > 0.0) {
            bail!("{name} {v} must be a positive number");
        }
    }
    if !(args.plotjuggler_rate.is_finite() && args.plotjuggler_rate >= 0.0) {
        bail!(
            "--plotjuggler-rate {} must be 0 or more",
            args.plotjuggler_rate
        );
    }
    if let Some(path) = &args.mcap
        && path.exists()
    {
        bail!(
            "{} exists: the MCAP recording goes into a new file",
            path.display()
        );
    }
    let settings = service::settings::Settings::load_or_simulator(args.config.as_deref())?;
    let calibration = &settings.detection.channel;
    let instances = args
        .instances
        .clone()
        .map_or_else(|| vec![args.instance], |list| list.0);
    let layouts = instances
        .iter()
        .map(|&n| {
            Layout::new(n, &settings.observer.measured, |c: Output| {
                calibration.get(c.name()).map(|k| k.alarm_band())
            })
        })
        .collect();
    let (prefix, mirror) = args.remote.setup(&args.shm, &instances)?;
    let options = dashboard::Options {
        layouts,
        prefix,
        web: args.bind,
        foxglove: args.foxglove,
        mcap: args.mcap.clone(),
        foxglove_serving: dashboard::foxglove::Serving {
            clock: args.clock,
            thin_hz: args.foxglove_thin,
        },
        plotjuggler: args.plotjuggler.map(|a| (a, args.plotjuggler_rate)),
        history_s: args.history,
        tick: Duration::from_secs_f64(1.0 / args.rate),
        max_viewers: args.max_viewers,
    };
    let stop = super::stop_flag()?;
    // a mirror that stops (its endpoint refused, say) stops the dashboard with its error
    let done = || stop.load(Ordering::Relaxed) || mirror.as_ref().is_some_and(|m| m.stopped());
    let summary = dashboard::run(options, &done, |at| {
        let shown = match &args.instances {
            Some(_) => format!("instances {}", wire::services::instance_list(&instances)),
            None => format!("instance {}", args.instance),
        };
        let from = match &args.remote.remote {
            Some(endpoint) => format!(" (through the bridge at {endpoint})"),
            None => String::new(),
        };
        let mut line = format!("dashboard of SITL {shown}{from} at http://{}/", at.web);
        if let Some(f) = at.foxglove {
            line += &format!(", Foxglove at ws://{f}");
        }
        if let Some(p) = args.plotjuggler {
            line += &format!(", PlotJuggler datagrams to udp://{p}");
        }
        if let Some(m) = &args.mcap {
            line += &format!(", recording {}", m.display());
        }
        tracing::info!("{line}");
    })
    .context("the dashboard stopped");
    if let Some(mirror) = mirror {
        mirror.finish()?;
    }
    let summary = summary?;
    let c = summary.counts;
    let mut report = format!(
        "dashboard: {} residuals, {} lost, {} rejected, {} reinitialised; {} viewers dropped for a stalled socket",
        c.frames, c.lost, c.rejected, c.reinitialised, summary.viewers_dropped
    );
    if let Some((sent, refused)) = summary.plotjuggler {
        report += &format!("; PlotJuggler datagrams: {sent} sent, {refused} refused");
    }
    println!("{report}");
    Ok(())
}
