//! The transports as lanes of an interleaved run: each lane's answering processes (the
//! service and its subscribers, UDP's echo, raw iceoryx2's answerer, the floor's), kept running
//! but paused outside the lane's own rounds, and the measuring process it runs once per round.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use peers::{Peer, PeerError};

use crate::load::{Measured, Report};
use crate::usage::{RssSampler, Usage, cpu_seconds, memory_mb};
use crate::{BenchError, Options, Placement, Rate};

/// Runs a measuring peer to its end and reads its JSON line.
fn measure(exe: &Path, args: &[&str]) -> Result<Report, BenchError> {
    let child = start_measuring(exe, args)?;
    finish_measuring(args, child)
}

/// Starts a measuring peer, its output piped.
pub(crate) fn start_measuring(exe: &Path, args: &[&str]) -> Result<Child, BenchError> {
    Command::new(exe)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|source| {
            PeerError::Start {
                command: format!("sitl-observer {}", args.join(" ")),
                source,
            }
            .into()
        })
}

/// Waits for the measuring peer started with `args` to end, and reads its JSON line.
pub(crate) fn finish_measuring(args: &[&str], child: Child) -> Result<Report, BenchError> {
    let command = args.join(" ");
    let out = child
        .wait_with_output()
        .map_err(|source| PeerError::Start {
            command: format!("sitl-observer {command}"),
            source,
        })?;
    if !out.status.success() {
        return Err(BenchError::PeerFailed {
            command,
            stderr: String::from_utf8_lossy(&out.stderr).trim().to_owned(),
        });
    }
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    serde_json::from_str(text.trim()).map_err(|source| BenchError::Answer {
        command,
        text,
        source,
    })
}

/// Starts `sitl-observer ARGS` with its standard error piped, and its standard output piped
/// when `stdout`.
pub(crate) fn spawn(exe: &Path, args: &[&str], stdout: bool) -> Result<Peer, BenchError> {
    let mut command = Command::new(exe);
    command
        .args(args)
        .stdout(if stdout {
            Stdio::piped()
        } else {
            Stdio::null()
        })
        .stderr(Stdio::piped());
    Ok(Peer::start(&mut command)?)
}

/// The service's side: `serve` of `--instances` on a setup of its own with `--subscribers`
/// `watch` processes of them all beside it, ready; returns them and the setup's prefix.
pub(crate) fn start_service(
    exe: &Path,
    options: &Options,
    placement: Option<Placement>,
) -> Result<(Vec<Peer>, String), BenchError> {
    let prefix = format!("bench{}s_", std::process::id());
    let cpus = Placement::flag(placement, false);
    let instances = format!("0-{}", options.instances.max(1) - 1);
    let mut serve = vec![
        "serve",
        "--iceoryx-prefix",
        &prefix,
        "--instances",
        &instances,
        "--wait",
        options.wait.name(),
        "--summary-every",
        "0",
    ];
    serve.extend(cpus.iter().map(String::as_str));
    let record = options
        .record
        .as_ref()
        .map(|dir| dir.to_string_lossy().into_owned());
    if let Some(dir) = &record {
        serve.extend(["--record", dir]);
    }
    let mut service = spawn(exe, &serve, false)?;
    service.wait_for_log("waiting for frames")?;
    let mut peers = vec![service];
    for _ in 0..options.subscribers {
        let mut w = spawn(
            exe,
            &[
                "watch",
                "--iceoryx-prefix",
                &prefix,
                "--instances",
                &instances,
                "--every",
                "1",
            ],
            true,
        )?;
        w.wait_for_output("time_s")?;
        peers.push(w);
    }
    Ok((peers, prefix))
}

/// A soak through the service: one measuring run, with the service's resource use, its RSS also
/// read every `rss_every` (the soak's windows).
pub fn through_service(
    exe: &Path,
    options: &Options,
    placement: Option<Placement>,
    load: &[String],
    rss_every: Duration,
) -> Result<(Report, Usage), BenchError> {
    let (peers, prefix) = start_service(exe, options, placement)?;
    let pid = peers[0].id();
    let (cpu_before, started) = (cpu_seconds(pid)?, Instant::now());
    let rss_start_mb = memory_mb(pid, "VmRSS:")?;
    let sampler = RssSampler::start(pid, rss_every);
    let mut publisher = vec!["bench-peer", "publisher", "--prefix", &prefix];
    publisher.extend(load.iter().map(String::as_str));
    let measured = measure(exe, &publisher)?;
    let usage = Usage {
        cpu_share: (cpu_seconds(pid)? - cpu_before) / started.elapsed().as_secs_f64(),
        rss_start_mb,
        rss_mb: memory_mb(pid, "VmRSS:")?,
        peak_rss_mb: memory_mb(pid, "VmHWM:")?,
        window_rss_mb: sampler.finish(),
    };
    drop(peers);
    wire::services::remove_setup_files(&prefix);
    Ok((measured, usage))
}

