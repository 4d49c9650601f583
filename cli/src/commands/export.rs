//! `sitl-observer export`: a recording's `run.mcap` as the files of earlier versions, for the
//! tools that read them: `frames.csv`, `residuals.csv` and the report's three text logs.

use std::path::PathBuf;

use anyhow::{Result, bail};
use recording::RunDir;

/// Arguments of `export`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The recording: a directory `serve --record` wrote, or its `run.mcap`.
    run: PathBuf,
    /// Where to write the files (default: beside the recording).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
}

/// Runs `export`.
pub fn run(args: &Args) -> Result<()> {
    let mcap = if args.run.is_dir() {
        RunDir::new(&args.run).mcap_path()
    } else {
        args.run.clone()
    };
    let out = match &args.out {
        Some(dir) => RunDir::create(dir)?,
        None => RunDir::new(mcap.parent().unwrap_or(&args.run)),
    };
    for file in [RunDir::FRAMES, RunDir::RESIDUALS] {
        let path = out.path().join(file);
        if path.exists() {
            bail!("{} exists: export writes new files", path.display());
        }
    }
    let read = recording::export::export(&mcap, &out)?;
    println!(
        "exported {} frame(s) of {} into {} (frames.csv, residuals.csv, the report's three logs); {} gap(s) in the recording, {} frame(s) missing",
        read.frames,
        mcap.display(),
        out.path().display(),
        read.gaps,
        read.missing
    );
    if let Some(reason) = read.cut_short {
        println!(
            "the recording ends before its index ({reason}): its recorder was stopped short; every whole frame before was exported"
        );
    }
    Ok(())
}
