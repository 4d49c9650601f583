//! `sitl-observer bench`: the round trip a SITL frame makes, through the observer service and
//! through what a user would use instead, measured in one run with the same payload.
//!
//! - `shm`: a publisher process calls the shim's C API as SIM_JSON would, the service answers
//!   (K extra `watch` subscribers beside it); publish to residual back in the publisher.
//! - `iceoryx2_raw`: the same publisher against a process that answers each frame at once with
//!   the same wait strategy and no observer: what the transport costs alone.
//! - `udp`: a frame-sized datagram and a residual-sized answer over loopback, both sides blocking
//!   in recv, as SIM_JSON receives; `udp_spin`: both sides polling non-blocking sockets.
//!
//! With `--duration`, a soak instead: `shm` alone for that long, summed up per window (a minute by
//! default) with the service's RSS, to show that nothing is lost and nothing grows.

use std::fmt::Write as _;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use serde_json::json;
use service::wait::WaitStrategy;

use super::Peer;
use super::bench_peer::{Measured, Report};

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
    #[arg(long, value_enum, default_value = "hybrid")]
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
}

/// Where the two sides of each round trip run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Placement {
    sitl: usize,
    service: usize,
}

impl Placement {
    /// `--cpus N` for a process of the SITL side or of the service side.
    fn flag(placement: Option<Placement>, sitl_side: bool) -> Vec<String> {
        placement.map_or_else(Vec::new, |p| {
            let cpu = if sitl_side { p.sitl } else { p.service };
            vec!["--cpus".to_owned(), cpu.to_string()]
        })
    }
}

/// The service's resource use over the timed run.
#[derive(Debug, Clone)]
struct Usage {
    cpu_share: f64,
    /// RSS as the timed run started, MB.
    rss_start_mb: f64,
    /// RSS at its end, MB.
    rss_mb: f64,
    peak_rss_mb: f64,
    /// RSS at the end of each soak window, MB.
    window_rss_mb: Vec<f64>,
}

/// CPU seconds (user + system) of a process so far.
fn cpu_seconds(pid: u32) -> Result<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"))?;
    // the fields after the command name, which is in parentheses and may hold spaces
    let fields: Vec<&str> = stat[stat.rfind(')').ok_or_else(|| anyhow!("bad stat"))? + 2..]
        .split_whitespace()
        .collect();
    let ticks: f64 = fields[11].parse::<f64>()? + fields[12].parse::<f64>()?;
    Ok(ticks / unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64)
}

/// A `VmRSS`-style line of /proc/PID/status, MB.
fn memory_mb(pid: u32, key: &str) -> Result<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status"))?;
    let kb: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix(key))
        .and_then(|v| v.split_whitespace().next())
        .ok_or_else(|| anyhow!("no {key} in /proc/{pid}/status"))?
        .parse()?;
    Ok(kb / 1024.0)
}

fn spawn(exe: &Path, args: &[&str], stdout: bool) -> Result<Peer> {
    let child = Command::new(exe)
        .args(args)
        .stdout(if stdout {
            Stdio::piped()
        } else {
            Stdio::null()
        })
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("cannot start sitl-observer {}", args.join(" ")))?;
    Ok(Peer(child))
}

/// Reads lines of a peer's stream until one contains `needle`; keeps draining it afterwards.
fn wait_for(stream: impl std::io::Read + Send + 'static, needle: &str) -> Result<String> {
    let mut lines = BufReader::new(stream).lines();
    let line = loop {
        match lines.next() {
            Some(Ok(line)) if line.contains(needle) => break line,
            Some(Ok(_)) => {}
            _ => bail!("a peer stopped before it said `{needle}`"),
        }
    };
    std::thread::spawn(move || lines.for_each(drop));
    Ok(line)
}

