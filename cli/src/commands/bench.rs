//! `sitl-observer bench`: the round trip a SITL frame makes, through the observer service and
//! through what a user would use instead (the `roundtrip` crate); with `--duration`, a soak.

use std::time::Duration;

use anyhow::{Context, Result, anyhow, bail};
use roundtrip::{Cpus, Options, Rate, Soak};
use service::wait::WaitStrategy;

/// Arguments of `bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Frames to time per transport (after 200 untimed ones per round).
    #[arg(long, default_value_t = 12_000)]
    frames: u64,
    /// Rounds the transports take turns in (A B C D E, A B C D E, ...), the frames split evenly
    /// among them, so that a disturbance of the machine falls on every transport alike.
    #[arg(long, default_value_t = 6)]
    rounds: u64,
    /// Frames per second, or `max` (each frame as soon as the last was answered).
    #[arg(long, default_value = "1200")]
    rate: String,
    /// Extra residual subscribers (`watch` processes) beside the publisher.
    #[arg(long, default_value_t = 0)]
    subscribers: u32,
    /// The service's wait strategy (and the raw iceoryx2 answerer's).
    #[arg(long, value_parser = super::wait_strategy(), default_value = "hybrid")]
    wait: WaitStrategy,
    /// CPUs for the SITL side and the service side of every transport, `A,B`; `auto`: the first
    /// and the last this process may use (when there are two); `none`: the kernel's choice.
    #[arg(long, default_value = "auto", value_name = "A,B|auto|none")]
    cpus: String,
    /// Soak: run only `shm` (through the service) this long, e.g. `10m`, `90s` (frames and
    /// `max` rate do not apply), and sum it up per `--window`.
    #[arg(long, value_name = "DURATION")]
    duration: Option<String>,
    /// A soak's window, seconds.
    #[arg(long, value_name = "SECONDS", default_value_t = 60.0)]
    window: f64,
    /// Print one JSON object instead of the tables.
    #[arg(long)]
    json: bool,
    /// Have the service record into this new directory too (`serve --record`), as a flight's
    /// would: to measure what recording costs, and whether it keeps every frame.
    #[arg(long, value_name = "DIR")]
    record: Option<std::path::PathBuf>,
    /// Serve this many SITL instances at once (`serve --instances 0-(N-1)`), each from a
    /// publisher process of its own at the rate, `--frames` each: one row per instance.
    #[arg(long, value_name = "N", default_value_t = 1)]
    instances: u32,
}

impl Args {
    /// The CPUs of `--cpus`.
    fn cpus(&self) -> Result<Cpus> {
        match self.cpus.as_str() {
            "none" => Ok(Cpus::None),
            "auto" => Ok(Cpus::Auto),
            pair => {
                let parsed: Vec<usize> = pair
                    .split(',')
                    .map(|c| c.trim().parse::<usize>())
                    .collect::<Result<_, _>>()
                    .map_err(|_| anyhow!("--cpus {pair}: expected A,B, auto or none"))?;
                let [sitl, service] = parsed[..] else {
                    bail!("--cpus {pair}: expected two CPUs, A,B");
                };
                Ok(Cpus::Pair(sitl, service))
            }
        }
    }

    /// A soak's length, if `--duration` asks for one.
    fn soak(&self) -> Result<Option<Duration>> {
        let Some(text) = &self.duration else {
            return Ok(None);
        };
        let (number, unit) = match text.strip_suffix(['s', 'm', 'h']) {
            Some(number) => (number, &text[number.len()..]),
            None => (text.as_str(), "s"),
        };
        let scale = match unit {
            "m" => 60.0,
            "h" => 3600.0,
            _ => 1.0,
        };
        match number.parse::<f64>() {
            Ok(n) if n.is_finite() && n > 0.0 => Ok(Some(Duration::from_secs_f64(n * scale))),
            _ => bail!("--duration {text}: expected a time such as 10m, 90s or 600"),
        }
    }

    /// The rate of `--rate`.
    fn rate(&self) -> Result<Rate> {
        if self.rate == "max" {
            return Ok(Rate::Max);
        }
        match self.rate.parse::<f64>() {
            Ok(r) if r.is_finite() && r > 0.0 => Ok(Rate::Hz(r)),
            _ => bail!(
                "--rate {} must be a positive number of frames per second or `max`",
                self.rate
            ),
        }
    }
}

/// Runs `bench`.
pub fn run(args: &Args) -> Result<()> {
    let options = Options {
        frames: args.frames,
        rounds: args.rounds,
        rate: args.rate()?,
        subscribers: args.subscribers,
        wait: args.wait,
        cpus: args.cpus()?,
        soak: args.soak()?.map(|duration| Soak {
            duration,
            window: args.window,
        }),
        json: args.json,
        record: args.record.clone(),
        instances: args.instances,
    };
    let exe = std::env::current_exe().context("cannot find the sitl-observer binary")?;
    print!("{}", roundtrip::run(&exe, &options)?);
    Ok(())
}
