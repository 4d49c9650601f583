//! The accuracy of pole placement on a fixed set of random problems, for comparing two versions of
//! `observer::place`: one line per problem (`n,m,seed,cond,max_relative_error,iterations`), then
//! a summary on stderr.
//!
//! `cargo run --release -p observer --example place_accuracy > place.csv`
//!
//! The set: plain random pairs (entries uniform in [-1, 1]) with n = 4 ... 12 states and m = 2, 3, 4
//! inputs, 40 seeds each, half with complex pairs among the poles (as `place_n12_m3`).

use faer::{Mat, c64};
use observer::place::place;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

fn random_matrix(rng: &mut StdRng, rows: usize, cols: usize) -> Mat<f64> {
    Mat::from_fn(rows, cols, |_, _| rng.random_range(-1.0..1.0))
}

/// Real poles spread over [-10, -0.5], and complex pairs for every other seed.
fn poles(rng: &mut StdRng, n: usize, complex: bool) -> Vec<c64> {
    let mut poles = Vec::with_capacity(n);
    while poles.len() < n {
        let re = rng.random_range(-10.0..-0.5);
        if complex && n - poles.len() >= 2 && rng.random_range(0.0..1.0) < 0.4 {
            let im = rng.random_range(0.5..5.0);
            poles.extend([c64::new(re, im), c64::new(re, -im)]);
        } else {
            poles.push(c64::new(re, 0.0));
        }
    }
    poles
}

fn main() {
    println!("n,m,seed,cond,max_relative_error,iterations");
    let (mut conds, mut errors, mut sweeps) = (Vec::new(), Vec::new(), Vec::new());
    for n in 4..=12 {
        for m in 2..=4 {
            for seed in 0..40u64 {
                let mut rng = StdRng::seed_from_u64(seed * 1000 + n as u64 * 10 + m as u64);
                let a = random_matrix(&mut rng, n, n);
                let b = random_matrix(&mut rng, n, m);
                let p = poles(&mut rng, n, seed % 2 == 1);
                match place(a.as_ref(), b.as_ref(), &p) {
                    Ok(placed) => {
                        println!(
                            "{n},{m},{seed},{:.6e},{:.3e},{}",
                            placed.cond, placed.max_relative_error, placed.iterations
                        );
                        conds.push(placed.cond);
                        errors.push(placed.max_relative_error);
                        sweeps.push(placed.iterations as f64);
                    }
                    Err(e) => println!("{n},{m},{seed},refused: {e},,"),
                }
            }
        }
    }
    let quantile = |v: &mut Vec<f64>, q: f64| {
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * q).round() as usize]
    };
    eprintln!(
        "{} placements: cond median {:.4e}, max {:.4e}; max relative error median {:.3e}, max {:.3e}; sweeps median {}, max {}",
        conds.len(),
        quantile(&mut conds, 0.5),
        quantile(&mut conds, 1.0),
        quantile(&mut errors, 0.5),
        quantile(&mut errors, 1.0),
        quantile(&mut sweeps, 0.5),
        quantile(&mut sweeps, 1.0),
    );
}
