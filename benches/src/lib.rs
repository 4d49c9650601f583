//! Baselines for the benchmarks: the report's way of advancing the observer, an adaptive
//! Dormand-Prince 5(4) integration of its ODE over each frame with 1e-12 tolerances (Boost.Odeint's
//! `integrate_adaptive` with a controlled `runge_kutta_dopri5`), and a fine fixed-step RK4 used as
//! the accuracy reference for both.

use observer::discrete::{DRIVE, DriveMatrix};
use observer::model::{StateMatrix, StateVector};

/// The held input w = [du, dy] of one frame.
pub type Drive = nalgebra::SVector<f64, DRIVE>;

// Dormand-Prince 5(4) tableau (Dormand & Prince, J. Comput. Appl. Math. 6(1), 1980). Its last row
// holds the 5th-order weights (first same as last), so the 5th-order solution is the seventh stage's
// point; the right-hand side is autonomous over a frame, so the nodes c_i are not needed.
const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
const B4: [f64; 7] = [
    5179.0 / 57600.0,
    0.0,
    7571.0 / 16695.0,
    393.0 / 640.0,
    -92097.0 / 339200.0,
    187.0 / 2100.0,
    1.0 / 40.0,
];

/// Result of one adaptive integration.
#[derive(Debug, Clone, Copy)]
pub struct Adaptive {
    /// The state at the end of the frame.
    pub state: StateVector,
    /// Accepted steps.
    pub steps: usize,
    /// Right-hand-side evaluations.
    pub evaluations: usize,
}

/// Advances `d/dt x = F x + G w` over `dt` s by adaptive Dormand-Prince with the given tolerances,
/// starting from a step of `dt` as the report's `integrate_adaptive(..., 0, dt, dt)` call does.
pub fn dopri5(
    f: &StateMatrix,
    g: &DriveMatrix,
    x0: &StateVector,
    w: &Drive,
    dt: f64,
    rtol: f64,
    atol: f64,
) -> Adaptive {
    let forcing = g * w;
    let rhs = |x: &StateVector| f * x + forcing;
    let (mut t, mut h, mut x) = (0.0, dt, *x0);
    let mut k = [StateVector::zeros(); 7];
    k[0] = rhs(&x);
    let (mut steps, mut evaluations) = (0, 1);
    while t < dt {
        h = h.min(dt - t);
        let mut x5 = x;
        for s in 1..7 {
            let mut xs = x;
            for (j, kj) in k.iter().enumerate().take(s) {
                xs += kj * (A[s][j] * h);
            }
            k[s] = rhs(&xs);
            evaluations += 1;
            x5 = xs;
        }
        let mut x4 = x;
        for (s, ks) in k.iter().enumerate() {
            x4 += ks * (B4[s] * h);
        }
        let err = (0..x.len())
            .map(|i| {
                let scale = atol + rtol * x[i].abs().max(x5[i].abs());
                ((x5[i] - x4[i]) / scale).powi(2)
            })
            .sum::<f64>()
            / x.len() as f64;
        let err = err.sqrt();
        if err <= 1.0 {
            t += h;
            x = x5;
            k[0] = k[6]; // first same as last
            steps += 1;
        }
        let factor = if err == 0.0 {
            5.0
        } else {
            (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
        };
        h *= factor;
    }
    Adaptive {
        state: x,
        steps,
        evaluations,
    }
}

/// Fixed-step RK4 over the frame in `substeps` steps: the accuracy reference.
pub fn rk4(
    f: &StateMatrix,
    g: &DriveMatrix,
    x0: &StateVector,
    w: &Drive,
    dt: f64,
    substeps: usize,
) -> StateVector {
    let forcing = g * w;
    let rhs = |x: &StateVector| f * x + forcing;
    let h = dt / substeps as f64;
    let mut x = *x0;
    for _ in 0..substeps {
        let k1 = rhs(&x);
        let k2 = rhs(&(x + k1 * (h / 2.0)));
        let k3 = rhs(&(x + k2 * (h / 2.0)));
        let k4 = rhs(&(x + k3 * h));
        x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use observer::config::Config;
    use observer::design::Design;
    use observer::discrete::discretise;

    #[test]
    fn adaptive_and_exact_steps_agree_with_the_reference() {
        let design = Design::new(&Config::default()).unwrap();
        let (f, g) = design.continuous();
        let x0 = StateVector::from_fn(|i, _| 0.1 * (i as f64 + 1.0).sin());
        let w = Drive::from_fn(|i, _| 0.05 * (i as f64 * 0.7).cos());
        let reference = rk4(&f, &g, &x0, &w, 3e-3, 4000);
        let adaptive = dopri5(&f, &g, &x0, &w, 3e-3, 1e-12, 1e-12);
        let d = discretise(&f, &g, 3000).unwrap();
        let exact = d.ad * x0 + d.gd * w;
        assert!(adaptive.steps > 1, "the tolerance forces several steps");
        assert!((adaptive.state - reference).norm() < 1e-11 * reference.norm());
        assert!((exact - reference).norm() < 1e-13 * reference.norm());
    }
}
