//! Dashboards and exporters of the observer's residuals, all subscribers outside the frame loop:
//! nothing they do (a browser, a recorder, a network) can slow the service.
//!
//! - [`feed`]: drains one instance's residuals and alarm events, keeps counts, compute-time
//!   quantiles and whether the service is alive, and ticks about 30 times a second;
//! - [`buckets`]: each tick carries every channel's minimum, maximum and last value since the
//!   previous one, so that a one-frame spike is never lost while full resolution stays in the
//!   recordings;
//! - [`web`]: the live page and its WebSocket, for many viewers at once;
//! - [`foxglove`]: the Foxglove WebSocket protocol and MCAP recording, every frame;
//! - [`subprotocol`]: the Foxglove server's door for clients of the protocol's first name;
//! - [`plotjuggler`]: JSON datagrams for PlotJuggler's UDP server;
//! - [`terminal`]: the feed as terminal lines (`sitl-observer watch`);
//! - [`layout`]: the channels shown, their panels and alarm bands.

pub mod buckets;
pub mod feed;
pub mod foxglove;
mod json;
pub mod layout;
pub mod plotjuggler;
pub mod subprotocol;
pub mod terminal;
pub mod web;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use wire::{AlarmEvent, Residual, Transport};

use crate::feed::{Counts, Feed, Outputs, Tick};
use crate::layout::Layout;
use crate::web::Hub;
use wire::Gap;

/// Why a dashboard could not run.
#[derive(Debug, thiserror::Error)]
pub enum DashboardError {
    /// The shared-memory transport refused.
    #[error(transparent)]
    Transport(#[from] wire::TransportError),
    /// Receiving from a service failed.
    #[error("cannot receive from the observer service: {0}")]
    Receive(String),
    /// A server could not listen.
    #[error("cannot start the {what} on {addr}: {reason}")]
    Bind {
        /// Which server.
        what: &'static str,
        /// The address asked for.
        addr: SocketAddr,
        /// What the system said.
        reason: String,
    },
    /// The MCAP recording could not be created or completed.
    #[error("cannot record MCAP to {}: {reason}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the writer said.
        reason: String,
    },
    /// No instance was given to show.
    #[error("no instance to show")]
    NoInstance,
    /// A Foxglove channel could not be made.
    #[error("cannot open a Foxglove channel: {0}")]
    Foxglove(String),
    /// The runtime of the servers could not start.
    #[error("cannot start the dashboard's network runtime: {0}")]
    Runtime(std::io::Error),
}

/// What a dashboard serves, and where.
#[derive(Debug, Clone)]
pub struct Options {
    /// The instances shown, each with its channels (the page's overview lists them, Foxglove
    /// and the MCAP recording carry them all; PlotJuggler, given only with one instance, the first).
    pub layouts: Vec<Layout>,
    /// iceoryx2 prefix of the setup.
    pub prefix: Option<String>,
    /// The page's address.
    pub web: SocketAddr,
    /// The Foxglove WebSocket server's address, if one runs.
    pub foxglove: Option<SocketAddr>,
    /// An MCAP file to record into (it must not exist).
    pub mcap: Option<PathBuf>,
    /// How Foxglove's channels are stamped and thinned.
    pub foxglove_serving: foxglove::Serving,
    /// A PlotJuggler UDP server to send to, if any, and at most how many datagrams a second
    /// (0: every residual).
    pub plotjuggler: Option<(SocketAddr, f64)>,
    /// Seconds of physics time a new viewer gets at once.
    pub history_s: f64,
    /// Time between two ticks.
    pub tick: Duration,
    /// Viewers served at once; more are refused.
    pub max_viewers: usize,
}

/// Where the servers listen, once bound.
#[derive(Debug, Clone, Copy)]
pub struct Endpoints {
    /// The page.
    pub web: SocketAddr,
    /// The Foxglove server, if one runs.
    pub foxglove: Option<SocketAddr>,
}

/// What a dashboard did, when it stops.
#[derive(Debug, Clone, Copy)]
pub struct Summary {
    /// The feed's counts.
    pub counts: Counts,
    /// Viewers dropped for a stalled socket.
    pub viewers_dropped: usize,
    /// Datagrams sent to PlotJuggler, and refused.
    pub plotjuggler: Option<(u64, u64)>,
}

/// The outputs the feed hands to.
struct Sinks {
    hub: Arc<Hub>,
    foxglove: Option<foxglove::VehicleChannels>,
    plotjuggler: Option<plotjuggler::Sender>,
}

impl Outputs for Sinks {
    fn residual(&mut self, residual: &Residual) {
        if let Some(f) = &mut self.foxglove {
            f.residual(residual);
        }
        if let Some(p) = &mut self.plotjuggler {
            p.offer(residual);
        }
    }

