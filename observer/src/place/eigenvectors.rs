//! The robust choice of closed-loop eigenvectors: coordinate ascent on ln|det X|.
//!
//! X holds one unit column per real pole and two, `[Re x, Im x]` with |x| = 1, per complex pair.
//! Every column is built as `S a` from an orthonormal basis S of its admissible subspace and a unit
//! coefficient vector a, so it lies in that subspace to machine precision; no projector `S S^T` is
//! ever formed. Each update replaces one column (KNV method 0) or two (Tits-Yang) by the exact
//! maximiser of |det X| with the others fixed, so |det X| never decreases. The directions
//! orthogonal to the fixed columns are the matching rows of X^-1, which is kept current by
//! Sherman-Morrison-Woodbury updates and refreshed by an LU factorisation every sweep. Convergence
//! is judged on the change of ln|det X| over a sweep, whatever the size of |det X|.

use faer::linalg::solvers::DenseSolveCore;
use faer::prelude::*;
use faer::{Mat, MatRef, c64};

use super::{Method, PlaceError, PlaceOptions};

/// The eigenvector columns a pole occupies in X.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Slot {
    /// A real pole: one column.
    Real(f64),
    /// A complex pair, stored as its member with positive imaginary part: two columns.
    Complex(c64),
}

impl Slot {
    /// The pole (the member with positive imaginary part for a pair).
    pub(super) fn pole(&self) -> c64 {
        match *self {
            Slot::Real(p) => c64::new(p, 0.0),
            Slot::Complex(p) => p,
        }
    }

    /// Number of columns of X it occupies.
    pub(super) fn width(&self) -> usize {
        match self {
            Slot::Real(_) => 1,
            Slot::Complex(_) => 2,
        }
    }
}

/// The chosen eigenvector matrix and the sweeps it took.
pub(super) struct Chosen {
    pub(super) x: Mat<f64>,
    pub(super) iterations: usize,
}

/// Orthonormal basis of a pole's admissible subspace.
enum Kernel {
    Real(Mat<f64>),
    Complex(Mat<c64>),
}

/// Chooses X for `A - B K = X Lambda X^-1`, given U1 (orthonormal complement of range(B)).
pub(super) fn choose(
    a: MatRef<'_, f64>,
    u1: MatRef<'_, f64>,
    slots: &[Slot],
    options: &PlaceOptions,
) -> Result<Chosen, PlaceError> {
    let n = a.nrows();
    let rank = n - u1.ncols();
    let kernels: Vec<Kernel> = slots
        .iter()
        .map(|s| kernel(a, u1, s.pole(), rank))
        .collect();
    let columns: Vec<usize> = slots
        .iter()
        .scan(0, |col, s| {
            let c = *col;
            *col += s.width();
            Some(c)
        })
        .collect();

    let mut state = Ascent {
        x: initial_columns(&kernels, n)?,
        x_inv: Mat::zeros(n, n),
    };
    let mut log_det = state.refresh()?;
    let mut iterations = 0;
    if rank == 1 {
        // every admissible subspace is a line: X is already determined
        return Ok(Chosen {
            x: state.x,
            iterations,
        });
    }
    let real: Vec<usize> = (0..slots.len())
        .filter(|&s| matches!(slots[s], Slot::Real(_)))
        .collect();
    while iterations < options.max_iterations {
        iterations += 1;
        match (options.method, real.len()) {
            (Method::TitsYang, len) if len >= 2 => {
                for (k, &i) in real.iter().enumerate() {
                    for &j in &real[k + 1..] {
                        state.update_real_pair(
                            columns[i],
                            real_kernel(&kernels[i]),
                            columns[j],
                            real_kernel(&kernels[j]),
                        );
                    }
                }
            }
            _ => {
                for &i in &real {
                    state.update_real_column(columns[i], real_kernel(&kernels[i]));
                }
            }
        }
        for (s, k) in kernels.iter().enumerate() {
            if let Kernel::Complex(basis) = k {
                state.update_complex_pair(columns[s], basis.as_ref());
            }
        }
        let next = state.refresh()?;
        let gain = next - log_det;
        log_det = next;
        if gain < options.tolerance {
            break;
        }
    }
    Ok(Chosen {
        x: state.x,
        iterations,
    })
}

