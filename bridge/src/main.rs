//! `sitl-observer-bridge`: sends the residuals and alarms of the host's instances to a ground
//! station over MAVLink and to viewers on other machines over zenoh; or, on a viewer's machine,
//! mirrors a remote host's onto this one (also run as `sitl-observer bridge`).

use std::io::IsTerminal;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use sitl_observer_bridge::address::MavAddress;
use sitl_observer_bridge::follow::{Destination, Follow};
use sitl_observer_bridge::ground::{COMPONENT_ID, Ground, GroundStation};
use sitl_observer_bridge::mirror::Mirror;
use sitl_observer_bridge::publish::Publish;
use sitl_observer_bridge::session::{self, Endpoint};

/// Send the residuals and alarms of the host's SITL instances beyond the host: to a ground
/// station over MAVLink, to viewers on other machines over zenoh; or, with --mirror, bring a
/// remote host's onto this machine.
#[derive(Debug, Parser)]
#[command(name = "sitl-observer-bridge", version, long_about = None)]
struct Args {
    /// SITL instances to follow (with --mirror: to mirror): `0-7`, `0,2,5`.
    #[arg(long, value_name = "LIST", default_value = "0", value_parser = wire::services::parse_instances)]
    instances: wire::services::InstanceList,
    /// The ground station, as MAVProxy's --out writes it: udpout:HOST:PORT (to one that listens,
    /// as Mission Planner and QGroundControl do on 14550), udpin:, udpbcast:, tcpout: or tcpin:.
    #[arg(long, value_name = "ADDRESS")]
    mavlink: Option<String>,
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
    /// The channels whose residual is sent over MAVLink and in zenoh's summary: `sensors`,
    /// `truth`, or names separated by commas.
    #[arg(long, value_name = "CHANNELS", default_value = "sensors")]
    channels: observer::output::OutputList,
    /// Publish over zenoh, listening here for viewers (`tcp/0.0.0.0:7447` for any machine's,
    /// `tcp/127.0.0.1:7447` for this one's); repeatable.
    #[arg(long, value_name = "ENDPOINT")]
    zenoh_listen: Vec<String>,
    /// Publish over zenoh through a zenoh router or peer here (`tcp/ROUTER:7447`); repeatable.
    #[arg(long, value_name = "ENDPOINT")]
    zenoh_connect: Vec<String>,
    /// The host's name in zenoh's keys (default: this machine's host name); with --mirror, the
    /// host to mirror (default: the first heard of each instance).
    #[arg(long, value_name = "NAME")]
    host: Option<String>,
    /// On a viewer's machine: connect to the bridge listening at ENDPOINT and publish its
    /// instances' residuals and alarms on this machine's iceoryx2, for `watch` and `dashboard`
    /// (what their --remote runs).
    #[arg(long, value_name = "ENDPOINT", conflicts_with_all = ["mavlink", "zenoh_listen", "zenoh_connect"])]
    mirror: Option<String>,
    /// iceoryx2 prefix of the observer's setup (with --mirror: of the setup to publish on).
    #[arg(long, value_name = "PREFIX")]
    iceoryx_prefix: Option<String>,
}

/// The log's filter without RUST_LOG: zenoh's own news (its session's id, each link) only when
/// it warns.
const DEFAULT_LOG: &str = "info,zenoh=warn,zenoh_transport=warn,zenoh_link=warn,zenoh_link_tcp=warn,zenoh_link_udp=warn,zenoh_config=warn,zenoh_runtime=warn";

/// How often the bridge looks for residuals and events (a residual waits half of it, on average,
/// before it goes on).
const POLL: Duration = Duration::from_micros(250);

/// A host name as zenoh's keys may hold it.
fn host_name(given: Option<&str>) -> Result<String> {
    let name = match given {
        Some(name) => name.to_owned(),
        None => std::fs::read_to_string("/proc/sys/kernel/hostname")
            .map(|n| n.trim().to_owned())
            .unwrap_or_else(|_| "localhost".to_owned()),
    };
    if name.is_empty() || name.contains(['/', '*', '$', '?', '#', ' ']) {
        bail!("--host `{name}` must be a name without /, *, $, ?, # or spaces");
    }
    Ok(name)
}

