//! `sitl-observer evaluate`: a detection campaign on the built-in simulator (every core), the
//! detector against the autopilot-like gate, as a table or one JSON object.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use campaign::flight::{Vehicle, fly};
use campaign::flights::{Counts, FlightSpec, SeedRange, campaign, campaign_seeds};
use campaign::run::fly_all;
use campaign::score::report;
use campaign::tables::markdown;
use service::settings::Settings;

/// Arguments of `evaluate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Faulty flights per fault and size (13 of them).
    #[arg(long, default_value_t = 50)]
    flights: usize,
    /// Fault-free flights (random missions of 1 to 5 minutes, flown to their landing).
    #[arg(long, default_value_t = 200)]
    fault_free: usize,
    /// Two-fault flights per ordered pair of two of the five classes (20 pairs): the second
    /// fault 2-10 s after the first, while the first acts.
    #[arg(long, default_value_t = 0)]
    pairs: usize,
    /// Seed of the first flight; each flight's seed follows from it.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Threads (0: every core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Configuration with the `[detection]` table to evaluate (default: the shipped calibration
    /// of the built-in simulator); its vehicle is replaced by the simulator's, unless
    /// `--vehicle` is given.
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Fly this vehicle (a TOML of the simulator's airframe: mass, inertia, thrust_coefficient,
    /// motor_time_constant, ...) instead of the lab drone; the observer keeps the configuration's
    /// `[vehicle]`, as a real vehicle's observer has only its model.
    #[arg(long, value_name = "FILE.toml")]
    vehicle: Option<PathBuf>,
    /// Print the report as one JSON object instead of tables.
    #[arg(long)]
    json: bool,
}

/// Runs `evaluate`.
pub fn run(args: &Args) -> Result<()> {
    let settings = Settings::load_or_simulator(args.config.as_deref())?;
    if !settings.detection.enabled() {
        anyhow::bail!(
            "the configuration has no calibrated [detection] table: run `sitl-observer calibrate` first"
        );
    }
    let counts = Counts {
        fault_free: args.fault_free,
        per_case: args.flights,
        per_pair: args.pairs,
    };
    let range = SeedRange::of_all(campaign_seeds(args.seed, counts))
        .map_err(|(a, b)| {
            anyhow::anyhow!(
                "the campaign from seed {} reaches from {} into {}: keep a campaign's flights in one seed range",
                args.seed,
                a.describe(),
                b.describe()
            )
        })?;
    if range == SeedRange::Calibration {
        anyhow::bail!(
            "seed {} is in {}: evaluate on flights no calibration learnt from (seeds below 900000000)",
            args.seed,
            range.describe()
        );
    }
    eprintln!("flights from {}", range.describe());
    let specs = campaign(args.seed, counts);
    let started = Instant::now();
    let total = specs.len();
    let airframe = super::vehicle(args.vehicle.as_deref())?;
    let vehicle = airframe.as_ref().map_or(Vehicle::Lab, Vehicle::Other);
    let fly = |spec: &FlightSpec| fly(spec, vehicle, &settings);
    let outcomes = fly_all(&specs, args.threads, fly, |done| {
        if done % 50 == 0 || done == total {
            eprint!("\rflown {done}/{total} flights");
            let _ = std::io::stderr().flush();
        }
    })
    .context("cannot build the service's pipeline")?;
    eprintln!(" in {:.0} s", started.elapsed().as_secs_f64());
    let report = report(&outcomes, range, settings.detection.promise.as_ref());
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", markdown(&report, args.seed, args.flights));
    }
    Ok(())
}
