//! `sitl-observer bench-peer`: the processes `bench` spawns, each one role of a round trip. Not
//! meant to be run by hand; each prints one JSON line (its result) or `ready ...` lines.

use std::net::UdpSocket;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow};
use serde::{Deserialize, Serialize};
use service::shim_link::{LOCKSTEP_SPIN_US, ShimLink};
use service::timing::Timing;
use service::wait::{WaitStrategy, Waiter, precise_timers, published_at};
use wire::services::ServiceNames;
use wire::{Frame, Residual, Status, Transport};

/// Arguments of `bench-peer`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    role: Role,
    /// Run on these CPUs only (as `serve --cpus`).
    #[arg(long, global = true, value_delimiter = ',')]
    cpus: Vec<usize>,
}

/// One side of a round trip.
#[derive(Debug, clap::Subcommand)]
enum Role {
    /// Publish frames through the shim's C API and time each residual's return.
    Publisher {
        #[arg(long)]
        prefix: String,
        #[command(flatten)]
        load: Load,
    },
    /// Answer each frame with a residual at once, without an observer (raw iceoryx2).
    Pong {
        #[arg(long)]
        prefix: String,
        #[arg(long, value_enum)]
        wait: WaitStrategy,
    },
    /// The floor's answering side: answer each frame at once, busy-polling, with no notification
    /// and no yield (raw iceoryx2).
    FloorPong {
        #[arg(long)]
        prefix: String,
    },
    /// The floor's measuring side: publish each frame raw and busy-poll for its answer.
    FloorPing {
        #[arg(long)]
        prefix: String,
        #[command(flatten)]
        load: Load,
    },
    /// Sleep on a high-resolution timer to each frame's moment and time how late each wake-up
    /// is: the floor under any waiting that sleeps between frames.
    Wakeup {
        #[command(flatten)]
        load: Load,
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
        load: Load,
    },
}

/// How many frames at which rate.
#[derive(Debug, Clone, clap::Args)]
pub struct Load {
    /// Frames to time (after 200 untimed ones).
    #[arg(long)]
    pub frames: u64,
    /// Frames per second; 0: as fast as the answers come.
    #[arg(long)]
    pub rate: f64,
    /// Also sum up every window of this many timed frames (0: none), for a soak's rows.
    #[arg(long, default_value_t = 0)]
    pub window: u64,
}

/// What one transport measured, as `bench` reports it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Measured {
    /// Median round trip, us.
    pub p50_us: f64,
    /// 99th percentile, us.
    pub p99_us: f64,
    /// 99.9th percentile, us.
    pub p999_us: f64,
    /// Largest, us.
    pub max_us: f64,
    /// Frames never answered (within 10 periods, and at least 20 ms).
    pub lost: u64,
    /// Frames answered later than one period.
    pub deadline_misses: u64,
}

/// What a measuring peer prints: the whole run, and each window of it when asked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// All timed frames.
    #[serde(flatten)]
    pub total: Measured,
    /// Each `--window` frames in turn (the last may be shorter).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub windows: Vec<Measured>,
}

/// A sum-up of a timing and its lost frames.
fn measured(timing: &Timing, lost: u64) -> Measured {
    let q = timing.latency();
    let us = |ns: u64| ns as f64 / 1e3;
    Measured {
        p50_us: us(q.p50),
        p99_us: us(q.p99),
        p999_us: us(q.p999),
        max_us: us(q.max),
        lost,
        deadline_misses: timing.deadline_misses,
    }
}

const WARM_UP: u64 = 200;

impl Load {
    fn period(&self) -> Option<Duration> {
        (self.rate > 0.0).then(|| Duration::from_secs_f64(1.0 / self.rate))
    }

    fn timeout(&self) -> Duration {
        self.period()
            .map_or(Duration::ZERO, |p| p * 10)
            .max(Duration::from_millis(20))
    }

    /// Runs `round_trip(k)` (Some(rtt) or None for lost) for the warm-up and the timed frames, at
    /// the rate, and sums up the timed ones, in all and per window.
    fn run(&self, mut round_trip: impl FnMut(u32) -> Result<Option<Duration>>) -> Result<Report> {
        let (mut timing, mut window) = (Timing::default(), Timing::default());
        let (mut lost, mut window_lost, mut windows) = (0, 0, Vec::new());
        let period = self.period();
        let start = Instant::now();
        for k in 1..=(WARM_UP + self.frames) {
            if let Some(p) = period {
                pace(start + p * k as u32);
            }
            let answer = round_trip(k as u32)?;
            if k <= WARM_UP {
                continue;
            }
            match answer {
                Some(rtt) => {
                    let (rtt, deadline) = (
                        rtt.as_nanos() as u64,
                        period.map_or(0, |p| p.as_nanos() as u64),
                    );
                    timing.record_latency(rtt, deadline);
                    window.record_latency(rtt, deadline);
                }
                None => (lost, window_lost) = (lost + 1, window_lost + 1),
            }
            let timed = k - WARM_UP;
            if self.window > 0 && (timed.is_multiple_of(self.window) || timed == self.frames) {
                windows.push(measured(&window, window_lost));
                (window, window_lost) = (Timing::default(), 0);
            }
        }
        Ok(Report {
            total: measured(&timing, lost),
            windows,
        })
    }
}

