//! `sitl-observer plot`: a recording's figures (the `figures` crate), with the alarm bands of the
//! configuration it was flown with and, when the recording has one, the true windows of its
//! faults (`scenario.toml`, which `demo --record` leaves).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use figures::{Format, Interval};
use observer::output::Output;
use service::settings::Settings;
use simulator::scenario::Scenario;

/// Arguments of `plot`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The recording (`serve --record DIR`, `demo --record DIR`).
    dir: PathBuf,
    /// Where to write the figures (default: DIR/figures).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// The figures' format.
    #[arg(long, value_enum, default_value = "png")]
    format: FormatArg,
    /// Configuration whose `[detection]` table gives the alarm bands (default: the recording's
    /// own settings.toml).
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
}

/// The formats, as the flag names them.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum FormatArg {
    Png,
    Svg,
}

/// Runs `plot`.
pub fn run(args: &Args) -> Result<()> {
    let format = match args.format {
        FormatArg::Png => Format::Png,
        FormatArg::Svg => Format::Svg,
    };
    let out = args.out.clone().unwrap_or_else(|| args.dir.join("figures"));
    for path in write(&args.dir, &out, format, args.config.as_deref())? {
        println!("{}", path.display());
    }
    Ok(())
}

/// Writes the figures of the recording in `dir` into `out`; returns their paths.
pub fn write(
    dir: &Path,
    out: &Path,
    format: Format,
    config: Option<&Path>,
) -> Result<Vec<PathBuf>> {
    let recording = figures::recording::read(&dir.join("residuals.csv"))?;
    let own = dir.join("settings.toml");
    let settings = match config {
        Some(path) => Some(Settings::load(Some(path))?),
        None if own.exists() => Some(Settings::load(Some(&own))?),
        None => None,
    };
    let calibration = settings.map(|s| s.detection.channel).unwrap_or_default();
    let band = |c: Output| calibration.get(c.name()).map(|k| k.alarm_band());
    let faults = faults(dir, recording.time_s.last().copied().unwrap_or(0.0))?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    figures::figures(&recording, band, &faults)
        .iter()
        .map(|f| Ok(figures::render(f, out, format)?))
        .collect()
}

/// The true windows of the faults of the recording's `scenario.toml`, if it has one; a fault
/// without an end lasts to `end_s`.
fn faults(dir: &Path, end_s: f64) -> Result<Vec<Interval>> {
    let path = dir.join("scenario.toml");
    if !path.exists() {
        return Ok(Vec::new());
    }
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let scenario =
        Scenario::from_toml_str(&text).with_context(|| format!("invalid {}", path.display()))?;
    Ok(scenario
        .fault
        .iter()
        .map(|f| Interval {
            label: f.kind.name().to_owned(),
            start: f.start_s,
            end: f.end_s.unwrap_or(end_s),
        })
        .collect())
}

/// Leaves `scenario` in the recording `dir`, for `plot` to shade its faults' windows.
pub fn keep_scenario(dir: &Path, scenario: &Scenario) -> Result<()> {
    let text = toml::to_string(scenario).context("cannot write the scenario as TOML")?;
    std::fs::write(dir.join("scenario.toml"), text)
        .with_context(|| format!("cannot write {}", dir.join("scenario.toml").display()))
}
