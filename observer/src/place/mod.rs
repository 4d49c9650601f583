//! Pole placement by state feedback: find K with eig(A - B K) equal to the requested poles.
//!
//! For a multi-input pair the gain is not unique; among the gains that place the poles this picks
//! one whose closed-loop eigenvector matrix X is well conditioned, so that the placed poles are
//! insensitive to perturbations. It follows
//!
//! - J. Kautsky, N. K. Nichols, P. Van Dooren, "Robust pole assignment in linear state feedback",
//!   Int. J. Control 41(5), 1985 (method 0: rank-one updates of X), and
//! - A. L. Tits, Y. Yang, "Globally convergent algorithms for robust pole assignment by state
//!   feedback", IEEE Trans. Automatic Control 41(10), 1996 (rank-two updates, complex pairs),
//!
//! both of which maximise |det X| over unit eigenvectors, each in its admissible subspace
//! `S_j = null(U1^T (A - lambda_j I))` where `B = [U0 U1] [Z; 0]`. Then `A - B K = X Lambda X^-1`
//! gives `K = Z^+ U0^T (A - X Lambda X^-1)`. A B of full rank n is solved directly:
//! `K = B^-1 (A - Lambda)`.
//!
//! The observer gain follows by duality: `H = place(A^T, C^T, poles)^T` places eig(A - H C).

mod controllability;
mod eigenvectors;
mod subspaces;

use faer::prelude::*;
use faer::{Mat, MatRef, c64};

use eigenvectors::Slot;

/// How the closed-loop eigenvectors are chosen when B has more than one independent column.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Tits-Yang rank-two updates for pairs of real poles and for complex pairs.
    #[default]
    TitsYang,
    /// Kautsky-Nichols-Van Dooren method 0 (rank-one updates) for real poles; Tits-Yang's update
    /// for complex pairs, which method 0 does not cover.
    Knv0,
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Method::TitsYang => "tits-yang",
            Method::Knv0 => "knv0",
        })
    }
}

/// Tuning of the eigenvector iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaceOptions {
    /// The update method.
    pub method: Method,
    /// Most sweeps over the poles.
    pub max_iterations: usize,
    /// Stop when a sweep raises ln|det X| by less than this (a relative change of |det X|).
    pub tolerance: f64,
}

impl Default for PlaceOptions {
    fn default() -> Self {
        PlaceOptions {
            method: Method::TitsYang,
            max_iterations: 50,
            tolerance: 1e-3,
        }
    }
}

/// Relative miss of an achieved pole above which a placement is reported as inaccurate (as MATLAB).
pub const MISS_WARNING_THRESHOLD: f64 = 0.1;

/// A placed gain and how well the placement went.
#[derive(Debug, Clone)]
pub struct Placement {
    /// The gain K (m x n): eig(A - B K) are the poles.
    pub gain: Mat<f64>,
    /// The achieved eigenvalues of A - B K, each matched to the requested pole at the same index.
    pub computed_poles: Vec<c64>,
    /// 2-norm condition number of the closed-loop eigenvector matrix (unit columns).
    pub cond: f64,
    /// Sweeps of the eigenvector iteration (0 when there was nothing to choose).
    pub iterations: usize,
    /// Largest |achieved - requested| / |requested| (absolute where the requested pole is 0).
    pub max_relative_error: f64,
}

impl Placement {
    /// Indices of poles missed by more than [`MISS_WARNING_THRESHOLD`].
    pub fn missed_poles(&self, requested: &[c64]) -> Vec<usize> {
        requested
            .iter()
            .zip(&self.computed_poles)
            .enumerate()
            .filter(|(_, (want, got))| relative_miss(**want, **got) > MISS_WARNING_THRESHOLD)
            .map(|(i, _)| i)
            .collect()
    }
}