/// One transport of an interleaved run: its answering side, running throughout, and the command
/// of its measuring side, run once per round.
pub struct Lane {
    /// The transport's name in the report.
    pub name: &'static str,
    client: Vec<String>,
    peers: Vec<Peer>,
    prefix: Option<String>,
    /// Each round's result.
    pub rounds: Vec<Measured>,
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

    /// The service's process id, in the lane that runs it.
    pub fn service_pid(&self) -> Option<u32> {
        self.peers.first().map(Peer::id)
    }

    /// The share of a core its first peer (the service) took over the lane's own rounds.
    pub fn cpu_share(&self) -> f64 {
        self.cpu_s / self.wall_s
    }

    /// Pauses its answering side.
    pub fn pause(&self) {
        self.peers.iter().for_each(Peer::pause);
    }

    /// Runs one round of `load`, its peers resumed for it and paused again after: a paused
    /// lane's busy-polling answerer takes no CPU from the lane that measures.
    pub fn round(&mut self, exe: &Path, load: &[String]) -> Result<(), BenchError> {
        let pid = self.service_pid();
        self.peers.iter().for_each(Peer::resume);
        let cpu_before = pid.map(cpu_seconds).transpose()?;
        let started = Instant::now();
        let args: Vec<&str> = self.client.iter().chain(load).map(String::as_str).collect();
        let report = measure(exe, &args);
        self.pause();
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
    pub fn combined(&self) -> Measured {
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
    pub fn spread(&self, f: fn(&Measured) -> f64) -> [f64; 2] {
        self.rounds
            .iter()
            .map(f)
            .fold([f64::INFINITY, f64::NEG_INFINITY], |[lo, hi], v| {
                [lo.min(v), hi.max(v)]
            })
    }

    /// Stops its peers and removes its setup's files.
    pub fn finish(self) {
        drop(self.peers);
        if let Some(prefix) = self.prefix {
            wire::services::remove_setup_files(&prefix);
        }
    }
}

/// Starts the answering side of every transport: the service, UDP's echo blocking and spinning,
/// raw iceoryx2's answerer, and the floor's (both sides busy-polling raw iceoryx2).
pub fn lanes(
    exe: &Path,
    options: &Options,
    placement: Option<Placement>,
) -> Result<Vec<Lane>, BenchError> {
    let cpus = Placement::flag(placement, false);
    let cpus: Vec<&str> = cpus.iter().map(String::as_str).collect();
    let (peers, prefix) = start_service(exe, options, placement)?;
    let client = vec!["bench-peer", "publisher", "--prefix", &prefix];
    let mut lanes = vec![Lane::new("shm", client, peers, Some(prefix.clone()))];
    for (name, spin) in [("udp", false), ("udp_spin", true)] {
        let spin_flag = if spin { vec!["--spin"] } else { Vec::new() };
        let mut echo = vec!["bench-peer", "udp-echo"];
        echo.extend(cpus.iter().chain(&spin_flag));
        let mut echo = spawn(exe, &echo, true)?;
        let ready = echo.wait_for_output("ready")?;
        let address = ready.trim_start_matches("ready ").trim().to_owned();
        let mut client = vec!["bench-peer", "udp-client", "--server", &address];
        client.extend(&spin_flag);
        lanes.push(Lane::new(name, client, vec![echo], None));
    }
    let wait = ["--wait", options.wait.name()];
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
    if options.rate != Rate::Max {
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
) -> Result<Lane, BenchError> {
    let prefix = format!("bench{}{tag}_", std::process::id());
    let mut command = vec!["bench-peer", answer, "--prefix", &prefix];
    command.extend(flags.iter().chain(cpus));
    let mut answerer = spawn(exe, &command, true)?;
    answerer.wait_for_output("ready")?;
    let client = vec!["bench-peer", client, "--prefix", &prefix];
    Ok(Lane::new(
        name,
        client,
        vec![answerer],
        Some(prefix.clone()),
    ))
}
