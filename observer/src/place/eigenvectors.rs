//! The robust choice of closed-loop eigenvectors: coordinate ascent on ln|det X|.
//!
//! X holds one unit column per real pole and two, `[Re x, Im x]` with |x| = 1, per complex pair.
//! Every column is built as `S a` from an orthonormal basis S of its admissible subspace and a unit
//! coefficient vector a, so it lies in that subspace to machine precision; no projector `S S^T` is
//! ever formed. Each update replaces one column (KNV method 0) or two (Tits-Yang) by the exact
//! maximiser of |det X| with the others fixed, so |det X| never decreases. The directions
//! orthogonal to the fixed columns are the matching rows of X^-1, which is kept current by
//! Sherman-Morrison-Woodbury updates (whose determinant factor also tracks ln|det X|) and
//! refreshed from an LU factorisation every few sweeps. Convergence is judged on the change of
//! ln|det X| over a sweep, whatever the size of |det X|. The updates work in flat arrays with
//! preallocated scratch space: only the LU refreshes go through faer. The subspaces' bases come
//! from [`super::subspaces`].

use faer::prelude::*;
use faer::{Mat, MatRef, c64};

use super::subspaces::{Basis, Entry, Subspaces};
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

/// Sweeps between two LU refreshes of X^-1 (the rank-two updates drift slowly).
const REFRESH_EVERY: usize = 4;

