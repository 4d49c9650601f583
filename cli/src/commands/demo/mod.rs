//! `sitl-observer demo`: the whole system on one machine. It starts the observer service and a
//! `watch` subscriber as separate processes, flies the built-in quadrotor's mission with a fault
//! through the shim's C API in lockstep (each frame waits for its residual), and ends with a
//! summary; with `--vehicles N`, a swarm of them ([`swarm`]).

mod swarm;

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use campaign::flight::{ResidualWindow, Vehicle, fault_window, residuals_in_window};
use campaign::verdict::{AlarmLog, verdict};
use observer::output::Output;
use peers::Peer;
use recording::RunDir;
use service::settings::Settings;
use service::timing::Timing;
use simulator::mission::{Mission, Phase, Plan};
use simulator::scenario::{Fault, FaultKind, Scenario};
use simulator::simulation::{SimSettings, Simulation};
use simulator::wind::WindSpec;
use sitl_shim::link::{LOCKSTEP_SPIN_US, ShimLink};
use wire::{Frame, Residual, Status};

use super::Shm;

/// Arguments of `demo`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The fault: none, gps-glitch, accel-bias, gyro-noise, baro-drift, motor (each from 60 s to
    /// 90 s), or a scenario file (TOML).
    #[arg(long, default_value = "gps-glitch")]
    scenario: String,
    /// A fault given here instead of a scenario: its kind (with --value, --start, --ramp, --end).
    #[arg(long, value_enum, value_name = "KIND")]
    fault: Option<FaultArg>,
    /// The fault's size per axis, in its kind's units (m, m/s^2, deg/s, m/s; for motor the share
    /// of thrust left and the motor mask, SIM_ENGINE_MUL and SIM_ENGINE_FAIL).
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
    /// The mission: square (the report's take-off to 100 m and 60 m square), hover, fast, turns,
    /// climb, random (drawn from --seed), or a mission file (TOML).
    #[arg(long, default_value = "square")]
    mission: String,
    /// Mean wind, m/s (SITL's SIM_WIND_SPD).
    #[arg(long, value_name = "M/S", default_value_t = 0.0)]
    wind: f64,
    /// Where the wind blows from, degrees true (SIM_WIND_DIR).
    #[arg(long, value_name = "DEG", default_value_t = 180.0)]
    wind_dir: f64,
    /// Turbulence, m/s (SIM_WIND_TURB).
    #[arg(long, value_name = "M/S", default_value_t = 0.0)]
    turbulence: f64,
    /// Fly at the speed of real time instead of as fast as the service answers.
    #[arg(long)]
    realtime: bool,
    /// Seed of the sensor noise, the turbulence and the random mission.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Seconds between two lines of the watch subscriber.
    #[arg(long, value_name = "SECONDS", default_value_t = 2.0)]
    watch_every: f64,
    /// Configuration whose `[detection]` table the service tests with (as `calibrate` writes
    /// it; default: the shipped calibration of the built-in simulator). Its `[vehicle]` is
    /// replaced by the simulator's, unless `--vehicle` is given.
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Fly this vehicle (a TOML of the simulator's airframe: mass, inertia, thrust_coefficient,
    /// motor_time_constant, ...) instead of the lab drone; the service then observes it with
    /// `--config`'s `[vehicle]` (default: the lab drone's), as a real vehicle's observer has only
    /// its model.
    #[arg(long, value_name = "FILE.toml")]
    vehicle: Option<PathBuf>,
    /// Record the run (as `serve --record`) into DIR, with the scenario (`scenario.toml`) that
    /// `plot` shades.
    #[arg(long, value_name = "DIR")]
    record: Option<PathBuf>,
    /// Write the run's figures (as `plot`, PNG) into DIR at the end.
    #[arg(long, value_name = "DIR")]
    plots: Option<PathBuf>,
    /// Fly this many vehicles side by side, each as its own SITL instance through its own shim,
    /// against one `serve --instances`; `--scenario` then lists one scenario per vehicle
    /// (`gps-glitch,none,motor`; the vehicles past the list fly none), `--seed` is vehicle 0's
    /// (vehicle i's is seed + i), and each mission lies 20 m east of the one before.
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=16))]
    vehicles: u32,
    #[command(flatten)]
    shm: Shm,
}