/// Sleeps until shortly before `due`, then spins to it, as a fixed-rate simulator does.
fn pace(due: Instant) {
    let margin = Duration::from_micros(300);
    let now = Instant::now();
    if due > now + margin {
        std::thread::sleep(due - now - margin);
    }
    while Instant::now() < due {
        std::hint::spin_loop();
    }
}

/// A hover frame on the observer's model (the true state and the sensors as they read it, so
/// that the service takes it whole), built once; [`frame`] stamps it per publish.
fn hover() -> Frame {
    let params = observer::params::Params::default();
    let x = observer::model::hover_state([0.0, 0.0, -100.0], 0.1);
    let pwm =
        observer::mixer::Mixer::new(&params).uniform_pwm_for_thrust(params.mass * params.gravity);
    simulator::model_flight::model_frame(&params, &x, [pwm.round() as u16; 4], 0, 0)
}

/// `hover` with this count, one period after the previous one.
fn frame(hover: &Frame, k: u32) -> Frame {
    Frame {
        frame_count: k,
        time_us: 1_000_000 + u64::from(k) * 833,
        ..*hover
    }
}

/// Runs `bench-peer`.
pub fn run(args: &Args) -> Result<()> {
    service::cpu::pin_current_thread(&args.cpus).context("--cpus")?;
    precise_timers();
    match &args.role {
        Role::Publisher { prefix, load } => publisher(prefix, load),
        Role::Pong { prefix, wait } => pong(prefix, *wait),
        Role::FloorPong { prefix } => floor_pong(prefix),
        Role::FloorPing { prefix, load } => floor_ping(prefix, load),
        Role::Wakeup { load } => wakeup(load),
        Role::UdpEcho { spin } => udp_echo(*spin),
        Role::UdpClient { server, spin, load } => udp_client(server, *spin, load),
    }
}