fn real_kernel(k: &Kernel) -> MatRef<'_, f64> {
    match k {
        Kernel::Real(basis) => basis.as_ref(),
        Kernel::Complex(_) => unreachable!("real slots have real kernels"),
    }
}

/// Basis of `null(U1^T (A - lambda I))`: the trailing columns of the full Q of its adjoint's QR.
fn kernel(a: MatRef<'_, f64>, u1: MatRef<'_, f64>, lambda: c64, rank: usize) -> Kernel {
    let n = a.nrows();
    if lambda.im == 0.0 {
        let shifted = Mat::from_fn(n, n, |i, j| {
            a[(i, j)] - if i == j { lambda.re } else { 0.0 }
        });
        let space = u1.transpose() * &shifted;
        let q = space.transpose().qr().compute_Q();
        Kernel::Real(q.subcols(n - rank, rank).to_owned())
    } else {
        let shifted = Mat::from_fn(n, n, |i, j| {
            c64::new(a[(i, j)], 0.0) - if i == j { lambda } else { c64::new(0.0, 0.0) }
        });
        let u1c = Mat::from_fn(u1.nrows(), u1.ncols(), |i, j| c64::new(u1[(i, j)], 0.0));
        let space = u1c.transpose() * &shifted;
        let q = space.adjoint().qr().compute_Q();
        Kernel::Complex(q.subcols(n - rank, rank).to_owned())
    }
}

/// Greedy start: each eigenvector as far as its subspace allows from the span of those before it,
/// so that repeated poles get independent vectors and X starts well away from singular.
fn initial_columns(kernels: &[Kernel], n: usize) -> Result<Mat<f64>, PlaceError> {
    let mut x = Mat::<f64>::zeros(n, n);
    let mut basis = Mat::<f64>::zeros(n, n); // orthonormal basis of the columns chosen so far
    let mut filled = 0;
    for k in kernels {
        match k {
            Kernel::Real(s) => {
                let coef = s.transpose() * basis.subcols(0, filled);
                let residual = s - basis.subcols(0, filled) * coef.transpose();
                let v = top_right_singular_vector_real(residual.as_ref())?;
                let col = s * &v;
                let norm = col.norm_l2();
                for i in 0..n {
                    x[(i, filled)] = col[i] / norm;
                }
                push_orthonormal(&mut basis, filled, x.col(filled));
                filled += 1;
            }
            Kernel::Complex(s) => {
                let bc = Mat::from_fn(n, filled, |i, j| c64::new(basis[(i, j)], 0.0));
                let residual = s - &bc * (bc.transpose() * s);
                let v = top_right_singular_vector_complex(residual.as_ref())?;
                let col = s * &v;
                let norm = col.norm_l2();
                for i in 0..n {
                    x[(i, filled)] = col[i].re / norm;
                    x[(i, filled + 1)] = col[i].im / norm;
                }
                push_orthonormal(&mut basis, filled, x.col(filled));
                push_orthonormal(&mut basis, filled + 1, x.col(filled + 1));
                filled += 2;
            }
        }
    }
    Ok(x)
}

fn top_right_singular_vector_real(m: MatRef<'_, f64>) -> Result<Col<f64>, PlaceError> {
    let svd = m
        .thin_svd()
        .map_err(|_| PlaceError::Numerical("SVD in the initial eigenvectors"))?;
    Ok(svd.V().col(0).to_owned())
}

fn top_right_singular_vector_complex(m: MatRef<'_, c64>) -> Result<Col<c64>, PlaceError> {
    let svd = m
        .thin_svd()
        .map_err(|_| PlaceError::Numerical("SVD in the initial eigenvectors"))?;
    Ok(svd.V().col(0).to_owned())
}

