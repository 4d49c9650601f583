//! `sitl-observer plot`: a recording's figures (the `figures` crate), with the alarm bands of the
//! configuration it was flown with and, when the recording has one, the true windows of its
//! faults (`scenario.toml`, which `demo --record` leaves).

use std::path::PathBuf;

use anyhow::Result;
use figures::Format;
use observer::output::Output;
use recording::RunDir;
use service::settings::Settings;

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
    let run = RunDir::new(&args.dir);
    let settings = match &args.config {
        Some(path) => Some(Settings::load(Some(path))?),
        None => Settings::recorded(&run)?,
    };
    let calibration = settings.map(|s| s.detection.channel).unwrap_or_default();
    let band = |c: Output| calibration.get(c.name()).map(|k| k.alarm_band());
    for path in figures::write_run(&run, &out, format, band)? {
        println!("{}", path.display());
    }
    Ok(())
}
