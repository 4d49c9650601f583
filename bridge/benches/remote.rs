//! What a viewer on another machine costs and gets, on loopback: vehicles publish residuals at
//! 1200 Hz on the host's iceoryx2 (each stamped with the wall clock when published); a local
//! subscriber reads them there (the baseline: what a local `watch` or dashboard gets), and a
//! second reads them from the mirror of a bridge (`--zenoh-listen` on the host, `--mirror` on the
//! viewer's side, both this crate's binary). Each round runs one vehicle and then all of them,
//! alone on the machine; the table gives the latency from publish to read at both places (p50,
//! p99), their difference (what the bridge adds), what the remote reader lost, and the bytes a
//! second of each stream per vehicle (payloads, as the bridge counts them) and on the wire (what
//! the loopback interface carried, headers and all).
//!
//! `cargo bench -p sitl-observer-bridge --bench remote -- [--vehicles N] [--seconds S] [--rounds R]`

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Barrier, mpsc};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use wire::{Residual, Residuals, Transport};

/// Microseconds of the wall clock (one clock for every process of the machine).
fn wall_us() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .expect("after 1970")
        .as_secs_f64()
        * 1e6
}

/// Bytes the loopback interface has carried so far (with their TCP/IP headers; on this machine
/// only the bridge's link to the mirror uses it during a run).
fn loopback_bytes() -> u64 {
    std::fs::read_to_string("/sys/class/net/lo/statistics/rx_bytes")
        .expect("the loopback interface's counters")
        .trim()
        .parse()
        .expect("a number")
}

/// A child process and the lines of its stderr.
struct Peer {
    child: Child,
    lines: mpsc::Receiver<String>,
}

impl Peer {
    fn start(args: &[&str]) -> Peer {
        let mut child = Command::new(env!("CARGO_BIN_EXE_sitl-observer-bridge"))
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("the bridge's binary runs");
        let (tx, lines) = mpsc::channel();
        let stderr = child.stderr.take().expect("piped");
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        Peer { child, lines }
    }

    /// Waits until `count` lines containing `text` came.
    fn wait_for(&self, text: &str, count: usize) {
        let mut seen = 0;
        while seen < count {
            let line = self
                .lines
                .recv_timeout(Duration::from_secs(20))
                .unwrap_or_else(|_| panic!("no {text:?} from the bridge"));
            seen += usize::from(line.contains(text));
        }
    }

    /// Stops it with SIGTERM; its report.
    fn stop(mut self) -> String {
        Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()
            .unwrap();
        let out = std::mem::replace(&mut self.child, Command::new("true").spawn().unwrap())
            .wait_with_output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout).into_owned()
    }
}

/// Reads every residual of `instances` on `prefix` until `stop`, polling every 100 us, once it
/// has told `ready` its subscribers stand; each one's lateness after its publish, us.
fn read(prefix: &str, instances: u32, ready: &Barrier, stop: &AtomicBool) -> Vec<f64> {
    let transport = Transport::new(Some(prefix)).unwrap();
    let subscribers: Vec<_> = (0..instances)
        .map(|n| transport.subscriber(Residuals, n).unwrap())
        .collect();
    ready.wait();
    let mut late = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        for s in &subscribers {
            while let Some(r) = s.receive().unwrap() {
                late.push(wall_us() - r.xhat[0]);
            }
        }
        std::thread::sleep(Duration::from_micros(100));
    }
    late
}

/// One run's figures.
struct Outcome {
    vehicles: u32,
    published: u64,
    local: [f64; 2],
    remote: [f64; 2],
    remote_lost: u64,
    /// Per vehicle, kB/s: residual, summary and alarm payloads, then the mirror's socket reads.
    rates: [f64; 4],
}

fn quantiles(mut v: Vec<f64>) -> [f64; 2] {
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    [q(0.5), q(0.99)]
}

/// The number before `unit` after `label` in `text`.
fn figure(text: &str, label: &str) -> f64 {
    let rest = &text[text
        .find(label)
        .unwrap_or_else(|| panic!("no {label} in {text}"))
        + label.len()..];
    rest.split_whitespace().next().unwrap().parse().unwrap()
}