/// Why a placement was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlaceError {
    /// A is not square.
    #[error("A must be square, it is {rows} x {cols}")]
    NotSquare {
        /// Rows of A.
        rows: usize,
        /// Columns of A.
        cols: usize,
    },
    /// A has no states.
    #[error("A is empty: there is no state to place")]
    Empty,
    /// B does not have as many rows as A.
    #[error("B has {b_rows} rows but A has {n}: they must match")]
    RowMismatch {
        /// Rows of B.
        b_rows: usize,
        /// States (rows of A).
        n: usize,
    },
    /// B has no columns, or more columns than states.
    #[error("B has {m} columns: it needs between 1 and n = {n}")]
    InputCount {
        /// Columns of B.
        m: usize,
        /// States.
        n: usize,
    },
    /// An entry of A or B is NaN or infinite.
    #[error("{matrix}[{row}][{col}] is not finite ({value})")]
    NonFiniteEntry {
        /// "A" or "B".
        matrix: &'static str,
        /// 0-based row.
        row: usize,
        /// 0-based column.
        col: usize,
        /// The offending value.
        value: f64,
    },
    /// A pole is NaN or infinite.
    #[error("pole {index} is not finite ({pole})")]
    NonFinitePole {
        /// 0-based index in the pole list.
        index: usize,
        /// The pole.
        pole: c64,
    },
    /// The number of poles is not the number of states.
    #[error("{got} poles given for {n} states: give exactly one pole per state")]
    PoleCount {
        /// Poles given.
        got: usize,
        /// States.
        n: usize,
    },
    /// A complex pole's conjugate is not in the list (a real gain cannot place it).
    #[error("complex pole {index} ({re} {sign} {im_abs}i) has no conjugate in the list", re = pole.re, sign = if pole.im < 0.0 { "-" } else { "+" }, im_abs = pole.im.abs())]
    MissingConjugate {
        /// 0-based index in the pole list.
        index: usize,
        /// The pole.
        pole: c64,
    },
    /// A pole repeats more often than B has independent columns.
    #[error("pole {re}{sign}{im_abs}i is repeated {multiplicity} times but rank(B) = {rank}: a pole can be placed at most rank(B) times", re = pole.re, sign = if pole.im < 0.0 { "-" } else { "+" }, im_abs = pole.im.abs())]
    MultiplicityExceedsRank {
        /// The repeated pole.
        pole: c64,
        /// How often it appears.
        multiplicity: usize,
        /// Rank of B.
        rank: usize,
    },
    /// B is numerically zero.
    #[error("B is zero: no input reaches the states")]
    ZeroInput,
    /// (A, B) has modes no gain can move.
    #[error("(A, B) is not controllable: {count} mode(s) cannot be moved by any gain, at {modes}", count = modes.len(), modes = format_poles(modes))]
    Uncontrollable {
        /// The uncontrollable eigenvalues of A.
        modes: Vec<c64>,
    },
    /// No set of independent eigenvectors was found (the pair is nearly uncontrollable).
    #[error(
        "no independent closed-loop eigenvectors exist for these poles (the pair is nearly uncontrollable)"
    )]
    DependentEigenvectors,
    /// A dense decomposition failed to converge.
    #[error("numerical failure: {0} did not converge")]
    Numerical(&'static str),
}

fn format_poles(poles: &[c64]) -> String {
    let parts: Vec<String> = poles
        .iter()
        .map(|p| format!("{:.6}{:+.6}i", p.re, p.im))
        .collect();
    parts.join(", ")
}

/// Places the poles of A - B K with the default options. See [`place_with`].
pub fn place(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    poles: &[c64],
) -> Result<Placement, PlaceError> {
    place_with(a, b, poles, &PlaceOptions::default())
}

