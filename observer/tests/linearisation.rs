//! The analytic linearisation against central finite differences of the nonlinear model.

use observer::model::{
    InputVector, StateVector, dynamics, hover_input, hover_state, linearise_at_hover,
};
use observer::params::Params;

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
            let h = 1e-6;
            for j in 0..12 {
                let mut xp = x0;
                let mut xm = x0;
                xp[j] += h;
                xm[j] -= h;
                let col: StateVector =
                    (dynamics(&params, &xp, &u0) - dynamics(&params, &xm, &u0)) / (2.0 * h);
                for i in 0..12 {
                    assert!(
                        (col[i] - a[(i, j)]).abs() < 1e-7,
                        "A[{i}][{j}] psi0={psi0}: fd {} vs {}",
                        col[i],
                        a[(i, j)]
                    );
                }
            }
            for j in 0..4 {
                let mut up = u0;
                let mut um = u0;
                up[j] += h;
                um[j] -= h;
                let col: StateVector =
                    (dynamics(&params, &x0, &up) - dynamics(&params, &x0, &um)) / (2.0 * h);
                for i in 0..12 {
                    assert!(
                        (col[i] - b[(i, j)]).abs() < 1e-6,
                        "B[{i}][{j}]: fd {} vs {}",
                        col[i],
                        b[(i, j)]
                    );
                }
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
