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
    Real(Basis<f64>),
    Complex(Basis<c64>),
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

    let mut state = Ascent::new(initial_columns(&kernels, n)?);
    let mut log_det = state.refresh()?;
    let mut iterations = 0;
    if rank == 1 {
        // every admissible subspace is a line: X is already determined
        return Ok(Chosen {
            x: state.into_matrix(),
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
                state.update_complex_pair(columns[s], basis);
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
        x: state.into_matrix(),
        iterations,
    })
}

fn real_kernel(k: &Kernel) -> &Basis<f64> {
    match k {
        Kernel::Real(basis) => basis,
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
        Kernel::Real(Basis::from_mat(q.subcols(n - rank, rank)))
    } else {
        let shifted = Mat::from_fn(n, n, |i, j| {
            c64::new(a[(i, j)], 0.0) - if i == j { lambda } else { c64::new(0.0, 0.0) }
        });
        let u1c = Mat::from_fn(u1.nrows(), u1.ncols(), |i, j| c64::new(u1[(i, j)], 0.0));
        let space = u1c.transpose() * &shifted;
        let q = space.adjoint().qr().compute_Q();
        Kernel::Complex(Basis::from_mat(q.subcols(n - rank, rank)))
    }
}

/// Greedy start: each eigenvector as far as its subspace allows from the span of those before it,
/// so that repeated poles get independent vectors and X starts well away from singular.
fn initial_columns(kernels: &[Kernel], n: usize) -> Result<Mat<f64>, PlaceError> {
    let mut x = Mat::<f64>::zeros(n, n);
    let mut chosen = Mat::<f64>::zeros(n, n); // orthonormal basis of the columns chosen so far
    let mut filled = 0;
    for k in kernels {
        match k {
            Kernel::Real(basis) => {
                let s = basis.as_mat();
                let coef = s.transpose() * chosen.subcols(0, filled);
                let residual = s - chosen.subcols(0, filled) * coef.transpose();
                let v = top_right_singular_vector_real(residual.as_ref())?;
                let col = s * &v;
                let norm = col.norm_l2();
                for i in 0..n {
                    x[(i, filled)] = col[i] / norm;
                }
                push_orthonormal(&mut chosen, filled, x.col(filled));
                filled += 1;
            }
            Kernel::Complex(basis) => {
                let s = basis.as_mat();
                let bc = Mat::from_fn(n, filled, |i, j| c64::new(chosen[(i, j)], 0.0));
                let residual = s - &bc * (bc.transpose() * s);
                let v = top_right_singular_vector_complex(residual.as_ref())?;
                let col = s * &v;
                let norm = col.norm_l2();
                for i in 0..n {
                    x[(i, filled)] = col[i].re / norm;
                    x[(i, filled + 1)] = col[i].im / norm;
                }
                push_orthonormal(&mut chosen, filled, x.col(filled));
                push_orthonormal(&mut chosen, filled + 1, x.col(filled + 1));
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

/// X (by columns) and X^-1 (by rows) during the ascent, in flat arrays so that every update is a
/// few contiguous dot products and axpys; the scratch vectors are reused, not reallocated.
struct Ascent {
    n: usize,
    /// X, column-major: column j is `x[j n .. (j + 1) n]`.
    x: Vec<f64>,
    /// X^-1, row-major: row i is `inv[i n .. (i + 1) n]`.
    inv: Vec<f64>,
    q1: Vec<f64>,
    q2: Vec<f64>,
    new: [Vec<f64>; 2],
    rows: [Vec<f64>; 2],
    w: Vec<[f64; 2]>,
}

impl Ascent {
    fn new(x: Mat<f64>) -> Self {
        let n = x.nrows();
        let flat = (0..n * n).map(|k| x[(k % n, k / n)]).collect();
        let v = || vec![0.0; n];
        Ascent {
            n,
            x: flat,
            inv: v().repeat(n),
            q1: v(),
            q2: v(),
            new: [v(), v()],
            rows: [v(), v()],
            w: vec![[0.0; 2]; n],
        }
    }

    /// X as a matrix.
    fn into_matrix(self) -> Mat<f64> {
        let n = self.n;
        Mat::from_fn(n, n, |i, j| self.x[j * n + i])
    }

    /// Recomputes X^-1 from an LU factorisation and returns ln|det X|.
    fn refresh(&mut self) -> Result<f64, PlaceError> {
        let n = self.n;
        let lu = Mat::from_fn(n, n, |i, j| self.x[j * n + i]).partial_piv_lu();
        let u = lu.U();
        let log_det: f64 = (0..n).map(|i| u[(i, i)].abs().ln()).sum();
        if !log_det.is_finite() {
            return Err(PlaceError::DependentEigenvectors);
        }
        let inv = lu.inverse();
        for i in 0..n {
            for j in 0..n {
                self.inv[i * n + j] = inv[(i, j)];
            }
        }
        Ok(log_det)
    }

    /// Sets q1, q2 to an orthonormal pair spanning the directions orthogonal to all columns of X
    /// but `i` and `j`.
    fn complement_pair(&mut self, i: usize, j: usize) {
        let n = self.n;
        self.q1.copy_from_slice(&self.inv[i * n..(i + 1) * n]);
        self.q2.copy_from_slice(&self.inv[j * n..(j + 1) * n]);
        normalise(&mut self.q1);
        for _ in 0..2 {
            let d = dot(&self.q1, &self.q2);
            axpy(-d, &self.q1, &mut self.q2);
        }
        normalise(&mut self.q2);
    }

    /// KNV method 0: column `i` becomes the unit vector of S closest to the dual direction.
    fn update_real_column(&mut self, i: usize, s: &Basis<f64>) {
        let n = self.n;
        self.q1.copy_from_slice(&self.inv[i * n..(i + 1) * n]);
        normalise(&mut self.q1);
        let mut coef = s.project(&self.q1);
        if norm(&coef) <= f64::EPSILON {
            return;
        }
        normalise(&mut coef);
        s.combine_into(&coef, &mut self.new[0]);
        self.replace(&[i]);
    }

    /// Tits-Yang real pair: columns `i`, `j` maximise det([q1 q2]^T [x_i x_j]) = a^T M b over unit
    /// a, b, with `M = S_i^T (q1 q2^T - q2 q1^T) S_j`, a rank-two matrix whose top singular pair is
    /// found in the plane of its factors.
    fn update_real_pair(&mut self, i: usize, si: &Basis<f64>, j: usize, sj: &Basis<f64>) {
        self.complement_pair(i, j);
        let (a1, a2) = (si.project(&self.q1), si.project(&self.q2));
        let (b1, b2) = (sj.project(&self.q1), sj.project(&self.q2));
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
        let mut coef_i: Vec<f64> = (0..si.cols)
            .map(|r| pa[0][r] * u[0] + pa[1][r] * u[1])
            .collect();
        let mut coef_j: Vec<f64> = (0..sj.cols)
            .map(|r| pb[0][r] * v[0] + pb[1][r] * v[1])
            .collect();
        if norm(&coef_i) <= f64::EPSILON || norm(&coef_j) <= f64::EPSILON {
            return;
        }
        normalise(&mut coef_i);
        normalise(&mut coef_j);
        let [new_i, new_j] = &mut self.new;
        si.combine_into(&coef_i, new_i);
        sj.combine_into(&coef_j, new_j);
        self.replace(&[i, j]);
    }

    /// Tits-Yang complex pair at columns `c`, `c + 1` = [Re x, Im x], x = S a, |a| = 1:
    /// det([q1 q2]^T [Re x, Im x]) = Im(conj(p1^T a) p2^T a) = a^H K a with the Hermitian
    /// `K = (conj(p1) p2^T - conj(p2) p1^T) / 2i`, `p = S^T q`; the best a is K's eigenvector of
    /// largest |eigenvalue|, found in the plane of conj(p1), conj(p2).
    fn update_complex_pair(&mut self, c: usize, s: &Basis<c64>) {
        if s.cols < 2 {
            return;
        }
        self.complement_pair(c, c + 1);
        let p1 = s.project(&self.q1);
        let p2 = s.project(&self.q2);
        let w1: Vec<c64> = p1.iter().map(|v| v.conj()).collect();
        let w2: Vec<c64> = p2.iter().map(|v| v.conj()).collect();
        let basis = orthonormal_pair_complex(&w1, &w2);
        // K2[a][b] = w_a^H K w_b, with w^H conj(p1) = conj(p1^T w) and p2^T w
        let k_entry = |wa: &[c64], wb: &[c64]| {
            let t1 = cdot_t(&p1, wa).conj() * cdot_t(&p2, wb);
            let t2 = cdot_t(&p2, wa).conj() * cdot_t(&p1, wb);
            (t1 - t2) / c64::new(0.0, 2.0)
        };
        let e: Vec<c64> = match &basis {
            [Some(b0), Some(b1)] => {
                let k00 = k_entry(b0, b0).re;
                let k11 = k_entry(b1, b1).re;
                let k01 = k_entry(b0, b1);
                let e = dominant_eigenvector_hermitian_2x2(k00, k01, k11);
                b0.iter()
                    .zip(b1)
                    .map(|(x0, x1)| *x0 * e[0] + *x1 * e[1])
                    .collect()
            }
            [Some(b0), None] => b0.clone(),
            _ => return,
        };
        let [new_re, new_im] = &mut self.new;
        for (r, (re, im)) in new_re.iter_mut().zip(new_im.iter_mut()).enumerate() {
            let v: c64 = (0..s.cols).map(|k| s.data[k * s.rows + r] * e[k]).sum();
            (*re, *im) = (v.re, v.im);
        }
        self.replace(&[c, c + 1]);
    }

    /// Replaces columns `cols` of X by `self.new[..]` and updates X^-1 by Sherman-Morrison-Woodbury:
    /// `(X + D E^T)^-1 = X^-1 - W (I + E^T W)^-1 E^T X^-1` with `W = X^-1 D`.
    fn replace(&mut self, cols: &[usize]) {
        let n = self.n;
        let k = cols.len();
        // D's columns, in place of the new ones (restored below)
        for (c, &col) in cols.iter().enumerate() {
            axpy(-1.0, &self.x[col * n..(col + 1) * n], &mut self.new[c]);
        }
        for (r, w) in self.w.iter_mut().enumerate() {
            let row = &self.inv[r * n..(r + 1) * n];
            for (wc, d) in w.iter_mut().zip(&self.new[..k]) {
                *wc = dot(row, d);
            }
        }
        // T = I + E^T W (k x k); rows of T^-1 E^T X^-1 into self.rows
        let t = |a: usize, b: usize| f64::from(u8::from(a == b)) + self.w[cols[a]][b];
        let t_inv = if k == 1 {
            [[1.0 / t(0, 0), 0.0], [0.0, 0.0]]
        } else {
            let det = t(0, 0) * t(1, 1) - t(0, 1) * t(1, 0);
            [
                [t(1, 1) / det, -t(0, 1) / det],
                [-t(1, 0) / det, t(0, 0) / det],
            ]
        };
        for (target, t_row) in self.rows[..k].iter_mut().zip(&t_inv) {
            target.fill(0.0);
            for (&coef, &col) in t_row.iter().zip(cols) {
                axpy(coef, &self.inv[col * n..(col + 1) * n], target);
            }
        }
        for (r, w) in self.w.iter().enumerate() {
            let row = &mut self.inv[r * n..(r + 1) * n];
            for (wc, r) in w.iter().zip(&self.rows[..k]) {
                axpy(-wc, r, row);
            }
        }
        for (c, &col) in cols.iter().enumerate() {
            let column = &mut self.x[col * n..(col + 1) * n];
            for (x, d) in column.iter_mut().zip(&self.new[c]) {
                *x += d;
            }
        }
    }
}

/// An orthonormal basis (n x r, column-major) of an admissible subspace.
struct Basis<T> {
    rows: usize,
    cols: usize,
    data: Vec<T>,
}

impl<T: Copy + faer::traits::ComplexField> Basis<T> {
    fn from_mat(m: MatRef<'_, T>) -> Self {
        let (rows, cols) = (m.nrows(), m.ncols());
        Basis {
            rows,
            cols,
            data: (0..rows * cols).map(|k| m[(k % rows, k / rows)]).collect(),
        }
    }

    fn as_mat(&self) -> MatRef<'_, T> {
        MatRef::from_column_major_slice(&self.data, self.rows, self.cols)
    }

    fn col(&self, c: usize) -> &[T] {
        &self.data[c * self.rows..(c + 1) * self.rows]
    }
}

impl Basis<f64> {
    /// `S^T q`.
    fn project(&self, q: &[f64]) -> Vec<f64> {
        (0..self.cols).map(|c| dot(self.col(c), q)).collect()
    }

    /// `out = S a`.
    fn combine_into(&self, a: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        for (c, &ac) in a.iter().enumerate() {
            axpy(ac, self.col(c), out);
        }
    }
}

impl Basis<c64> {
    /// `S^T q` (no conjugation) for a real q.
    fn project(&self, q: &[f64]) -> Vec<c64> {
        (0..self.cols)
            .map(|c| self.col(c).iter().zip(q).map(|(s, q)| s * q).sum())
            .collect()
    }
}

fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    y.iter_mut().zip(x).for_each(|(y, x)| *y += alpha * x);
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
