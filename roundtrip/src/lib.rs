//! The round trip a SITL frame makes, through the observer service and through what a user
//! would use instead, measured in one run with the same payload: what `sitl-observer bench` runs.
//!
//! - `shm`: a publisher process calls the shim's C API as SIM_JSON would, the service answers
//!   (K extra `watch` subscribers beside it); publish to residual back in the publisher.
//! - `iceoryx2_raw`: the same publisher against a process that answers each frame at once with
//!   the same wait strategy and no observer: what the transport costs alone.
//! - `udp`: a frame-sized datagram and a residual-sized answer over loopback, both sides blocking
//!   in recv, as SIM_JSON receives; `udp_spin`: both sides polling non-blocking sockets.
//! - `floor`: raw iceoryx2 with both sides busy-polling, no notification and no yield.
//! - `wakeup` (at a fixed rate): how late a thread that sleeps on a timer to each frame wakes.
//!
//! Each transport's two sides are processes of the `sitl-observer` binary ([`roles`], run as
//! `sitl-observer bench-peer ROLE`), placed on two CPUs ([`Placement`]). The transports take turns
//! in interleaved rounds ([`lanes`]), a lane's answering processes paused outside its own rounds;
//! [`report`] sums the rounds up, [`usage`] reads the service's CPU and memory from `/proc`.
//! With a soak ([`Soak`]), only `shm` runs, for that long, summed up per window. With several
//! instances ([`instances`]), only `shm` runs, one publisher per instance at once.

pub mod instances;
pub mod lanes;
pub mod load;
pub mod report;
pub mod roles;
pub mod usage;

use std::path::{Path, PathBuf};
use std::time::Duration;

use service::wait::WaitStrategy;

use crate::lanes::{Lane, lanes, through_service};
use crate::report::{soak_report, summary};
use crate::usage::Usage;

/// Why a benchmark could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// An option is out of range (the message names it).
    #[error("{0}")]
    Invalid(String),
    /// A peer process could not be started, waited for or stopped.
    #[error(transparent)]
    Peer(#[from] peers::PeerError),
    /// A measuring peer failed.
    #[error("sitl-observer {command} failed: {stderr}")]
    PeerFailed {
        /// Its arguments.
        command: String,
        /// What it said.
        stderr: String,
    },
    /// A measuring peer's answer is not its JSON line.
    #[error("unexpected answer {text:?} from sitl-observer {command}")]
    Answer {
        /// Its arguments.
        command: String,
        /// What it printed.
        text: String,
        /// Why it does not parse.
        source: serde_json::Error,
    },
    /// A process's entry in `/proc` cannot be read.
    #[error("cannot read /proc/{pid}/{file}: {reason}")]
    Proc {
        /// The process.
        pid: u32,
        /// `stat` or `status`.
        file: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// An answer came for another frame than the one sent: (instance, frame count) of each.
    #[error("frame {} of instance {} was answered by the residual of frame {} of instance {}", sent.1, sent.0, answered.1, answered.0)]
    Mismatch {
        /// The frame sent.
        sent: (u32, u32),
        /// What the answer said it answers.
        answered: (u32, u32),
    },
    /// The shim refused.
    #[error(transparent)]
    Shim(#[from] sitl_shim::link::ShimError),
    /// The transport refused.
    #[error(transparent)]
    Transport(#[from] wire::TransportError),
    /// The CPUs asked for cannot be had.
    #[error(transparent)]
    Cpu(#[from] service::sched::CpuError),
    /// A socket or the machine failed.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// A raw iceoryx2 port failed.
    #[error("{0}")]
    Ports(String),
    /// Nobody answers the frames.
    #[error("nobody subscribed to the frames within 10 s")]
    NoSubscriber,
}

/// Frames per second, or as fast as each frame is answered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rate {
    /// This many frames a second.
    Hz(f64),
    /// Each frame as soon as the last was answered.
    Max,
}

impl Rate {
    /// The rate as the peers take it (0: as fast as possible).
    pub fn hz(self) -> f64 {
        match self {
            Rate::Hz(hz) => hz,
            Rate::Max => 0.0,
        }
    }
}

/// Where the two sides of each round trip run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Placement {
    /// The SITL side's CPU.
    pub sitl: usize,
    /// The service side's CPU.
    pub service: usize,
}

/// How to place the two sides.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cpus {
    /// The first and the last CPU this process may use, when there are two or more.
    Auto,
    /// Wherever the kernel puts them.
    None,
    /// These two.
    Pair(usize, usize),
}

impl Cpus {
    /// The placement this asks for, checked against the CPUs this process may use.
    pub fn placement(self) -> Result<Option<Placement>, BenchError> {
        let allowed = service::sched::allowed()?;
        match self {
            Cpus::None => Ok(None),
            Cpus::Auto => Ok(match allowed.as_slice() {
                [first, .., last] => Some(Placement {
                    sitl: *first,
                    service: *last,
                }),
                _ => None,
            }),
            Cpus::Pair(sitl, service) => {
                for cpu in [sitl, service] {
                    if !allowed.contains(&cpu) {
                        return Err(BenchError::Invalid(format!(
                            "--cpus {sitl},{service}: CPU {cpu} is not available (this process may use {})",
                            service::sched::list(&allowed)
                        )));
                    }
                }
                Ok(Some(Placement { sitl, service }))
            }
        }
    }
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

/// A soak: `shm` alone for `duration`, summed up per `window`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Soak {
    /// How long.
    pub duration: Duration,
    /// Each row's length, s.
    pub window: f64,
}

/// What to measure.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Frames to time per transport (after 200 untimed ones per round).
    pub frames: u64,
    /// Rounds the transports take turns in.
    pub rounds: u64,
    /// The rate.
    pub rate: Rate,
    /// Extra residual subscribers (`watch` processes) beside the publisher.
    pub subscribers: u32,
    /// The service's wait strategy (and the raw iceoryx2 answerer's).
    pub wait: WaitStrategy,
    /// Where the two sides run.
    pub cpus: Cpus,
    /// A soak instead of the interleaved comparison.
    pub soak: Option<Soak>,
    /// One JSON object instead of the tables.
    pub json: bool,
    /// A directory the service records into (`serve --record`), if any.
    pub record: Option<PathBuf>,
    /// SITL instances served at once (1: today's single vehicle).
    pub instances: u32,
}

