//! `sitl-observer demo`: the whole system on one machine. It starts the observer service and a
//! `watch` subscriber as separate processes, flies the built-in quadrotor's mission with a fault
//! through the shim's C API in lockstep (each frame waits for its residual), and ends with a
//! summary.

use std::fmt::Write as _;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use observer::state::Channel;
use service::measurement::{AltitudeSource, Source, Sources};
use service::pipeline::Pipeline;
use service::settings::Settings;
use service::shim_link::{LOCKSTEP_SPIN_US, ShimLink};
use service::timing::Timing;
use simulator::controller::{Mission, Phase};
use simulator::scenario::{Fault, FaultKind, Scenario};
use simulator::simulation::{SimSettings, Simulation};
use wire::{Residual, Status};

use super::{Peer, Shm};

/// Arguments of `demo`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The fault: none, gps-glitch, accel-bias, gyro-noise, baro-drift (each from 60 s to 90 s),
    /// or a scenario file (TOML).
    #[arg(long, default_value = "gps-glitch")]
    scenario: String,
    /// A fault given here instead of a scenario: its kind (with --value, --start, --ramp, --end).
    #[arg(long, value_enum, value_name = "KIND")]
    fault: Option<FaultArg>,
    /// The fault's size per axis, in its kind's units (m, m/s^2, deg/s, m/s).
    #[arg(long, value_name = "X,Y,Z", value_delimiter = ',', num_args = 1..=3, requires = "fault")]
    value: Vec<f64>,
    /// When the fault starts, s of simulated time.
    #[arg(long, value_name = "S", default_value_t = 60.0, requires = "fault")]
    start: f64,
    /// Seconds the fault takes to reach its full size.
    #[arg(long, value_name = "S", default_value_t = 0.0, requires = "fault")]
    ramp: f64,
    /// When the fault ends, s (default: never).
    #[arg(long, value_name = "S", requires = "fault")]
    end: Option<f64>,
    /// Fly at the speed of real time instead of as fast as the service answers.
    #[arg(long)]
    realtime: bool,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Seconds between two lines of the watch subscriber.
    #[arg(long, value_name = "SECONDS", default_value_t = 2.0)]
    watch_every: f64,
    /// Record the run (as `serve --record`) into DIR.
    #[arg(long, value_name = "DIR")]
    record: Option<PathBuf>,
    #[command(flatten)]
    shm: Shm,
}

/// Residual statistics of one time window, per state.
#[derive(Debug, Clone, Copy, Default)]
struct Window {
    frames: u64,
    sum_sq: [f64; 12],
    worst: [f64; 12],
}

impl Window {
    fn add(&mut self, r: &Residual) {
        self.frames += 1;
        for i in 0..12 {
            if r.r[i].is_finite() {
                self.sum_sq[i] += r.r[i] * r.r[i];
                self.worst[i] = self.worst[i].max(r.r[i].abs());
            }
        }
    }

    fn rms(&self, i: usize) -> f64 {
        (self.sum_sq[i] / self.frames.max(1) as f64).sqrt()
    }
}

/// The fault kinds, as flags name them.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum FaultArg {
    GpsGlitch,
    AccelBias,
    GyroNoise,
    BaroDrift,
}

impl Args {
    /// The scenario the flags describe.
    fn scenario(&self) -> Result<Scenario> {
        let Some(kind) = self.fault else {
            return scenario(&self.scenario);
        };
        let mut value = [0.0; 3];
        value[..self.value.len()].copy_from_slice(&self.value);
        let kind = match kind {
            FaultArg::GpsGlitch => FaultKind::GpsGlitch,
            FaultArg::AccelBias => FaultKind::AccelBias,
            FaultArg::GyroNoise => FaultKind::GyroNoise,
            FaultArg::BaroDrift => FaultKind::BaroDrift,
        };
        let scenario = Scenario {
            fault: vec![Fault {
                kind,
                value,
                start_s: self.start,
                ramp_s: self.ramp,
                end_s: self.end,
            }],
        };
        scenario.validate().context("invalid fault")?;
        Ok(scenario)
    }
}

fn scenario(name: &str) -> Result<Scenario> {
    match Scenario::builtin(name) {
        Ok(s) => Ok(s),
        Err(_) if std::path::Path::new(name).exists() => {
            let text = std::fs::read_to_string(name)
                .with_context(|| format!("cannot read scenario {name}"))?;
            Scenario::from_toml_str(&text).with_context(|| format!("invalid scenario {name}"))
        }
        Err(e) => Err(anyhow!(e)),
    }
}

