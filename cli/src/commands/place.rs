//! `sitl-observer place --input FILE.json`: pole placement for an arbitrary (A, B).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use faer::{Mat, c64};
use observer::config::Pole;
use observer::place::{Method, PlaceOptions, Placement, place_with};
use serde::{Deserialize, Serialize};

/// Arguments of `place`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// JSON file `{"A": [[...]], "B": [[...]], "poles": [...]}`: row-major matrices, each pole a
    /// number or `[re, im]` (complex poles with their conjugates).
    #[arg(long, value_name = "FILE.json")]
    input: PathBuf,
    /// How to choose the closed-loop eigenvectors when B has several independent columns.
    #[arg(long, value_enum, default_value = "tits-yang")]
    method: MethodArg,
    /// Most sweeps of the eigenvector iteration.
    #[arg(long, default_value_t = PlaceOptions::default().max_iterations)]
    max_iterations: usize,
    /// Stop when a sweep raises ln|det X| by less than this.
    #[arg(long, default_value_t = PlaceOptions::default().tolerance)]
    tolerance: f64,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum MethodArg {
    TitsYang,
    Knv0,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Problem {
    #[serde(rename = "A")]
    a: Vec<Vec<f64>>,
    #[serde(rename = "B")]
    b: Vec<Vec<f64>>,
    poles: Vec<Pole>,
}

#[derive(Debug, Serialize)]
struct Answer {
    #[serde(rename = "K")]
    k: Vec<Vec<f64>>,
    computed_poles: Vec<[f64; 2]>,
    cond: f64,
    iterations: usize,
    max_relative_error: f64,
    method: Method,
    warnings: Vec<String>,
}

/// Runs `place`: reads the problem, places, prints one JSON object on stdout.
pub fn run(args: &Args) -> Result<()> {
    let text = std::fs::read_to_string(&args.input)
        .with_context(|| format!("cannot read {}", args.input.display()))?;
    let problem: Problem = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a valid placement problem", args.input.display()))?;
    let a = matrix("A", &problem.a)?;
    let b = matrix("B", &problem.b)?;
    let poles: Vec<c64> = problem.poles.iter().map(|p| p.value()).collect();
    let method = match args.method {
        MethodArg::TitsYang => Method::TitsYang,
        MethodArg::Knv0 => Method::Knv0,
    };
    let options = PlaceOptions {
        method,
        max_iterations: args.max_iterations,
        tolerance: args.tolerance,
    };
    let placement =
        place_with(a.as_ref(), b.as_ref(), &poles, &options).context("pole placement failed")?;
    let answer = answer(&placement, &poles, method);
    println!("{}", serde_json::to_string(&answer)?);
    Ok(())
}

fn answer(placement: &Placement, poles: &[c64], method: Method) -> Answer {
    let k = &placement.gain;
    let warnings = placement
        .missed_poles(poles)
        .into_iter()
        .map(|i| {
            let (want, got) = (poles[i], placement.computed_poles[i]);
            format!(
                "pole {i} requested {}{:+}i was placed at {}{:+}i (more than 10 % away)",
                want.re, want.im, got.re, got.im
            )
        })
        .collect();
    Answer {
        k: (0..k.nrows())
            .map(|i| (0..k.ncols()).map(|j| k[(i, j)]).collect())
            .collect(),
        computed_poles: placement
            .computed_poles
            .iter()
            .map(|z| super::pair(*z))
            .collect(),
        cond: placement.cond,
        iterations: placement.iterations,
        max_relative_error: placement.max_relative_error,
        method,
        warnings,
    }
}

/// A row-major nested list as a matrix; every row must have the same length.
fn matrix(name: &str, rows: &[Vec<f64>]) -> Result<Mat<f64>> {
    let cols = rows.first().map_or(0, Vec::len);
    if let Some((i, row)) = rows.iter().enumerate().find(|(_, r)| r.len() != cols) {
        bail!(
            "{name} is ragged: row {i} has {} entries, row 0 has {cols}",
            row.len()
        );
    }
    Ok(Mat::from_fn(rows.len(), cols, |i, j| rows[i][j]))
}