/// Places the poles of A - B K: returns K with eig(A - B K) = `poles`, and its diagnostics.
///
/// Complex poles must come with their conjugates (in any order); a pole may repeat up to rank(B)
/// times. A warning is logged when an achieved pole misses its target by more than 10 %.
pub fn place_with(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    poles: &[c64],
    options: &PlaceOptions,
) -> Result<Placement, PlaceError> {
    let n = validate_shapes(a, b)?;
    check_finite("A", a)?;
    check_finite("B", b)?;
    let slots = pair_poles(poles, n)?;

    let svd = b.svd().map_err(|_| PlaceError::Numerical("SVD of B"))?;
    let sigma = svd.S().column_vector();
    let rank_tol = (n.max(b.ncols()) as f64) * f64::EPSILON * sigma[0];
    let rank = (0..sigma.nrows()).filter(|&i| sigma[i] > rank_tol).count();
    if rank == 0 {
        return Err(PlaceError::ZeroInput);
    }
    check_multiplicity(&slots, rank)?;
    // A in the coordinates of range(B) and its complement: the controllability test's first
    // step, and the eigenvectors' admissible subspaces
    let rotated = svd.U().transpose() * a * svd.U();
    let modes = controllability::uncontrollable_modes(a, rotated.as_ref(), rank)?;
    if !modes.is_empty() {
        return Err(PlaceError::Uncontrollable { modes });
    }

    let (gain, x, iterations) = if rank == n {
        // B invertible: any eigenvector basis works; X = I gives K = B^-1 (A - Lambda) directly.
        let lambda = block_diagonal(&slots, n);
        let gain = b.partial_piv_lu().solve(a - &lambda);
        (gain, Mat::identity(n, n), 0)
    } else {
        let u0 = svd.U().subcols(0, rank);
        let u1 = svd.U().subcols(rank, n - rank);
        let a11 = rotated.submatrix(rank, rank, n - rank, n - rank);
        let subspaces = subspaces::Subspaces::new(a, u0, u1, a11);
        let chosen = eigenvectors::choose(&subspaces, &slots, options)?;
        let lambda = block_diagonal(&slots, n);
        // A - B K = X Lambda X^-1  <=>  X^T (A - B K)^T = (X Lambda)^T
        let x_lambda = &chosen.x * &lambda;
        let closed_t = chosen
            .x
            .partial_piv_lu()
            .solve_transpose(x_lambda.transpose());
        let target = a - closed_t.transpose();
        // B = U0 Sigma_r V_r^T on its range: K = V_r Sigma_r^-1 U0^T (A - X Lambda X^-1)
        let mut reduced = u0.transpose() * &target;
        for i in 0..rank {
            let inv = 1.0 / sigma[i];
            for j in 0..n {
                reduced[(i, j)] *= inv;
            }
        }
        let gain = svd.V().subcols(0, rank) * &reduced;
        (gain, chosen.x, chosen.iterations)
    };

    let closed = a - b * &gain;
    let achieved = closed
        .eigenvalues()
        .map_err(|_| PlaceError::Numerical("eigenvalues of A - B K"))?;
    let computed_poles = match_to_requested(poles, &achieved);
    let max_relative_error = poles
        .iter()
        .zip(&computed_poles)
        .map(|(w, g)| relative_miss(*w, *g))
        .fold(0.0, f64::max);
    let placement = Placement {
        gain,
        computed_poles,
        cond: eigenvector_condition(&x, &slots)?,
        iterations,
        max_relative_error,
    };
    for i in placement.missed_poles(poles) {
        tracing::warn!(
            requested = %format_poles(&poles[i..=i]),
            achieved = %format_poles(&placement.computed_poles[i..=i]),
            "pole placement missed a pole by more than 10 %; the result may be inaccurate (cond = {:.3e})",
            placement.cond
        );
    }
    Ok(placement)
}