/// The settings the demo's service runs with: the defaults, measuring position and velocity
/// from the GPS and the altitude from the barometer, as the autopilot sees them.
fn service_settings() -> Settings {
    let mut settings = Settings {
        measurement: Sources {
            position: Source::Gps,
            velocity: Source::Gps,
            altitude: AltitudeSource::Baro,
        },
        ..Settings::default()
    };
    settings.service.summary_interval_s = 0.0;
    settings
}

/// Starts `serve` and waits until it listens.
fn start_service(
    exe: &PathBuf,
    prefix: &str,
    config: &PathBuf,
    record: Option<&PathBuf>,
) -> Result<Peer> {
    let mut command = Command::new(exe);
    command
        .args(["serve", "--iceoryx-prefix", prefix, "--config"])
        .arg(config)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if let Some(dir) = record {
        command.arg("--record").arg(dir);
    }
    let mut child = Peer(
        command
            .spawn()
            .context("cannot start the observer service")?,
    );
    let stderr = child.0.stderr.take().expect("piped");
    let mut lines = BufReader::new(stderr).lines();
    loop {
        match lines.next() {
            Some(Ok(line)) if line.contains("waiting for frames") => break,
            Some(Ok(_)) => continue,
            _ => bail!("the observer service stopped before it was ready"),
        }
    }
    std::thread::spawn(move || lines.for_each(drop));
    Ok(child)
}

/// Runs `demo`.
pub fn run(args: &Args) -> Result<()> {
    let scenario = args.scenario()?;
    let name = match args.fault {
        Some(_) => "the fault given",
        None => args.scenario.as_str(),
    };
    let exe = std::env::current_exe().context("cannot find the sitl-observer binary")?;
    // a setup of its own, so that a demo never meets another one or a stale service
    let own_prefix = format!("demo{}_", std::process::id());
    let prefix = args
        .shm
        .iceoryx_prefix
        .clone()
        .unwrap_or(own_prefix.clone());
    let work = std::env::temp_dir().join(&own_prefix);
    std::fs::create_dir_all(&work).context("cannot create the demo's work directory")?;
    let config = work.join("service.toml");
    std::fs::write(&config, service_settings().to_toml())
        .context("cannot write the service's settings")?;

    let service = start_service(&exe, &prefix, &config, args.record.as_ref())?;
    let watch = Peer(
        Command::new(&exe)
            .args(["watch", "--iceoryx-prefix", &prefix, "--every"])
            .arg(args.watch_every.to_string())
            .stdout(Stdio::inherit())
            .stderr(Stdio::null())
            .spawn()
            .context("cannot start the watch subscriber")?,
    );
    let mut link =
        ShimLink::open(0, Some(&prefix), true, LOCKSTEP_SPIN_US).context("cannot open the shim")?;
    let stop = super::stop_flag()?;

    let (fault_start, fault_end) = fault_window(&scenario);
    println!(
        "sitl-observer demo: {} ({}), take-off to 100 m, a 60 m square, landing; residual windows: before {:.0}-{:.0} s, during {:.0}-{:.0} s",
        name,
        describe(&scenario),
        fault_start - 30.0,
        fault_start,
        fault_start,
        fault_end
    );
    let settings = SimSettings {
        seed: args.seed,
        ..SimSettings::default()
    };
    let baseline = without_faults(&settings, (fault_start, fault_end))?;
    let mut sim = Simulation::new(&settings, Mission::default(), scenario);
    let (mut before, mut during) = (Window::default(), Window::default());
    let mut round_trip = Timing::default();
    let mut phase = sim.phase();
    let started = Instant::now();
    while !sim.finished() && !stop.load(Ordering::Relaxed) {
        let frame = sim.step();
        let t = sim.time_s();
        if args.realtime {
            let due = started + Duration::from_secs_f64(t);
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
        }
        let sent = Instant::now();
        link.publish(&frame)?;
        let residual = link.wait(frame.frame_count, 1_000_000)?.ok_or_else(|| {
            anyhow!(
                "the observer service stopped answering at frame {}",
                frame.frame_count
            )
        })?;
        round_trip.record_frame(&residual, 0, 0, Some((sent.elapsed().as_nanos() as u64, 0)));
        if residual.status() == Some(Status::Ok) {
            if (fault_start - 30.0..fault_start).contains(&t) {
                before.add(&residual);
            } else if (fault_start..fault_end).contains(&t) {
                during.add(&residual);
            }
        }
        if sim.phase() != phase {
            phase = sim.phase();
            println!("{t:7.1} s  {}", phase_name(phase));
        }
        if t > 600.0 {
            bail!("the mission did not end within 600 s of simulated time");
        }
    }
    let wall = started.elapsed();
    drop(link);
    watch.stop()?;
    let report = service.stop()?;
    let _ = std::fs::remove_dir_all(&work);
    if args.shm.iceoryx_prefix.is_none() {
        wire::services::remove_setup_files(&own_prefix);
    }
    let windows = [&before, &baseline, &during];
    print!("{}", summary(&sim, wall, windows, &round_trip, &report));
    Ok(())
}

