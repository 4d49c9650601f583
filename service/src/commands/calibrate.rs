//! `sitl-observer calibrate`: learns the detector's `[detection]` table from fault-free flights,
//! recorded (`serve --record` directories) or flown on the built-in simulator.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use campaign::flights::FlightSpec;
use service::calibrate::calibrate;
use service::flight::{flight_settings, fly_with};
use service::frames_csv::FramesReader;
use service::pipeline::Pipeline;
use service::settings::Settings;
use simulator::simulation::SimSettings;
use wire::Frame;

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
    /// Seed of the first simulated flight (the next ones follow it).
    #[arg(long, default_value_t = 900_000_000)]
    seed: u64,
    /// Configuration whose vehicle and observer the recordings were flown with (default: the
    /// recordings' own settings.toml; with --simulated, the simulator's vehicle). Its
    /// `[detection]` shapes (windows, margin) are kept.
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Where to write the configuration with the learnt `[detection]` table.
    #[arg(long, value_name = "FILE.toml")]
    out: PathBuf,
}

/// The frames of a recording, read as they are needed.
fn frames(dir: &Path) -> Result<impl Iterator<Item = Result<Frame>>> {
    let path = dir.join("frames.csv");
    let input = File::open(&path).with_context(|| format!("cannot open {}", path.display()))?;
    let reader = FramesReader::new(BufReader::new(input))
        .with_context(|| format!("cannot read {}", path.display()))?;
    Ok(reader.map(move |f| f.with_context(|| format!("cannot read {}", path.display()))))
}

/// The frame rate of a recording: the median period of its first frames.
fn rate_hz(dir: &Path) -> Result<Option<f64>> {
    let first = frames(dir)?.take(2000).collect::<Result<Vec<_>>>()?;
    let mut periods: Vec<u64> = first
        .windows(2)
        .filter_map(|w| w[1].time_us.checked_sub(w[0].time_us))
        .filter(|&dt| dt > 0)
        .collect();
    periods.sort_unstable();
    Ok(periods
        .get(periods.len() / 2)
        .map(|&dt| (1e6 / dt as f64).round()))
}

/// The settings a recording was flown with: `--config`, else its own settings.toml; a recording
/// whose settings.toml describes another vehicle than `--config` is refused.
fn recording_settings(dir: &Path, config: Option<&Settings>) -> Result<Settings> {
    let own = dir.join("settings.toml");
    let own = own
        .exists()
        .then(|| Settings::load(Some(&own)))
        .transpose()?;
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
    let (settings, learnt, source) = if let Some(count) = args.simulated {
        let settings = flight_settings(&config.unwrap_or_default(), &SimSettings::default());
        let rate = f64::from(SimSettings::default().rate_hz);
        let learnt = calibrate(&settings, rate, count, |i, settings, each| {
            fly_with(
                &FlightSpec::fault_free(args.seed + i as u64),
                settings,
                |_, p| each(p),
            )
        })
        .context("cannot calibrate from the simulated flights")?;
        let source = format!(
            "{count} fault-free flights of the built-in simulator, seeds {}..",
            args.seed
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
            let rate = rate_hz(dir)?
                .with_context(|| format!("{} holds fewer than two frames", dir.display()))?;
            recordings.push((rate, dir));
        }
        let settings = settings.expect("at least one recording");
        let rate = recordings[0].0;
        if let Some((k, (other, _))) = recordings.iter().enumerate().find(|(_, (r, _))| *r != rate)
        {
            bail!(
                "{} runs at {other} Hz and {} at {rate} Hz: calibrate recordings of one frame rate",
                args.recording[k].display(),
                args.recording[0].display()
            );
        }
        let learnt = calibrate(&settings, rate, recordings.len(), |i, settings, each| {
            let mut pipeline = Pipeline::new(settings).context("cannot design the observer")?;
            for frame in frames(recordings[i].1)? {
                each(&pipeline.process(&frame?));
                pipeline.relinearise_if_due();
            }
            anyhow::Ok(())
        })
        .map_err(|e| match e {
            service::calibrate::CalibrateError::Flight(e) => e,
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
    Ok(())
}
