//! Baselines for the benchmarks: the report's way of advancing the observer, an adaptive
//! Dormand-Prince 5(4) integration of its ODE over each frame with 1e-12 tolerances (Boost.Odeint's
//! `integrate_adaptive` with a controlled `runge_kutta_dopri5`), both as the report implemented it
//! and at its best (fixed-size, forcing precomputed); and a fine fixed-step RK4 as the accuracy
//! reference for all.

use nalgebra::{DMatrix, DVector};
use observer::design::Design;
use observer::discrete::DriveMatrix;
use observer::model::{StateMatrix, StateVector};
use observer::state::{N_INPUTS, N_STATES};

/// The held input w = [du, dy] of one frame.
pub use observer::discrete::DriveVector as Drive;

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

/// How an adaptive integration measures its error and adapts its step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Controller {
    /// Hairer's: RMS norm of `err / (atol + rtol max(|x|, |x_new|))`, step factor
    /// `0.9 err^(-1/5)` within [0.2, 5].
    Hairer,
    /// Boost.Odeint's `controlled_runge_kutta` defaults, as the report used them: max norm of
    /// `err / (atol + rtol (|x| + dt |dx/dt|))`; on rejection the step shrinks by
    /// `max(0.9 err^(-1/3), 0.2)`, and grows by `0.9 err^(-1/5)` (at most 5x) when `err < 0.5`.
    Odeint,
}

/// Advances `dx/dt = rhs(x)` over `dt` s by adaptive Dormand-Prince with the given tolerances,
/// starting from a step of `dt` as the report's `integrate_adaptive(..., 0, dt, dt)` call does.
pub fn dopri5(
    rhs: impl Fn(&StateVector) -> StateVector,
    x0: &StateVector,
    dt: f64,
    (rtol, atol): (f64, f64),
    controller: Controller,
) -> Adaptive {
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
        let ratio = |i: usize| {
            let scale = match controller {
                Controller::Hairer => atol + rtol * x[i].abs().max(x5[i].abs()),
                Controller::Odeint => atol + rtol * (x[i].abs() + h * k[0][i].abs()),
            };
            (x5[i] - x4[i]) / scale
        };
        let err = match controller {
            Controller::Hairer => {
                ((0..x.len()).map(|i| ratio(i).powi(2)).sum::<f64>() / x.len() as f64).sqrt()
            }
            Controller::Odeint => (0..x.len()).map(|i| ratio(i).abs()).fold(0.0, f64::max),
        };
        let accepted = err <= 1.0;
        if accepted {
            t += h;
            x = x5;
            k[0] = k[6]; // first same as last
            steps += 1;
        }
        h *= match controller {
            Controller::Hairer if err == 0.0 => 5.0,
            Controller::Hairer => (0.9 * err.powf(-0.2)).clamp(0.2, 5.0),
            Controller::Odeint if !accepted => (0.9 * err.powf(-1.0 / 3.0)).max(0.2),
            Controller::Odeint if err < 0.5 => 0.9 * err.max(5f64.powi(-5)).powf(-0.2),
            Controller::Odeint => 1.0,
        };
    }
    Adaptive {
        state: x,
        steps,
        evaluations,
    }
}

/// The observer's right-hand side `F x + G w`, fixed-size, the forcing computed once: the best an
/// adaptive integrator can be given.
pub fn fixed_size_rhs<'a>(
    f: &'a StateMatrix,
    g: &DriveMatrix,
    w: &Drive,
) -> impl Fn(&StateVector) -> StateVector + 'a {
    let forcing = g * w;
    move |x| f * x + forcing
}

/// The observer's right-hand side as the report computed it: `A x + B du + H (dy - x)` with
/// heap-allocated dynamic matrices and temporaries (Boost.uBLAS `prod` in the report).
pub struct ReportRhs {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    c: DMatrix<f64>,
    d: DMatrix<f64>,
    h: DMatrix<f64>,
    du: DVector<f64>,
    dy: DVector<f64>,
}

impl ReportRhs {
    /// From the design's A, B, H and the measured rows of C and D, and the frame's held du and
    /// dy (the measured channels in the design's order).
    pub fn new(design: &Design, w: &Drive) -> Self {
        let rows: Vec<usize> = design.measured.iter().map(|c| c.index()).collect();
        let p = rows.len();
        let a = DMatrix::from_fn(N_STATES, N_STATES, |i, j| design.a[(i, j)]);
        let b = DMatrix::from_fn(N_STATES, N_INPUTS, |i, j| design.b[(i, j)]);
        let c = DMatrix::from_fn(p, N_STATES, |k, j| design.c[(rows[k], j)]);
        let d = DMatrix::from_fn(p, N_INPUTS, |k, j| design.d[(rows[k], j)]);
        let h = DMatrix::from_fn(N_STATES, p, |i, k| design.h[(i, k)]);
        let du = DVector::from_fn(N_INPUTS, |i, _| w[i]);
        let dy = DVector::from_fn(p, |k, _| w[N_INPUTS + k]);
        ReportRhs {
            a,
            b,
            c,
            d,
            h,
            du,
            dy,
        }
    }

    /// Evaluates the right-hand side, allocating as uBLAS temporaries do.
    pub fn eval(&self, x: &StateVector) -> StateVector {
        let xd = DVector::from_column_slice(x.as_slice());
        let innovation = &self.dy - &self.c * &xd - &self.d * &self.du;
        let d = &self.a * &xd + &self.b * &self.du + &self.h * innovation;
        StateVector::from_column_slice(d.as_slice())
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

/// The pair of the `place_n12_m3` benchmark: a random 12 x 3 (A, B) (entries uniform in [-1, 1],
/// seed 1) and 8 real poles with 2 complex pairs.
pub fn random_pair_n12_m3() -> (faer::Mat<f64>, faer::Mat<f64>, Vec<faer::c64>) {
    use faer::c64;
    use rand::{RngExt, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let a = faer::Mat::from_fn(12, 12, |_, _| rng.random_range(-1.0..1.0));
    let b = faer::Mat::from_fn(12, 3, |_, _| rng.random_range(-1.0..1.0));
    let mut poles: Vec<c64> = (0..8)
        .map(|i| c64::new(-1.0 - i as f64 * 0.5, 0.0))
        .collect();
    poles.extend([
        c64::new(-2.0, 1.0),
        c64::new(-2.0, -1.0),
        c64::new(-3.0, 2.0),
        c64::new(-3.0, -2.0),
    ]);
    (a, b, poles)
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
        let adaptive = dopri5(
            fixed_size_rhs(&f, &g, &w),
            &x0,
            3e-3,
            (1e-12, 1e-12),
            Controller::Hairer,
        );
        let report = ReportRhs::new(&design, &w);
        let odeint = dopri5(
            |x| report.eval(x),
            &x0,
            3e-3,
            (1e-12, 1e-12),
            Controller::Odeint,
        );
        let d = discretise(&f, &g, 3000).unwrap();
        let exact = d.advance(&x0, &w);
        assert!(adaptive.steps > 1, "the tolerance forces several steps");
        assert!((adaptive.state - reference).norm() < 1e-11 * reference.norm());
        assert!((odeint.state - reference).norm() < 1e-11 * reference.norm());
        // the two right-hand sides are the same function
        assert!((report.eval(&x0) - fixed_size_rhs(&f, &g, &w)(&x0)).norm() < 1e-12 * x0.norm());
        assert!((exact - reference).norm() < 1e-13 * reference.norm());
    }
}
