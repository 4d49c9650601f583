//! `sitl-observer-bridge`: sends the residuals and alarms of the host's instances to a ground
//! station over MAVLink (also run as `sitl-observer bridge`).

use std::io::IsTerminal;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use sitl_observer_bridge::address::MavAddress;
use sitl_observer_bridge::follow::Follow;
use sitl_observer_bridge::ground::{COMPONENT_ID, Ground};

/// Send the residuals and alarms of the host's SITL instances to a ground station over MAVLink.
#[derive(Debug, Parser)]
#[command(name = "sitl-observer-bridge", version, long_about = None)]
struct Args {
    /// SITL instances to follow: `0-7`, `0,2,5`.
    #[arg(long, value_name = "LIST", default_value = "0", value_parser = wire::services::parse_instances)]
    instances: wire::services::InstanceList,
    /// The ground station, as MAVProxy's --out writes it: udpout:HOST:PORT (to one that listens,
    /// as Mission Planner and QGroundControl do on 14550), udpin:, udpbcast:, tcpout: or tcpin:.
    #[arg(long, value_name = "ADDRESS")]
    mavlink: String,
    /// Residual messages a second per vehicle and channel (NAMED_VALUE_FLOAT).
    #[arg(long, value_name = "HZ", default_value_t = 10.0)]
    rate: f64,
    /// The observer's component id in each vehicle's system.
    #[arg(long, value_name = "ID", default_value_t = COMPONENT_ID)]
    component_id: u8,
    /// The system id of instance 0; instance i is this plus i (`sim_vehicle.py --auto-sysid`
    /// gives instance i the id i + 1).
    #[arg(long, value_name = "ID", default_value_t = 1)]
    system_id_base: u32,
    /// The channels whose residual is sent: `sensors`, `truth`, or names separated by commas.
    #[arg(long, value_name = "CHANNELS", default_value = "sensors")]
    channels: observer::output::OutputList,
    /// iceoryx2 prefix of the observer's setup.
    #[arg(long, value_name = "PREFIX")]
    iceoryx_prefix: Option<String>,
}

/// How often the bridge looks for residuals and events.
const POLL: Duration = Duration::from_millis(2);
/// How long without a residual before a vehicle's observer is said to stand by.
const SILENCE: Duration = Duration::from_secs(2);

fn run(args: &Args) -> Result<()> {
    if !(args.rate.is_finite() && args.rate > 0.0) {
        bail!("--rate {} must be a positive number", args.rate);
    }
    let address: MavAddress = args.mavlink.parse()?;
    let instances = &args.instances.0;
    let systems: Vec<u8> = instances
        .iter()
        .map(|&i| {
            u8::try_from(args.system_id_base + i)
                .ok()
                .filter(|&id| id > 0)
                .with_context(|| {
                    format!(
                        "instance {i}'s system id {} is outside 1-255 (--system-id-base)",
                        args.system_id_base + i
                    )
                })
        })
        .collect::<Result<_>>()?;
    let prefix = args.iceoryx_prefix.as_deref();
    // dropped after every port: the last process of the setup leaves no file behind
    let _last_out = wire::departure::LastOut::new(prefix)?;
    let mut follow = Follow::open(prefix, instances)?;
    let mut ground = Ground::connect(&address, args.component_id)?;
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&stop))
            .context("cannot install the SIGINT and SIGTERM handlers")?;
    }
    tracing::info!(
        "bridging instance(s) {} to MAVLink {} as component {} of system(s) {}",
        join(instances),
        address,
        args.component_id,
        join(&systems)
    );
    let every = Duration::from_secs_f64(1.0 / args.rate);
    let (mut next_values, mut next_beat) = (Instant::now(), Instant::now());
    let mut events = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        follow.drain(&mut events)?;
        for (k, event) in events.drain(..) {
            ground.alarm(systems[k], &event);
        }
        let now = Instant::now();
        if now >= next_beat {
            next_beat += Duration::from_secs(1);
            for (v, &system) in follow.vehicles.iter().zip(&systems) {
                let live = v.heard.is_some_and(|h| now - h < SILENCE);
                ground.heartbeat(system, live);
            }
        }
        if now >= next_values {
            next_values = (next_values + every).max(now);
            for (v, &system) in follow.vehicles.iter_mut().zip(&systems) {
                if let Some(residual) = v.take_fresh() {
                    ground.residuals(system, &residual, &args.channels.0);
                }
            }
        }
        std::thread::sleep(POLL);
    }
    let received: u64 = follow.vehicles.iter().map(|v| v.received).sum();
    let lost: u64 = follow.vehicles.iter().map(|v| v.lost).sum();
    println!(
        "bridge: {received} residuals of {} instance(s), {lost} lost; MAVLink: {} messages sent, {} refused",
        instances.len(),
        ground.sent,
        ground.failed
    );
    Ok(())
}

fn join<T: ToString>(items: &[T]) -> String {
    items.iter().map(T::to_string).collect::<Vec<_>>().join(",")
}

fn main() -> ExitCode {
    let args = Args::parse();
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_target(false)
        .with_ansi(std::io::stderr().is_terminal())
        .init();
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
