//! `sitl-observer watch`: prints the residuals of one SITL instance, or of several (a thread
//! each, their lines interleaved under one header), at a readable rate (the dashboard's feed as
//! terminal lines, `dashboard::terminal`).

use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::{Context, Result, anyhow};
use dashboard::terminal::Watch;
use wire::Transport;

use super::{Remote, Shm};

/// Arguments of `watch`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// SITL instance whose residuals to print (`-I N`).
    #[arg(long, default_value_t = 0, conflicts_with = "instances")]
    instance: u32,
    /// SITL instances whose residuals to print, each line led by its instance: `0-7`, `0,2,5`.
    #[arg(long, value_name = "LIST", value_parser = wire::services::parse_instances)]
    instances: Option<wire::services::InstanceList>,
    /// Seconds between two printed lines.
    #[arg(long, value_name = "SECONDS", default_value_t = 0.5)]
    every: f64,
    /// The channels whose residual to print: `sensors`, `truth`, or names separated by commas
    /// (gps_n, baro_alt, accel_z, ..., as `[observer] measured` names them).
    #[arg(long, value_name = "CHANNELS", default_value = "sensors")]
    channels: observer::output::OutputList,
    /// Stop after printing this many lines, per instance (default: run until SIGINT or SIGTERM).
    #[arg(long, value_name = "N")]
    lines: Option<u64>,
    #[command(flatten)]
    shm: Shm,
    #[command(flatten)]
    remote: Remote,
}

/// Runs `watch`.
pub fn run(args: &Args) -> Result<()> {
    if !(args.every.is_finite() && args.every > 0.0) {
        return Err(anyhow!(
            "--every {} must be a positive number of seconds",
            args.every
        ));
    }
    let instances = args
        .instances
        .clone()
        .map_or_else(|| vec![args.instance], |list| list.0);
    let (prefix, mirror) = args.remote.setup(&args.shm, &instances)?;
    // dropped after every port: the last process of the setup leaves no file behind
    let _last_out = wire::departure::LastOut::new(prefix.as_deref())?;
    let several = args.instances.is_some();
    let hint = match &args.remote.remote {
        Some(endpoint) => format!(
            "is `sitl-observer bridge --zenoh-listen` running on the remote host and listening at {endpoint}, with its service serving?"
        ),
        None => {
            let prefix = prefix
                .as_ref()
                .map_or(String::new(), |p| format!(" --iceoryx-prefix {p}"));
            let serve = match several {
                true => format!("--instances {}", wire::services::instance_list(&instances)),
                false => format!("--instance {}", args.instance),
            };
            format!("is `sitl-observer serve {serve}{prefix}` running, and SITL publishing frames?")
        }
    };
    let watches: Vec<Watch> = instances
        .iter()
        .map(|&instance| Watch {
            instance,
            instance_column: several,
            channels: args.channels.0.clone(),
            every: Duration::from_secs_f64(args.every),
            lines: args.lines,
            hint: hint.clone(),
        })
        .collect();
    let stop = super::stop_flag()?;
    // a mirror that stops (its endpoint refused, say) stops the watch with its error
    let done = || stop.load(Ordering::Relaxed) || mirror.as_ref().is_some_and(|m| m.stopped());
    println!("{}", dashboard::terminal::header(&args.channels.0, several));
    let watched = std::thread::scope(|scope| {
        let threads: Vec<_> = watches
            .iter()
            .map(|watch| {
                let (done, prefix) = (&done, prefix.as_deref());
                scope.spawn(move || -> Result<()> {
                    let transport = Transport::new(prefix)?;
                    let c = dashboard::terminal::watch(&transport, watch, std::io::stdout(), done)
                        .with_context(|| format!("instance {}", watch.instance))?;
                    tracing::info!(
                        "instance {}: {} residuals, {} lost, {} rejected, {} reinitialised",
                        watch.instance,
                        c.frames,
                        c.lost,
                        c.rejected,
                        c.reinitialised
                    );
                    Ok(())
                })
            })
            .collect();
        threads.into_iter().try_for_each(|t| {
            t.join()
                .unwrap_or_else(|_| Err(anyhow!("a watch thread panicked")))
        })
    });
    if let Some(mirror) = mirror {
        mirror.finish()?;
    }
    watched
}
