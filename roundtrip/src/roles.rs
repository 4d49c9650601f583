//! The processes `bench` spawns, each one side of one transport's round trip
//! (`sitl-observer bench-peer ROLE`). A measuring role returns its JSON line (a
//! [`crate::load::Report`]); an answering role says `ready ...` through its caller's `ready`, then
//! answers until its caller's `stop` says so.

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use service::sched::precise_timers;
use service::timing::Timing;
use service::wait::{WaitStrategy, Waiter, published_at};
use sitl_shim::link::{LOCKSTEP_SPIN_US, ShimLink};
use wire::departure::LastOut;
use wire::services::ServiceNames;
use wire::{Frame, Frames, Residual, Residuals, Status, Transport};

use crate::BenchError;
use crate::load::{Load, Report, WARM_UP, frame, hover, measured};

/// One side of a round trip.
#[derive(Debug, Clone, PartialEq)]
pub enum Role {
    /// Publish frames through the shim's C API and time each residual's return.
    Publisher {
        /// The setup's iceoryx2 prefix.
        prefix: String,
        /// The SITL instance it publishes as.
        instance: u32,
        /// What to send.
        load: Load,
    },
    /// Answer each frame with a residual at once, without an observer (raw iceoryx2).
    Pong {
        /// The setup's iceoryx2 prefix.
        prefix: String,
        /// How to wait for frames.
        wait: WaitStrategy,
    },
    /// The floor's answering side: answer each frame at once, busy-polling, with no notification
    /// and no yield (raw iceoryx2).
    FloorPong {
        /// The setup's iceoryx2 prefix.
        prefix: String,
    },
    /// The floor's measuring side: publish each frame raw and busy-poll for its answer.
    FloorPing {
        /// The setup's iceoryx2 prefix.
        prefix: String,
        /// What to send.
        load: Load,
    },
    /// Sleep on a high-resolution timer to each frame's moment and time how late each wake-up
    /// is: the floor under any waiting that sleeps between frames.
    Wakeup {
        /// The frames' moments.
        load: Load,
    },
    /// Answer each datagram with a residual-sized one.
    UdpEcho {
        /// Poll a non-blocking socket instead of blocking in recv.
        spin: bool,
    },
    /// Send frame-sized datagrams and time each answer.
    UdpClient {
        /// The echo's address.
        server: String,
        /// Poll a non-blocking socket instead of blocking in recv.
        spin: bool,
        /// What to send.
        load: Load,
    },
}

/// How an answering role says it is ready (its caller prints the line).
pub type Ready<'a> = &'a dyn Fn(&str);
/// Whether an answering role should stop.
pub type Stop<'a> = &'a dyn Fn() -> bool;

/// Plays `role` on `cpus` (none: wherever the kernel puts it): a measuring role returns its JSON
/// line, an answering one the empty string once `stop` says so.
pub fn play(role: &Role, cpus: &[usize], ready: Ready, stop: Stop) -> Result<String, BenchError> {
    service::sched::pin_current_thread(cpus)?;
    precise_timers();
    match role {
        Role::Publisher {
            prefix,
            instance,
            load,
        } => publisher(prefix, *instance, load),
        Role::Pong { prefix, wait } => pong(prefix, *wait, ready, stop),
        Role::FloorPong { prefix } => floor_pong(prefix, ready, stop),
        Role::FloorPing { prefix, load } => floor_ping(prefix, load),
        Role::Wakeup { load } => wakeup(load),
        Role::UdpEcho { spin } => udp_echo(*spin, ready, stop),
        Role::UdpClient { server, spin, load } => udp_client(server, *spin, load),
    }
}

/// A measuring role's result as its one line.
fn json_line(report: &Report) -> String {
    serde_json::to_string(report).expect("a report is plain numbers")
}

fn receive_error(e: impl std::fmt::Debug) -> BenchError {
    BenchError::Ports(format!("cannot receive: {e:?}"))
}

