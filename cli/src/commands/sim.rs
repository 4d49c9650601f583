//! `sitl-observer sim --json`: the built-in vehicle as the physics backend of real ArduPilot SITL
//! started with `--model JSON`.

use std::net::UdpSocket;
use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::{Context, Result};
use simulator::airframe::Airframe;
use simulator::json::{Handled, JsonBackend};
use simulator::simulation::true_state_frame;
use sitl_shim::link::ShimLink;

use super::Shm;

/// Arguments of `sim`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Speak ArduPilot's JSON physics protocol (the only backend there is).
    #[arg(long, required = true)]
    json: bool,
    /// Address to listen on for SITL's servo packets (instance -I N: port 9002 + 10 N).
    #[arg(long, value_name = "ADDR:PORT", default_value = "127.0.0.1:9002")]
    bind: String,
    /// Also publish every frame to the observer service, as the shim in ArduPilot would.
    #[arg(long)]
    publish: bool,
    /// SITL instance the published frames belong to.
    #[arg(long, default_value_t = 0)]
    instance: u32,
    #[command(flatten)]
    shm: Shm,
}

/// Runs `sim`.
pub fn run(args: &Args) -> Result<()> {
    debug_assert!(args.json, "clap requires --json");
    let socket =
        UdpSocket::bind(&args.bind).with_context(|| format!("cannot listen on {}", args.bind))?;
    socket
        .set_read_timeout(Some(Duration::from_millis(100)))
        .context("cannot set the socket's timeout")?;
    let mut link = match args.publish {
        true => Some(
            ShimLink::open(args.instance, args.shm.iceoryx_prefix.as_deref(), false, 0)
                .context("cannot open the link to the observer service")?,
        ),
        false => None,
    };
    if link.is_some() {
        tracing::info!(
            "publishing the true state of every frame (SITL's sensors are not in this process): \
             observe it with `[observer] measured = \"truth\"` in serve's configuration"
        );
    }
    let stop = super::stop_flag()?;
    let mut backend = JsonBackend::new(&Airframe::default());
    tracing::info!(
        "JSON physics backend listening on {}: start SITL with --model JSON",
        socket.local_addr()?
    );
    let mut buffer = [0u8; 1024];
    while !stop.load(Ordering::Relaxed) {
        let (size, from) = match socket.recv_from(&mut buffer) {
            Ok(received) => received,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                        | std::io::ErrorKind::Interrupted
                ) =>
            {
                continue;
            }
            Err(e) => return Err(e).context("cannot receive servo packets"),
        };
        match backend.handle(&buffer[..size]) {
            Handled::Ignored(_) => continue,
            Handled::Resent => {}
            Handled::Stepped(packet) => {
                if let Some(link) = link.as_mut() {
                    let physics = backend.physics();
                    let mut frame =
                        true_state_frame(physics.body(), packet.frame_count, physics.time_us());
                    frame.instance = args.instance;
                    frame.pwm = packet.pwm;
                    frame.pwm_count = packet.channels as u32;
                    link.publish(&frame).context("cannot publish a frame")?;
                }
            }
        }
        // one reply per packet, to the port SITL sent from
        if let Err(e) = socket.send_to(backend.reply(), from) {
            tracing::warn!("cannot answer {from}: {e}");
        }
    }
    let s = backend.stats();
    println!(
        "sitl-observer sim: frames {}, resends {}, restarts {}, bad packets {}",
        s.frames, s.resends, s.restarts, s.bad
    );
    Ok(())
}