/// Runs a measuring peer to its end and reads its JSON line.
fn measure(exe: &Path, args: &[&str]) -> Result<Report> {
    let out = Command::new(exe)
        .args(args)
        .output()
        .with_context(|| format!("cannot run sitl-observer {}", args.join(" ")))?;
    if !out.status.success() {
        bail!(
            "sitl-observer {} failed: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.trim()).with_context(|| format!("unexpected answer {text:?}"))
}

impl Args {
    /// The CPUs of `--cpus`.
    fn placement(&self) -> Result<Option<Placement>> {
        let allowed = service::cpu::allowed()?;
        match self.cpus.as_str() {
            "none" => Ok(None),
            "auto" => Ok(match allowed.as_slice() {
                [first, .., last] => Some(Placement {
                    sitl: *first,
                    service: *last,
                }),
                _ => None,
            }),
            pair => {
                let parsed: Vec<usize> = pair
                    .split(',')
                    .map(|c| c.trim().parse::<usize>())
                    .collect::<Result<_, _>>()
                    .map_err(|_| anyhow!("--cpus {pair}: expected A,B, auto or none"))?;
                let [sitl, service] = parsed[..] else {
                    bail!("--cpus {pair}: expected two CPUs, A,B");
                };
                for cpu in [sitl, service] {
                    if !allowed.contains(&cpu) {
                        bail!(
                            "--cpus {pair}: CPU {cpu} is not available (this process may use {})",
                            service::cpu::list(&allowed)
                        );
                    }
                }
                Ok(Some(Placement { sitl, service }))
            }
        }
    }

    /// A soak's length, if `--duration` asks for one.
    fn soak(&self) -> Result<Option<std::time::Duration>> {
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
            Ok(n) if n.is_finite() && n > 0.0 => {
                Ok(Some(std::time::Duration::from_secs_f64(n * scale)))
            }
            _ => bail!("--duration {text}: expected a time such as 10m, 90s or 600"),
        }
    }

    /// The rate as `bench-peer` takes it (0: as fast as possible).
    fn rate_hz(&self) -> Result<f64> {
        if self.rate == "max" {
            return Ok(0.0);
        }
        match self.rate.parse::<f64>() {
            Ok(r) if r.is_finite() && r > 0.0 => Ok(r),
            _ => bail!(
                "--rate {} must be a positive number of frames per second or `max`",
                self.rate
            ),
        }
    }
}

/// The service with K watchers, and the publisher: the `shm` row and the service's usage, its RSS
/// also read every `rss_every` (a soak's windows).
/// The service's side: `serve` on a setup of its own with `--subscribers` `watch` processes
/// beside it, ready; returns them and the setup's prefix.
fn start_service(
    exe: &Path,
    args: &Args,
    placement: Option<Placement>,
) -> Result<(Vec<Peer>, String)> {
    let prefix = format!("bench{}s_", std::process::id());
    let cpus = Placement::flag(placement, false);
    let mut serve = vec![
        "serve",
        "--iceoryx-prefix",
        &prefix,
        "--wait",
        args.wait.name(),
        "--summary-every",
        "0",
    ];
    serve.extend(cpus.iter().map(String::as_str));
    let mut service = spawn(exe, &serve, false)?;
    wait_for(
        service.0.stderr.take().expect("piped"),
        "waiting for frames",
    )?;
    let mut peers = vec![service];
    for _ in 0..args.subscribers {
        let mut w = spawn(
            exe,
            &["watch", "--iceoryx-prefix", &prefix, "--every", "1"],
            true,
        )?;
        wait_for(w.0.stdout.take().expect("piped"), "time_s")?;
        peers.push(w);
    }
    Ok((peers, prefix))
}

/// A soak through the service: one measuring run, with the service's resource use.
fn through_service(
    exe: &Path,
    args: &Args,
    placement: Option<Placement>,
    load: &[String],
    rss_every: Option<std::time::Duration>,
) -> Result<(Report, Usage)> {
    let (peers, prefix) = start_service(exe, args, placement)?;
    let pid = peers[0].0.id();
    let (cpu_before, started) = (cpu_seconds(pid)?, Instant::now());
    let rss_start_mb = memory_mb(pid, "VmRSS:")?;
    let sampler = rss_every.map(|period| RssSampler::start(pid, period));
    let mut publisher = vec!["bench-peer", "publisher", "--prefix", &prefix];
    publisher.extend(load.iter().map(String::as_str));
    let measured = measure(exe, &publisher)?;
    let usage = Usage {
        cpu_share: (cpu_seconds(pid)? - cpu_before) / started.elapsed().as_secs_f64(),
        rss_start_mb,
        rss_mb: memory_mb(pid, "VmRSS:")?,
        peak_rss_mb: memory_mb(pid, "VmHWM:")?,
        window_rss_mb: sampler.map_or_else(Vec::new, RssSampler::finish),
    };
    drop(peers);
    wire::services::remove_setup_files(&prefix);
    Ok((measured, usage))
}

/// Reads a process's RSS once per period from a thread of its own, until finished.
struct RssSampler {
    stop: std::sync::mpsc::Sender<()>,
    thread: std::thread::JoinHandle<Vec<f64>>,
}

impl RssSampler {
    fn start(pid: u32, period: std::time::Duration) -> RssSampler {
        let (stop, stopped) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || {
            let mut samples = Vec::new();
            while let Err(std::sync::mpsc::RecvTimeoutError::Timeout) = stopped.recv_timeout(period)
            {
                samples.extend(memory_mb(pid, "VmRSS:").ok());
            }
            samples
        });
        RssSampler { stop, thread }
    }

    fn finish(self) -> Vec<f64> {
        let _ = self.stop.send(());
        self.thread.join().unwrap_or_default()
    }
}

