//! The admissible subspaces of the closed-loop eigenvectors, `S = null(U1^T (A - lambda I))`, for
//! every pole from one Hessenberg reduction.
//!
//! With `B = [U0 U1] [Z; 0]` write `x = U0 c + U1 v`: then
//! `U1^T (A - lambda I) x = A10 c + (A11 - lambda I) v` with `A10 = U1^T A U0` and
//! `A11 = U1^T A U1`, so `S = { U0 c - U1 (A11 - lambda I)^-1 A10 c }`, one solve per pole. With
//! `A11 = P H P^T` reduced to Hessenberg form once (by faer), and `W = U1 P`, `G = P^T A10`, the
//! basis `U0 - W Y` needs only `(H - lambda I) Y = G`: a Hessenberg elimination with partial
//! pivoting, O(k^2 r) for k = n - r, instead of a QR with its full Q per pole.
//!
//! Each column `U0 e_c - W Y e_c` so computed has a residual of the order of `eps |H - lambda I|`,
//! whatever the size of Y (the elimination is backward stable), and its columns are never closer
//! to dependent than `[I; -Y]`, whose smallest singular value is at least 1. Orthonormalising them
//! amplifies the residual by up to `|Y|`, which is large only when the pole is near an
//! eigenvalue of A11: past [`GROWTH_LIMIT`] the basis comes from the QR of the adjoint of
//! `U1^T (A - lambda I)` instead, as it always did before.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::hessenberg;
use faer::linalg::householder;
use faer::{Accum, Conj, Mat, MatRef, Par, c64};

/// |Y|_F above which a pole's basis is taken from a QR instead (a residual amplified by at most
/// this over the QR's, about 1e-12 relative).
const GROWTH_LIMIT: f64 = 1e4;

/// A real or complex matrix entry, for the routines shared by real and complex poles.
pub(super) trait Entry:
    Copy
    + std::ops::Add<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Div<Output = Self>
    + std::iter::Sum
{
    const ZERO: Self;
    const ONE: Self;
    fn real(value: f64) -> Self;
    fn conj(self) -> Self;
    fn abs2(self) -> f64;
    fn scale(self, s: f64) -> Self;
}

impl Entry for f64 {
    const ZERO: f64 = 0.0;
    const ONE: f64 = 1.0;
    fn real(value: f64) -> f64 {
        value
    }
    fn conj(self) -> f64 {
        self
    }
    fn abs2(self) -> f64 {
        self * self
    }
    fn scale(self, s: f64) -> f64 {
        self * s
    }
}

impl Entry for c64 {
    const ZERO: c64 = c64::new(0.0, 0.0);
    const ONE: c64 = c64::new(1.0, 0.0);
    fn real(value: f64) -> c64 {
        c64::new(value, 0.0)
    }
    fn conj(self) -> c64 {
        c64::conj(&self)
    }
    fn abs2(self) -> f64 {
        self.norm_sqr()
    }
    fn scale(self, s: f64) -> c64 {
        self * s
    }
}

/// An orthonormal basis (n x r, column-major) of an admissible subspace.
pub(super) struct Basis<T> {
    pub(super) rows: usize,
    pub(super) cols: usize,
    pub(super) data: Vec<T>,
}

impl<T: Copy> Basis<T> {
    fn from_mat(m: MatRef<'_, T>) -> Self {
        let (rows, cols) = (m.nrows(), m.ncols());
        Basis {
            rows,
            cols,
            data: (0..rows * cols).map(|k| m[(k % rows, k / rows)]).collect(),
        }
    }

    /// Column `c`.
    pub(super) fn col(&self, c: usize) -> &[T] {
        &self.data[c * self.rows..(c + 1) * self.rows]
    }
}

/// The pole-independent parts of every admissible subspace of one pair (A, B).
pub(super) struct Subspaces<'a> {
    a: MatRef<'a, f64>,
    u1: MatRef<'a, f64>,
    /// The rank r of B: the dimension of every subspace.
    rank: usize,
    /// The Hessenberg form of `A11` (k x k, column-major; zero below the subdiagonal).
    h: Vec<f64>,
    /// `U1 P` (n x k, row-major).
    w: Vec<f64>,
    /// `P^T A10 = W^T A U0` (k x r, column-major).
    g: Vec<f64>,
    /// `U0` (n x r, column-major).
    u0_flat: Vec<f64>,
}