/// Gram-Schmidt (twice, for orthogonality to machine precision) of `v` against `basis[.., ..k]`.
fn push_orthonormal(basis: &mut Mat<f64>, k: usize, v: ColRef<'_, f64>) {
    let mut w = v.to_owned();
    for _ in 0..2 {
        for j in 0..k {
            let dot: f64 = (0..w.nrows()).map(|i| basis[(i, j)] * w[i]).sum();
            for i in 0..w.nrows() {
                w[i] -= dot * basis[(i, j)];
            }
        }
    }
    let norm = w.norm_l2();
    for i in 0..w.nrows() {
        basis[(i, k)] = if norm > 0.0 { w[i] / norm } else { 0.0 };
    }
}

/// X and its inverse during the ascent.
struct Ascent {
    x: Mat<f64>,
    x_inv: Mat<f64>,
}

impl Ascent {
    /// Recomputes X^-1 from an LU factorisation and returns ln|det X|.
    fn refresh(&mut self) -> Result<f64, PlaceError> {
        let lu = self.x.partial_piv_lu();
        let u = lu.U();
        let log_det: f64 = (0..u.nrows()).map(|i| u[(i, i)].abs().ln()).sum();
        if !log_det.is_finite() {
            return Err(PlaceError::DependentEigenvectors);
        }
        self.x_inv = lu.inverse();
        Ok(log_det)
    }

    /// Row `i` of X^-1: orthogonal to every column of X but column `i`.
    fn dual_row(&self, i: usize) -> Vec<f64> {
        (0..self.x.nrows()).map(|k| self.x_inv[(i, k)]).collect()
    }

    /// Orthonormal pair spanning the directions orthogonal to all columns but `i` and `j`.
    fn complement_pair(&self, i: usize, j: usize) -> (Vec<f64>, Vec<f64>) {
        let mut q1 = self.dual_row(i);
        normalise(&mut q1);
        let mut q2 = self.dual_row(j);
        for _ in 0..2 {
            let d = dot(&q1, &q2);
            q2.iter_mut().zip(&q1).for_each(|(b, a)| *b -= d * a);
        }
        normalise(&mut q2);
        (q1, q2)
    }

    /// KNV method 0: column `i` becomes the unit vector of S closest to the dual direction.
    fn update_real_column(&mut self, i: usize, s: MatRef<'_, f64>) {
        let mut y = self.dual_row(i);
        normalise(&mut y);
        let mut coef: Vec<f64> = (0..s.ncols())
            .map(|c| (0..s.nrows()).map(|r| s[(r, c)] * y[r]).sum())
            .collect();
        if norm(&coef) <= f64::EPSILON {
            return;
        }
        normalise(&mut coef);
        let new = combine_real(s, &coef);
        self.replace(&[(i, new)]);
    }

