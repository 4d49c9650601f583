//! Pole placement checked independently: the closed loop's eigenvalues are recomputed with
//! nalgebra (a different eigen-solver from the faer one the library uses) and matched to the poles.

use faer::linalg::solvers::Solve;
use faer::{Mat, c64};
use nalgebra::DMatrix;
use observer::place::{Method, PlaceError, PlaceOptions, place, place_with};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

fn random_matrix(rng: &mut StdRng, rows: usize, cols: usize) -> Mat<f64> {
    Mat::from_fn(rows, cols, |_, _| rng.random_range(-1.0..1.0))
}

/// Random poles: well separated, some complex pairs when asked.
fn random_poles(rng: &mut StdRng, n: usize, complex: bool) -> Vec<c64> {
    let mut poles: Vec<c64> = Vec::with_capacity(n);
    while poles.len() < n {
        let re = rng.random_range(-10.0..-0.5);
        let pair = complex && n - poles.len() >= 2 && rng.random_range(0.0..1.0) < 0.5;
        let candidate = if pair {
            c64::new(re, rng.random_range(0.5..5.0))
        } else {
            c64::new(re, 0.0)
        };
        if poles
            .iter()
            .any(|p| (p - candidate).norm() < 0.2 || (p - candidate.conj()).norm() < 0.2)
        {
            continue;
        }
        poles.push(candidate);
        if pair {
            poles.push(candidate.conj());
        }
    }
    poles
}

/// Eigenvalues of A - B K by nalgebra, each matched to the nearest requested pole; the largest
/// relative error.
fn independent_relative_error(a: &Mat<f64>, b: &Mat<f64>, k: &Mat<f64>, poles: &[c64]) -> f64 {
    let n = a.nrows();
    let to_na = |m: &Mat<f64>| DMatrix::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)]);
    let closed = to_na(a) - to_na(b) * to_na(k);
    let eig: Vec<c64> = nalgebra::Schur::try_new(closed, f64::EPSILON, 100_000)
        .expect("nalgebra's Schur iteration converges")
        .complex_eigenvalues()
        .iter()
        .map(|z| c64::new(z.re, z.im))
        .collect();
    assert_eq!(eig.len(), n);
    let mut taken = vec![false; n];
    let mut worst = 0.0f64;
    for p in poles {
        let (j, d) = eig
            .iter()
            .enumerate()
            .filter(|(j, _)| !taken[*j])
            .map(|(j, e)| (j, (e - p).norm()))
            .min_by(|x, y| x.1.total_cmp(&y.1))
            .unwrap();
        taken[j] = true;
        worst = worst.max(d / p.norm());
    }
    worst
}

/// A random controllable pair with a known well-conditioned solution: A = X0 Lambda X0^-1 + B K0,
/// X0 a random orthogonal matrix perturbed by 25 %, so that poles are placeable to machine
/// precision whatever m (for m = 1 the gain is unique and must be K0).
fn random_system(rng: &mut StdRng, n: usize, m: usize, poles: &[c64]) -> (Mat<f64>, Mat<f64>) {
    let q = random_matrix(rng, n, n).qr().compute_Q();
    let x0 = &q + random_matrix(rng, n, n) * faer::Scale(0.25);
    let mut lambda = Mat::<f64>::zeros(n, n);
    let mut i = 0;
    while i < n {
        let p = poles[i];
        lambda[(i, i)] = p.re;
        if p.im != 0.0 {
            lambda[(i + 1, i + 1)] = p.re;
            lambda[(i, i + 1)] = p.im.abs();
            lambda[(i + 1, i)] = -p.im.abs();
            i += 1;
        }
        i += 1;
    }
    let closed = x0
        .partial_piv_lu()
        .solve_transpose((&x0 * &lambda).transpose())
        .transpose()
        .to_owned();
    let b = random_matrix(rng, n, m);
    let a = closed + &b * random_matrix(rng, m, n);
    (a, b)
}