/// One transport of an interleaved run: its answering side, running throughout, and the command
/// of its measuring side, run once per round.
struct Lane {
    name: &'static str,
    client: Vec<String>,
    peers: Vec<Peer>,
    prefix: Option<String>,
    /// Each round's result.
    rounds: Vec<Measured>,
    /// CPU seconds of its first peer (the service) and wall seconds, over its own rounds.
    cpu_s: f64,
    wall_s: f64,
}

impl Lane {
    fn new(
        name: &'static str,
        client: Vec<&str>,
        peers: Vec<Peer>,
        prefix: Option<String>,
    ) -> Lane {
        Lane {
            name,
            client: client.into_iter().map(str::to_owned).collect(),
            peers,
            prefix,
            rounds: Vec::new(),
            cpu_s: 0.0,
            wall_s: 0.0,
        }
    }

    /// Runs one round of `load`, its peers resumed for it and paused again after: a paused
    /// lane's busy-polling answerer takes no CPU from the lane that measures.
    fn round(&mut self, exe: &Path, load: &[String]) -> Result<()> {
        let pid = self.peers.first().map(|p| p.0.id());
        self.peers.iter().for_each(Peer::resume);
        let cpu_before = pid.map(cpu_seconds).transpose()?;
        let started = Instant::now();
        let args: Vec<&str> = self.client.iter().chain(load).map(String::as_str).collect();
        let report = measure(exe, &args);
        self.peers.iter().for_each(Peer::pause);
        let report = report?;
        self.wall_s += started.elapsed().as_secs_f64();
        if let (Some(pid), Some(before)) = (pid, cpu_before) {
            self.cpu_s += cpu_seconds(pid)? - before;
        }
        self.rounds.push(report.total);
        Ok(())
    }