    /// Tits-Yang real pair: columns `i`, `j` maximise det([q1 q2]^T [x_i x_j]) = a^T M b over unit
    /// a, b, with `M = S_i^T (q1 q2^T - q2 q1^T) S_j`, a rank-two matrix whose top singular pair is
    /// found in the plane of its factors.
    fn update_real_pair(&mut self, i: usize, si: MatRef<'_, f64>, j: usize, sj: MatRef<'_, f64>) {
        let (q1, q2) = self.complement_pair(i, j);
        let (a1, a2) = (project_real(si, &q1), project_real(si, &q2));
        let (b1, b2) = (project_real(sj, &q1), project_real(sj, &q2));
        // M = [a1, -a2] [b2, b1]^T
        let neg_a2: Vec<f64> = a2.iter().map(|v| -v).collect();
        let (pa, ra) = thin_qr2(&a1, &neg_a2);
        let (pb, rb) = thin_qr2(&b2, &b1);
        // core = ra rb^T (2 x 2); M = pa core pb^T
        let core = [
            [
                ra[0][0] * rb[0][0] + ra[0][1] * rb[0][1],
                ra[0][0] * rb[1][0] + ra[0][1] * rb[1][1],
            ],
            [
                ra[1][0] * rb[0][0] + ra[1][1] * rb[0][1],
                ra[1][0] * rb[1][0] + ra[1][1] * rb[1][1],
            ],
        ];
        let Some((u, v)) = top_singular_pair_2x2(core) else {
            return;
        };
        let mut coef_i: Vec<f64> = (0..si.ncols())
            .map(|r| pa[0][r] * u[0] + pa[1][r] * u[1])
            .collect();
        let mut coef_j: Vec<f64> = (0..sj.ncols())
            .map(|r| pb[0][r] * v[0] + pb[1][r] * v[1])
            .collect();
        if norm(&coef_i) <= f64::EPSILON || norm(&coef_j) <= f64::EPSILON {
            return;
        }
        normalise(&mut coef_i);
        normalise(&mut coef_j);
        let new_i = combine_real(si, &coef_i);
        let new_j = combine_real(sj, &coef_j);
        self.replace(&[(i, new_i), (j, new_j)]);
    }

    /// Tits-Yang complex pair at columns `c`, `c + 1` = [Re x, Im x], x = S a, |a| = 1:
    /// det([q1 q2]^T [Re x, Im x]) = Im(conj(p1^T a) p2^T a) = a^H K a with the Hermitian
    /// `K = (conj(p1) p2^T - conj(p2) p1^T) / 2i`, `p = S^T q`; the best a is K's eigenvector of
    /// largest |eigenvalue|, found in the plane of conj(p1), conj(p2).
    fn update_complex_pair(&mut self, c: usize, s: MatRef<'_, c64>) {
        if s.ncols() < 2 {
            return;
        }
        let (q1, q2) = self.complement_pair(c, c + 1);
        let p1 = project_complex(s, &q1);
        let p2 = project_complex(s, &q2);
        let w1: Vec<c64> = p1.iter().map(|v| v.conj()).collect();
        let w2: Vec<c64> = p2.iter().map(|v| v.conj()).collect();
        let basis = orthonormal_pair_complex(&w1, &w2);
        // K2[a][b] = w_a^H K w_b, with w^H conj(p1) = conj(p1^T w) and p2^T w
        let k_entry = |wa: &[c64], wb: &[c64]| {
            let t1 = cdot_t(&p1, wa).conj() * cdot_t(&p2, wb);
            let t2 = cdot_t(&p2, wa).conj() * cdot_t(&p1, wb);
            (t1 - t2) / c64::new(0.0, 2.0)
        };
        let Some(e) = (match &basis {
            [Some(b0), Some(b1)] => {
                let k00 = k_entry(b0, b0).re;
                let k11 = k_entry(b1, b1).re;
                let k01 = k_entry(b0, b1);
                let e = dominant_eigenvector_hermitian_2x2(k00, k01, k11);
                Some(
                    b0.iter()
                        .zip(b1)
                        .map(|(x0, x1)| *x0 * e[0] + *x1 * e[1])
                        .collect::<Vec<c64>>(),
                )
            }
            [Some(b0), None] => Some(b0.clone()),
            _ => None,
        }) else {
            return;
        };
        let x = combine_complex(s, &e);
        let re: Vec<f64> = x.iter().map(|v| v.re).collect();
        let im: Vec<f64> = x.iter().map(|v| v.im).collect();
        self.replace(&[(c, re), (c + 1, im)]);
    }

