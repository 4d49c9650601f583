//! `sitl-observer bridge`: runs `sitl-observer-bridge`, the binary of its own beside this one
//! (the MAVLink dialect it is built with takes a while, which no other command should wait for),
//! with the same arguments.

use std::ffi::OsString;
use std::os::unix::process::CommandExt;

use anyhow::{Context, Result, bail};

/// Arguments of `bridge`: all of them `sitl-observer-bridge`'s (`sitl-observer bridge --help`).
#[derive(Debug, clap::Args)]
#[command(disable_help_flag = true)]
pub struct Args {
    /// The bridge's arguments (`--mavlink ADDRESS`, `--instances LIST`, ...).
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    args: Vec<OsString>,
}

/// Runs `bridge`: becomes `sitl-observer-bridge`.
pub fn run(args: &Args) -> Result<()> {
    let exe = std::env::current_exe().context("cannot find the sitl-observer binary")?;
    let bridge = exe.with_file_name("sitl-observer-bridge");
    if !bridge.exists() {
        bail!(
            "sitl-observer bridge runs {}, which is not built: `cargo build --release -p sitl-observer-bridge` builds it beside this binary",
            bridge.display()
        );
    }
    // named as it was called, in its usage and errors
    let error = std::process::Command::new(&bridge)
        .arg0("sitl-observer bridge")
        .args(&args.args)
        .exec();
    Err(error).with_context(|| format!("cannot run {}", bridge.display()))
}
