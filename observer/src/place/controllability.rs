//! Controllability of (A, B) by the orthogonal staircase reduction.
//!
//! Each step splits the state space into the part B reaches directly (the rank of B) and the rest,
//! which A then couples to; what no step reaches is uncontrollable, and its modes are the
//! eigenvalues of the block left over. Orthogonal transformations keep this well conditioned even
//! where A is defective (as the quadrotor's chains of integrators are), unlike a rank test at
//! computed eigenvalues.

use faer::{MatRef, c64};

use super::PlaceError;

/// Eigenvalues of A that no gain can move (empty when (A, B) is controllable), given
/// `rotated = U^T A U` with U the full left singular vectors of B, and B's numerical rank: the
/// first step of the staircase.
pub(super) fn uncontrollable_modes(
    a: MatRef<'_, f64>,
    rotated: MatRef<'_, f64>,
    rank: usize,
) -> Result<Vec<c64>, PlaceError> {
    let n = a.nrows();
    let tol = 10.0 * n as f64 * f64::EPSILON * a.norm_l2().max(f64::MIN_POSITIVE);
    if rank == n {
        return Ok(Vec::new());
    }
    let mut b_rest = rotated.submatrix(rank, 0, n - rank, rank).to_owned();
    let mut a_rest = rotated.submatrix(rank, rank, n - rank, n - rank).to_owned();
    loop {
        let k = a_rest.nrows();
        if k == 0 {
            return Ok(Vec::new());
        }
        let svd = b_rest
            .svd()
            .map_err(|_| PlaceError::Numerical("SVD in the controllability test"))?;
        let sigma = svd.S().column_vector();
        let reached = (0..sigma.nrows()).filter(|&i| sigma[i] > tol).count();
        if reached == 0 {
            return a_rest
                .eigenvalues()
                .map_err(|_| PlaceError::Numerical("eigenvalues of the uncontrollable part"));
        }
        if reached == k {
            return Ok(Vec::new());
        }
        let u = svd.U();
        let rotated = u.transpose() * &a_rest * u;
        b_rest = rotated
            .submatrix(reached, 0, k - reached, reached)
            .to_owned();
        a_rest = rotated
            .submatrix(reached, reached, k - reached, k - reached)
            .to_owned();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::Mat;

    fn modes(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Vec<c64> {
        let svd = b.svd().unwrap();
        let s = svd.S().column_vector();
        let rank = (0..s.nrows()).filter(|&i| s[i] > 1e-12).count();
        let rotated = svd.U().transpose() * a * svd.U();
        uncontrollable_modes(a, rotated.as_ref(), rank).unwrap()
    }

    #[test]
    fn chain_of_integrators_is_controllable_from_its_end() {
        let n = 5;
        let a = Mat::from_fn(n, n, |i, j| if j == i + 1 { 1.0 } else { 0.0 });
        let b = Mat::from_fn(n, 1, |i, _| if i == n - 1 { 1.0 } else { 0.0 });
        assert!(modes(a.as_ref(), b.as_ref()).is_empty());
        // from the start of the chain nothing downstream is reached
        let b = Mat::from_fn(n, 1, |i, _| if i == 0 { 1.0 } else { 0.0 });
        let found = modes(a.as_ref(), b.as_ref());
        assert_eq!(found.len(), n - 1);
        assert!(found.iter().all(|m| m.norm() < 1e-12));
    }

    #[test]
    fn decoupled_mode_is_found_with_its_value() {
        // a state with dynamics -3 that no input touches, hidden by a rotation
        let a0 = Mat::from_fn(3, 3, |i, j| match (i, j) {
            (0, 1) => 1.0,
            (1, 0) => -2.0,
            (2, 2) => -3.0,
            _ => 0.0,
        });
        let b0 = Mat::from_fn(3, 1, |i, _| if i == 1 { 1.0 } else { 0.0 });
        let (c, s) = (0.6, 0.8);
        let t = Mat::from_fn(3, 3, |i, j| match (i, j) {
            (0, 0) | (2, 2) => c,
            (0, 2) => -s,
            (2, 0) => s,
            (1, 1) => 1.0,
            _ => 0.0,
        });
        let a = &t * &a0 * t.transpose();
        let b = &t * &b0;
        let found = modes(a.as_ref(), b.as_ref());
        assert_eq!(found.len(), 1);
        assert!((found[0] - c64::new(-3.0, 0.0)).norm() < 1e-12, "{found:?}");
    }
}