    /// Replaces columns of X and updates X^-1 by Sherman-Morrison-Woodbury:
    /// `(X + D E^T)^-1 = X^-1 - W (I + E^T W)^-1 E^T X^-1` with `W = X^-1 D`.
    fn replace(&mut self, new: &[(usize, Vec<f64>)]) {
        let n = self.x.nrows();
        let k = new.len();
        let mut w = vec![vec![0.0; n]; k];
        for (c, (col, v)) in new.iter().enumerate() {
            for (row, wr) in w[c].iter_mut().enumerate() {
                *wr = (0..n)
                    .map(|t| self.x_inv[(row, t)] * (v[t] - self.x[(t, *col)]))
                    .sum();
            }
        }
        // T = I + E^T W (k x k), then R = T^-1 E^T X^-1 (k x n)
        let t = |r: usize, c: usize| f64::from(u8::from(r == c)) + w[c][new[r].0];
        let rows: Vec<Vec<f64>> = new.iter().map(|(col, _)| self.dual_row(*col)).collect();
        let r: Vec<Vec<f64>> = if k == 1 {
            let inv = 1.0 / t(0, 0);
            vec![rows[0].iter().map(|v| v * inv).collect()]
        } else {
            let det = t(0, 0) * t(1, 1) - t(0, 1) * t(1, 0);
            let inv = [
                [t(1, 1) / det, -t(0, 1) / det],
                [-t(1, 0) / det, t(0, 0) / det],
            ];
            (0..2)
                .map(|a| {
                    (0..n)
                        .map(|col| inv[a][0] * rows[0][col] + inv[a][1] * rows[1][col])
                        .collect()
                })
                .collect()
        };
        for row in 0..n {
            for col in 0..n {
                let delta: f64 = (0..k).map(|c| w[c][row] * r[c][col]).sum();
                self.x_inv[(row, col)] -= delta;
            }
        }
        for (col, v) in new {
            for (row, value) in v.iter().enumerate() {
                self.x[(row, *col)] = *value;
            }
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

fn normalise(a: &mut [f64]) {
    let n = norm(a);
    if n > 0.0 {
        a.iter_mut().for_each(|v| *v /= n);
    }
}

/// `S^T q` for a real basis.
fn project_real(s: MatRef<'_, f64>, q: &[f64]) -> Vec<f64> {
    (0..s.ncols())
        .map(|c| (0..s.nrows()).map(|r| s[(r, c)] * q[r]).sum())
        .collect()
}

/// `S^T q` (no conjugation) for a complex basis and a real q.
fn project_complex(s: MatRef<'_, c64>, q: &[f64]) -> Vec<c64> {
    (0..s.ncols())
        .map(|c| (0..s.nrows()).map(|r| s[(r, c)] * q[r]).sum())
        .collect()
}

/// `S a` for a real basis.
fn combine_real(s: MatRef<'_, f64>, a: &[f64]) -> Vec<f64> {
    (0..s.nrows())
        .map(|r| (0..s.ncols()).map(|c| s[(r, c)] * a[c]).sum())
        .collect()
}

/// `S a` for a complex basis.
fn combine_complex(s: MatRef<'_, c64>, a: &[c64]) -> Vec<c64> {
    (0..s.nrows())
        .map(|r| (0..s.ncols()).map(|c| s[(r, c)] * a[c]).sum())
        .collect()
}

/// `p^T w` (no conjugation).
fn cdot_t(p: &[c64], w: &[c64]) -> c64 {
    p.iter().zip(w).map(|(a, b)| a * b).sum()
}

/// Thin QR of the two columns `[c0, c1]`: returns the orthonormal factor (as two rows, a zero row
/// where the columns span only a line) and the 2 x 2 upper-triangular R.
fn thin_qr2(c0: &[f64], c1: &[f64]) -> ([Vec<f64>; 2], [[f64; 2]; 2]) {
    let r00 = norm(c0);
    let q0: Vec<f64> = if r00 > 0.0 {
        c0.iter().map(|v| v / r00).collect()
    } else {
        vec![0.0; c0.len()]
    };
    let mut rest = c1.to_vec();
    let mut r01 = 0.0;
    for _ in 0..2 {
        let d = dot(&q0, &rest);
        r01 += d;
        rest.iter_mut().zip(&q0).for_each(|(b, a)| *b -= d * a);
    }
    let r11 = norm(&rest);
    let scale = r00.max(norm(c1)).max(f64::MIN_POSITIVE);
    let q1: Vec<f64> = if r11 > 64.0 * f64::EPSILON * scale {
        rest.iter().map(|v| v / r11).collect()
    } else {
        vec![0.0; c1.len()]
    };
    let r11 = if q1.iter().any(|v| *v != 0.0) {
        r11
    } else {
        0.0
    };
    ([q0, q1], [[r00, r01], [0.0, r11]])
}

/// Leading left and right singular vectors of a 2 x 2 matrix, or None when it is zero.
fn top_singular_pair_2x2(m: [[f64; 2]; 2]) -> Option<([f64; 2], [f64; 2])> {
    // right vector: dominant eigenvector of M^T M
    let g00 = m[0][0] * m[0][0] + m[1][0] * m[1][0];
    let g01 = m[0][0] * m[0][1] + m[1][0] * m[1][1];
    let g11 = m[0][1] * m[0][1] + m[1][1] * m[1][1];
    let e = dominant_eigenvector_hermitian_2x2(g00, c64::new(g01, 0.0), g11);
    let v = [e[0].re, e[1].re];
    let u = [
        m[0][0] * v[0] + m[0][1] * v[1],
        m[1][0] * v[0] + m[1][1] * v[1],
    ];
    let sigma = (u[0] * u[0] + u[1] * u[1]).sqrt();
    if sigma <= f64::MIN_POSITIVE {
        return None;
    }
    Some(([u[0] / sigma, u[1] / sigma], v))
}

/// Unit eigenvector, for the eigenvalue of largest magnitude, of the Hermitian [[a, b], [conj b, d]].
fn dominant_eigenvector_hermitian_2x2(a: f64, b: c64, d: f64) -> [c64; 2] {
    let mean = 0.5 * (a + d);
    let radius = (0.25 * (a - d) * (a - d) + b.norm_sqr()).sqrt();
    let mu = if mean >= 0.0 {
        mean + radius
    } else {
        mean - radius
    };
    if b.norm() <= f64::EPSILON * (a.abs() + d.abs()) {
        let one = c64::new(1.0, 0.0);
        let zero = c64::new(0.0, 0.0);
        return if (a - mu).abs() <= (d - mu).abs() {
            [one, zero]
        } else {
            [zero, one]
        };
    }
    // (A - mu I) e = 0: use the better-conditioned of the two rows
    let e = if (a - mu).abs() >= (d - mu).abs() {
        [b, c64::new(mu - a, 0.0)]
    } else {
        [c64::new(mu - d, 0.0), b.conj()]
    };
    let n = (e[0].norm_sqr() + e[1].norm_sqr()).sqrt();
    [e[0] / n, e[1] / n]
}

/// Orthonormal basis of span{w1, w2} (complex), each vector None where the span is smaller.
fn orthonormal_pair_complex(w1: &[c64], w2: &[c64]) -> [Option<Vec<c64>>; 2] {
    let cnorm = |v: &[c64]| v.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt();
    let scale = cnorm(w1).max(cnorm(w2));
    if scale <= f64::MIN_POSITIVE {
        return [None, None];
    }
    let (first, second) = if cnorm(w1) >= cnorm(w2) {
        (w1, w2)
    } else {
        (w2, w1)
    };
    let n0 = cnorm(first);
    let b0: Vec<c64> = first.iter().map(|z| z / n0).collect();
    let mut rest = second.to_vec();
    for _ in 0..2 {
        let d: c64 = b0.iter().zip(&rest).map(|(a, b)| a.conj() * b).sum();
        rest.iter_mut().zip(&b0).for_each(|(r, a)| *r -= d * a);
    }
    let n1 = cnorm(&rest);
    if n1 <= 64.0 * f64::EPSILON * scale {
        return [Some(b0), None];
    }
    let b1 = rest.iter().map(|z| z / n1).collect();
    [Some(b0), Some(b1)]
}