#[test]
fn random_controllable_systems_are_placed_to_1e_9() {
    let mut rng = StdRng::seed_from_u64(0x5eed);
    let mut cases = 0;
    for method in [Method::TitsYang, Method::Knv0] {
        for n in 2..=12 {
            for m in 1..=4.min(n) {
                for complex in [false, true] {
                    for _ in 0..4 {
                        let poles = random_poles(&mut rng, n, complex);
                        let (a, b) = random_system(&mut rng, n, m, &poles);
                        let options = PlaceOptions {
                            method,
                            ..PlaceOptions::default()
                        };
                        let placed = place_with(a.as_ref(), b.as_ref(), &poles, &options)
                            .unwrap_or_else(|e| panic!("n={n} m={m} {method:?}: {e}"));
                        assert_eq!((placed.gain.nrows(), placed.gain.ncols()), (m, n));
                        let err = independent_relative_error(&a, &b, &placed.gain, &poles);
                        assert!(
                            err <= 1e-9,
                            "n={n} m={m} complex={complex} {method:?}: error {err:e}, cond {:e}",
                            placed.cond
                        );
                        assert!(placed.max_relative_error <= 1e-9);
                        assert!(placed.cond >= 1.0 && placed.cond.is_finite());
                        cases += 1;
                    }
                }
            }
        }
    }
    assert!(cases > 600);
}

#[test]
fn generic_random_pairs_with_several_inputs_are_placed() {
    // plain random (A, B): conditioning is whatever it is; with 3 or 4 inputs it stays moderate
    let mut rng = StdRng::seed_from_u64(7);
    for n in 4..=12 {
        for m in 3..=4 {
            let a = random_matrix(&mut rng, n, n);
            let b = random_matrix(&mut rng, n, m);
            let poles = random_poles(&mut rng, n, true);
            let placed = place(a.as_ref(), b.as_ref(), &poles).unwrap();
            let err = independent_relative_error(&a, &b, &placed.gain, &poles);
            assert!(err <= 1e-9, "n={n} m={m}: {err:e} cond {:e}", placed.cond);
        }
    }
}

#[test]
fn both_methods_reach_the_same_optimum_and_improve_on_the_start() {
    let mut rng = StdRng::seed_from_u64(11);
    for (n, m) in [(6, 2), (8, 3), (12, 3), (10, 4)] {
        let a = random_matrix(&mut rng, n, n);
        let b = random_matrix(&mut rng, n, m);
        let poles = random_poles(&mut rng, n, false);
        let tight = |method| PlaceOptions {
            method,
            max_iterations: 1000,
            tolerance: 1e-12,
        };
        let ty = place_with(a.as_ref(), b.as_ref(), &poles, &tight(Method::TitsYang)).unwrap();
        let knv = place_with(a.as_ref(), b.as_ref(), &poles, &tight(Method::Knv0)).unwrap();
        let start = place_with(
            a.as_ref(),
            b.as_ref(),
            &poles,
            &PlaceOptions {
                max_iterations: 0,
                ..tight(Method::TitsYang)
            },
        )
        .unwrap();
        assert_eq!(start.iterations, 0);
        assert!(ty.iterations > 0 && knv.iterations > 0);
        assert!(
            (ty.cond / knv.cond - 1.0).abs() < 1e-2,
            "n={n} m={m}: TY {} KNV0 {}",
            ty.cond,
            knv.cond
        );
        assert!(
            ty.cond <= start.cond * (1.0 + 1e-9),
            "n={n} m={m}: {} > start {}",
            ty.cond,
            start.cond
        );
    }
}

#[test]
fn repeated_poles_up_to_rank_b_are_placed_semisimple() {
    let mut rng = StdRng::seed_from_u64(3);
    let (n, m) = (6, 3);
    let poles: Vec<c64> = [-1.0, -1.0, -1.0, -2.0, -2.0, -3.0]
        .map(|p| c64::new(p, 0.0))
        .to_vec();
    let distinct = [-1.0, -1.5, -2.0, -2.5, -3.0, -3.5].map(|p| c64::new(p, 0.0));
    let (a, b) = random_system(&mut rng, n, m, &distinct);
    let placed = place(a.as_ref(), b.as_ref(), &poles).unwrap();
    // independent check: a pole of multiplicity k leaves exactly k singular values of
    // A - B K - lambda I at zero (a semisimple eigenvalue, not a Jordan block)
    let to_na = |m: &Mat<f64>| DMatrix::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)]);
    let closed = to_na(&a) - to_na(&b) * to_na(&placed.gain);
    for (pole, multiplicity) in [(-1.0, 3), (-2.0, 2), (-3.0, 1)] {
        let shifted = &closed - DMatrix::identity(n, n) * pole;
        let mut sv: Vec<f64> = shifted.singular_values().iter().copied().collect();
        sv.sort_by(f64::total_cmp);
        let scale = closed.norm();
        assert!(sv[multiplicity - 1] < 1e-12 * scale, "pole {pole}: {sv:?}");
        assert!(
            sv[multiplicity] > 1e-3 * scale,
            "pole {pole} has multiplicity {multiplicity}: {sv:?}"
        );
    }
}

