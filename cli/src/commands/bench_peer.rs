//! `sitl-observer bench-peer`: the processes `bench` spawns, each one side of a round trip
//! (`roundtrip::roles`). Not meant to be run by hand; each prints one JSON line (its result) or
//! `ready ...` lines.

use std::sync::atomic::Ordering;

use anyhow::Result;
use roundtrip::load::Load;
use roundtrip::roles::{Role, play};
use service::wait::WaitStrategy;

/// Arguments of `bench-peer`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    role: RoleArg,
    /// Run on these CPUs only (as `serve --cpus`).
    #[arg(long, global = true, value_delimiter = ',')]
    cpus: Vec<usize>,
}

/// One side of a round trip, as its flags name it.
#[derive(Debug, clap::Subcommand)]
enum RoleArg {
    /// Publish frames through the shim's C API and time each residual's return.
    Publisher {
        #[arg(long)]
        prefix: String,
        /// The SITL instance it publishes as.
        #[arg(long, default_value_t = 0)]
        instance: u32,
        #[command(flatten)]
        load: LoadArg,
    },
    /// Answer each frame with a residual at once, without an observer (raw iceoryx2).
    Pong {
        #[arg(long)]
        prefix: String,
        #[arg(long, value_parser = super::wait_strategy())]
        wait: WaitStrategy,
    },
    /// The floor's answering side: busy-polling raw iceoryx2, no notification, no yield.
    FloorPong {
        #[arg(long)]
        prefix: String,
    },
    /// The floor's measuring side: publish each frame raw and busy-poll for its answer.
    FloorPing {
        #[arg(long)]
        prefix: String,
        #[command(flatten)]
        load: LoadArg,
    },
    /// Sleep on a high-resolution timer to each frame's moment and time each wake-up's lateness.
    Wakeup {
        #[command(flatten)]
        load: LoadArg,
    },
    /// Answer each datagram with a residual-sized one.
    UdpEcho {
        /// Poll a non-blocking socket instead of blocking in recv.
        #[arg(long)]
        spin: bool,
    },
    /// Send frame-sized datagrams and time each answer.
    UdpClient {
        #[arg(long)]
        server: String,
        #[arg(long)]
        spin: bool,
        #[command(flatten)]
        load: LoadArg,
    },
}

/// How many frames at which rate.
#[derive(Debug, Clone, clap::Args)]
struct LoadArg {
    /// Frames to time (after 200 untimed ones).
    #[arg(long)]
    frames: u64,
    /// Frames per second; 0: as fast as the answers come.
    #[arg(long)]
    rate: f64,
    /// Also sum up every window of this many timed frames (0: none), for a soak's rows.
    #[arg(long, default_value_t = 0)]
    window: u64,
}

impl LoadArg {
    fn load(&self) -> Load {
        Load {
            frames: self.frames,
            rate: self.rate,
            window: self.window,
        }
    }
}

impl RoleArg {
    fn role(&self) -> Role {
        match self {
            RoleArg::Publisher {
                prefix,
                instance,
                load,
            } => Role::Publisher {
                prefix: prefix.clone(),
                instance: *instance,
                load: load.load(),
            },
            RoleArg::Pong { prefix, wait } => Role::Pong {
                prefix: prefix.clone(),
                wait: *wait,
            },
            RoleArg::FloorPong { prefix } => Role::FloorPong {
                prefix: prefix.clone(),
            },
            RoleArg::FloorPing { prefix, load } => Role::FloorPing {
                prefix: prefix.clone(),
                load: load.load(),
            },
            RoleArg::Wakeup { load } => Role::Wakeup { load: load.load() },
            RoleArg::UdpEcho { spin } => Role::UdpEcho { spin: *spin },
            RoleArg::UdpClient { server, spin, load } => Role::UdpClient {
                server: server.clone(),
                spin: *spin,
                load: load.load(),
            },
        }
    }
}

/// Runs `bench-peer`.
pub fn run(args: &Args) -> Result<()> {
    let stop = super::stop_flag()?;
    let line = play(
        &args.role.role(),
        &args.cpus,
        &|ready| println!("{ready}"),
        &|| stop.load(Ordering::Relaxed),
    )?;
    if !line.is_empty() {
        println!("{line}");
    }
    Ok(())
}