fn run(vehicles: u32, seconds: f64, round: usize) -> Outcome {
    let id = format!("bnr{}r{round}v{vehicles}", std::process::id());
    let (host, view) = (format!("{id}host_"), format!("{id}view_"));
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let list = format!("0-{}", vehicles - 1);
    let transport = Transport::new(Some(&host)).unwrap();
    let publishers: Vec<_> = (0..vehicles)
        .map(|n| transport.publisher(Residuals, n).unwrap())
        .collect();
    let bridge = Peer::start(&[
        "--iceoryx-prefix",
        &host,
        "--instances",
        &list,
        "--zenoh-listen",
        &endpoint,
        "--host",
        "bench",
    ]);
    bridge.wait_for("publishing instance(s)", 1);
    let mirror = Peer::start(&[
        "--mirror",
        &endpoint,
        "--iceoryx-prefix",
        &view,
        "--instances",
        &list,
    ]);
    mirror.wait_for("is served", vehicles as usize);
    std::thread::sleep(Duration::from_millis(500));
    let stop = AtomicBool::new(false);
    let frames = (seconds * 1200.0) as u32;
    let ready = Barrier::new(3);
    let (local, remote, wire) = std::thread::scope(|scope| {
        let local = scope.spawn(|| read(&host, vehicles, &ready, &stop));
        let remote = scope.spawn(|| read(&view, vehicles, &ready, &stop));
        ready.wait();
        let read_before = loopback_bytes();
        let start = Instant::now();
        for k in 0..frames {
            for (n, p) in publishers.iter().enumerate() {
                let mut r = Residual::pending(n as u32, k + 1, u64::from(k) * 1_000_000 / 1200);
                r.status = wire::Status::Ok as u32;
                r.xhat[0] = wall_us();
                p.send_copy(r).unwrap();
            }
            if k % 12 == 11 {
                let due = start + Duration::from_secs_f64(f64::from(k + 1) / 1200.0);
                std::thread::sleep(due.saturating_duration_since(Instant::now()));
            }
        }
        let elapsed = start.elapsed().as_secs_f64();
        std::thread::sleep(Duration::from_millis(500));
        let wire = (loopback_bytes() - read_before) as f64 / elapsed / 1e3;
        stop.store(true, Ordering::Relaxed);
        (local.join().unwrap(), remote.join().unwrap(), wire)
    });
    drop(publishers);
    let report = bridge.stop();
    mirror.stop();
    drop(transport);
    for prefix in [&host, &view] {
        wire::services::remove_setup_files(prefix);
    }
    let published = u64::from(frames) * u64::from(vehicles);
    let per = |label| figure(&report, label);
    // every vehicle's rates are alike: the first one's
    let rates = [
        per("residual "),
        per("summary "),
        per("alarm "),
        wire / f64::from(vehicles),
    ];
    Outcome {
        vehicles,
        published,
        local: quantiles(local),
        remote_lost: published - remote.len() as u64,
        remote: quantiles(remote),
        rates,
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let flag = |name: &str, default: f64| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1)?.parse().ok())
            .unwrap_or(default)
    };
    let (vehicles, seconds, rounds) = (
        flag("--vehicles", 8.0) as u32,
        flag("--seconds", 10.0),
        flag("--rounds", 3.0) as usize,
    );
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    println!(
        "residuals at 1200 Hz per vehicle for {seconds} s, read locally and through the bridge on loopback, {rounds} interleaved rounds"
    );
    println!(
        "round vehicles   local p50/p99 us   remote p50/p99 us   added p50/p99 us   remote lost   kB/s per vehicle: residual summary alarm wire"
    );
    for round in 0..rounds {
        for n in [1, vehicles] {
            let o = run(n, seconds, round);
            println!(
                "{round:>5} {:>8} {:>9.0} {:>7.0} {:>10.0} {:>8.0} {:>9.0} {:>8.0} {:>9} of {:<7} {:>8.1} {:>7.2} {:>5.3} {:>6.1}",
                o.vehicles,
                o.local[0],
                o.local[1],
                o.remote[0],
                o.remote[1],
                o.remote[0] - o.local[0],
                o.remote[1] - o.local[1],
                o.remote_lost,
                o.published,
                o.rates[0],
                o.rates[1],
                o.rates[2],
                o.rates[3],
            );
        }
    }
}
