//! `sitl-observer serve`: answers every frame of one SITL instance, or of several (one thread
//! each, `service::instance`), with its residual.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::sync::mpsc;
use std::thread::JoinHandle;

use anyhow::{Context, Result, anyhow};
use service::instance::{InstanceError, Options};
use service::settings::Settings;
use service::sinks::recorder::WhenFull;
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
    #[arg(long, conflicts_with = "instances")]
    instance: Option<u32>,
    /// SITL instances to observe, each on a thread of its own: `0-7`, `0,2,5` (as
    /// `sim_vehicle.py --count N` numbers them from 0); `[instance.N]` tables of `--config` set
    /// each one's own keys.
    #[arg(long, value_name = "LIST", value_parser = wire::services::parse_instances)]
    instances: Option<wire::services::InstanceList>,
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
    /// CPUs the frame loops may run on, e.g. `1` or `2,3` (none: the kernel's choice); every
    /// instance's unless its `[instance.N.service]` says otherwise [config: service.cpus,
    /// default none].
    #[arg(long, value_name = "LIST", value_delimiter = ',')]
    cpus: Option<Vec<usize>>,
    /// Record the run into DIR: `run.mcap` (every frame, residual, alarm and gap; `export` writes
    /// the CSV files and the report's logs from it) and the settings used; of several instances,
    /// each into `DIR/instance-N`.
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
    let instances = args
        .instances
        .clone()
        .map_or_else(|| vec![settings.service.instance], |list| list.0);
    let prefix = args.shm.iceoryx_prefix.clone();
    // dropped after every port: the last process of the setup leaves no file behind
    let _last_out = LastOut::new(prefix.as_deref())?;
    let cleaned = Transport::new(prefix.as_deref())?.clean_up_dead_peers();
    if cleaned > 0 {
        tracing::info!("removed what {cleaned} crashed process(es) left in shared memory");
    }
    for n in settings.instance.keys() {
        if !instances.iter().any(|i| i.to_string() == *n) {
            tracing::warn!("[instance.{n}] of the configuration is not served: not in --instances");
        }
    }
    let stop = super::stop_flag()?;
    let (ready_tx, ready_rx) = mpsc::channel();
    let mut served = Vec::new();
    for &n in &instances {
        let settings = settings
            .for_instance(n)
            .with_context(|| format!("instance {n}"))?;
        let options = Options {
            prefix: prefix.clone(),
            record: args.record.as_ref().map(|dir| match instances.len() {
                1 => dir.clone(),
                _ => dir.join(format!("instance-{n}")),
            }),
            record_full: args.record_full,
            frames: args.frames,
        };
        served.push((
            n,
            spawn(n, settings, options, Arc::clone(&stop), ready_tx.clone())?,
        ));
    }
    drop(ready_tx);
    // every instance ready (its line) or ended before it was (none)
    let mut live = Vec::new();
    let mut decided = 0;
    while decided < served.len() {
        match ready_rx.recv() {
            Ok((n, Some(line))) => {
                tracing::info!("{line}");
                live.push(n);
                decided += 1;
            }
            Ok((_, None)) => decided += 1,
            // every thread gone, a panic before it was ready among them
            Err(mpsc::RecvError) => break,
        }
    }
    live.sort_unstable();
    if !live.is_empty() {
        tracing::info!(
            "waiting for frames of instance(s) {}",
            wire::services::instance_list(&live)
        );
    }

    let mut failed = Vec::new();
    for (n, handle) in served {
        match handle.join() {
            Ok(Ok(report)) => print!("{report}"),
            Ok(Err(e)) => failed.push((n, anyhow!(e))),
            Err(panic) => failed.push((n, anyhow!("panicked: {}", panic_text(&panic)))),
        }
    }
    match (instances.len(), failed.len()) {
        (_, 0) => Ok(()),
        (1, _) => Err(failed.remove(0).1),
        (all, _) => {
            for (n, e) in &failed {
                println!("sitl-observer serve: instance {n} failed: {e:#}");
            }
            Err(anyhow!(
                "{} of {all} instance(s) failed: {}",
                failed.len(),
                wire::services::instance_list(&failed.iter().map(|(n, _)| *n).collect::<Vec<_>>())
            ))
        }
    }
}

/// Serves instance `n` on a thread of its own; `ready` is told once: its ready line, or none if
/// it ended before it was ready.
fn spawn(
    n: u32,
    settings: Settings,
    options: Options,
    stop: Arc<AtomicBool>,
    ready: mpsc::Sender<(u32, Option<String>)>,
) -> Result<JoinHandle<Result<String, InstanceError>>> {
    std::thread::Builder::new()
        .name(format!("instance-{n}"))
        .spawn(move || {
            let mut told = false;
            let served = service::instance::serve(&settings, &options, &stop, |line| {
                told = true;
                let _ = ready.send((n, Some(line)));
            });
            if !told {
                let _ = ready.send((n, None));
            }
            served
        })
        .context("cannot start a thread")
}

/// What a panic said, if it said it in text.
fn panic_text(panic: &Box<dyn std::any::Any + Send>) -> &str {
    panic
        .downcast_ref::<&str>()
        .copied()
        .or_else(|| panic.downcast_ref::<String>().map(String::as_str))
        .unwrap_or("(no message)")
}