impl<'a> Subspaces<'a> {
    /// From A and the orthonormal `U0` (range of B, r columns) and `U1` (its complement, k >= 1
    /// columns); `a11` is `U1^T A U1`.
    pub(super) fn new(
        a: MatRef<'a, f64>,
        u0: MatRef<'a, f64>,
        u1: MatRef<'a, f64>,
        a11: MatRef<'_, f64>,
    ) -> Self {
        let k = u1.ncols();
        let mut h = a11.to_owned();
        let mut w = u1.to_owned();
        if k > 1 {
            let block =
                faer::linalg::qr::no_pivoting::factor::recommended_block_size::<f64>(k - 1, k - 1);
            let mut factor = Mat::<f64>::zeros(block, k - 1);
            let mut buffer = MemBuffer::new(
                hessenberg::hessenberg_in_place_scratch::<f64>(
                    k,
                    block,
                    Par::Seq,
                    Default::default(),
                )
                .or(
                    householder::apply_block_householder_sequence_on_the_right_in_place_scratch::<
                        f64,
                    >(k - 1, block, u1.nrows()),
                ),
            );
            let stack = MemStack::new(&mut buffer);
            hessenberg::hessenberg_in_place(
                h.as_mut(),
                factor.as_mut(),
                Par::Seq,
                stack,
                Default::default(),
            );
            // P = diag(1, the reflections stored below the subdiagonal)
            householder::apply_block_householder_sequence_on_the_right_in_place_with_conj(
                h.as_ref().submatrix(1, 0, k - 1, k - 1),
                factor.as_ref(),
                Conj::No,
                w.as_mut().submatrix_mut(0, 1, u1.nrows(), k - 1),
                Par::Seq,
                stack,
            );
        }
        let mut au0 = Mat::<f64>::zeros(a.nrows(), u0.ncols());
        faer::linalg::matmul::matmul(au0.as_mut(), Accum::Replace, a, u0, 1.0, Par::Seq);
        let g = w.transpose() * &au0;
        let (n, r) = (a.nrows(), u0.ncols());
        Subspaces {
            a,
            u1,
            rank: r,
            h: (0..k * k)
                .map(|e| {
                    let (i, j) = (e % k, e / k);
                    if i > j + 1 { 0.0 } else { h[(i, j)] }
                })
                .collect(),
            w: (0..n * k).map(|e| w[(e / k, e % k)]).collect(),
            g: (0..k * r).map(|e| g[(e % k, e / k)]).collect(),
            u0_flat: (0..n * r).map(|e| u0[(e % n, e / n)]).collect(),
        }
    }

    /// The number of states, n.
    pub(super) fn states(&self) -> usize {
        self.a.nrows()
    }

    /// The dimension of every subspace: the rank r of B.
    pub(super) fn rank(&self) -> usize {
        self.rank
    }

    /// The basis of a pole's subspace: real for a real pole, orthonormal in the Hermitian product
    /// for a complex one.
    pub(super) fn basis<T: Entry + faer::traits::ComplexField>(&self, lambda: T) -> Basis<T> {
        self.by_hessenberg(lambda)
            .unwrap_or_else(|| self.by_qr(lambda))
    }

    /// The basis from the QR of `(U1^T (A - lambda I))^H`.
    fn by_qr<T: Entry + faer::traits::ComplexField>(&self, lambda: T) -> Basis<T> {
        let (n, k) = (self.a.nrows(), self.u1.ncols());
        let space = Mat::from_fn(k, n, |i, j| {
            let ua: f64 = (0..n).map(|t| self.u1[(t, i)] * self.a[(t, j)]).sum();
            <T as Entry>::real(ua) - lambda * <T as Entry>::real(self.u1[(j, i)])
        });
        trailing_q(space.adjoint().to_owned().as_ref())
    }

