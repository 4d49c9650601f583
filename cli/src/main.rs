//! `sitl-observer`: the diagnostic observer for quadrotors flown in ArduPilot SITL.

mod commands;

use std::io::IsTerminal;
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
    /// Answer every frame of a SITL instance with its residual, until SIGINT or SIGTERM.
    Serve(commands::serve::Args),
    /// Run the service's pipeline offline over a recording's frames (run.mcap or frames.csv).
    Replay(commands::replay::Args),
    /// Write a recording's run.mcap as frames.csv, residuals.csv and the report's three logs.
    Export(commands::export::Args),
    /// Make a recording whose recorder was killed whole again (indexed, every whole frame).
    Recover(commands::recover::Args),
    /// Print a SITL instance's residuals at a readable rate.
    Watch(commands::watch::Args),
    /// Serve a SITL instance's live web page; optionally Foxglove, MCAP and PlotJuggler too.
    Dashboard(commands::dashboard::Args),
    /// Draw a recording's figures: measurement, estimate and residual per channel, faults and alarms shaded.
    Plot(commands::plot::Args),
    /// Fly the built-in quadrotor's mission with a fault against the observer service, and sum up.
    Demo(commands::demo::Args),
    /// Learn the fault detector's [detection] table from fault-free flights.
    Calibrate(commands::calibrate::Args),
    /// Learn the vehicle's model ([vehicle]) from recordings of its fault-free flights.
    Identify(commands::identify::Args),
    /// Measure fault detection on a campaign of simulated flights against the autopilot's gate.
    Evaluate(commands::evaluate::Args),
    /// Run the built-in quadrotor as ArduPilot SITL's JSON physics backend.
    Sim(commands::sim::Args),
    /// Measure the frame round trip through the service against UDP loopback and raw iceoryx2.
    Bench(commands::bench::Args),
    /// Send the residuals and alarms to a ground station over MAVLink (runs
    /// sitl-observer-bridge, built on its own: `cargo build --release -p sitl-observer-bridge`).
    Bridge(commands::bridge::Args),
    /// One side of a `bench` round trip (spawned by `bench`).
    #[command(hide = true)]
    BenchPeer(commands::bench_peer::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_target(false)
        .with_ansi(std::io::stderr().is_terminal())
        .init();
    // iceoryx2's own warnings (no config file, a stale service being cleaned) are not the user's
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let result = match cli.command {
        Command::Place(args) => commands::place::run(&args),
        Command::Gain(args) => commands::gain::run(&args),
        Command::Serve(args) => commands::serve::run(&args),
        Command::Replay(args) => commands::replay::run(&args),
        Command::Export(args) => commands::export::run(&args),
        Command::Recover(args) => commands::recover::run(&args),
        Command::Watch(args) => commands::watch::run(&args),
        Command::Dashboard(args) => commands::dashboard::run(&args),
        Command::Plot(args) => commands::plot::run(&args),
        Command::Demo(args) => commands::demo::run(&args),
        Command::Calibrate(args) => commands::calibrate::run(&args),
        Command::Identify(args) => commands::identify::run(&args),
        Command::Evaluate(args) => commands::evaluate::run(&args),
        Command::Sim(args) => commands::sim::run(&args),
        Command::Bench(args) => commands::bench::run(&args),
        Command::BenchPeer(args) => commands::bench_peer::run(&args),
        Command::Bridge(args) => commands::bridge::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
