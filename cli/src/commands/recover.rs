//! `sitl-observer recover`: a recording whose recorder was killed (`kill -9`, a full disk) made
//! whole again: every frame, gap and alarm it holds, in a complete MCAP file with its index, which
//! any MCAP reader opens. The cut file is kept beside it.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};

/// Arguments of `recover`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The recording's `run.mcap`.
    file: PathBuf,
}

/// Runs `recover`.
pub fn run(args: &Args) -> Result<()> {
    let mut cut = args.file.clone().into_os_string();
    cut.push(".cut");
    let cut = PathBuf::from(cut);
    if cut.exists() {
        bail!("{} exists: a recovery was begun before", cut.display());
    }
    std::fs::rename(&args.file, &cut)
        .with_context(|| format!("cannot move {} aside", args.file.display()))?;
    match recording::export::recover(&cut, &args.file) {
        Ok(read) => {
            println!(
                "{}: {} frame(s), {} gap(s) ({} frame(s) missing), indexed; the cut file is {} ({})",
                args.file.display(),
                read.frames,
                read.gaps,
                read.missing,
                cut.display(),
                read.cut_short
                    .map_or("it was whole".to_owned(), |r| format!("it ended: {r}"))
            );
            Ok(())
        }
        Err(e) => {
            // leave things as they were
            let _ = std::fs::remove_file(&args.file);
            let _ = std::fs::rename(&cut, &args.file);
            Err(e.into())
        }
    }
}