    /// `orth(U0 - W Y)` with `(H - lambda I) Y = G`; None when the elimination meets a zero pivot
    /// or Y grows past [`GROWTH_LIMIT`].
    fn by_hessenberg<T: Entry>(&self, lambda: T) -> Option<Basis<T>> {
        let (n, r) = (self.a.nrows(), self.rank);
        let k = n - r;
        // M = H - lambda I and Y = G, column-major
        let mut m: Vec<T> = self.h.iter().map(|&v| T::real(v)).collect();
        for i in 0..k {
            m[i * k + i] = m[i * k + i] - lambda;
        }
        let mut y: Vec<T> = self.g.iter().map(|&v| T::real(v)).collect();
        for j in 0..k.saturating_sub(1) {
            if m[j * k + j + 1].abs2() > m[j * k + j].abs2() {
                for c in j..k {
                    m.swap(c * k + j, c * k + j + 1);
                }
                for c in 0..r {
                    y.swap(c * k + j, c * k + j + 1);
                }
            }
            let pivot = m[j * k + j];
            if pivot.abs2() == 0.0 {
                return None;
            }
            let l = m[j * k + j + 1] / pivot;
            for c in j + 1..k {
                m[c * k + j + 1] = m[c * k + j + 1] - l * m[c * k + j];
            }
            for c in 0..r {
                y[c * k + j + 1] = y[c * k + j + 1] - l * y[c * k + j];
            }
        }
        for c in 0..r {
            for i in (0..k).rev() {
                let pivot = m[i * k + i];
                if pivot.abs2() == 0.0 {
                    return None;
                }
                let known: T = (i + 1..k).map(|t| m[t * k + i] * y[c * k + t]).sum();
                y[c * k + i] = (y[c * k + i] - known) / pivot;
            }
        }
        let growth: f64 = y.iter().map(|v| v.abs2()).sum();
        // (a NaN growth fails the test too)
        if growth.is_nan() || growth > GROWTH_LIMIT * GROWTH_LIMIT {
            return None;
        }
        // the columns U0 e_c - W Y e_c, then Gram-Schmidt twice
        let mut data = vec![T::ZERO; n * r];
        for c in 0..r {
            let column = &mut data[c * n..(c + 1) * n];
            let yc = &y[c * k..(c + 1) * k];
            for ((out, w_row), &u) in column
                .iter_mut()
                .zip(self.w.chunks_exact(k))
                .zip(&self.u0_flat[c * n..(c + 1) * n])
            {
                let wy: T = w_row.iter().zip(yc).map(|(&w, &y)| y.scale(w)).sum();
                *out = T::real(u) - wy;
            }
        }
        for c in 0..r {
            let (done, rest) = data.split_at_mut(c * n);
            let column = &mut rest[..n];
            for _ in 0..2 {
                for previous in done.chunks_exact(n) {
                    let d: T = previous
                        .iter()
                        .zip(column.iter())
                        .map(|(p, x)| p.conj() * *x)
                        .sum();
                    column
                        .iter_mut()
                        .zip(previous)
                        .for_each(|(x, p)| *x = *x - d * *p);
                }
            }
            let norm = column.iter().map(|x| x.abs2()).sum::<f64>().sqrt();
            column.iter_mut().for_each(|x| *x = x.scale(1.0 / norm));
        }
        Some(Basis {
            rows: n,
            cols: r,
            data,
        })
    }
}