/// Runs the benchmark with `exe` (the `sitl-observer` binary) as every peer, and returns what to
/// print: the tables, or one JSON line.
pub fn run(exe: &Path, options: &Options) -> Result<String, BenchError> {
    let placement = options.cpus.placement()?;
    let exe: PathBuf = exe.to_owned();
    if !(1..=64).contains(&options.instances) {
        return Err(BenchError::Invalid(format!(
            "--instances {} must be between 1 and 64",
            options.instances
        )));
    }
    if options.instances > 1 {
        if options.soak.is_some() || options.json {
            return Err(BenchError::Invalid(
                "--instances takes neither --duration nor --json".to_owned(),
            ));
        }
        return instances::run_instances(&exe, options, placement);
    }
    if let Some(soak) = options.soak {
        return run_soak(&exe, options, placement, soak);
    }
    if options.rounds == 0 || options.rounds > options.frames {
        return Err(BenchError::Invalid(format!(
            "--rounds {} must be between 1 and --frames ({})",
            options.rounds, options.frames
        )));
    }
    let rate = options.rate.hz();
    // what the SITL side of every transport is given, per round
    let per_round = options.frames / options.rounds;
    let mut load = vec![
        "--frames".to_owned(),
        per_round.to_string(),
        "--rate".to_owned(),
        rate.to_string(),
    ];
    load.extend(Placement::flag(placement, true));
    let mut lanes = lanes(&exe, options, placement)?;
    lanes.iter().for_each(Lane::pause);
    let service_pid = lanes[0]
        .service_pid()
        .expect("the shm lane runs the service");
    let rss_start_mb = usage::memory_mb(service_pid, "VmRSS:")?;
    // A B C D E, A B C D E, ...: what else happens on the machine falls on every transport alike
    for _ in 0..options.rounds {
        for lane in &mut lanes {
            lane.round(&exe, &load)?;
        }
    }
    let usage = Usage {
        cpu_share: lanes[0].cpu_share(),
        rss_start_mb,
        rss_mb: usage::memory_mb(service_pid, "VmRSS:")?,
        peak_rss_mb: usage::memory_mb(service_pid, "VmHWM:")?,
        window_rss_mb: Vec::new(),
    };
    let output = summary(
        options,
        per_round * options.rounds,
        placement,
        &lanes,
        &usage,
    );
    lanes.into_iter().for_each(Lane::finish);
    Ok(output)
}

/// A soak: the service alone at the rate for that long, per window.
fn run_soak(
    exe: &Path,
    options: &Options,
    placement: Option<Placement>,
    soak: Soak,
) -> Result<String, BenchError> {
    let Rate::Hz(rate) = options.rate else {
        return Err(BenchError::Invalid(
            "--duration needs a rate in frames per second, not `max`".to_owned(),
        ));
    };
    if !(soak.window.is_finite() && soak.window > 0.0) {
        return Err(BenchError::Invalid(format!(
            "--window {} must be a positive number of seconds",
            soak.window
        )));
    }
    let frames = (soak.duration.as_secs_f64() * rate).round().max(1.0) as u64;
    let window = (soak.window * rate).round().max(1.0) as u64;
    let mut load = vec![
        "--frames".to_owned(),
        frames.to_string(),
        "--rate".to_owned(),
        rate.to_string(),
        "--window".to_owned(),
        window.to_string(),
    ];
    load.extend(Placement::flag(placement, true));
    let every = Duration::from_secs_f64(soak.window);
    let (shm, usage) = through_service(exe, options, placement, &load, every)?;
    Ok(soak_report(options, soak, frames, placement, &shm, &usage))
}
