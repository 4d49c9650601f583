//! `sitl-observer`: the diagnostic observer for quadrotors flown in ArduPilot SITL.

mod commands;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Real-time diagnostic observer for quadrotors flown in ArduPilot SITL.
#[derive(Debug, Parser)]
#[command(name = "sitl-observer", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Place the poles of A - B K for any controllable pair and print K with its diagnostics as JSON.
    Place(commands::place::Args),
    /// Design the quadrotor's observer gain H and print it with its placed eigenvalues.
    Gain(commands::gain::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_target(false)
        .init();
    let result = match cli.command {
        Command::Place(args) => commands::place::run(&args),
        Command::Gain(args) => commands::gain::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