fn endpoints(texts: &[String]) -> Result<Vec<Endpoint>> {
    Ok(texts
        .iter()
        .map(|t| t.parse())
        .collect::<Result<Vec<Endpoint>, _>>()?)
}

/// A flag that turns true on SIGINT or SIGTERM.
fn stop_flag() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&stop))
            .context("cannot install the SIGINT and SIGTERM handlers")?;
    }
    Ok(stop)
}

/// `--mirror`: a remote host's instances onto this machine's iceoryx2.
fn mirror(args: &Args, endpoint: &str) -> Result<()> {
    let endpoint: Endpoint = endpoint.parse()?;
    let host = match &args.host {
        Some(_) => host_name(args.host.as_deref())?,
        None => "*".to_owned(),
    };
    let prefix = args.iceoryx_prefix.as_deref();
    // dropped after every port: the last process of the setup leaves no file behind
    let _last_out = wire::departure::LastOut::new(prefix)?;
    let transport = wire::Transport::new(prefix)?;
    let stop = stop_flag()?;
    let session = session::open(&[], std::slice::from_ref(&endpoint))?;
    let mirror = Mirror::subscribe(&session, &host, &args.instances.0, transport)?;
    tracing::info!(
        "mirroring instance(s) {} of host {host} from {endpoint}",
        join(&args.instances.0)
    );
    let report = mirror.run(&|| stop.load(Ordering::Relaxed))?;
    println!(
        "mirror: {} residuals and {} alarm events of {} instance(s), {} lost, {} payloads refused",
        report.residuals,
        report.events,
        args.instances.0.len(),
        report.lost,
        report.refused
    );
    Ok(())
}

fn run(args: &Args) -> Result<()> {
    if let Some(endpoint) = &args.mirror {
        return mirror(args, endpoint);
    }
    if !(args.rate.is_finite() && args.rate > 0.0) {
        bail!("--rate {} must be a positive number", args.rate);
    }
    let address: Option<MavAddress> = args.mavlink.as_deref().map(str::parse).transpose()?;
    let (listen, connect) = (
        endpoints(&args.zenoh_listen)?,
        endpoints(&args.zenoh_connect)?,
    );
    let zenoh = !(listen.is_empty() && connect.is_empty());
    if address.is_none() && !zenoh {
        bail!(
            "nothing to bridge to: give --mavlink ADDRESS, --zenoh-listen ENDPOINT or --zenoh-connect ENDPOINT (or, on a viewer's machine, --mirror ENDPOINT)"
        );
    }
    let host = host_name(args.host.as_deref())?;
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
    let mut destinations: Vec<Box<dyn Destination>> = Vec::new();
    if let Some(address) = &address {
        let ground = Ground::connect(address, args.component_id)?;
        let station =
            GroundStation::new(ground, systems.clone(), args.channels.0.clone(), args.rate);
        destinations.push(Box::new(station));
        tracing::info!(
            "bridging instance(s) {} to MAVLink {} as component {} of system(s) {}",
            join(instances),
            address,
            args.component_id,
            join(&systems)
        );
    }
    if zenoh {
        let session = session::open(&listen, &connect)?;
        let publish = Publish::declare(session, &host, instances, args.channels.0.clone())?;
        destinations.push(Box::new(publish));
        tracing::info!(
            "publishing instance(s) {} over zenoh as host {host}, listening on {} and connecting to {}",
            join(instances),
            or_none(&listen),
            or_none(&connect)
        );
    }
    let stop = stop_flag()?;
    while !stop.load(Ordering::Relaxed) {
        follow.drain(&mut destinations)?;
        let now = Instant::now();
        destinations
            .iter_mut()
            .for_each(|d| d.tick(now, &follow.vehicles));
        std::thread::sleep(POLL);
    }
    let received: u64 = follow.vehicles.iter().map(|v| v.received).sum();
    let lost: u64 = follow.vehicles.iter().map(|v| v.lost).sum();
    let reports: Vec<String> = destinations.iter().map(|d| d.report()).collect();
    println!(
        "bridge: {received} residuals of {} instance(s), {lost} lost; {}",
        instances.len(),
        reports.join("; ")
    );
    Ok(())
}

/// The endpoints, or `none`.
fn or_none(endpoints: &[Endpoint]) -> String {
    match endpoints.is_empty() {
        true => "none".to_owned(),
        false => join(endpoints),
    }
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
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(DEFAULT_LOG)),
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