    fn gap(&mut self, gap: &Gap) {
        if let Some(f) = &mut self.foxglove {
            f.gap(gap);
        }
    }

    fn event(&mut self, event: &AlarmEvent) {
        if let Some(f) = &mut self.foxglove {
            f.event(event);
        }
    }

    fn tick(&mut self, tick: &Tick) {
        self.hub.tick(tick);
    }
}

/// Runs a dashboard until `stop` says so; `ready` is told where it listens once it does. Each
/// instance's feed runs on a thread of its own (the first on the calling thread).
pub fn run(
    options: Options,
    stop: &(dyn Fn() -> bool + Sync),
    ready: impl FnOnce(&Endpoints),
) -> Result<Summary, DashboardError> {
    let Some(first) = options.layouts.first().cloned() else {
        return Err(DashboardError::NoInstance);
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("dashboard-net")
        .enable_all()
        .build()
        .map_err(DashboardError::Runtime)?;
    let hubs: Vec<Arc<Hub>> = options
        .layouts
        .iter()
        .map(|layout| Hub::new(layout, options.history_s, options.tick, options.max_viewers))
        .collect();
    let (web, serve) = runtime
        .block_on(web::bind(options.web, hubs.clone()))
        .map_err(|e| DashboardError::Bind {
            what: "dashboard's web server",
            addr: options.web,
            reason: e.to_string(),
        })?;
    let server = runtime.spawn(serve);
    let (foxglove, mut channels) = match (options.foxglove, &options.mcap) {
        (None, None) => (None, Vec::new()),
        (addr, mcap) => {
            let (foxglove, channels) = foxglove::Foxglove::start(
                &options.layouts,
                addr.map(|a| (a, runtime.handle())),
                mcap.as_deref(),
                options.foxglove_serving,
            )?;
            (Some(foxglove), channels.into_iter().map(Some).collect())
        }
    };
    channels.resize_with(options.layouts.len(), || None);
    let foxglove_addr = foxglove.as_ref().and_then(foxglove::Foxglove::address);
    let plotjuggler = match options.plotjuggler {
        Some((addr, rate)) => {
            Some(
                plotjuggler::Sender::new(addr, rate).map_err(|e| DashboardError::Bind {
                    what: "PlotJuggler sender",
                    addr,
                    reason: e.to_string(),
                })?,
            )
        }
        None => None,
    };
    // dropped after every port: the last process of the setup leaves no file behind
    let _last_out = wire::departure::LastOut::new(options.prefix.as_deref())?;
    let transport = Transport::new(options.prefix.as_deref())?;
    transport.clean_up_dead_peers();
    ready(&Endpoints {
        web,
        foxglove: foxglove_addr,
    });
    let mut channels = channels.into_iter();
    let mut sinks = Sinks {
        hub: Arc::clone(&hubs[0]),
        foxglove: channels.next().flatten(),
        plotjuggler,
    };
    let counts: Vec<Result<Counts, DashboardError>> = std::thread::scope(|scope| {
        let others: Vec<_> = options.layouts[1..]
            .iter()
            .zip(&hubs[1..])
            .zip(channels.by_ref())
            .map(|((layout, hub), foxglove)| {
                let prefix = options.prefix.as_deref();
                let tick = options.tick;
                scope.spawn(move || {
                    let transport = Transport::new(prefix)?;
                    let mut sinks = Sinks {
                        hub: Arc::clone(hub),
                        foxglove,
                        plotjuggler: None,
                    };
                    feed::run(
                        &transport,
                        Feed::new(layout.clone()),
                        tick,
                        &mut sinks,
                        stop,
                    )
                })
            })
            .collect();
        let mut counts = vec![feed::run(
            &transport,
            Feed::new(first.clone()),
            options.tick,
            &mut sinks,
            stop,
        )];
        counts.extend(others.into_iter().map(|t| {
            t.join()
                .unwrap_or_else(|_| Err(DashboardError::Receive("a feed thread panicked".into())))
        }));
        counts
    });
    server.abort();
    let plotjuggler = sinks.plotjuggler.as_ref().map(|p| (p.sent, p.refused));
    drop(sinks.foxglove.take());
    if let Some(f) = foxglove {
        f.finish()?;
    }
    runtime.shutdown_timeout(Duration::from_secs(1));
    let mut total = Counts::default();
    for c in counts {
        let c = c?;
        total.frames += c.frames;
        total.lost += c.lost;
        total.rejected += c.rejected;
        total.reinitialised += c.reinitialised;
    }
    Ok(Summary {
        counts: total,
        viewers_dropped: hubs.iter().map(|h| h.dropped.load(Ordering::Relaxed)).sum(),
        plotjuggler,
    })
}
