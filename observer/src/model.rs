//! The quadrotor's nonlinear model in NED and its analytic linearisation at hover.
//!
//! State `x = [n, e, d, vn, ve, vd, p, q, r, roll, pitch, yaw]`, input `u = [uf, up, uq, ur]`
//! (total thrust along body -z, N; body torques, N m). Euler angles are ZYX, body-to-earth
//! `R = Rz(yaw) Ry(pitch) Rx(roll)`.

use nalgebra::{SMatrix, SVector};

use crate::params::Params;
use crate::state::{N_INPUTS, N_STATES};

/// A full state vector.
pub type StateVector = SVector<f64, N_STATES>;
/// A virtual input vector `[uf, up, uq, ur]`.
pub type InputVector = SVector<f64, N_INPUTS>;
/// The state matrix A.
pub type StateMatrix = SMatrix<f64, N_STATES, N_STATES>;
/// The input matrix B.
pub type InputMatrix = SMatrix<f64, N_STATES, N_INPUTS>;

/// The nonlinear dynamics `dx/dt = f(x, u)`.
pub fn dynamics(params: &Params, x: &StateVector, u: &InputVector) -> StateVector {
    let [ix, iy, iz] = params.inertia;
    let (m, g, kt, kr) = (
        params.mass,
        params.gravity,
        params.linear_drag,
        params.angular_drag,
    );
    let (vn, ve, vd) = (x[3], x[4], x[5]);
    let (p, q, r) = (x[6], x[7], x[8]);
    let (sphi, cphi) = x[9].sin_cos();
    let (sth, cth) = x[10].sin_cos();
    let (spsi, cpsi) = x[11].sin_cos();
    let uf = u[0];
    let euler_rate_common = q * sphi + r * cphi;
    StateVector::from([
        vn,
        ve,
        vd,
        (-(cphi * sth * cpsi + sphi * spsi) * uf - kt * vn) / m,
        (-(cphi * sth * spsi - sphi * cpsi) * uf - kt * ve) / m,
        g + (-cphi * cth * uf - kt * vd) / m,
        (-kr * p + (iy - iz) * q * r + u[1]) / ix,
        (-kr * q + (iz - ix) * p * r + u[2]) / iy,
        (-kr * r + (ix - iy) * p * q + u[3]) / iz,
        p + euler_rate_common * sth / cth,
        q * cphi - r * sphi,
        euler_rate_common / cth,
    ])
}

/// The hover input `ue = [m g, 0, 0, 0]`: thrust equal to weight, no torque.
pub fn hover_input(params: &Params) -> InputVector {
    InputVector::new(params.mass * params.gravity, 0.0, 0.0, 0.0)
}

/// The hover equilibrium at a position, with zero velocity and rates, level, at yaw `psi0`.
pub fn hover_state(position: [f64; 3], psi0: f64) -> StateVector {
    let mut x = StateVector::zeros();
    x.fixed_rows_mut::<3>(0).copy_from_slice(&position);
    x[11] = psi0;
    x
}

/// The Jacobians `(A, B)` of [`dynamics`] at hover with yaw `psi0`, in closed form.
pub fn linearise_at_hover(params: &Params, psi0: f64) -> (StateMatrix, InputMatrix) {
    let [ix, iy, iz] = params.inertia;
    let (m, g) = (params.mass, params.gravity);
    let (spsi, cpsi) = psi0.sin_cos();
    let mut a = StateMatrix::zeros();
    for i in 0..3 {
        a[(i, i + 3)] = 1.0;
        a[(i + 3, i + 3)] = -params.linear_drag / m;
        a[(i + 9, i + 6)] = 1.0;
    }
    a[(3, 9)] = -g * spsi;
    a[(3, 10)] = -g * cpsi;
    a[(4, 9)] = g * cpsi;
    a[(4, 10)] = -g * spsi;
    a[(6, 6)] = -params.angular_drag / ix;
    a[(7, 7)] = -params.angular_drag / iy;
    a[(8, 8)] = -params.angular_drag / iz;

    let mut b = InputMatrix::zeros();
    b[(5, 0)] = -1.0 / m;
    b[(6, 1)] = 1.0 / ix;
    b[(7, 2)] = 1.0 / iy;
    b[(8, 3)] = 1.0 / iz;
    (a, b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hover_is_an_equilibrium_at_any_yaw() {
        let p = Params::default();
        for psi0 in [-3.0, -1.0, 0.0, 0.5, 3.1] {
            let f = dynamics(
                &p,
                &hover_state([3.0, -4.0, -100.0], psi0),
                &hover_input(&p),
            );
            assert!(f.amax() < 1e-14, "{f}");
        }
    }

    #[test]
    fn nose_up_pitch_accelerates_south_and_right_roll_east() {
        let p = Params::default();
        let u = hover_input(&p);
        let mut x = hover_state([0.0; 3], 0.0);
        x[10] = 0.1;
        assert!(dynamics(&p, &x, &u)[3] < 0.0);
        x[10] = 0.0;
        x[9] = 0.1;
        assert!(dynamics(&p, &x, &u)[4] > 0.0);
    }
}
