//! `sitl-observer calibrate`: learns the detector's `[detection]` table from fault-free flights,
//! recorded (`serve --record` directories) or flown on the built-in simulator.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use campaign::flight::{Vehicle, fly_with};
use campaign::flights::{FlightSpec, SeedRange};
use recording::RunDir;
use service::calibrate::{CalibrateError, calibrate};
use service::frame_loop::{FrameLoop, LoopError};
use service::pipeline::Pipeline;
use service::settings::Settings;
use service::sources::recording::RecordedFrames;
use simulator::simulation::SimSettings;

/// Arguments of `calibrate`.
#[derive(Debug, clap::Args)]
#[command(group = clap::ArgGroup::new("source").required(true).multiple(false))]
pub struct Args {
    /// Recordings of fault-free flights (directories `serve --record` wrote, with frames.csv).
    #[arg(long, value_name = "DIR", num_args = 1.., group = "source")]
    recording: Vec<PathBuf>,
    /// Fly this many fault-free flights of the built-in simulator instead (random missions in
    /// random wind, as `evaluate` draws them).
    #[arg(long, value_name = "FLIGHTS", group = "source")]
    simulated: Option<usize>,
    /// Seed of the first simulated flight (the next ones follow it), in the calibration range
    /// (900000000 and up), which no campaign evaluates.
    #[arg(long, default_value_t = 900_000_000)]
    seed: u64,
    /// False alarms per flight hour and class to set the thresholds for (default: the
    /// configuration's `[detection] false_alarms_per_hour`); 0: thresholds from the largest
    /// statistics times the margin, with no rate promised (for a few minutes of flight).
    #[arg(long, value_name = "RATE")]
    false_alarms_per_hour: Option<f64>,
    /// Configuration whose vehicle and observer the recordings were flown with (default: the
    /// recordings' own settings.toml; with --simulated, the simulator's vehicle). Its
    /// `[detection]` shapes (windows, margin) are kept.
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// With --simulated: fly this vehicle (a TOML of the simulator's airframe) instead of the
    /// lab drone, observed with the configuration's `[vehicle]`.
    #[arg(long, value_name = "FILE.toml", requires = "simulated")]
    vehicle: Option<PathBuf>,
    /// Where to write the configuration with the learnt `[detection]` table.
    #[arg(long, value_name = "FILE.toml")]
    out: PathBuf,
}

/// The settings a recording was flown with: `--config`, else its own settings.toml; a recording
/// whose settings.toml describes another vehicle than `--config` is refused.
fn recording_settings(dir: &Path, config: Option<&Settings>) -> Result<Settings> {
    let own = Settings::recorded(&RunDir::new(dir))?;
    match (config, own) {
        (Some(config), Some(own)) if own.vehicle != config.vehicle => bail!(
            "{} was flown with another vehicle than --config describes (its settings.toml [vehicle] differs): calibrate each vehicle from its own flights",
            dir.display()
        ),
        (Some(config), _) => Ok(config.clone()),
        (None, Some(own)) => Ok(own),
        (None, None) => bail!(
            "{} has no settings.toml: say with --config which vehicle and observer it was flown with",
            dir.display()
        ),
    }
}