/// The fault kinds, as flags name them.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum FaultArg {
    GpsGlitch,
    AccelBias,
    GyroNoise,
    BaroDrift,
    Motor,
}

impl Args {
    /// The wind the flags describe, checked.
    fn wind(&self) -> Result<WindSpec> {
        let wind = WindSpec {
            speed: self.wind,
            direction_deg: self.wind_dir,
            turbulence: self.turbulence,
            ..WindSpec::default()
        };
        wind.validate().map_err(|e| anyhow!("invalid wind: {e}"))?;
        Ok(wind)
    }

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
            FaultArg::Motor => FaultKind::Motor,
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

/// A built-in mission or a mission file.
fn mission(name: &str, seed: u64) -> Result<Plan> {
    builtin_or_file(
        name,
        "mission",
        |n| Plan::builtin(n, seed),
        Plan::from_toml_str,
    )
}

/// A built-in scenario or a scenario file.
fn scenario(name: &str) -> Result<Scenario> {
    builtin_or_file(name, "scenario", Scenario::builtin, Scenario::from_toml_str)
}

/// `builtin(name)`, or, when that does not know the name and a file of that name exists, the
/// file parsed; errors say which `what` they are about.
fn builtin_or_file<T, E, F>(
    name: &str,
    what: &str,
    builtin: impl FnOnce(&str) -> Result<T, E>,
    parse: impl FnOnce(&str) -> Result<T, F>,
) -> Result<T>
where
    E: std::error::Error + Send + Sync + 'static,
    F: std::error::Error + Send + Sync + 'static,
{
    match builtin(name) {
        Ok(found) => Ok(found),
        Err(_) if std::path::Path::new(name).exists() => {
            let text = std::fs::read_to_string(name)
                .with_context(|| format!("cannot read {what} {name}"))?;
            parse(&text).with_context(|| format!("invalid {what} {name}"))
        }
        Err(e) => Err(anyhow!(e)),
    }
}

/// The settings the demo's service runs with: the defaults (the sensor channels, as the
/// autopilot reads them), with the detection of `config`, for the vehicle the simulator flies
/// (the lab drone) or, for another `vehicle`, with `config`'s model of it.
fn service_settings(vehicle: Vehicle<'_>, config: Option<&std::path::Path>) -> Result<Settings> {
    let loaded = Settings::load_or_simulator(config)?;
    let mut settings = vehicle.service_settings(&Settings {
        vehicle: loaded.vehicle,
        detection: loaded.detection,
        ..Settings::default()
    });
    settings.service.summary_interval_s = 0.0;
    Ok(settings)
}

/// Where a demo runs: the binary, its iceoryx2 setup, and a work directory of its own.
struct Place {
    exe: PathBuf,
    /// The prefix the demo would take for itself (its work directory's name too).
    own_prefix: String,
    /// The setup's prefix: the user's (`--iceoryx-prefix`), else its own, so that a demo never
    /// meets another one or a stale service.
    prefix: String,
    work: PathBuf,
}

impl Place {
    /// The place of a demo with `args`, its work directory made.
    fn of(args: &Args) -> Result<Place> {
        let exe = std::env::current_exe().context("cannot find the sitl-observer binary")?;
        let own_prefix = format!("demo{}_", std::process::id());
        let prefix = args
            .shm
            .iceoryx_prefix
            .clone()
            .unwrap_or(own_prefix.clone());
        let work = std::env::temp_dir().join(&own_prefix);
        std::fs::create_dir_all(&work).context("cannot create the demo's work directory")?;
        Ok(Place {
            exe,
            own_prefix,
            prefix,
            work,
        })
    }
}

/// Starts `serve` and waits until it listens; a recorder at real time drops (and counts) what the
/// disk cannot take, as a flight's does, and one faster than real time waits for the disk.
fn start_service(
    exe: &PathBuf,
    prefix: &str,
    config: &PathBuf,
    record: Option<&PathBuf>,
    (vehicles, realtime): (u32, bool),
) -> Result<Peer> {
    let mut command = Command::new(exe);
    command
        .args(["serve", "--iceoryx-prefix", prefix, "--config"])
        .arg(config)
        .args(["--instances", &format!("0-{}", vehicles - 1)])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if let Some(dir) = record {
        let full = if realtime { "drop" } else { "wait" };
        command
            .arg("--record")
            .arg(dir)
            .args(["--record-full", full]);
    }
    let mut service = Peer::start(&mut command).context("cannot start the observer service")?;
    service
        .wait_for_log("waiting for frames")
        .context("the observer service stopped before it was ready")?;
    Ok(service)
}

/// Runs `demo`.
pub fn run(args: &Args) -> Result<()> {
    if args.vehicles > 1 {
        return swarm::run(args);
    }
    let scenario = args.scenario()?;
    let plan = mission(&args.mission, args.seed)?;
    let wind = args.wind()?;
    let name = match args.fault {
        Some(_) => "the fault given",
        None => args.scenario.as_str(),
    };
    let Place {
        exe,
        own_prefix,
        prefix,
        work,
    } = Place::of(args)?;
    let airframe = super::vehicle(args.vehicle.as_deref())?;
    let vehicle = airframe.as_ref().map_or(Vehicle::Lab, Vehicle::Other);
    let settings = SimSettings {
        seed: args.seed,
        wind,
        airframe: vehicle.airframe(),
        ..SimSettings::default()
    };
    let service_settings = service_settings(vehicle, args.config.as_deref())?;
    let config = work.join("service.toml");
    std::fs::write(&config, service_settings.to_toml())
        .context("cannot write the service's settings")?;

    // the figures are drawn from a recording: the one asked for, or one of the demo's own
    let record = args
        .record
        .clone()
        .or_else(|| args.plots.as_ref().map(|_| work.join("demo")));
    if let Some(dir) = &record {
        // beside the recording before the run: the recorder puts it into the file's metadata
        RunDir::create(dir)?.write_scenario(&scenario)?;
    }
    let service = start_service(&exe, &prefix, &config, record.as_ref(), (1, args.realtime))?;
    let watch = Peer::start(
        Command::new(&exe)
            .args(["watch", "--iceoryx-prefix", &prefix, "--every"])
            .arg(args.watch_every.to_string())
            .stdout(Stdio::inherit())
            .stderr(Stdio::null()),
    )
    .context("cannot start the watch subscriber")?;
    let mut link =
        ShimLink::open(0, Some(&prefix), true, LOCKSTEP_SPIN_US).context("cannot open the shim")?;
    let stop = super::stop_flag()?;

    let (fault_start, fault_end) = fault_window(&scenario);
    println!(
        "sitl-observer demo: {} ({}), mission {} (take-off to {} m, {} waypoint(s), landing), wind {} m/s from {} deg, turbulence {} m/s; residual windows: before {:.0}-{:.0} s, during {:.0}-{:.0} s",
        name,
        describe(&scenario),
        args.mission,
        plan.altitude,
        plan.waypoint.len(),
        args.wind,
        args.wind_dir,
        args.turbulence,
        fault_start - 30.0,
        fault_start,
        fault_start,
        fault_end
    );
    // the same flight without its faults, through the same pipeline in-process: the residual's
    // statistics in the fault's window as they would have been without the fault (the simulation
    // is deterministic, and the sensor noise does not depend on the faults)
    let baseline = residuals_in_window(
        &settings,
        Mission::new(plan.clone()),
        Scenario::default(),
        &service_settings,
        (fault_start, fault_end),
    )
    .context("cannot design the observer")?;
    let mut sim = Simulation::new(&settings, Mission::new(plan), scenario.clone());
    let (mut before, mut during) = (ResidualWindow::default(), ResidualWindow::default());
    let mut phase = sim.phase();
    let flown = fly(
        &mut sim,
        &mut link,
        0,
        args.realtime,
        &stop,
        |sim, residual| {
            let t = sim.time_s();
            if residual.status() == Some(Status::Ok) {
                if (fault_start - 30.0..fault_start).contains(&t) {
                    before.add(residual);
                } else if (fault_start..fault_end).contains(&t) {
                    during.add(residual);
                }
            }
            if sim.phase() != phase {
                phase = sim.phase();
                println!("{t:7.1} s  {}", phase_name(phase));
            }
        },
    )?;
    let Flown {
        round_trip,
        alarms,
        wall,
    } = flown;
    drop(link);
    watch.stop()?;
    let report = service.stop()?;
    let figures = match (&record, &args.plots) {
        (Some(dir), Some(out)) => write_figures(&RunDir::new(dir), out, &service_settings)?,
        _ => Vec::new(),
    };
    let _ = std::fs::remove_dir_all(&work);
    if args.shm.iceoryx_prefix.is_none() {
        wire::services::remove_setup_files(&own_prefix);
    }
    let windows = [&before, &baseline, &during];
    let measured = &service_settings.observer.measured;
    print!(
        "{}",
        summary(&sim, wall, windows, measured, &round_trip, &report)
    );
    println!(
        "\nverdict of the fault detector:\n{}",
        verdict(&alarms, &scenario, sim.time_s())
    );
    if !figures.is_empty() {
        println!("\nfigures:");
        for f in figures {
            println!("  {}", f.display());
        }
    }
    Ok(())
}

/// The figures of a recorded run (as `plot`, PNG) into `out`, with the alarm bands of `settings`.
fn write_figures(run: &RunDir, out: &std::path::Path, settings: &Settings) -> Result<Vec<PathBuf>> {
    let calibration = &settings.detection.channel;
    Ok(figures::write_run(
        run,
        out,
        figures::Format::Png,
        |c: Output| calibration.get(c.name()).map(|k| k.alarm_band()),
    )?)
}

/// What a vehicle's flight through the shim gave: its round trips, its alarms, its wall time.
struct Flown {
    round_trip: Timing,
    alarms: AlarmLog,
    wall: Duration,
}

/// Flies `sim`'s mission through `link` as `instance`, each frame in lockstep with its answer
/// (at real time with `realtime`), until it ends or `stop`; `each` sees every answer.
fn fly(
    sim: &mut Simulation,
    link: &mut ShimLink,
    instance: u32,
    realtime: bool,
    stop: &AtomicBool,
    mut each: impl FnMut(&Simulation, &Residual),
) -> Result<Flown> {
    let mut flown = Flown {
        round_trip: Timing::default(),
        alarms: AlarmLog::default(),
        wall: Duration::ZERO,
    };
    let started = Instant::now();
    while !sim.finished() && !stop.load(Ordering::Relaxed) {
        let frame = Frame {
            instance,
            ..sim.step()
        };
        let t = sim.time_s();
        if realtime {
            let due = started + Duration::from_secs_f64(t);
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
        }
        let sent = Instant::now();
        link.publish(&frame)?;
        let residual = link.wait(frame.frame_count, 1_000_000)?.ok_or_else(|| {
            anyhow!(
                "the observer service stopped answering instance {instance} at frame {}",
                frame.frame_count
            )
        })?;
        let ns = sent.elapsed().as_nanos() as u64;
        flown
            .round_trip
            .record_frame(&residual, 0, 0, Some((ns, 0)));
        flown.alarms.add(t, residual.alarms);
        each(sim, &residual);
        if t > 600.0 {
            bail!("the mission did not end within 600 s of simulated time");
        }
    }
    flown.wall = started.elapsed();
    Ok(flown)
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
    windows: [&ResidualWindow; 3],
    measured: &[Output],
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
        "\nresidual per channel, RMS (max): before the fault | its window without the fault | with it\n(<- where the fault raises the RMS 3x or the max 3x)"
    );
    for c in measured {
        let i = c.index();
        let cell = |w: &ResidualWindow| format!("{:>9.2e} ({:>8.2e})", w.rms(i), w.max(i));
        let flagged =
            during.rms(i) > 3.0 * baseline.rms(i) || during.max(i) > 3.0 * baseline.max(i);
        let _ = writeln!(
            s,
            "  {:>10} {:>6}  {} | {} | {}{}",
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