fn publisher(prefix: &str, instance: u32, load: &Load) -> Result<String, BenchError> {
    let mut link = ShimLink::open(instance, Some(prefix), true, LOCKSTEP_SPIN_US)?;
    let hover = Frame {
        instance,
        ..hover()
    };
    // wait until the answering side is subscribed
    let ready = Instant::now() + Duration::from_secs(10);
    while !link.publish(&frame(&hover, 0))? {
        if Instant::now() > ready {
            return Err(BenchError::NoSubscriber);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let timeout = load.timeout().as_micros() as u64;
    let measured = load.run(|k| {
        let sent = Instant::now();
        link.publish(&frame(&hover, k))?;
        match link.wait(k, timeout)? {
            Some(answer) if (answer.instance, answer.frame_count) != (instance, k) => {
                Err(BenchError::Mismatch {
                    sent: (instance, k),
                    answered: (answer.instance, answer.frame_count),
                })
            }
            answer => Ok(answer.map(|_| sent.elapsed())),
        }
    })?;
    Ok(json_line(&measured))
}

fn pong(prefix: &str, wait: WaitStrategy, ready: Ready, stop: Stop) -> Result<String, BenchError> {
    let _last_out = LastOut::new(Some(prefix))?;
    let transport = Transport::new(Some(prefix))?;
    let names = ServiceNames::for_instance(0);
    let frames = transport.subscriber(Frames, 0)?;
    let frames_ready = transport.listener(&names.frames_ready)?;
    let residuals = transport.publisher(Residuals, 0)?;
    let residuals_ready = transport.notifier(&names.residuals_ready)?;
    let mut waiter = Waiter::new(wait);
    ready("ready");
    let mut previous = None;
    while !stop() {
        waiter.wait(&frames_ready, &frames, None)?;
        while let Some(sample) = frames.receive().map_err(receive_error)? {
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
    Ok(String::new())
}

fn floor_pong(prefix: &str, ready: Ready, stop: Stop) -> Result<String, BenchError> {
    let _last_out = LastOut::new(Some(prefix))?;
    let transport = Transport::new(Some(prefix))?;
    let frames = transport.subscriber(Frames, 0)?;
    let residuals = transport.publisher(Residuals, 0)?;
    ready("ready");
    while !stop() {
        match frames.receive().map_err(receive_error)? {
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
    Ok(String::new())
}

fn floor_ping(prefix: &str, load: &Load) -> Result<String, BenchError> {
    let _last_out = LastOut::new(Some(prefix))?;
    let transport = Transport::new(Some(prefix))?;
    let frames = transport.publisher(Frames, 0)?;
    let residuals = transport.subscriber(Residuals, 0)?;
    let hover = hover();
    let publish = |k: u32| -> Result<usize, BenchError> {
        let mut sample = frames
            .loan_uninit()
            .map_err(|e| BenchError::Ports(format!("cannot loan a frame: {e:?}")))?;
        *sample.user_header_mut() = wire::FrameStamp::now(0, u64::from(k), 0);
        sample
            .write_payload(frame(&hover, k))
            .send()
            .map_err(|e| BenchError::Ports(format!("cannot send a frame: {e:?}")))
    };
    // wait until the answering side is subscribed
    let ready = Instant::now() + Duration::from_secs(10);
    while publish(0)? == 0 {
        if Instant::now() > ready {
            return Err(BenchError::NoSubscriber);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let timeout = load.timeout();
    let measured = load.run(|k| {
        let sent = Instant::now();
        publish(k)?;
        loop {
            match residuals.receive().map_err(receive_error)? {
                Some(r) if r.frame_count == k => return Ok(Some(sent.elapsed())),
                // the answer to the readiness frame, or a late one
                Some(_) => {}
                None if sent.elapsed() >= timeout => return Ok(None),
                None => std::hint::spin_loop(),
            }
        }
    })?;
    Ok(json_line(&measured))
}

fn wakeup(load: &Load) -> Result<String, BenchError> {
    let period = load
        .period()
        .ok_or_else(|| BenchError::Invalid("timing wake-ups needs a rate".to_owned()))?;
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
    Ok(json_line(&Report {
        total: measured(&timing, 0),
        windows: Vec::new(),
    }))
}

fn udp_echo(spin: bool, ready: Ready, stop: Stop) -> Result<String, BenchError> {
    let socket = UdpSocket::bind("127.0.0.1:0")?;
    if spin {
        socket.set_nonblocking(true)?;
    } else {
        socket.set_read_timeout(Some(Duration::from_millis(50)))?;
    }
    ready(&format!("ready {}", socket.local_addr()?));
    let mut answer = [0u8; std::mem::size_of::<Residual>()];
    let mut buffer = [0u8; 2048];
    while !stop() {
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
    Ok(String::new())
}

fn udp_client(server: &str, spin: bool, load: &Load) -> Result<String, BenchError> {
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
    Ok(json_line(&measured))
}
