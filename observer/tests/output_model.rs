//! The output model's C and D against central finite differences of the nonlinear sensor model,
//! at hover and at any yaw, with and without drag.

use observer::model::{InputVector, StateVector, hover_input, hover_state};
use observer::output::{N_OUTPUTS, Output, linearise_outputs_at_hover, outputs};
use observer::params::Params;

#[test]
fn c_and_d_are_the_jacobians_of_the_sensor_model_at_hover() {
    let step = 1e-6;
    for drag in [0.0, 0.15] {
        let params = Params {
            linear_drag: drag,
            ..Params::default()
        };
        for psi0 in [-2.9, -0.7, 0.0, 0.4, 1.6, 3.1] {
            let x0 = hover_state([12.0, -7.0, -80.0], psi0);
            let u0 = hover_input(&params);
            let (c, d) = linearise_outputs_at_hover(&params, psi0);
            for j in 0..12 {
                let mut e = StateVector::zeros();
                e[j] = step;
                let fd = (outputs(&params, &(x0 + e), &u0) - outputs(&params, &(x0 - e), &u0))
                    / (2.0 * step);
                for i in 0..N_OUTPUTS {
                    assert!(
                        (fd[i] - c[(i, j)]).abs() < 1e-7,
                        "drag {drag}, psi0 {psi0}: C[{}][{j}] = {} but the sensor model gives {}",
                        Output::ALL[i],
                        c[(i, j)],
                        fd[i]
                    );
                }
            }
            for j in 0..4 {
                let mut e = InputVector::zeros();
                e[j] = step;
                let fd = (outputs(&params, &x0, &(u0 + e)) - outputs(&params, &x0, &(u0 - e)))
                    / (2.0 * step);
                for i in 0..N_OUTPUTS {
                    assert!(
                        (fd[i] - d[(i, j)]).abs() < 1e-7,
                        "drag {drag}, psi0 {psi0}: D[{}][{j}]",
                        Output::ALL[i]
                    );
                }
            }
        }
    }
}

#[test]
fn the_accelerometer_reads_thrust_and_drag_in_the_body_frame_at_any_attitude() {
    // an independent statement of the specific force: R^T (dv/dt - g e3) from the dynamics
    let params = Params {
        linear_drag: 0.2,
        ..Params::default()
    };
    let mut x = StateVector::zeros();
    x.copy_from_slice(&[
        1.0, 2.0, -30.0, 3.0, -2.0, 0.5, 0.1, -0.2, 0.3, 0.2, -0.3, 2.0,
    ]);
    let u = InputVector::new(14.0, 0.01, -0.02, 0.003);
    let f = observer::model::dynamics(&params, &x, &u);
    let accel_earth = nalgebra::Vector3::new(f[3], f[4], f[5] - params.gravity);
    let rotation = nalgebra::Rotation3::from_euler_angles(x[9], x[10], x[11]);
    let want = rotation.inverse() * accel_earth;
    let y = outputs(&params, &x, &u);
    for i in 0..3 {
        let got = y[Output::AccelX.index() + i];
        assert!(
            (got - want[i]).abs() < 1e-12,
            "axis {i}: {got} vs {}",
            want[i]
        );
    }
}
