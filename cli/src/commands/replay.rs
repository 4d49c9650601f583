//! `sitl-observer replay`: the service's pipeline over a recording's frames, offline.

use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;

use anyhow::{Context, Result};
use recording::FramesFile;
use recording::residuals_csv::ResidualsCsv;
use service::frame_loop::{FrameLoop, LoopError};
use service::pipeline::Pipeline;
use service::settings::Settings;
use service::sinks::residuals_file::ResidualsFile;
use service::sources::recording::RecordedFrames;

/// Arguments of `replay`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Frames to replay: the `run.mcap` of `serve --record`, or a `frames.csv` (`export`'s, an
    /// earlier version's, or any file with its columns).
    #[arg(long, value_name = "FILE.mcap|FILE.csv")]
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
    let pipeline = Pipeline::new(&settings).context("cannot design the observer")?;
    // the recording's errors name its file, its line and what is wrong
    let mut frames = RecordedFrames(FramesFile::open(&args.frames)?);
    let writing = || format!("cannot write {}", args.out.display());
    let output =
        File::create(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut out = ResidualsFile(ResidualsCsv::new(BufWriter::new(output)).with_context(writing)?);
    let mut frame_loop = FrameLoop::offline(pipeline);
    match frame_loop.run(&mut frames, &mut [&mut out], &|_| false) {
        Ok(()) => {}
        Err(LoopError::Source(e)) => return Err(e.into()),
        Err(LoopError::Sink(e)) => return Err(e).with_context(writing),
    }
    out.0.finish().with_context(writing)?;
    if let Some(reason) = frames.0.cut_short() {
        tracing::warn!(
            "{} ends before its index ({reason}): its recorder was stopped short; every whole frame before was replayed",
            args.frames.display()
        );
    }
    let (timing, pipeline) = (frame_loop.timing(), frame_loop.pipeline());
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