/// Runs `calibrate`.
pub fn run(args: &Args) -> Result<()> {
    let config = args
        .config
        .as_deref()
        .map(|p| Settings::load(Some(p)))
        .transpose()?;
    // the rate asked for, over the flights' own settings
    let with_rate = |mut settings: Settings| {
        if let Some(rate) = args.false_alarms_per_hour {
            settings.detection.false_alarms_per_hour = rate;
        }
        settings
    };
    let (settings, learnt, source) = if let Some(count) = args.simulated {
        let seeds = args.seed..args.seed + count as u64;
        if SeedRange::of_all(seeds.clone()) != Ok(SeedRange::Calibration) {
            bail!(
                "calibration flights come from the calibration range, seeds 900000000 and up (seeds {}..{} are not): the other ranges are evaluated",
                seeds.start,
                seeds.end
            );
        }
        let airframe = super::vehicle(args.vehicle.as_deref())?;
        let vehicle = airframe.as_ref().map_or(Vehicle::Lab, Vehicle::Other);
        let settings = with_rate(vehicle.service_settings(&config.unwrap_or_default()));
        let rate = f64::from(SimSettings::default().rate_hz);
        let learnt = calibrate(&settings, rate, count, 0, |i, settings, each| {
            fly_with(
                &FlightSpec::fault_free(args.seed + i as u64),
                vehicle,
                settings,
                |answer| each(answer.processed),
            )
        })
        .context("cannot calibrate from the simulated flights")?;
        let source = format!(
            "{count} fault-free flights of the built-in simulator, seeds {}..={} (the calibration range)",
            args.seed,
            seeds.end - 1
        );
        (settings, learnt, source)
    } else {
        let mut recordings = Vec::new();
        let mut settings: Option<Settings> = None;
        for dir in &args.recording {
            let own = recording_settings(dir, config.as_ref())?;
            if let Some(first) = &settings
                && first.vehicle != own.vehicle
            {
                bail!(
                    "{} was flown with another vehicle than {}: calibrate each vehicle from its own flights",
                    dir.display(),
                    args.recording[0].display()
                );
            }
            settings.get_or_insert(own);
            let rate = RunDir::new(dir)
                .frame_rate_hz()?
                .with_context(|| format!("{} holds fewer than two frames", dir.display()))?;
            recordings.push((rate, dir));
        }
        let settings = with_rate(settings.expect("at least one recording"));
        let rate = recordings[0].0;
        if let Some((k, (other, _))) = recordings.iter().enumerate().find(|(_, (r, _))| *r != rate)
        {
            bail!(
                "{} runs at {other} Hz and {} at {rate} Hz: calibrate recordings of one frame rate",
                args.recording[k].display(),
                args.recording[0].display()
            );
        }
        let learnt = calibrate(&settings, rate, recordings.len(), 0, |i, settings, each| {
            let pipeline = Pipeline::new(settings).context("cannot design the observer")?;
            let mut frames = RecordedFrames(RunDir::new(recordings[i].1).frames()?);
            let mut each = |answer: &service::answer::Answer<'_>| each(answer.processed);
            match FrameLoop::offline(pipeline).run(&mut frames, &mut [&mut each], &|_| false) {
                Ok(()) => Ok(()),
                Err(LoopError::Source(e)) => Err(anyhow::Error::from(e)),
                Err(LoopError::Sink(e)) => Err(e.into()),
            }
        })
        .map_err(|e| match e {
            CalibrateError::Flight(e) => e,
            other => anyhow::anyhow!(other),
        })
        .context("cannot calibrate from the recordings (flights are numbered as given)")?;
        let source = format!("{} recording(s)", recordings.len());
        (settings, learnt, source)
    };
    let out = Settings {
        detection: learnt,
        ..settings
    };
    let command: Vec<String> = std::env::args()
        .skip(1)
        .map(|a| a.replace('\n', " "))
        .collect();
    let text = format!(
        "# Written by `sitl-observer {}` from {source}.\n# The [detection] table is what serve, replay, demo and evaluate test residuals with.\n{}",
        command.join(" "),
        out.to_toml()
    );
    std::fs::write(&args.out, text)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    println!(
        "calibrated {} residual(s) from {source} into {}",
        out.detection.channel.len(),
        args.out.display()
    );
    match &out.detection.promise {
        Some(promise) => {
            println!(
                "thresholds for {} false alarms per hour per class, from {:.1} h of flight; predicted per hour (fit, 95 % interval):",
                out.detection.false_alarms_per_hour, promise.hours
            );
            for (class, [low, fit, high]) in &promise.per_hour {
                println!("  {class:<10} {fit:.3} ({low:.3}-{high:.3})");
            }
        }
        None => println!(
            "thresholds: the largest statistics times {} (no false-alarm rate promised)",
            out.detection.margin
        ),
    }
    Ok(())
}