fn publisher(prefix: &str, load: &Load) -> Result<()> {
    let mut link = ShimLink::open(0, Some(prefix), true, LOCKSTEP_SPIN_US)?;
    let hover = hover();
    // wait until the answering side is subscribed
    let ready = Instant::now() + Duration::from_secs(10);
    while !link.publish(&frame(&hover, 0))? {
        if Instant::now() > ready {
            return Err(anyhow!("nobody subscribed to the frames within 10 s"));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let timeout = load.timeout().as_micros() as u64;
    let measured = load.run(|k| {
        let sent = Instant::now();
        link.publish(&frame(&hover, k))?;
        Ok(link.wait(k, timeout)?.map(|_| sent.elapsed()))
    })?;
    println!("{}", serde_json::to_string(&measured)?);
    Ok(())
}

fn pong(prefix: &str, wait: WaitStrategy) -> Result<()> {
    let transport = Transport::new(Some(prefix))?;
    let names = ServiceNames::for_instance(0);
    let frames = transport.frame_subscriber(0)?;
    let frames_ready = transport.listener(&names.frames_ready)?;
    let residuals = transport.residual_publisher(0)?;
    let residuals_ready = transport.notifier(&names.residuals_ready)?;
    let stop = super::stop_flag()?;
    let mut waiter = Waiter::new(wait);
    println!("ready");
    let mut previous = None;
    while !stop.load(Ordering::Relaxed) {
        waiter.wait(&frames_ready, &frames, None)?;
        while let Some(sample) = frames.receive().map_err(|e| anyhow!("{e:?}"))? {
            let arrived =
                published_at(sample.user_header().published_ns).unwrap_or_else(Instant::now);
            let mut r = Residual::pending(sample.instance, sample.frame_count, sample.time_us);
            r.status = Status::Ok as u32;
            r.answers(sample.user_header());
            let count = sample.frame_count;
            drop(sample);
            if let Ok(s) = residuals.loan_uninit() {
                let _ = s.write_payload(r).send();
            }
            let _ = residuals_ready.notify();
            waiter.arrived(
                arrived,
                previous.is_some_and(|p: u32| count == p.wrapping_add(1)),
            );
            previous = Some(count);
        }
    }
    Ok(())
}

fn floor_pong(prefix: &str) -> Result<()> {
    let transport = Transport::new(Some(prefix))?;
    let frames = transport.frame_subscriber(0)?;
    let residuals = transport.residual_publisher(0)?;
    let stop = super::stop_flag()?;
    println!("ready");
    while !stop.load(Ordering::Relaxed) {
        match frames.receive().map_err(|e| anyhow!("{e:?}"))? {
            Some(sample) => {
                let mut r = Residual::pending(sample.instance, sample.frame_count, sample.time_us);
                r.answers(sample.user_header());
                drop(sample);
                if let Ok(s) = residuals.loan_uninit() {
                    let _ = s.write_payload(r).send();
                }
            }
            None => std::hint::spin_loop(),
        }
    }
    Ok(())
}

fn floor_ping(prefix: &str, load: &Load) -> Result<()> {
    let transport = Transport::new(Some(prefix))?;
    let frames = transport.frame_publisher(0)?;
    let residuals = transport.residual_subscriber(0)?;
    let hover = hover();
    let publish = |k: u32| -> Result<usize> {
        let mut sample = frames.loan_uninit().map_err(|e| anyhow!("{e:?}"))?;
        *sample.user_header_mut() = wire::FrameStamp::now(0, u64::from(k), 0);
        sample
            .write_payload(frame(&hover, k))
            .send()
            .map_err(|e| anyhow!("{e:?}"))
    };
    // wait until the answering side is subscribed
    let ready = Instant::now() + Duration::from_secs(10);
    while publish(0)? == 0 {
        if Instant::now() > ready {
            return Err(anyhow!("nobody subscribed to the frames within 10 s"));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let timeout = load.timeout();
    let measured = load.run(|k| {
        let sent = Instant::now();
        publish(k)?;
        loop {
            match residuals.receive().map_err(|e| anyhow!("{e:?}"))? {
                Some(r) if r.frame_count == k => return Ok(Some(sent.elapsed())),
                // the answer to the readiness frame, or a late one
                Some(_) => {}
                None if sent.elapsed() >= timeout => return Ok(None),
                None => std::hint::spin_loop(),
            }
        }
    })?;
    println!("{}", serde_json::to_string(&measured)?);
    Ok(())
}

fn wakeup(load: &Load) -> Result<()> {
    let period = load
        .period()
        .ok_or_else(|| anyhow!("timing wake-ups needs a rate"))?;
    precise_timers();
    let mut timing = Timing::default();
    let start = Instant::now();
    for k in 1..=(WARM_UP + load.frames) {
        let due = start + period * k as u32;
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        let late = Instant::now().saturating_duration_since(due);
        if k > WARM_UP {
            timing.record_latency(late.as_nanos() as u64, period.as_nanos() as u64);
        }
    }
    println!(
        "{}",
        serde_json::to_string(&Report {
            total: measured(&timing, 0),
            windows: Vec::new(),
        })?
    );
    Ok(())
}

fn udp_echo(spin: bool) -> Result<()> {
    let socket = UdpSocket::bind("127.0.0.1:0").context("cannot bind a UDP socket")?;
    if spin {
        socket.set_nonblocking(true)?;
    } else {
        socket.set_read_timeout(Some(Duration::from_millis(50)))?;
    }
    let stop = super::stop_flag()?;
    println!("ready {}", socket.local_addr()?);
    let mut answer = [0u8; std::mem::size_of::<Residual>()];
    let mut buffer = [0u8; 2048];
    while !stop.load(Ordering::Relaxed) {
        match socket.recv_from(&mut buffer) {
            Ok((_, from)) => {
                // the residual's frame_count sits where the frame's does (bytes 4..8)
                answer[4..8].copy_from_slice(&buffer[4..8]);
                socket.send_to(&answer, from)?;
            }
            Err(_) if spin => std::hint::spin_loop(),
            Err(_) => {}
        }
    }
    Ok(())
}

fn udp_client(server: &str, spin: bool, load: &Load) -> Result<()> {
    let socket = UdpSocket::bind("127.0.0.1:0")?;
    socket.connect(server)?;
    let timeout = load.timeout();
    if spin {
        socket.set_nonblocking(true)?;
    } else {
        socket.set_read_timeout(Some(timeout))?;
    }
    let mut buffer = [0u8; 2048];
    let mut datagram = [0u8; std::mem::size_of::<Frame>()];
    let measured = load.run(|k| {
        datagram[4..8].copy_from_slice(&k.to_le_bytes());
        let sent = Instant::now();
        socket.send(&datagram)?;
        loop {
            match socket.recv(&mut buffer) {
                Ok(_) if buffer[4..8] == k.to_le_bytes() => return Ok(Some(sent.elapsed())),
                // a late answer to an earlier frame
                Ok(_) => {}
                Err(_) if sent.elapsed() >= timeout => return Ok(None),
                Err(_) if spin => std::hint::spin_loop(),
                Err(_) => return Ok(None),
            }
        }
    })?;
    println!("{}", serde_json::to_string(&measured)?);
    Ok(())
}
