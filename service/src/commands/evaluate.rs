//! `sitl-observer evaluate`: a detection campaign on the built-in simulator (every core), the
//! detector against the autopilot-like gate, as a table or one JSON object.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use campaign::flights::{CASES, FlightSpec};
use campaign::run::fly_all;
use campaign::score::{FalseAlarms, Report, Scores, report};
use observer::detection::FaultClass;
use service::flight::fly;
use service::settings::{SIMULATOR_CALIBRATION, Settings};

/// The shipped calibration, or the file given.
pub fn detection_settings(path: Option<&std::path::Path>) -> Result<Settings> {
    match path {
        Some(_) => Settings::load(path),
        None => Settings::from_toml_str(SIMULATOR_CALIBRATION)
            .context("the shipped calibration/simulator.toml is invalid"),
    }
}

/// Arguments of `evaluate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Faulty flights per fault and size (13 of them).
    #[arg(long, default_value_t = 50)]
    flights: usize,
    /// Fault-free flights (random missions of 1 to 5 minutes, flown to their landing).
    #[arg(long, default_value_t = 200)]
    fault_free: usize,
    /// Seed of the first flight; each flight's seed follows from it.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Threads (0: every core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Configuration with the `[detection]` table to evaluate (default: the shipped calibration
    /// of the built-in simulator); its vehicle is replaced by the simulator's.
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Print the report as one JSON object instead of tables.
    #[arg(long)]
    json: bool,
}

/// The campaign's flights: `fault_free` fault-free ones, then `flights` per case.
pub fn flights(seed: u64, fault_free: usize, flights: usize) -> Vec<FlightSpec> {
    let mut specs: Vec<FlightSpec> = (0..fault_free as u64)
        .map(|i| FlightSpec::fault_free(seed + i))
        .collect();
    for case in 0..CASES.len() {
        let base = seed + 1_000_000 * (case as u64 + 1);
        specs.extend((0..flights as u64).map(|i| FlightSpec::faulty(base + i, case)));
    }
    specs
}

/// Runs `evaluate`.
pub fn run(args: &Args) -> Result<()> {
    let settings = detection_settings(args.config.as_deref())?;
    if !settings.detection.enabled() {
        anyhow::bail!(
            "the configuration has no calibrated [detection] table: run `sitl-observer calibrate` first"
        );
    }
    let specs = flights(args.seed, args.fault_free, args.flights);
    let started = Instant::now();
    let total = specs.len();
    let fly = |spec: &FlightSpec| fly(spec, &settings);
    let outcomes = fly_all(&specs, args.threads, fly, |done| {
        if done % 50 == 0 || done == total {
            eprint!("\rflown {done}/{total} flights");
            let _ = std::io::stderr().flush();
        }
    })
    .context("cannot build the service's pipeline")?;
    eprintln!(" in {:.0} s", started.elapsed().as_secs_f64());
    let report = report(&outcomes);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", tables(&report, args));
    }
    Ok(())
}

fn delays(scores: &Scores, k: usize) -> String {
    scores.cases[k].delay_s.map_or("-".into(), |d| {
        format!("{:.3} / {:.3} / {:.3}", d.median, d.p95, d.max)
    })
}

/// The report as Markdown tables.
pub fn tables(report: &Report, args: &Args) -> String {
    let mut out = String::new();
    let mut line = |s: String| {
        out.push_str(&s);
        out.push('\n');
    };
    line(format!(
        "{} flights (seed {}): {} fault-free, {} per fault and size; {:.1} h of fault-free flight tested; {} faulty flight(s) landed before their window ended",
        report.flights,
        args.seed,
        report.fault_free_flights,
        args.flights,
        report.fault_free_hours,
        report.not_flown_through
    ));
    line(String::new());
    line("| fault | size | flights | detected within 5 s | delay median / p95 / max, s | named right | gate: detected | gate: delay median / p95 / max, s | gate: named right |".into());
    line("| --- | --- | --- | --- | --- | --- | --- | --- | --- |".into());
    for (k, case) in CASES.iter().enumerate() {
        let (d, g) = (&report.detector.cases[k], &report.gate.cases[k]);
        line(format!(
            "| {} | {} {} | {} | {:.1} % | {} | {:.1} % | {:.1} % | {} | {:.1} % |",
            case.kind.name(),
            case.size,
            case.unit,
            d.flights,
            100.0 * d.detection_rate,
            delays(&report.detector, k),
            100.0 * d.isolation_rate,
            100.0 * g.detection_rate,
            delays(&report.gate, k),
            100.0 * g.isolation_rate,
        ));
    }
    line(String::new());
    for (name, scores) in [("detector", &report.detector), ("gate", &report.gate)] {
        line(format!(
            "Classes named by the {name}'s first alarm within 5 s (rows: the fault injected):"
        ));
        line(String::new());
        let header: Vec<&str> = FaultClass::ALL.iter().map(|c| c.name()).collect();
        line(format!(
            "| fault | size | {} | missed |",
            header.join(" | ")
        ));
        line(format!(
            "| --- | --- |{}",
            " --- |".repeat(header.len() + 1)
        ));
        for s in &scores.cases {
            let cells: Vec<String> = header
                .iter()
                .chain(&["missed"])
                .map(|c| s.named[c].to_string())
                .collect();
            line(format!(
                "| {} | {} {} | {} |",
                s.case.kind.name(),
                s.case.size,
                s.case.unit,
                cells.join(" | ")
            ));
        }
        line(String::new());
    }
    line("False alarms in fault-free flight, per flight hour (count; 95 % upper bound):".into());
    line(String::new());
    let header: Vec<&str> = FaultClass::ALL.iter().map(|c| c.name()).collect();
    line(format!("| | all | {} |", header.join(" | ")));
    line(format!("| --- | --- |{}", " --- |".repeat(header.len())));
    for (name, scores) in [("detector", &report.detector), ("gate", &report.gate)] {
        let cell = |f: &FalseAlarms| format!("{:.2} ({}; {:.2})", f.per_hour, f.count, f.upper_95);
        let cells: Vec<String> = header
            .iter()
            .map(|c| cell(&scores.false_alarms_by_class[c]))
            .collect();
        line(format!(
            "| {name} | {} | {} |",
            cell(&scores.false_alarms),
            cells.join(" | ")
        ));
    }
    out
}
