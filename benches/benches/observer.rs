//! The observer's per-frame cost against the report's adaptive Runge-Kutta, in one run, and the
//! cost of pole placement. Run with `cargo bench -p benchmarks`.
//!
//! Before timing, it prints each method's error over one frame against a fine RK4 reference, so
//! that the speed ratio is read at known accuracy.

use benchmarks::{Controller, Drive, ReportRhs, dopri5, fixed_size_rhs, rk4};
use divan::{Bencher, black_box};
use faer::Mat;
use observer::config::Config;
use observer::design::Design;
use observer::discrete::discretise;
use observer::luenberger::Observer;
use observer::model::{StateVector, hover_input, hover_state};
use observer::output::outputs;
use observer::place::place;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// The report's frame period, s.
const FRAME: f64 = 3e-3;
/// The report's tolerances (relative, absolute).
const TOLERANCES: (f64, f64) = (1e-12, 1e-12);

fn frame_inputs() -> (StateVector, Drive) {
    let x0 = StateVector::from_fn(|i, _| 0.1 * (i as f64 + 1.0).sin());
    let w = Drive::from_fn(|i, _| 0.05 * (i as f64 * 0.7).cos());
    (x0, w)
}

fn print_accuracy() {
    let design = Design::new(&Config::default()).unwrap();
    let (f, g) = design.continuous();
    let (x0, w) = frame_inputs();
    let reference = rk4(&f, &g, &x0, &w, FRAME, 20_000);
    let d = discretise(&f, &g, 3000).unwrap();
    let exact = d.advance(&x0, &w);
    let adaptive = dopri5(
        fixed_size_rhs(&f, &g, &w),
        &x0,
        FRAME,
        TOLERANCES,
        Controller::Hairer,
    );
    let report = ReportRhs::new(&design, &w);
    let odeint = dopri5(
        |x| report.eval(x),
        &x0,
        FRAME,
        TOLERANCES,
        Controller::Odeint,
    );
    let rel = |x: &StateVector| (x - reference).norm() / reference.norm();
    eprintln!("accuracy over one 3 ms frame against RK4 with 20000 steps (relative 2-norm error):");
    eprintln!("  exact ZOH step (matrix exponential): {:.2e}", rel(&exact));
    eprintln!(
        "  adaptive Dormand-Prince, rtol = atol = 1e-12: {:.2e} ({} steps, {} evaluations)",
        rel(&adaptive.state),
        adaptive.steps,
        adaptive.evaluations
    );
    eprintln!(
        "  adaptive Dormand-Prince as the report ran it (Odeint control, dynamic matrices): {:.2e} ({} steps, {} evaluations)",
        rel(&odeint.state),
        odeint.steps,
        odeint.evaluations
    );
}

fn main() {
    print_accuracy();
    divan::main();
}

/// One frame by the exact discretisation (cached period): the product's per-frame observer cost.
#[divan::bench(name = "observer_step_exact", sample_count = 200, sample_size = 1000)]
fn observer_step(bencher: Bencher) {
    let design = Design::new(&Config::default()).unwrap();
    let ue = hover_input(&design.params);
    let mut obs = Observer::new(&design);
    let (x, _) = frame_inputs();
    let y = outputs(&design.params, &(hover_state([0.0; 3], 0.0) + x), &ue);
    obs.step(0, &ue, &y).unwrap();
    bencher.bench_local(|| {
        black_box(
            obs.step(black_box(3000), black_box(&ue), black_box(&y))
                .unwrap(),
        )
    });
}

/// One frame by adaptive Dormand-Prince at 1e-12 tolerances, at its best: fixed-size, the
/// forcing computed once, Hairer's step control (baseline).
#[divan::bench(
    name = "observer_step_dopri5_fixed_size",
    sample_count = 200,
    sample_size = 100
)]
fn observer_step_dopri5(bencher: Bencher) {
    let design = Design::new(&Config::default()).unwrap();
    let (f, g) = design.continuous();
    let (x0, w) = frame_inputs();
    let rhs = fixed_size_rhs(&f, &g, &w);
    bencher.bench_local(|| {
        black_box(dopri5(
            &rhs,
            black_box(&x0),
            FRAME,
            TOLERANCES,
            Controller::Hairer,
        ))
    });
}

/// One frame as the report ran it: Odeint's step control, `A x + B du + H (dy - x)` on dynamic,
/// allocating matrices (baseline).
#[divan::bench(
    name = "observer_step_dopri5_as_report",
    sample_count = 200,
    sample_size = 100
)]
fn observer_step_dopri5_report(bencher: Bencher) {
    let design = Design::new(&Config::default()).unwrap();
    let (x0, w) = frame_inputs();
    let report = ReportRhs::new(&design, &w);
    bencher.bench_local(|| {
        black_box(dopri5(
            |x| report.eval(x),
            black_box(&x0),
            FRAME,
            TOLERANCES,
            Controller::Odeint,
        ))
    });
}

/// A new frame period: the matrix exponential of the 28 x 28 augmented system (a cache miss).
#[divan::bench]
fn discretise_new_period(bencher: Bencher) {
    let design = Design::new(&Config::default()).unwrap();
    let (f, g) = design.continuous();
    bencher.bench_local(|| black_box(discretise(black_box(&f), black_box(&g), black_box(833))));
}

/// The report's design: H = place(A^T, I, -23 ... -12)^T (B of full rank: solved directly).
#[divan::bench]
fn place_report_case(bencher: Bencher) {
    let config = Config::default();
    bencher.bench_local(|| black_box(Design::new(black_box(&config)).unwrap()));
}

/// A generic n = 12, m = 3 placement with real and complex poles (Tits-Yang iteration).
#[divan::bench]
fn place_n12_m3(bencher: Bencher) {
    let (a, b, poles) = benchmarks::random_pair_n12_m3();
    bencher.bench_local(|| {
        black_box(place(black_box(a.as_ref()), black_box(b.as_ref()), &poles).unwrap())
    });
}

/// The dense faer calls one n = 12 placement makes, alone: the floor under `place_n12_m3`.
#[divan::bench_group]
mod faer_at_n12 {
    use super::*;

    fn matrix(rows: usize, cols: usize) -> Mat<f64> {
        let mut rng = StdRng::seed_from_u64(2);
        Mat::from_fn(rows, cols, |_, _| rng.random_range(-1.0..1.0))
    }

    /// Eigenvalues of a 12 x 12 (the check of the achieved poles).
    #[divan::bench]
    fn eigenvalues_12x12(bencher: Bencher) {
        let m = matrix(12, 12);
        bencher.bench_local(|| black_box(m.eigenvalues().unwrap()));
    }

    /// Singular values of a 12 x 12 (the eigenvector condition number).
    #[divan::bench]
    fn singular_values_12x12(bencher: Bencher) {
        let m = matrix(12, 12);
        bencher.bench_local(|| black_box(m.singular_values().unwrap()));
    }

    /// QR of a 12 x 9 with its full Q (one admissible subspace, once per pole).
    #[divan::bench]
    fn qr_with_q_12x9(bencher: Bencher) {
        let m = matrix(12, 9);
        bencher.bench_local(|| black_box(m.qr().compute_Q()));
    }

    /// LU of a 12 x 12 (a refresh of X^-1, and the gain).
    #[divan::bench]
    fn lu_12x12(bencher: Bencher) {
        let m = matrix(12, 12);
        bencher.bench_local(|| black_box(m.partial_piv_lu()));
    }
}
