//! `sitl-observer gain [--config FILE.toml]`: the quadrotor's observer gain, readable.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result};
use observer::config::Config;
use observer::design::Design;
use observer::output::Output;
use observer::state::State;
use serde::Serialize;
use service::settings::Settings;

/// Arguments of `gain`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Configuration file (TOML, as for `serve`); without it, the report's drone, poles -23 ... -12,
    /// the sensor channels, psi0 = 0.
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Print one JSON object instead of tables.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct GainJson {
    psi0: f64,
    measured: Vec<Output>,
    rank: usize,
    #[serde(rename = "H")]
    h: Vec<Vec<f64>>,
    requested_poles: Vec<[f64; 2]>,
    eigenvalues: Vec<[f64; 2]>,
    cond: f64,
    iterations: usize,
    max_relative_error: f64,
}

/// Runs `gain`.
pub fn run(args: &Args) -> Result<()> {
    let config = Settings::load(args.config.as_deref())?.observer_config();
    let design = Design::new(&config).context("cannot design the observer")?;
    let eig = design.observer_eigenvalues()?;
    if args.json {
        let h = &design.h;
        let out = GainJson {
            psi0: design.psi0,
            measured: design.measured.clone(),
            rank: design.rank,
            h: (0..h.nrows())
                .map(|i| (0..h.ncols()).map(|j| h[(i, j)]).collect())
                .collect(),
            requested_poles: config.poles().into_iter().map(super::pair).collect(),
            eigenvalues: design
                .placement
                .computed_poles
                .iter()
                .map(|z| super::pair(*z))
                .collect(),
            cond: design.placement.cond,
            iterations: design.placement.iterations,
            max_relative_error: design.placement.max_relative_error,
        };
        println!("{}", serde_json::to_string(&out)?);
    } else {
        print!("{}", report(&design, &config, &eig));
    }
    Ok(())
}

fn report(design: &Design, config: &Config, eig: &[faer::c64]) -> String {
    let mut s = String::new();
    let p = design.measured.len();
    let _ = writeln!(
        s,
        "Observer gain H ({} states x {p} measured channels), hover at psi0 = {} rad, {} placement",
        design.h.nrows(),
        design.psi0,
        config.observer.method
    );
    if design.rank < p {
        let _ = writeln!(
            s,
            "{} independent directions among them: redundant or blind channels share the correction of least norm",
            design.rank
        );
    }
    let _ = write!(s, "{:>7}", "");
    for c in &design.measured {
        let _ = write!(s, "{:>11}", c.name());
    }
    let _ = writeln!(s);
    for (i, c) in State::ALL.iter().enumerate() {
        let _ = write!(s, "{:>7}", c.name());
        for j in 0..p {
            let _ = write!(s, "{:>11.4}", design.h[(i, j)]);
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s, "\nEigenvalues of A - H C (requested -> placed):");
    for (want, got) in config.poles().iter().zip(&design.placement.computed_poles) {
        let _ = writeln!(
            s,
            "  {:>9.4}{:+.4}i -> {:>12.8}{:+.8}i",
            want.re, want.im, got.re, got.im
        );
    }
    let _ = writeln!(
        s,
        "\neigenvector condition number {:.4}, {} iteration(s), largest relative pole error {:.2e}",
        design.placement.cond, design.placement.iterations, design.placement.max_relative_error
    );
    let spread = eig.iter().map(|e| e.re).fold(f64::NEG_INFINITY, f64::max);
    let _ = writeln!(
        s,
        "slowest observer mode {:.4} 1/s (time constant {:.1} ms)",
        spread,
        -1000.0 / spread
    );
    s
}
