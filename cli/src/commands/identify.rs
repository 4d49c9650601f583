//! `sitl-observer identify`: the vehicle's model learnt from recordings of its fault-free
//! flights, written as the `[vehicle]` table of a configuration, each value with its uncertainty.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use identify::{Flight, identify};
use recording::RunDir;
use service::settings::Settings;

/// Arguments of `identify`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Recordings of fault-free flights (directories `serve --record` wrote, with frames.csv
    /// holding the PWM, IMU, AHRS and GPS), 5 minutes in the air or more.
    #[arg(long, value_name = "DIR", num_args = 1.., required = true)]
    recording: Vec<PathBuf>,
    /// Configuration whose `[vehicle]` is the prior (the datasheet: its mass, arm length, yaw
    /// inertia, PWM range and top rotor speed are kept); default: the first recording's
    /// settings.toml.
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Where to write the configuration with the identified `[vehicle]`.
    #[arg(long, value_name = "FILE.toml")]
    out: PathBuf,
}

/// Runs `identify`.
pub fn run(args: &Args) -> Result<()> {
    let prior = match &args.config {
        Some(path) => Settings::load(Some(path))?,
        None => Settings::recorded(&RunDir::new(&args.recording[0]))?.with_context(|| {
            format!(
                "{} has no settings.toml: say with --config which vehicle it is",
                args.recording[0].display()
            )
        })?,
    };
    let mut flights = Vec::new();
    for dir in &args.recording {
        let frames = RunDir::new(dir)
            .frames()?
            .collect::<Result<Vec<_>, _>>()
            .with_context(|| format!("cannot read {}", dir.display()))?;
        if frames.is_empty() {
            bail!("{} holds no frames", dir.display());
        }
        flights.push(Flight::new(frames, &prior.vehicle));
    }
    let found = identify(&flights, &prior.vehicle).context("cannot identify the vehicle")?;
    let mut comment = format!(
        "# Written by `sitl-observer {}`: [vehicle] identified from {:.0} s of airborne flight in {} recording(s).\n# Each ratio, identified +- one sigma (the prior's value):\n",
        std::env::args().skip(1).collect::<Vec<_>>().join(" "),
        found.airborne_s,
        args.recording.len()
    );
    println!(
        "identified from {:.0} s of airborne flight (the accelerometer reads the rotors {} frame(s) late, the gyro {}); fit explains {:.1} % of the specific force's variance, {:.1} % of the rates' changes",
        found.airborne_s,
        found.delay_frames[0],
        found.delay_frames[1],
        100.0 * found.explained[..3].iter().sum::<f64>() / 3.0,
        100.0 * found.explained[3..].iter().sum::<f64>() / 3.0,
    );
    for e in &found.estimates {
        let line = format!(
            "{}: {:.6} +- {:.6} {} ({:+.1} % from the prior's {:.6}; +- {:.2} %)",
            e.name,
            e.value,
            e.sigma,
            e.unit,
            100.0 * (e.value / e.prior - 1.0),
            e.prior,
            100.0 * e.sigma / e.value.abs(),
        );
        println!("  {line}");
        comment += &format!("#   {line}\n");
    }
    comment += &format!(
        "# [observer] accel_delay_frames = {}: the accelerometer reads the rotors that many frames late.\n# Kept from the prior (no flight tells them apart): mass, arm length, yaw inertia, PWM range, top rotor speed.\n",
        found.delay_frames[0]
    );
    let mut out = Settings {
        vehicle: found.vehicle,
        ..prior
    };
    out.observer.accel_delay_frames = found.delay_frames[0] as u32;
    std::fs::write(&args.out, format!("{comment}{}", out.to_toml()))
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    println!("wrote {}", args.out.display());
    Ok(())
}