#[test]
fn full_rank_b_is_solved_directly_and_identity_gives_a_minus_diag() {
    let mut rng = StdRng::seed_from_u64(5);
    let n = 7;
    let a = random_matrix(&mut rng, n, n);
    let poles: Vec<c64> = (0..n).map(|i| c64::new(-(i as f64) - 1.5, 0.0)).collect();
    let identity = Mat::<f64>::identity(n, n);
    let placed = place(a.as_ref(), identity.as_ref(), &poles).unwrap();
    assert_eq!(placed.iterations, 0);
    assert_eq!(placed.cond, 1.0);
    for i in 0..n {
        for j in 0..n {
            let expected = a[(i, j)] - if i == j { poles[i].re } else { 0.0 };
            assert_eq!(placed.gain[(i, j)], expected, "K[{i}][{j}]");
        }
    }
    // any invertible B, complex pairs in any order
    let b = random_matrix(&mut rng, n, n);
    let poles = [
        c64::new(-1.0, 2.0),
        c64::new(-4.0, 0.0),
        c64::new(-1.0, -2.0),
        c64::new(-2.0, -0.5),
        c64::new(-3.0, 0.0),
        c64::new(-2.0, 0.5),
        c64::new(-6.0, 0.0),
    ];
    let placed = place(a.as_ref(), b.as_ref(), &poles).unwrap();
    assert!(independent_relative_error(&a, &b, &placed.gain, &poles) < 1e-12);
    for (want, got) in poles.iter().zip(&placed.computed_poles) {
        assert!(
            (want - got).norm() < 1e-10,
            "computed_poles follow the requested order"
        );
    }
}

fn reject(a: &Mat<f64>, b: &Mat<f64>, poles: &[c64]) -> PlaceError {
    let err = place(a.as_ref(), b.as_ref(), poles).unwrap_err();
    assert!(!err.to_string().is_empty());
    err
}

fn reals(p: &[f64]) -> Vec<c64> {
    p.iter().map(|&x| c64::new(x, 0.0)).collect()
}

#[test]
fn bad_input_is_refused_with_a_named_reason() {
    let mut rng = StdRng::seed_from_u64(9);
    let a = random_matrix(&mut rng, 4, 4);
    let b = random_matrix(&mut rng, 4, 2);
    let poles = reals(&[-1.0, -2.0, -3.0, -4.0]);

    assert_eq!(
        reject(&a, &b, &poles[..3]),
        PlaceError::PoleCount { got: 3, n: 4 }
    );
    assert!(matches!(
        reject(&random_matrix(&mut rng, 4, 3), &b, &poles),
        PlaceError::NotSquare { rows: 4, cols: 3 }
    ));
    assert!(matches!(
        reject(&a, &random_matrix(&mut rng, 3, 2), &poles),
        PlaceError::RowMismatch { b_rows: 3, n: 4 }
    ));
    assert!(matches!(
        reject(&a, &random_matrix(&mut rng, 4, 5), &poles),
        PlaceError::InputCount { m: 5, n: 4 }
    ));
    assert!(matches!(
        reject(&a, &Mat::zeros(4, 0), &poles),
        PlaceError::InputCount { m: 0, .. }
    ));

    let mut bad = a.clone();
    bad[(2, 1)] = f64::NAN;
    assert!(matches!(
        reject(&bad, &b, &poles),
        PlaceError::NonFiniteEntry {
            matrix: "A",
            row: 2,
            col: 1,
            ..
        }
    ));
    let mut bad = b.clone();
    bad[(0, 1)] = f64::INFINITY;
    assert!(matches!(
        reject(&a, &bad, &poles),
        PlaceError::NonFiniteEntry {
            matrix: "B",
            row: 0,
            col: 1,
            ..
        }
    ));
    let mut bad_poles = poles.clone();
    bad_poles[3] = c64::new(f64::NAN, 0.0);
    assert!(matches!(
        reject(&a, &b, &bad_poles),
        PlaceError::NonFinitePole { index: 3, .. }
    ));

    let lonely = vec![
        c64::new(-1.0, 1.0),
        c64::new(-1.0, 2.0),
        c64::new(-3.0, 0.0),
        c64::new(-4.0, 0.0),
    ];
    assert!(matches!(
        reject(&a, &b, &lonely),
        PlaceError::MissingConjugate { index: 0, .. }
    ));

    let triple = reals(&[-1.0, -1.0, -1.0, -2.0]);
    assert!(matches!(
        reject(&a, &b, &triple),
        PlaceError::MultiplicityExceedsRank {
            multiplicity: 3,
            rank: 2,
            ..
        }
    ));
    // rank counts, not columns: two equal columns give rank 1
    let b_dup = Mat::from_fn(4, 2, |i, _| b[(i, 0)]);
    assert!(matches!(
        reject(&a, &b_dup, &reals(&[-1.0, -1.0, -2.0, -3.0])),
        PlaceError::MultiplicityExceedsRank { rank: 1, .. }
    ));

    assert_eq!(reject(&a, &Mat::zeros(4, 2), &poles), PlaceError::ZeroInput);

    // a mode at +0.5 that B cannot reach
    let mut a_unc = Mat::<f64>::zeros(4, 4);
    for i in 0..3 {
        for j in 0..3 {
            a_unc[(i, j)] = a[(i, j)];
        }
    }
    a_unc[(3, 3)] = 0.5;
    let mut b_unc = b.clone();
    b_unc[(3, 0)] = 0.0;
    b_unc[(3, 1)] = 0.0;
    match reject(&a_unc, &b_unc, &poles) {
        PlaceError::Uncontrollable { modes } => {
            assert_eq!(modes.len(), 1);
            assert!((modes[0] - c64::new(0.5, 0.0)).norm() < 1e-12);
        }
        other => panic!("expected Uncontrollable, got {other:?}"),
    }
}