/// Chooses X for `A - B K = X Lambda X^-1`, the eigenvectors in their admissible subspaces.
pub(super) fn choose(
    subspaces: &Subspaces<'_>,
    slots: &[Slot],
    options: &PlaceOptions,
) -> Result<Chosen, PlaceError> {
    let (n, rank) = (subspaces.states(), subspaces.rank());
    let kernels: Vec<Kernel> = slots
        .iter()
        .map(|s| match *s {
            Slot::Real(p) => Kernel::Real(subspaces.basis(p)),
            Slot::Complex(p) => Kernel::Complex(subspaces.basis(p)),
        })
        .collect();
    let columns: Vec<usize> = slots
        .iter()
        .scan(0, |col, s| {
            let c = *col;
            *col += s.width();
            Some(c)
        })
        .collect();

    let mut state = Ascent::new(n, rank);
    state.start(&kernels);
    state.refresh()?;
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
        let before = state.log_det;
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
        if iterations % REFRESH_EVERY == 0 {
            state.refresh()?;
        }
        if state.log_det - before < options.tolerance {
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

/// X (by columns) and X^-1 (by rows) during the ascent, with ln|det X| and scratch space.
struct Ascent {
    n: usize,
    /// X, column-major: column j is `x[j n .. (j + 1) n]`.
    x: Vec<f64>,
    /// X^-1, column-major: column j is `inv[j n .. (j + 1) n]`, so that products with it and its
    /// updates are sums of whole columns (which vectorise); its rows, the dual directions, are
    /// gathered when needed.
    inv: Vec<f64>,
    /// ln|det X|.
    log_det: f64,
    scratch: Scratch,
}

/// Work vectors of length n (state) and r (rank of B), reused by every update.
struct Scratch {
    q: [Vec<f64>; 2],
    new: [Vec<f64>; 2],
    w: [Vec<f64>; 2],
    rows: [Vec<f64>; 2],
    coef: [Vec<f64>; 4],
    plane: [Vec<f64>; 4],
    ccoef: [Vec<c64>; 4],
}

impl Ascent {
    fn new(n: usize, rank: usize) -> Self {
        let v = |len: usize| vec![0.0; len];
        let c = |len: usize| vec![c64::new(0.0, 0.0); len];
        Ascent {
            n,
            x: v(n * n),
            inv: v(n * n),
            log_det: 0.0,
            scratch: Scratch {
                q: [v(n), v(n)],
                new: [v(n), v(n)],
                w: [v(n), v(n)],
                rows: [v(n), v(n)],
                coef: [v(rank), v(rank), v(rank), v(rank)],
                plane: [v(rank), v(rank), v(rank), v(rank)],
                ccoef: [c(rank), c(rank), c(rank), c(rank)],
            },
        }
    }

    /// X as a matrix.
    fn into_matrix(self) -> Mat<f64> {
        let n = self.n;
        Mat::from_fn(n, n, |i, j| self.x[j * n + i])
    }

    /// Greedy start: each eigenvector as far as its subspace allows from the span of those before
    /// it (the dominant right singular vector of the subspace's part orthogonal to them, by a few
    /// power steps from its largest column), so that repeated poles get independent vectors and X
    /// starts well away from singular.
    fn start(&mut self, kernels: &[Kernel]) {
        let n = self.n;
        let mut chosen = vec![0.0; n * n]; // orthonormal basis of the columns so far, by columns
        let mut filled = 0;
        for k in kernels {
            match k {
                Kernel::Real(s) => {
                    let w = orthogonal_part(s, &chosen, filled);
                    let v = dominant_right_vector(&w, n, s.cols);
                    let column = &mut self.x[filled * n..(filled + 1) * n];
                    s.combine_into(&v, column);
                    normalise(column);
                    push_orthonormal(
                        &mut chosen,
                        n,
                        filled,
                        &self.x[filled * n..(filled + 1) * n],
                    );
                    filled += 1;
                }
                Kernel::Complex(s) => {
                    let w = orthogonal_part(s, &chosen, filled);
                    let v = complex_start(&w, n, s.cols);
                    let norm = (0..n)
                        .map(|r| s.row_dot(r, &v).norm_sqr())
                        .sum::<f64>()
                        .sqrt();
                    for r in 0..n {
                        let z = s.row_dot(r, &v) / norm;
                        self.x[filled * n + r] = z.re;
                        self.x[(filled + 1) * n + r] = z.im;
                    }
                    for col in [filled, filled + 1] {
                        push_orthonormal(&mut chosen, n, col, &self.x[col * n..(col + 1) * n]);
                    }
                    filled += 2;
                }
            }
        }
    }

    /// Recomputes X^-1 and ln|det X| from an LU factorisation.
    fn refresh(&mut self) -> Result<(), PlaceError> {
        let n = self.n;
        let lu = MatRef::from_column_major_slice(&self.x, n, n).partial_piv_lu();
        let u = lu.U();
        let log_det: f64 = (0..n).map(|i| u[(i, i)].abs().ln()).sum();
        if !log_det.is_finite() {
            return Err(PlaceError::DependentEigenvectors);
        }
        let inv = lu.solve(Mat::<f64>::identity(n, n));
        for j in 0..n {
            self.inv[j * n..(j + 1) * n].copy_from_slice(
                inv.col(j)
                    .try_as_col_major()
                    .expect("owned column")
                    .as_slice(),
            );
        }
        self.log_det = log_det;
        Ok(())
    }

    /// Sets `scratch.q` to an orthonormal pair spanning the directions orthogonal to all columns
    /// of X but `i` and `j` (rows i and j of X^-1).
    fn complement_pair(&mut self, i: usize, j: usize) {
        let n = self.n;
        let [q1, q2] = &mut self.scratch.q;
        dual_row(&self.inv, n, i, q1);
        dual_row(&self.inv, n, j, q2);
        normalise(q1);
        for _ in 0..2 {
            let d = dot(q1, q2);
            axpy(-d, q1, q2);
        }
        normalise(q2);
    }

    /// KNV method 0: column `i` becomes the unit vector of S closest to the dual direction.
    fn update_real_column(&mut self, i: usize, s: &Basis<f64>) {
        let n = self.n;
        let sc = &mut self.scratch;
        dual_row(&self.inv, n, i, &mut sc.q[0]);
        normalise(&mut sc.q[0]);
        let coef = &mut sc.coef[0];
        s.project_into(&sc.q[0], coef);
        if norm(coef) <= f64::EPSILON {
            return;
        }
        normalise(coef);
        s.combine_into(coef, &mut sc.new[0]);
        self.replace(&[i]);
    }

    /// Tits-Yang real pair: columns `i`, `j` maximise det([q1 q2]^T [x_i x_j]) = a^T M b over unit
    /// a, b, with `M = S_i^T (q1 q2^T - q2 q1^T) S_j = [a1, -a2] [b2, b1]^T` (`a = S_i^T q`,
    /// `b = S_j^T q`), a rank-two matrix whose top singular pair is found in the plane of its factors.
    fn update_real_pair(&mut self, i: usize, si: &Basis<f64>, j: usize, sj: &Basis<f64>) {
        self.complement_pair(i, j);
        let sc = &mut self.scratch;
        let [a1, a2, b1, b2] = &mut sc.coef;
        si.project_into(&sc.q[0], a1);
        si.project_into(&sc.q[1], a2);
        sj.project_into(&sc.q[0], b1);
        sj.project_into(&sc.q[1], b2);
        a2.iter_mut().for_each(|v| *v = -*v);
        let [pa0, pa1, pb0, pb1] = &mut sc.plane;
        let ra = thin_qr2(a1, a2, pa0, pa1);
        let rb = thin_qr2(b2, b1, pb0, pb1);
        // core = ra rb^T (2 x 2); M = [pa0 pa1] core [pb0 pb1]^T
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
        // the coefficients overwrite a1 and b1, no longer needed
        for r in 0..a1.len() {
            a1[r] = pa0[r] * u[0] + pa1[r] * u[1];
            b1[r] = pb0[r] * v[0] + pb1[r] * v[1];
        }
        if norm(a1) <= f64::EPSILON || norm(b1) <= f64::EPSILON {
            return;
        }
        normalise(a1);
        normalise(b1);
        let [new_i, new_j] = &mut sc.new;
        si.combine_into(a1, new_i);
        sj.combine_into(b1, new_j);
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
        let sc = &mut self.scratch;
        let [p1, p2, w0, w1] = &mut sc.ccoef;
        s.project_real_into(&sc.q[0], p1);
        s.project_real_into(&sc.q[1], p2);
        let planar = orthonormal_conjugate_pair(p1, p2, w0, w1);
        // K2[a][b] = w_a^H K w_b, with w^H conj(p1) = conj(p1^T w)
        let k_entry = |wa: &[c64], wb: &[c64]| {
            let t1 = cdot_t(p1, wa).conj() * cdot_t(p2, wb);
            let t2 = cdot_t(p2, wa).conj() * cdot_t(p1, wb);
            (t1 - t2) / c64::new(0.0, 2.0)
        };
        match planar {
            2 => {
                let e = dominant_eigenvector_hermitian_2x2(
                    k_entry(w0, w0).re,
                    k_entry(w0, w1),
                    k_entry(w1, w1).re,
                );
                w0.iter_mut()
                    .zip(w1.iter())
                    .for_each(|(x0, x1)| *x0 = *x0 * e[0] + *x1 * e[1]);
            }
            1 => {}
            _ => return,
        }
        let [new_re, new_im] = &mut sc.new;
        for r in 0..self.n {
            let v = s.row_dot(r, w0);
            new_re[r] = v.re;
            new_im[r] = v.im;
        }
        self.replace(&[c, c + 1]);
    }

    /// Replaces columns `cols` of X by `scratch.new[..]`, updates X^-1 by Sherman-Morrison-Woodbury,
    /// `(X + D E^T)^-1 = X^-1 - W (I + E^T W)^-1 E^T X^-1` with `W = X^-1 D`, and ln|det X| by
    /// `ln|det(I + E^T W)|`.
    fn replace(&mut self, cols: &[usize]) {
        let n = self.n;
        let k = cols.len();
        let sc = &mut self.scratch;
        // D's columns, in place of the new ones (added back to X below)
        for (new, &col) in sc.new.iter_mut().zip(cols) {
            axpy(-1.0, &self.x[col * n..(col + 1) * n], new);
        }
        // W = X^-1 D, column by column of X^-1
        let [w0, w1] = &mut sc.w;
        w0.fill(0.0);
        w1.fill(0.0);
        for (c, column) in self.inv.chunks_exact(n).enumerate() {
            axpy(sc.new[0][c], column, w0);
            if k == 2 {
                axpy(sc.new[1][c], column, w1);
            }
        }
        // T = I + E^T W: W's rows at the replaced columns
        let w = [&*w0, &*w1];
        let t = |a: usize, b: usize| f64::from(u8::from(a == b)) + w[b][cols[a]];
        let (det, t_inv) = if k == 1 {
            (t(0, 0), [[1.0 / t(0, 0), 0.0], [0.0, 0.0]])
        } else {
            let (t00, t01, t10, t11) = (t(0, 0), t(0, 1), t(1, 0), t(1, 1));
            let det = t00 * t11 - t01 * t10;
            let inv_det = 1.0 / det;
            (
                det,
                [
                    [t11 * inv_det, -t01 * inv_det],
                    [-t10 * inv_det, t00 * inv_det],
                ],
            )
        };
        // R = T^-1 E^T X^-1 (k rows, from X^-1 before the update), then X^-1 -= W R column by
        // column: column c loses W R[:, c]
        let [r0, r1] = &mut sc.rows;
        for (c, column) in self.inv.chunks_exact(n).enumerate() {
            let (e0, e1) = (column[cols[0]], if k == 2 { column[cols[1]] } else { 0.0 });
            r0[c] = t_inv[0][0] * e0 + t_inv[0][1] * e1;
            r1[c] = t_inv[1][0] * e0 + t_inv[1][1] * e1;
        }
        for (c, column) in self.inv.chunks_exact_mut(n).enumerate() {
            if k == 2 {
                let (a, b) = (r0[c], r1[c]);
                column
                    .iter_mut()
                    .zip(w0.iter().zip(w1.iter()))
                    .for_each(|(v, (x, y))| *v -= a * x + b * y);
            } else {
                axpy(-r0[c], w0, column);
            }
        }
        for (d, &col) in sc.new.iter().zip(cols) {
            axpy(1.0, d, &mut self.x[col * n..(col + 1) * n]);
        }
        self.log_det += det.abs().ln();
    }
}

/// Row `i` of the column-major n x n `inv`, into `out`.
fn dual_row(inv: &[f64], n: usize, i: usize, out: &mut [f64]) {
    for (o, column) in out.iter_mut().zip(inv.chunks_exact(n)) {
        *o = column[i];
    }
}

impl Basis<f64> {
    /// `out = S^T q`.
    fn project_into(&self, q: &[f64], out: &mut [f64]) {
        for (c, o) in out.iter_mut().enumerate() {
            *o = dot(self.col(c), q);
        }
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
    /// `out = S^T q` (no conjugation) for a real q.
    fn project_real_into(&self, q: &[f64], out: &mut [c64]) {
        for (c, o) in out.iter_mut().enumerate() {
            *o = self.col(c).iter().zip(q).map(|(s, q)| s * q).sum();
        }
    }

    /// Entry `r` of `S a`.
    fn row_dot(&self, r: usize, a: &[c64]) -> c64 {
        (0..self.cols)
            .map(|c| self.data[c * self.rows + r] * a[c])
            .sum()
    }
}

/// The n x r column-major basis `s` with each column made orthogonal to the first `filled`
/// columns of the real orthonormal `chosen`.
fn orthogonal_part<T: Entry>(s: &Basis<T>, chosen: &[f64], filled: usize) -> Vec<T> {
    let n = s.rows;
    let mut w = s.data.clone();
    for col in w.chunks_exact_mut(n) {
        for basis in chosen[..filled * n].chunks_exact(n) {
            let d: T = col.iter().zip(basis).map(|(x, b)| x.scale(*b)).sum();
            col.iter_mut()
                .zip(basis)
                .for_each(|(x, b)| *x = *x - d.scale(*b));
        }
    }
    w
}

/// Approximate dominant right singular vector of the n x r column-major `w`: a few power steps on
/// `w^H w` from the unit vector of its largest column (which alone gives `|w v| >= |w|_F / sqrt(r)`).
fn dominant_right_vector<T: Entry>(w: &[T], n: usize, r: usize) -> Vec<T> {
    let col_norm = |c: usize| w[c * n..(c + 1) * n].iter().map(|x| x.abs2()).sum::<f64>();
    let best = (0..r)
        .max_by(|&a, &b| col_norm(a).total_cmp(&col_norm(b)))
        .expect("a subspace has a column");
    let mut v = vec![T::ZERO; r];
    v[best] = T::ONE;
    let mut wv = vec![T::ZERO; n];
    for _ in 0..3 {
        for (row, out) in wv.iter_mut().enumerate() {
            *out = (0..r).map(|c| w[c * n + row] * v[c]).sum();
        }
        for (c, out) in v.iter_mut().enumerate() {
            *out = w[c * n..(c + 1) * n]
                .iter()
                .zip(&wv)
                .map(|(x, y)| x.conj() * *y)
                .sum();
        }
        let norm = v.iter().map(|x| x.abs2()).sum::<f64>().sqrt();
        if norm == 0.0 {
            break;
        }
        v.iter_mut().for_each(|x| *x = x.scale(1.0 / norm));
    }
    v
}

/// Start of a complex pair: its two columns are Re x and Im x, so what counts is the area that
/// the real and imaginary parts of `y = W a` span, not |y| (a real vector times a phase has the
/// largest |y| a real subspace offers and no area at all). The best of the dominant vector and a
/// few coefficient vectors with generic phases, by that area.
fn complex_start(w: &[c64], n: usize, r: usize) -> Vec<c64> {
    let area = |a: &[c64]| {
        let y: Vec<c64> = (0..n)
            .map(|row| (0..r).map(|c| w[c * n + row] * a[c]).sum())
            .collect();
        let s: f64 = y.iter().map(|z| z.norm_sqr()).sum();
        let t: c64 = y.iter().map(|z| z * z).sum();
        s * s - t.norm_sqr()
    };
    let phased = |phi: f64| -> Vec<c64> {
        (0..r)
            .map(|c| c64::from_polar(1.0 / (r as f64).sqrt(), phi * c as f64))
            .collect()
    };
    let candidates = [
        dominant_right_vector(w, n, r),
        phased(0.7),
        phased(1.9),
        phased(2.6),
    ];
    candidates
        .into_iter()
        .max_by(|a, b| area(a).total_cmp(&area(b)))
        .expect("candidates")
}

/// Gram-Schmidt (twice, for orthogonality to machine precision) of `v` against the first `k`
/// columns of the column-major n x n `basis`, stored as its column `k`.
fn push_orthonormal(basis: &mut [f64], n: usize, k: usize, v: &[f64]) {
    let (done, rest) = basis.split_at_mut(k * n);
    let target = &mut rest[..n];
    target.copy_from_slice(v);
    for _ in 0..2 {
        for j in 0..k {
            let b = &done[j * n..(j + 1) * n];
            let d = dot(b, target);
            axpy(-d, b, target);
        }
    }
    let norm = norm(target);
    target
        .iter_mut()
        .for_each(|x| *x = if norm > 0.0 { *x / norm } else { 0.0 });
}

/// `a . b` with four partial sums, so short products are not one long dependency chain.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (ac, bc) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ac
        .remainder()
        .iter()
        .zip(bc.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ac.zip(bc) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    y.iter_mut().zip(x).for_each(|(y, x)| *y += alpha * x);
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

/// Thin QR of the two columns `[c0, c1]` into the orthonormal `q0`, `q1` (zero where the columns
/// span only a line); returns the 2 x 2 upper-triangular R.
fn thin_qr2(c0: &[f64], c1: &[f64], q0: &mut [f64], q1: &mut [f64]) -> [[f64; 2]; 2] {
    let r00 = norm(c0);
    for (q, c) in q0.iter_mut().zip(c0) {
        *q = if r00 > 0.0 { c / r00 } else { 0.0 };
    }
    q1.copy_from_slice(c1);
    let mut r01 = 0.0;
    for _ in 0..2 {
        let d = dot(q0, q1);
        r01 += d;
        axpy(-d, q0, q1);
    }
    let mut r11 = norm(q1);
    if r11 > 64.0 * f64::EPSILON * r00.max(norm(c1)).max(f64::MIN_POSITIVE) {
        q1.iter_mut().for_each(|v| *v /= r11);
    } else {
        q1.fill(0.0);
        r11 = 0.0;
    }
    [[r00, r01], [0.0, r11]]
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

/// Orthonormal basis `w0`, `w1` of span{conj(p1), conj(p2)}; returns its dimension (0, 1 or 2).
fn orthonormal_conjugate_pair(p1: &[c64], p2: &[c64], w0: &mut [c64], w1: &mut [c64]) -> usize {
    let cnorm = |v: &[c64]| v.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt();
    let scale = cnorm(p1).max(cnorm(p2));
    if scale <= f64::MIN_POSITIVE {
        return 0;
    }
    let (first, second) = if cnorm(p1) >= cnorm(p2) {
        (p1, p2)
    } else {
        (p2, p1)
    };
    let n0 = cnorm(first);
    w0.iter_mut()
        .zip(first)
        .for_each(|(w, p)| *w = p.conj() / n0);
    w1.iter_mut().zip(second).for_each(|(w, p)| *w = p.conj());
    for _ in 0..2 {
        let d: c64 = w0.iter().zip(w1.iter()).map(|(a, b)| a.conj() * b).sum();
        w1.iter_mut().zip(w0.iter()).for_each(|(r, a)| *r -= d * a);
    }
    let n1 = cnorm(w1);
    if n1 <= 64.0 * f64::EPSILON * scale {
        return 1;
    }
    w1.iter_mut().for_each(|z| *z /= n1);
    2
}