/// The trailing columns of the full Q of `m`'s QR (n x k, k < n): an orthonormal basis of the
/// null space of `m^H`.
fn trailing_q<T: faer::traits::ComplexField + Copy>(m: MatRef<'_, T>) -> Basis<T> {
    let (n, k) = (m.nrows(), m.ncols());
    let q = m.qr().compute_Q();
    Basis::from_mat(q.subcols(k, n - k))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    /// A random pair's A, U0 and U1 (from B's SVD) and `U1^T A U1`.
    fn pair(seed: u64, n: usize, r: usize) -> (Mat<f64>, Mat<f64>, Mat<f64>, Mat<f64>) {
        let mut rng = StdRng::seed_from_u64(seed);
        let a = Mat::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
        let b = Mat::<f64>::from_fn(n, r, |_, _| rng.random_range(-1.0..1.0));
        let u = b.svd().unwrap().U().to_owned();
        let (u0, u1) = (u.subcols(0, r).to_owned(), u.subcols(r, n - r).to_owned());
        let a11 = u1.transpose() * &a * &u1;
        (a, u0, u1, a11)
    }

    /// `|U1^T (A - lambda I) S|`, `|S^H S - I|` and the distance of S's projector from that of
    /// the reference basis `t`.
    fn check(a: &Mat<f64>, u1: &Mat<f64>, lambda: c64, s: &[c64], t: &[c64], r: usize) -> [f64; 3] {
        let n = a.nrows();
        let s = Mat::from_fn(n, r, |i, j| s[j * n + i]);
        let t = Mat::from_fn(n, r, |i, j| t[j * n + i]);
        let m = Mat::from_fn(u1.ncols(), n, |i, j| {
            let ua: f64 = (0..n).map(|k| u1[(k, i)] * a[(k, j)]).sum();
            c64::new(ua, 0.0) - lambda * u1[(j, i)]
        });
        let residual = (&m * &s).norm_max();
        let orthogonality = (s.adjoint() * &s - Mat::<c64>::identity(r, r)).norm_max();
        let projector = (&s * s.adjoint() - &t * t.adjoint()).norm_max();
        [residual, orthogonality, projector]
    }

    fn widen(b: &Basis<f64>) -> Vec<c64> {
        b.data.iter().map(|&v| c64::new(v, 0.0)).collect()
    }

    #[test]
    fn the_hessenberg_bases_span_the_qr_bases_subspaces() {
        for (seed, n, r) in [(1, 12, 3), (2, 6, 2), (3, 9, 4), (4, 5, 1), (5, 3, 2)] {
            let (a, u0, u1, a11) = pair(seed, n, r);
            let spaces = Subspaces::new(a.as_ref(), u0.as_ref(), u1.as_ref(), a11.as_ref());
            for lambda in [-0.5, -2.0, -7.25] {
                let fast = spaces.by_hessenberg(lambda).expect("no pole near eig(A11)");
                let reference = spaces.by_qr(lambda);
                let errors = check(&a, &u1, lambda.into(), &widen(&fast), &widen(&reference), r);
                assert!(
                    errors.iter().all(|e| *e < 1e-12),
                    "n={n} r={r} {lambda}: {errors:?}"
                );
            }
            for lambda in [c64::new(-1.0, 2.0), c64::new(-3.0, 0.5)] {
                let fast: Basis<c64> = spaces.by_hessenberg(lambda).expect("no pole near eig(A11)");
                let reference = spaces.by_qr(lambda);
                let errors = check(&a, &u1, lambda, &fast.data, &reference.data, r);
                assert!(
                    errors.iter().all(|e| *e < 1e-12),
                    "n={n} r={r} {lambda}: {errors:?}"
                );
            }
        }
    }

    #[test]
    fn a_pole_at_an_eigenvalue_of_a11_falls_back_to_the_qr() {
        let (a, u0, u1, a11) = pair(6, 8, 2);
        let spaces = Subspaces::new(a.as_ref(), u0.as_ref(), u1.as_ref(), a11.as_ref());
        let eigenvalues = a11.eigenvalues().unwrap();
        let real = eigenvalues
            .iter()
            .find(|z| z.im == 0.0)
            .expect("a real eigenvalue");
        assert!(spaces.by_hessenberg::<f64>(real.re).is_none());
        let basis = spaces.basis(real.re);
        let errors = check(&a, &u1, *real, &widen(&basis), &widen(&basis), 2);
        assert!(errors[0] < 1e-12 && errors[1] < 1e-12, "{errors:?}");
        let complex = eigenvalues
            .iter()
            .find(|z| z.im != 0.0)
            .expect("a complex eigenvalue");
        assert!(spaces.by_hessenberg::<c64>(*complex).is_none());
        let basis = spaces.basis(*complex);
        let errors = check(&a, &u1, *complex, &basis.data, &basis.data, 2);
        assert!(errors[0] < 1e-12 && errors[1] < 1e-12, "{errors:?}");
    }
}
