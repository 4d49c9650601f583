//! `sitl-observer replay`: the service's pipeline over a recorded `frames.csv`, offline.

use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::PathBuf;

use anyhow::{Context, Result};
use service::frames_csv::FramesReader;
use service::pipeline::Pipeline;
use service::recording::ResidualsCsv;
use service::settings::Settings;
use service::timing::Timing;

/// Arguments of `replay`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Frames to replay (`frames.csv` of `serve --record`, or any file with its columns).
    #[arg(long, value_name = "FILE.csv")]
    frames: PathBuf,
    /// Where to write the residuals (the columns of `residuals.csv`).
    #[arg(long, value_name = "FILE.csv")]
    out: PathBuf,
    /// Configuration (TOML); `serve --record` leaves the one it used as `settings.toml`. Without
    /// it: the report's drone, poles -23 ... -12, psi0 = 0, the sensor channels.
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
}

/// Runs `replay`.
pub fn run(args: &Args) -> Result<()> {
    let settings = Settings::load(args.config.as_deref())?;
    let mut pipeline = Pipeline::new(&settings).context("cannot design the observer")?;
    let input = File::open(&args.frames)
        .with_context(|| format!("cannot open {}", args.frames.display()))?;
    let frames = FramesReader::new(BufReader::new(input))
        .with_context(|| format!("cannot replay {}", args.frames.display()))?;
    let output =
        File::create(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut out = ResidualsCsv::new(BufWriter::new(output))?;
    let mut timing = Timing::default();
    for frame in frames {
        let frame = frame.with_context(|| format!("cannot replay {}", args.frames.display()))?;
        let processed = pipeline.process(&frame);
        out.write(&processed.residual)
            .with_context(|| format!("cannot write {}", args.out.display()))?;
        timing.record_frame(&processed.residual, processed.lost, 0, None);
        timing.record_decision(&processed.decision);
        if let Some(observer::schedule::Relinearisation::Done(_)) = pipeline.relinearise_if_due() {
            timing.relinearisations += 1;
        }
    }
    out.finish()
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    println!(
        "replayed {} frame(s): {} rejected, {} reinitialised, {} lost, {} re-linearisation(s); final psi0 {:.4} rad; alarms {}",
        timing.frames,
        timing.rejected,
        timing.reinitialised,
        timing.lost,
        timing.relinearisations,
        pipeline.psi0(),
        if pipeline.detects() {
            timing.alarms()
        } else {
            "off (no calibrated [detection] table)".to_owned()
        }
    );
    Ok(())
}
