//! What a set of output channels can see: the unobservable subspace of (A, C) and the states
//! that have a part in it.
//!
//! The unobservable subspace is the kernel of the observability matrix
//! `O = [C; C A; ...; C A^(n-1)]` (Kalman's rank test); a state "cannot be seen" when its unit
//! vector is not orthogonal to that kernel, i.e. some motion involving it leaves every channel
//! unchanged. The kernel comes from the SVD of O, with O's rows scaled so that no power of A
//! dominates the rank decision.

use nalgebra::DMatrix;

use crate::model::StateMatrix;
use crate::state::{N_STATES, State};

/// A state's share in the unobservable subspace above which it counts as unseen.
const UNSEEN_SHARE: f64 = 1e-6;

/// The states that the rows `c` (p x 12) do not make observable with `a`, in state order.
pub fn unseen_states(a: &StateMatrix, c: &DMatrix<f64>) -> Vec<State> {
    let p = c.nrows();
    let a = DMatrix::from_fn(N_STATES, N_STATES, |i, j| a[(i, j)]);
    let mut o = DMatrix::zeros(p * N_STATES, N_STATES);
    let mut block = c.clone();
    for k in 0..N_STATES {
        let norm = block.norm();
        let scale = if norm > 0.0 { 1.0 / norm } else { 1.0 };
        o.view_mut((k * p, 0), (p, N_STATES))
            .copy_from(&(&block * scale));
        block = &block * &a;
    }
    let svd = o.svd(false, true);
    let v_t = svd.v_t.expect("asked for V^T");
    let sigma = &svd.singular_values;
    let largest = sigma.max();
    let tol = largest.max(f64::MIN_POSITIVE) * 1e-9 * (p * N_STATES) as f64;
    // rows of V^T whose singular value is (numerically) zero span the kernel; the SVD of a tall
    // matrix gives all 12 of them
    let mut share = [0.0; N_STATES];
    for (k, s) in sigma.iter().enumerate() {
        if *s <= tol || largest == 0.0 {
            for (i, v) in v_t.row(k).iter().enumerate() {
                share[i] += v * v;
            }
        }
    }
    State::ALL
        .into_iter()
        .filter(|c| share[c.index()] > UNSEEN_SHARE)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::linearise_at_hover;
    use crate::params::Params;

    fn rows(states: &[State]) -> DMatrix<f64> {
        DMatrix::from_fn(states.len(), N_STATES, |i, j| {
            f64::from(u8::from(states[i].index() == j))
        })
    }

    #[test]
    fn north_and_east_leave_height_and_heading_unseen() {
        let (a, _) = linearise_at_hover(&Params::default(), 0.0);
        let unseen = unseen_states(&a, &rows(&[State::N, State::E]));
        assert_eq!(unseen, [State::D, State::Vd, State::R, State::Yaw]);
        assert!(unseen_states(&a, &rows(&State::ALL)).is_empty());
        // position alone sees the tilt through the acceleration it causes, but not the heading
        let unseen = unseen_states(&a, &rows(&[State::N, State::E, State::D]));
        assert_eq!(unseen, [State::R, State::Yaw]);
        let unseen = unseen_states(&a, &DMatrix::zeros(1, N_STATES));
        assert_eq!(unseen.len(), N_STATES);
    }
}