/// The chain of integrators driven at its end, placed at -1, ..., -n: the closed loop is the
/// companion matrix of (s + 1) ... (s + n), Wilkinson's polynomial at n = 20, whose roots no
/// floating-point gain can place. The placement succeeds and says so.
fn wilkinson(n: usize) -> (Mat<f64>, Mat<f64>, Vec<c64>) {
    let a = Mat::from_fn(n, n, |i, j| if j == i + 1 { 1.0 } else { 0.0 });
    let b = Mat::from_fn(n, 1, |i, _| if i == n - 1 { 1.0 } else { 0.0 });
    (a, b, (1..=n).map(|i| c64::new(-(i as f64), 0.0)).collect())
}

#[test]
fn missed_poles_are_reported_and_well_placed_ones_are_not() {
    let (a, b, poles) = wilkinson(16);
    let placed = place(a.as_ref(), b.as_ref(), &poles).unwrap();
    assert!(placed.max_relative_error > 0.1);
    let missed = placed.missed_poles(&poles);
    assert!(!missed.is_empty());
    for i in missed {
        assert!((placed.computed_poles[i] - poles[i]).norm() > 0.1 * poles[i].norm());
    }
    let (a, b, poles) = wilkinson(6);
    let placed = place(a.as_ref(), b.as_ref(), &poles).unwrap();
    assert!(placed.missed_poles(&poles).is_empty());
    assert!(independent_relative_error(&a, &b, &placed.gain, &poles) < 1e-9);
}

#[test]
fn rank_deficient_b_is_placed_through_its_range() {
    // three columns spanning one direction: the placement is the single-input one, with the
    // minimum-norm split of the gain over the columns
    let mut rng = StdRng::seed_from_u64(13);
    let poles = random_poles(&mut rng, 5, true);
    let (a, b1) = random_system(&mut rng, 5, 1, &poles);
    let b = Mat::from_fn(5, 3, |i, j| b1[(i, 0)] * [1.0, 2.0, -1.0][j]);
    let placed = place(a.as_ref(), b.as_ref(), &poles).unwrap();
    assert_eq!((placed.gain.nrows(), placed.gain.ncols()), (3, 5));
    assert!(independent_relative_error(&a, &b, &placed.gain, &poles) < 1e-9);
    // minimum norm: each column of K is proportional to the combination [1, 2, -1]
    for j in 0..5 {
        let k0 = placed.gain[(0, j)];
        assert!((placed.gain[(1, j)] - 2.0 * k0).abs() < 1e-9 * k0.abs().max(1.0));
        assert!((placed.gain[(2, j)] + k0).abs() < 1e-9 * k0.abs().max(1.0));
    }
}
