//! `demo --vehicles N`: N built-in vehicles side by side, as `sim_vehicle.py --count N` flies N
//! SITL processes: each flies its mission (20 m east of the one before) with its own scenario and
//! noise, through its own shim as its own SITL instance, from a thread of its own, against one
//! `serve --instances 0-(N-1)`, with one `watch --instances` beside; then a verdict per vehicle.

use std::fmt::Write as _;
use std::process::{Command, Stdio};

use anyhow::{Context, Result};
use campaign::flight::Vehicle;
use campaign::verdict::verdict;
use peers::Peer;
use recording::RunDir;
use simulator::mission::{Mission, Plan};
use simulator::scenario::Scenario;
use simulator::simulation::{SimSettings, Simulation};
use sitl_shim::link::{LOCKSTEP_SPIN_US, ShimLink};

use super::{
    Args, Flown, Place, describe, fly, mission, scenario, service_settings, start_service,
};

/// How far east of the one before each vehicle's mission lies, m.
const SPACING_M: f64 = 20.0;

/// One vehicle of the swarm: what it flies.
struct Member {
    instance: u32,
    scenario_name: String,
    scenario: Scenario,
    plan: Plan,
    seed: u64,
}

/// The vehicles the flags describe: vehicle i flies the i-th scenario of `--scenario` (none past
/// the list; `--fault` is vehicle 0's), `--mission` drawn from seed + i, 20 m east per vehicle.
fn members(args: &Args) -> Result<Vec<Member>> {
    let names: Vec<&str> = args.scenario.split(',').map(str::trim).collect();
    (0..args.vehicles)
        .map(|i| {
            let name = names.get(i as usize).copied().unwrap_or("none");
            let scenario = match (i, args.fault) {
                (0, Some(_)) => args.scenario()?,
                _ => scenario(name).with_context(|| format!("vehicle {i}'s scenario"))?,
            };
            let seed = args.seed + u64::from(i);
            let mut plan = mission(&args.mission, seed)?;
            for w in &mut plan.waypoint {
                w.e += SPACING_M * f64::from(i);
            }
            Ok(Member {
                instance: i,
                scenario_name: match (i, args.fault) {
                    (0, Some(_)) => "the fault given".to_owned(),
                    _ => name.to_owned(),
                },
                scenario,
                plan,
                seed,
            })
        })
        .collect()
}

/// Runs `demo --vehicles N`.
pub(super) fn run(args: &Args) -> Result<()> {
    let members = members(args)?;
    let wind = args.wind()?;
    let Place {
        exe,
        own_prefix,
        prefix,
        work,
    } = Place::of(args)?;
    let airframe = super::super::vehicle(args.vehicle.as_deref())?;
    let vehicle = airframe.as_ref().map_or(Vehicle::Lab, Vehicle::Other);
    let service_settings = service_settings(vehicle, args.config.as_deref())?;
    let config = work.join("service.toml");
    std::fs::write(&config, service_settings.to_toml())
        .context("cannot write the service's settings")?;
    let record = args
        .record
        .clone()
        .or_else(|| args.plots.as_ref().map(|_| work.join("demo")));
    let run_of = |m: &Member| {
        record
            .as_ref()
            .map(|dir| RunDir::new(dir.join(format!("instance-{}", m.instance))))
    };
    for m in &members {
        if let Some(run) = run_of(m) {
            RunDir::create(run.path())?.write_scenario(&m.scenario)?;
        }
    }
    let n = args.vehicles;
    let service = start_service(&exe, &prefix, &config, record.as_ref(), (n, args.realtime))?;
    let watch = Peer::start(
        Command::new(&exe)
            .args(["watch", "--iceoryx-prefix", &prefix])
            .args(["--instances", &format!("0-{}", n - 1), "--every"])
            .arg(args.watch_every.to_string())
            .stdout(Stdio::inherit())
            .stderr(Stdio::null()),
    )
    .context("cannot start the watch subscriber")?;
    let stop = super::super::stop_flag()?;
    println!(
        "sitl-observer demo: {n} vehicles against one `serve --instances 0-{}`, mission {}, wind {} m/s from {} deg, turbulence {} m/s",
        n - 1,
        args.mission,
        args.wind,
        args.wind_dir,
        args.turbulence
    );

    let flights: Vec<Result<(Flown, f64)>> = std::thread::scope(|scope| {
        let threads: Vec<_> = members
            .iter()
            .map(|m| {
                let (stop, prefix) = (&stop, &prefix);
                let settings = SimSettings {
                    seed: m.seed,
                    wind: wind.clone(),
                    airframe: vehicle.airframe(),
                    ..SimSettings::default()
                };
                scope.spawn(move || -> Result<(Flown, f64)> {
                    let mut link = ShimLink::open(m.instance, Some(prefix), true, LOCKSTEP_SPIN_US)
                        .with_context(|| format!("vehicle {}: cannot open the shim", m.instance))?;
                    let mut sim = Simulation::new(
                        &settings,
                        Mission::new(m.plan.clone()),
                        m.scenario.clone(),
                    );
                    let flown = fly(
                        &mut sim,
                        &mut link,
                        m.instance,
                        args.realtime,
                        stop,
                        |_, _| {},
                    )
                    .with_context(|| format!("vehicle {}", m.instance))?;
                    Ok((flown, sim.time_s()))
                })
            })
            .collect();
        threads
            .into_iter()
            .map(|t| {
                t.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a vehicle's thread panicked")))
            })
            .collect()
    });
    watch.stop()?;
    let report = service.stop()?;
    let mut figures = Vec::new();
    if let Some(out) = &args.plots {
        for m in &members {
            let run = run_of(m).expect("plots record the run");
            let dir = out.join(format!("instance-{}", m.instance));
            figures.extend(super::write_figures(&run, &dir, &service_settings)?);
        }
    }
    let _ = std::fs::remove_dir_all(&work);
    if args.shm.iceoryx_prefix.is_none() {
        wire::services::remove_setup_files(&own_prefix);
    }
    let mut s = String::new();
    for (m, flight) in members.iter().zip(flights) {
        let (flown, flown_s) = flight?;
        let q = flown.round_trip.latency();
        let _ = writeln!(
            s,
            "\nvehicle {} (instance {}, seed {}): {} ({}), {} waypoint(s) from {:.0} m east; flew {flown_s:.1} s of simulated time in {:.1} s; round trip p50 {:.1} us, p99 {:.1} us",
            m.instance,
            m.instance,
            m.seed,
            m.scenario_name,
            describe(&m.scenario),
            m.plan.waypoint.len(),
            SPACING_M * f64::from(m.instance),
            flown.wall.as_secs_f64(),
            q.p50 as f64 / 1e3,
            q.p99 as f64 / 1e3,
        );
        let _ = writeln!(
            s,
            "verdict of the fault detector:\n{}",
            verdict(&flown.alarms, &m.scenario, flown_s)
        );
    }
    let _ = writeln!(s, "\nthe observer service's report:");
    for line in report.lines() {
        let _ = writeln!(s, "  {line}");
    }
    print!("{s}");
    if !figures.is_empty() {
        println!("\nfigures:");
        for f in figures {
            println!("  {}", f.display());
        }
    }
    Ok(())
}
