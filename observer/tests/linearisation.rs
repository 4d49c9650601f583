//! The analytic linearisation against central finite differences of the nonlinear model.

use observer::model::{
    InputVector, StateVector, dynamics, hover_input, hover_state, linearise_at_hover,
};
use observer::params::Params;

/// Central difference of `f` along coordinate `j` of a vector `v0`.
fn central_difference<const N: usize>(
    f: impl Fn(&nalgebra::SVector<f64, N>) -> StateVector,
    v0: &nalgebra::SVector<f64, N>,
    j: usize,
) -> StateVector {
    let h = 1e-6;
    let (mut plus, mut minus) = (*v0, *v0);
    plus[j] += h;
    minus[j] -= h;
    (f(&plus) - f(&minus)) / (2.0 * h)
}

#[test]
fn jacobians_match_central_differences_at_any_yaw_and_with_drag() {
    let with_drag = Params {
        linear_drag: 0.3,
        angular_drag: 0.002,
        ..Params::default()
    };
    for params in [Params::default(), with_drag] {
        for psi0 in [0.0, 0.7, -2.0, 3.1] {
            let (a, b) = linearise_at_hover(&params, psi0);
            let x0 = hover_state([10.0, -5.0, -100.0], psi0);
            let u0 = hover_input(&params);
            for j in 0..12 {
                let col = central_difference(|x| dynamics(&params, x, &u0), &x0, j);
                let err = (col - a.column(j)).amax();
                assert!(err < 1e-7, "A column {j}, psi0 = {psi0}: {err:e}");
            }
            for j in 0..4 {
                let col = central_difference(|u: &InputVector| dynamics(&params, &x0, u), &u0, j);
                let err = (col - b.column(j)).amax();
                assert!(err < 1e-6, "B column {j}, psi0 = {psi0}: {err:e}");
            }
        }
    }
}

#[test]
fn model_is_nonlinear_away_from_hover_as_written() {
    // gyroscopic coupling and Euler kinematics: a spot check of f against the reference equations
    let p = Params::default();
    let x = StateVector::from([
        0.0, 0.0, 0.0, 1.0, -2.0, 0.5, 0.3, -0.2, 0.1, 0.2, -0.1, 1.0,
    ]);
    let u = InputVector::new(12.0, 0.01, -0.02, 0.003);
    let f = dynamics(&p, &x, &u);
    let [ix, iy, iz] = p.inertia;
    let (phi, th, psi) = (0.2f64, -0.1f64, 1.0f64);
    let ve_dot = -(phi.cos() * th.sin() * psi.sin() - phi.sin() * psi.cos()) * 12.0 / p.mass;
    assert!((f[4] - ve_dot).abs() < 1e-12);
    assert!((f[7] - ((iz - ix) * 0.3 * 0.1 - 0.02) / iy).abs() < 1e-12);
    assert!((f[11] - (-0.2 * phi.sin() + 0.1 * phi.cos()) / th.cos()).abs() < 1e-12);
    assert!((f[8] - ((ix - iy) * 0.3 * -0.2 + 0.003) / iz).abs() < 1e-12);
}