    /// The rounds as one: the median of each quantile over the rounds, the largest maximum, and
    /// the lost frames and deadline misses summed.
    fn combined(&self) -> Measured {
        let median = |f: fn(&Measured) -> f64| {
            let mut v: Vec<f64> = self.rounds.iter().map(f).collect();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        Measured {
            p50_us: median(|m| m.p50_us),
            p99_us: median(|m| m.p99_us),
            p999_us: median(|m| m.p999_us),
            max_us: self.rounds.iter().map(|m| m.max_us).fold(0.0, f64::max),
            lost: self.rounds.iter().map(|m| m.lost).sum(),
            deadline_misses: self.rounds.iter().map(|m| m.deadline_misses).sum(),
        }
    }

    /// A quantile's smallest and largest value over the rounds.
    fn spread(&self, f: fn(&Measured) -> f64) -> [f64; 2] {
        self.rounds
            .iter()
            .map(f)
            .fold([f64::INFINITY, f64::NEG_INFINITY], |[lo, hi], v| {
                [lo.min(v), hi.max(v)]
            })
    }

    /// Stops its peers and removes its setup's files.
    fn finish(self) {
        drop(self.peers);
        if let Some(prefix) = self.prefix {
            wire::services::remove_setup_files(&prefix);
        }
    }
}

/// Starts the answering side of every transport: the service, UDP's echo blocking and spinning,
/// raw iceoryx2's answerer, and the floor's (both sides busy-polling raw iceoryx2).
fn lanes(exe: &Path, args: &Args, rate: f64, placement: Option<Placement>) -> Result<Vec<Lane>> {
    let cpus = Placement::flag(placement, false);
    let cpus: Vec<&str> = cpus.iter().map(String::as_str).collect();
    let (peers, prefix) = start_service(exe, args, placement)?;
    let client = vec!["bench-peer", "publisher", "--prefix", &prefix];
    let mut lanes = vec![Lane::new("shm", client, peers, Some(prefix.clone()))];
    for (name, spin) in [("udp", false), ("udp_spin", true)] {
        let spin_flag = if spin { vec!["--spin"] } else { Vec::new() };
        let mut echo = vec!["bench-peer", "udp-echo"];
        echo.extend(cpus.iter().chain(&spin_flag));
        let mut echo = spawn(exe, &echo, true)?;
        let ready = wait_for(echo.0.stdout.take().expect("piped"), "ready")?;
        let address = ready.trim_start_matches("ready ").trim().to_owned();
        let mut client = vec!["bench-peer", "udp-client", "--server", &address];
        client.extend(&spin_flag);
        lanes.push(Lane::new(name, client, vec![echo], None));
    }
    let wait = ["--wait", args.wait.name()];
    lanes.push(iceoryx2_lane(
        exe,
        "iceoryx2_raw",
        'r',
        ("pong", &wait),
        "publisher",
        &cpus,
    )?);
    lanes.push(iceoryx2_lane(
        exe,
        "floor",
        'f',
        ("floor-pong", &[]),
        "floor-ping",
        &cpus,
    )?);
    if rate > 0.0 {
        // how late a timer wakes a thread that sleeps between frames, on the SITL side's CPU
        lanes.push(Lane::new(
            "wakeup",
            vec!["bench-peer", "wakeup"],
            Vec::new(),
            None,
        ));
    }
    Ok(lanes)
}

/// A raw iceoryx2 lane on a setup of its own (prefix tagged `tag`): `bench-peer ANSWER --prefix P
/// FLAGS`, ready, answers; `bench-peer CLIENT --prefix P` measures.
fn iceoryx2_lane(
    exe: &Path,
    name: &'static str,
    tag: char,
    (answer, flags): (&str, &[&str]),
    client: &str,
    cpus: &[&str],
) -> Result<Lane> {
    let prefix = format!("bench{}{tag}_", std::process::id());
    let mut command = vec!["bench-peer", answer, "--prefix", &prefix];
    command.extend(flags.iter().chain(cpus));
    let mut answerer = spawn(exe, &command, true)?;
    wait_for(answerer.0.stdout.take().expect("piped"), "ready")?;
    let client = vec!["bench-peer", client, "--prefix", &prefix];
    Ok(Lane::new(
        name,
        client,
        vec![answerer],
        Some(prefix.clone()),
    ))
}

/// Runs `bench`.
pub fn run(args: &Args) -> Result<()> {
    let rate = args.rate_hz()?;
    let placement = args.placement()?;
    let exe: PathBuf = std::env::current_exe().context("cannot find the sitl-observer binary")?;
    if let Some(duration) = args.soak()? {
        return soak(&exe, args, placement, rate, duration);
    }
    if args.rounds == 0 || args.rounds > args.frames {
        bail!(
            "--rounds {} must be between 1 and --frames ({})",
            args.rounds,
            args.frames
        );
    }
    // what the SITL side of every transport is given, per round
    let per_round = args.frames / args.rounds;
    let mut load = vec![
        "--frames".to_owned(),
        per_round.to_string(),
        "--rate".to_owned(),
        rate.to_string(),
    ];
    load.extend(Placement::flag(placement, true));
    let mut lanes = lanes(&exe, args, rate, placement)?;
    for lane in &lanes {
        lane.peers.iter().for_each(Peer::pause);
    }
    let rss_start_mb = memory_mb(lanes[0].peers[0].0.id(), "VmRSS:")?;
    // A B C D E, A B C D E, ...: what else happens on the machine falls on every transport alike
    for _ in 0..args.rounds {
        for lane in &mut lanes {
            lane.round(&exe, &load)?;
        }
    }
    let service = &lanes[0];
    let pid = service.peers[0].0.id();
    let usage = Usage {
        cpu_share: service.cpu_s / service.wall_s,
        rss_start_mb,
        rss_mb: memory_mb(pid, "VmRSS:")?,
        peak_rss_mb: memory_mb(pid, "VmHWM:")?,
        window_rss_mb: Vec::new(),
    };
    let frames = per_round * args.rounds;
    let output = if args.json {
        let transports: serde_json::Map<String, serde_json::Value> = lanes
            .iter()
            .map(|lane| {
                let mut v = serde_json::to_value(lane.combined()).expect("plain numbers");
                v["p50_us_spread"] = json!(lane.spread(|m| m.p50_us));
                v["p99_us_spread"] = json!(lane.spread(|m| m.p99_us));
                v["p999_us_spread"] = json!(lane.spread(|m| m.p999_us));
                v["rounds"] = json!(lane.rounds);
                (lane.name.to_owned(), v)
            })
            .collect();
        let mut v = summary_json(args, frames, placement, rate, transports, &usage);
        v["rounds"] = json!(args.rounds);
        format!("{v}\n")
    } else {
        table(args, frames, placement, &lanes, &usage)
    };
    lanes.into_iter().for_each(Lane::finish);
    print!("{output}");
    Ok(())
}

/// The JSON line's fields that every run has (`frames`: those timed per transport).
fn summary_json(
    args: &Args,
    frames: u64,
    placement: Option<Placement>,
    rate: f64,
    transports: serde_json::Map<String, serde_json::Value>,
    usage: &Usage,
) -> serde_json::Value {
    let rate_hz = if rate > 0.0 {
        json!(rate)
    } else {
        json!("max")
    };
    json!({
        "rate_hz": rate_hz,
        "frames": frames,
        "subscribers": args.subscribers,
        "wait": args.wait.name(),
        "cpus": placement.map(|p| json!({"sitl": p.sitl, "service": p.service})),
        "transports": transports,
        "service": {
            "cpu_share": usage.cpu_share,
            "rss_mb": usage.rss_mb,
            "peak_rss_mb": usage.peak_rss_mb,
            "rss_start_mb": usage.rss_start_mb,
        },
    })
}

/// `bench --duration`: the service alone at the rate for that long, per window.
fn soak(
    exe: &Path,
    args: &Args,
    placement: Option<Placement>,
    rate: f64,
    duration: std::time::Duration,
) -> Result<()> {
    if rate == 0.0 {
        bail!("--duration needs a rate in frames per second, not `max`");
    }
    if !(args.window.is_finite() && args.window > 0.0) {
        bail!(
            "--window {} must be a positive number of seconds",
            args.window
        );
    }
    let frames = (duration.as_secs_f64() * rate).round().max(1.0) as u64;
    let window = (args.window * rate).round().max(1.0) as u64;
    let mut load = vec![
        "--frames".to_owned(),
        frames.to_string(),
        "--rate".to_owned(),
        rate.to_string(),
        "--window".to_owned(),
        window.to_string(),
    ];
    load.extend(Placement::flag(placement, true));
    let every = std::time::Duration::from_secs_f64(args.window);
    let (shm, usage) = through_service(exe, args, placement, &load, Some(every))?;
    let rows: Vec<(f64, &Measured, Option<f64>)> = shm
        .windows
        .iter()
        .enumerate()
        .map(|(i, m)| {
            (
                i as f64 * args.window,
                m,
                usage.window_rss_mb.get(i).copied(),
            )
        })
        .collect();
    if args.json {
        let mut out = summary_json(
            args,
            frames,
            placement,
            rate,
            [("shm".to_owned(), serde_json::to_value(shm.total)?)]
                .into_iter()
                .collect(),
            &usage,
        );
        out["duration_s"] = json!(duration.as_secs_f64());
        out["windows"] = rows
            .iter()
            .map(|(start_s, m, rss)| {
                let mut w = serde_json::to_value(m).expect("plain numbers");
                w["start_s"] = json!(start_s);
                w["rss_mb"] = json!(rss);
                w
            })
            .collect();
        println!("{out}");
        return Ok(());
    }
    let mut s = String::new();
    let _ = writeln!(
        s,
        "soak: {frames} frames at {rate} Hz ({:.0} s), {} extra subscriber(s), {} wait, {}:",
        duration.as_secs_f64(),
        args.subscribers,
        args.wait.name(),
        placed(placement)
    );
    let _ = writeln!(
        s,
        "  {:<14} {:>9} {:>9} {:>9} {:>10} {:>6} {:>16} {:>15}",
        "from s",
        "p50 us",
        "p99 us",
        "p99.9 us",
        "max us",
        "lost",
        "deadline misses",
        "service RSS MB"
    );
    let total = ("all".to_owned(), &shm.total, Some(usage.rss_mb));
    for (from, m, rss) in rows
        .iter()
        .map(|(start_s, m, rss)| (format!("{start_s:.0}"), *m, *rss))
        .chain(std::iter::once(total))
    {
        let rss = rss.map_or("-".to_owned(), |r| format!("{r:.1}"));
        let _ = writeln!(
            s,
            "  {:<14} {:>9.1} {:>9.1} {:>9.1} {:>10.1} {:>6} {:>16} {:>15}",
            from, m.p50_us, m.p99_us, m.p999_us, m.max_us, m.lost, m.deadline_misses, rss
        );
    }
    let _ = writeln!(
        s,
        "service: {:.1} % of a core, RSS {:.1} MB at the start, {:.1} MB at the end (peak {:.1} MB)",
        usage.cpu_share * 100.0,
        usage.rss_start_mb,
        usage.rss_mb,
        usage.peak_rss_mb
    );
    print!("{s}");
    Ok(())
}

/// Where the two sides ran, in words.
fn placed(placement: Option<Placement>) -> String {
    placement.map_or("placed by the kernel".to_owned(), |p| {
        format!(
            "SITL side on CPU {}, service side on CPU {}",
            p.sitl, p.service
        )
    })
}

fn table(
    args: &Args,
    frames: u64,
    placement: Option<Placement>,
    lanes: &[Lane],
    usage: &Usage,
) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "round trip of {frames} frames at {} Hz in {} interleaved rounds, {} extra subscriber(s), {} wait, {}:",
        args.rate,
        args.rounds,
        args.subscribers,
        args.wait.name(),
        placed(placement)
    );
    let _ = writeln!(
        s,
        "  {:<13} {:>19} {:>19} {:>19} {:>10} {:>6} {:>16}",
        "transport", "p50 us", "p99 us", "p99.9 us", "max us", "lost", "deadline misses"
    );
    let _ = writeln!(
        s,
        "  {:<13} {:>19} {:>19} {:>19}",
        "", "median [spread]", "median [spread]", "median [spread]"
    );
    let cell = |m: f64, [lo, hi]: [f64; 2]| format!("{m:.1} [{lo:.1}-{hi:.1}]");
    for lane in lanes {
        let m = lane.combined();
        let _ = writeln!(
            s,
            "  {:<13} {:>19} {:>19} {:>19} {:>10.1} {:>6} {:>16}",
            lane.name,
            cell(m.p50_us, lane.spread(|m| m.p50_us)),
            cell(m.p99_us, lane.spread(|m| m.p99_us)),
            cell(m.p999_us, lane.spread(|m| m.p999_us)),
            m.max_us,
            m.lost,
            m.deadline_misses
        );
    }
    let p50 = |name: &str| {
        lanes
            .iter()
            .find(|l| l.name == name)
            .map_or(f64::NAN, |l| l.combined().p50_us)
    };
    let shm = p50("shm");
    let _ = writeln!(
        s,
        "p50 ratios: UDP blocking / shm {:.2}x, UDP spinning / shm {:.2}x, shm / raw iceoryx2 {:.2}x, shm / floor {:.2}x",
        p50("udp") / shm,
        p50("udp_spin") / shm,
        shm / p50("iceoryx2_raw"),
        shm / p50("floor")
    );
    let _ = writeln!(
        s,
        "service: {:.1} % of a core over its rounds, RSS {:.1} MB (peak {:.1} MB)",
        usage.cpu_share * 100.0,
        usage.rss_mb,
        usage.peak_rss_mb
    );
    s
}