fn validate_shapes(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Result<usize, PlaceError> {
    let n = a.nrows();
    if a.ncols() != n {
        return Err(PlaceError::NotSquare {
            rows: n,
            cols: a.ncols(),
        });
    }
    if n == 0 {
        return Err(PlaceError::Empty);
    }
    if b.nrows() != n {
        return Err(PlaceError::RowMismatch {
            b_rows: b.nrows(),
            n,
        });
    }
    if b.ncols() == 0 || b.ncols() > n {
        return Err(PlaceError::InputCount { m: b.ncols(), n });
    }
    Ok(n)
}

fn check_finite(matrix: &'static str, m: MatRef<'_, f64>) -> Result<(), PlaceError> {
    for col in 0..m.ncols() {
        for row in 0..m.nrows() {
            let value = m[(row, col)];
            if !value.is_finite() {
                return Err(PlaceError::NonFiniteEntry {
                    matrix,
                    row,
                    col,
                    value,
                });
            }
        }
    }
    Ok(())
}

/// Two poles closer than this (relative) count as the same pole.
fn same_pole(p: c64, q: c64) -> bool {
    (p - q).norm() <= 1e-10 * p.norm().max(q.norm()).max(1.0)
}

/// Orders the poles into eigenvector slots: a real pole takes one column of X, a complex pair two
/// (`[Re x, Im x]` for the member with positive imaginary part). The user's order is kept, each
/// conjugate moved next to the first member of its pair.
fn pair_poles(poles: &[c64], n: usize) -> Result<Vec<Slot>, PlaceError> {
    for (index, &pole) in poles.iter().enumerate() {
        if !(pole.re.is_finite() && pole.im.is_finite()) {
            return Err(PlaceError::NonFinitePole { index, pole });
        }
    }
    if poles.len() != n {
        return Err(PlaceError::PoleCount {
            got: poles.len(),
            n,
        });
    }
    let mut used = vec![false; n];
    let mut slots = Vec::with_capacity(n);
    for i in 0..n {
        if used[i] {
            continue;
        }
        used[i] = true;
        let pole = poles[i];
        if pole.im == 0.0 {
            slots.push(Slot::Real(pole.re));
            continue;
        }
        let partner = (i + 1..n)
            .find(|&j| !used[j] && poles[j].im != 0.0 && same_pole(poles[j], pole.conj()));
        let Some(j) = partner else {
            return Err(PlaceError::MissingConjugate { index: i, pole });
        };
        used[j] = true;
        slots.push(Slot::Complex(c64::new(pole.re, pole.im.abs())));
    }
    Ok(slots)
}

fn check_multiplicity(slots: &[Slot], rank: usize) -> Result<(), PlaceError> {
    for (i, slot) in slots.iter().enumerate() {
        let pole = slot.pole();
        if slots[..i].iter().any(|s| same_pole(s.pole(), pole)) {
            continue;
        }
        let multiplicity = slots.iter().filter(|s| same_pole(s.pole(), pole)).count();
        if multiplicity > rank {
            return Err(PlaceError::MultiplicityExceedsRank {
                pole,
                multiplicity,
                rank,
            });
        }
    }
    Ok(())
}

/// The real block-diagonal Lambda: a real pole on the diagonal, a pair a+bi as [[a, b], [-b, a]].
fn block_diagonal(slots: &[Slot], n: usize) -> Mat<f64> {
    let mut lambda = Mat::zeros(n, n);
    let mut col = 0;
    for slot in slots {
        match *slot {
            Slot::Real(p) => lambda[(col, col)] = p,
            Slot::Complex(p) => {
                lambda[(col, col)] = p.re;
                lambda[(col + 1, col + 1)] = p.re;
                lambda[(col, col + 1)] = p.im;
                lambda[(col + 1, col)] = -p.im;
            }
        }
        col += slot.width();
    }
    lambda
}

/// Condition number of the complex eigenvector matrix, each column scaled to unit norm.
///
/// A pair's columns `[v, conj v]`, `v = (xr + i xi) / nu`, equal `[xr, xi] (sqrt 2 / nu) U` with the
/// unitary `U = [[1, 1], [i, -i]] / sqrt 2`, so the complex matrix has the singular values of the real
/// X with each pair's columns scaled by `sqrt 2 / nu`: a real SVD suffices.
fn eigenvector_condition(x: &Mat<f64>, slots: &[Slot]) -> Result<f64, PlaceError> {
    let n = x.nrows();
    let mut scaled = x.clone();
    let mut col = 0;
    for slot in slots {
        let width = slot.width();
        let nu = x.subcols(col, width).norm_l2();
        let factor = if width == 1 {
            1.0 / nu
        } else {
            std::f64::consts::SQRT_2 / nu
        };
        for c in col..col + width {
            for i in 0..n {
                scaled[(i, c)] *= factor;
            }
        }
        col += width;
    }
    let sv = scaled
        .singular_values()
        .map_err(|_| PlaceError::Numerical("SVD of the eigenvector matrix"))?;
    Ok(sv[0] / sv[n - 1])
}

fn relative_miss(want: c64, got: c64) -> f64 {
    let miss = (got - want).norm();
    if want.norm() > 0.0 {
        miss / want.norm()
    } else {
        miss
    }
}

/// Pairs each requested pole with a distinct achieved eigenvalue, closest pairs first.
fn match_to_requested(requested: &[c64], achieved: &[c64]) -> Vec<c64> {
    let n = requested.len();
    let mut pairs: Vec<(f64, usize, usize)> = Vec::with_capacity(n * n);
    for (i, r) in requested.iter().enumerate() {
        for (j, a) in achieved.iter().enumerate() {
            pairs.push(((r - a).norm(), i, j));
        }
    }
    pairs.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut out = vec![None; n];
    let mut taken = vec![false; n];
    for (_, i, j) in pairs {
        if out[i].is_none() && !taken[j] {
            out[i] = Some(achieved[j]);
            taken[j] = true;
        }
    }
    out.into_iter()
        .map(|p| p.expect("every requested pole gets an achieved one"))
        .collect()
}