/// The same flight without its faults, through the same pipeline in-process: the residual's
/// statistics in the fault's window, as they would have been without the fault (the simulation is
/// deterministic, and the sensor noise does not depend on the faults).
fn without_faults(settings: &SimSettings, window: (f64, f64)) -> Result<Window> {
    let mut sim = Simulation::new(settings, Mission::default(), Scenario::default());
    let mut pipeline = Pipeline::new(&service_settings()).context("cannot design the observer")?;
    let mut stats = Window::default();
    while !sim.finished() && sim.time_s() < window.1 {
        let processed = pipeline.process(&sim.step());
        pipeline.relinearise_if_due();
        if processed.residual.status() == Some(Status::Ok)
            && (window.0..window.1).contains(&sim.time_s())
        {
            stats.add(&processed.residual);
        }
    }
    Ok(stats)
}

fn fault_window(scenario: &Scenario) -> (f64, f64) {
    let start = scenario.first_start().unwrap_or(60.0).max(30.0);
    let end = scenario
        .fault
        .iter()
        .filter_map(|f| f.end_s)
        .reduce(f64::max)
        .unwrap_or(start + 30.0);
    (start, end)
}

fn describe(scenario: &Scenario) -> String {
    if scenario.fault.is_empty() {
        return "no fault".to_owned();
    }
    scenario
        .fault
        .iter()
        .map(|f| format!("{} {:?} from {} s", f.kind.name(), f.value, f.start_s))
        .collect::<Vec<_>>()
        .join(", ")
}

fn phase_name(phase: Phase) -> String {
    match phase {
        Phase::Armed => "armed".into(),
        Phase::Takeoff => "take-off".into(),
        Phase::Waypoint(i) => format!("waypoint {}", i + 1),
        Phase::Land => "landing".into(),
        Phase::Landed => "landed".into(),
    }
}

/// The closing summary; `windows` are before the fault, its window without it, and with it.
fn summary(
    sim: &Simulation,
    wall: Duration,
    windows: [&Window; 3],
    round_trip: &Timing,
    report: &str,
) -> String {
    let [before, baseline, during] = windows;
    let mut s = String::new();
    let flown = sim.time_s();
    let _ = writeln!(
        s,
        "\nflew {flown:.1} s of simulated time in {:.1} s ({:.1}x real time), {} frames at 1200 Hz, {} rejected",
        wall.as_secs_f64(),
        flown / wall.as_secs_f64(),
        round_trip.frames,
        round_trip.rejected
    );
    let _ = writeln!(
        s,
        "\nresidual per state, RMS (max): before the fault | its window without the fault | with it\n(<- where the fault raises the RMS 2x or the max 3x)"
    );
    for (i, c) in Channel::ALL.iter().enumerate() {
        let cell = |w: &Window| format!("{:>9.2e} ({:>8.2e})", w.rms(i), w.worst[i]);
        let flagged =
            during.rms(i) > 2.0 * baseline.rms(i) || during.worst[i] > 3.0 * baseline.worst[i];
        let _ = writeln!(
            s,
            "  {:>6} {:>6}  {} | {} | {}{}",
            c.name(),
            c.unit(),
            cell(before),
            cell(baseline),
            cell(during),
            if flagged { "  <-" } else { "" }
        );
    }
    let q = round_trip.latency();
    let _ = writeln!(
        s,
        "\nround trip (publish -> residual back, lockstep): p50 {:.1} us, p99 {:.1} us, p99.9 {:.1} us, max {:.1} us",
        q.p50 as f64 / 1e3,
        q.p99 as f64 / 1e3,
        q.p999 as f64 / 1e3,
        q.max as f64 / 1e3
    );
    let _ = writeln!(s, "\nthe observer service's report:");
    for line in report.lines() {
        let _ = writeln!(s, "  {line}");
    }
    s
}
