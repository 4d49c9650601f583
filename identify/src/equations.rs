//! The equations over windows of airborne frames: what the sensors give of each window (fixed),
//! what the rotors give for a lag, an expo and a delay ([`rotor_terms`]), and their linear least
//! squares ([`Fit`]).

use nalgebra::{DMatrix, DVector, Matrix3};

use crate::{Flight, FrameInputs, MAX_DELAY, Sensors, WINDOW};

/// What the sensors give of one window.
#[derive(Debug, Clone, Copy)]
struct Window {
    /// Mean specific force, body, m/s^2.
    force: [f64; 3],
    /// Mean GPS velocity in the body frame, m/s.
    velocity: [f64; 3],
    /// Mean earth-to-body rotation (what the wind's term takes).
    to_body: Matrix3<f64>,
    /// The body rates' change over the window, rad/s.
    rates_change: [f64; 3],
    /// The rates' integral, rad, and the gyroscopic products' (qr, pr, pq), rad^2/s.
    rates_integral: [f64; 3],
    cross_integral: [f64; 3],
    /// Seconds.
    seconds: f64,
}

/// A flight's windows.
#[derive(Debug, Clone, Default)]
pub(crate) struct Windows(Vec<Window>);

impl Windows {
    /// Windows so far.
    pub(crate) fn len(&self) -> usize {
        self.0.len()
    }

    /// Seconds the windows cover.
    pub(crate) fn seconds(&self) -> f64 {
        self.0.iter().map(|w| w.seconds).sum()
    }

    /// Adds the window of `frames`: the frame before it, then its [`WINDOW`] frames.
    pub(crate) fn push(&mut self, frames: &[Sensors]) {
        debug_assert_eq!(frames.len(), WINDOW + 1);
        let n = WINDOW as f64;
        let mut w = Window {
            force: [0.0; 3],
            velocity: [0.0; 3],
            to_body: Matrix3::zeros(),
            rates_change: std::array::from_fn(|a| frames[WINDOW].gyro[a] - frames[0].gyro[a]),
            rates_integral: [0.0; 3],
            cross_integral: [0.0; 3],
            seconds: 0.0,
        };
        for pair in frames.windows(2) {
            let (before, s) = (&pair[0], &pair[1]);
            let to_body = s.rotation.inverse();
            let v = to_body * nalgebra::Vector3::from(s.velocity);
            for a in 0..3 {
                w.force[a] += s.accel[a] / n;
                w.velocity[a] += v[a] / n;
            }
            w.to_body += to_body.matrix() / n;
            let mid: [f64; 3] = std::array::from_fn(|a| 0.5 * (before.gyro[a] + s.gyro[a]));
            let cross = [mid[1] * mid[2], mid[0] * mid[2], mid[0] * mid[1]];
            for a in 0..3 {
                w.rates_integral[a] += mid[a] * s.dt;
                w.cross_integral[a] += cross[a] * s.dt;
            }
            w.seconds += s.dt;
        }
        self.0.push(w);
    }
}

/// What the rotors give of each window for one lag, expo and delay: the mean of `W` (the rotors'
/// `(w / wmax)^2` summed) and the integrals of the roll, pitch and yaw inputs.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct RotorTerms {
    thrust: f64,
    torque: [f64; 3],
}

/// Runs the rotors through `flight`'s frames with lag `tau` and expo `expo`, calling `each`
/// with every frame, its rotors' `W` and roll, pitch and yaw inputs at the frame's end.
fn rotor_series(
    flight: &Flight,
    geometry: &[[f64; 3]; 4],
    (tau, expo): (f64, f64),
    mut each: impl FnMut(&FrameInputs, f64, [f64; 3]),
) {
    let mut speeds: Option<[f64; 4]> = None;
    let mut factor = (f64::NAN, 0.0);
    for frame in &flight.frames {
        let c = frame.cmd;
        let target: [f64; 4] =
            std::array::from_fn(|i| ((1.0 - expo) * c[i] + expo * c[i] * c[i]).sqrt());
        let s = match speeds {
            Some(before) if frame.dt > 0.0 => {
                if factor.0 != frame.dt {
                    factor = (frame.dt, (-frame.dt / tau).exp());
                }
                std::array::from_fn(|i| target[i] + (before[i] - target[i]) * factor.1)
            }
            _ => target,
        };
        speeds = Some(s);
        let sq = s.map(|x| x * x);
        let torque = std::array::from_fn(|a| (0..4).map(|i| geometry[i][a] * sq[i]).sum());
        each(frame, sq.iter().sum(), torque);
    }
}

/// Per delay of `delays` (frames, at most [`MAX_DELAY`]), per flight, per window: the rotors'
/// terms with lag `tau` and expo `expo`.
pub(crate) fn rotor_terms(
    flights: &[Flight],
    geometry: &[[f64; 3]; 4],
    point: (f64, f64),
    delays: &[usize],
) -> Vec<Vec<Vec<RotorTerms>>> {
    let mut out = vec![Vec::with_capacity(flights.len()); delays.len()];
    for flight in flights {
        let mut terms = vec![vec![RotorTerms::default(); flight.windows.len()]; delays.len()];
        // the last MAX_DELAY + 2 frames' (W, U): ring buffer, newest at `head`
        let mut history = [(0.0, [0.0; 3]); MAX_DELAY + 2];
        let mut head = 0;
        rotor_series(flight, geometry, point, |frame, thrust, torque| {
            head = (head + 1) % history.len();
            history[head] = (thrust, torque);
            let Some(w) = frame.window else { return };
            let at = |back: usize| history[(head + history.len() - back) % history.len()];
            for (&d, per_delay) in delays.iter().zip(terms.iter_mut()) {
                let (now, before) = (at(d), at(d + 1));
                let t = &mut per_delay[w as usize];
                t.thrust += now.0 / WINDOW as f64;
                for a in 0..3 {
                    t.torque[a] += 0.5 * (now.1[a] + before.1[a]) * frame.dt;
                }
            }
        });
        for (per_delay, t) in out.iter_mut().zip(terms) {
            per_delay.push(t);
        }
    }
    out
}

/// Per delay (0 ..= [`MAX_DELAY`] frames): the sum of squares of the accelerometer's z reading's
/// frame-to-frame change less the change of `thrust` times the rotors' `W` that many frames
/// before. The windows' means smooth the frame's timing away; the changes keep it.
pub(crate) fn accel_delay_residuals(
    flights: &[Flight],
    geometry: &[[f64; 3]; 4],
    point: (f64, f64),
    thrust: f64,
) -> [f64; MAX_DELAY + 1] {
    let mut sums = [0.0; MAX_DELAY + 1];
    for flight in flights {
        let mut history = [0.0; MAX_DELAY + 2];
        let (mut head, mut previous) = (0, f64::NAN);
        rotor_series(flight, geometry, point, |frame, w, _| {
            head = (head + 1) % history.len();
            history[head] = w;
            let change = frame.accel_z - previous;
            previous = frame.accel_z;
            if change.is_finite() {
                for (d, sum) in sums.iter_mut().enumerate() {
                    let at = |back: usize| history[(head + history.len() - back) % history.len()];
                    let e = change - thrust * (at(d) - at(d + 1));
                    *sum += e * e;
                }
            }
        });
    }
    sums
}

/// One linear least-squares problem, by its normal equations.
#[derive(Debug, Clone)]
pub(crate) struct Normal {
    xtx: DMatrix<f64>,
    xty: DVector<f64>,
    yty: f64,
    rows: usize,
    /// The solution, its residual sum and the inverse of `X'X` (after [`Normal::solve`]).
    solution: Option<(DVector<f64>, f64, DMatrix<f64>)>,
    /// The factor by which the residuals' correlation widens the solution's spread.
    inflation: f64,
}

impl Normal {
    fn new(unknowns: usize) -> Normal {
        Normal {
            xtx: DMatrix::zeros(unknowns, unknowns),
            xty: DVector::zeros(unknowns),
            yty: 0.0,
            rows: 0,
            solution: None,
            inflation: 1.0,
        }
    }

    /// Adds the row `x` (given by its non-zero entries) with observation `y`.
    fn add(&mut self, x: &[(usize, f64)], y: f64) {
        for &(i, xi) in x {
            self.xty[i] += xi * y;
            for &(j, xj) in x {
                self.xtx[(i, j)] += xi * xj;
            }
        }
        self.yty += y * y;
        self.rows += 1;
    }

    /// Solves; false when `X'X` is singular.
    fn solve(&mut self) -> bool {
        let Some(cholesky) = self.xtx.clone().cholesky() else {
            return false;
        };
        let theta = cholesky.solve(&self.xty);
        let sse = (self.yty - theta.dot(&self.xty)).max(0.0);
        self.solution = Some((theta, sse, cholesky.inverse()));
        true
    }

    /// The residual variance per row.
    pub(crate) fn variance(&self) -> f64 {
        let (_, sse, _) = self.solution.as_ref().expect("solved");
        sse / (self.rows.saturating_sub(self.xty.len())).max(1) as f64
    }

    /// The residual sum.
    pub(crate) fn sse(&self) -> f64 {
        self.solution.as_ref().expect("solved").1
    }

    /// Unknown `i`'s value and standard deviation.
    pub(crate) fn coefficient(&self, i: usize) -> (f64, f64) {
        let (theta, _, inverse) = self.solution.as_ref().expect("solved");
        let sigma = (self.variance() * inverse[(i, i)] * self.inflation).sqrt();
        (theta[i], sigma)
    }
}

/// The fit of all equations for one lag, expo and delay: the specific force's (its unknowns the
/// thrust and drag factors, then the horizontal wind's two terms per flight) and each rate axis's (the torque
/// factor, the damping, the gyroscopic factor).
#[derive(Debug, Clone)]
pub(crate) struct Fit {
    pub(crate) translation: Normal,
    pub(crate) rotation: [Normal; 3],
    /// Each equation's share of variance explained: force x, y, z, rates p, q, r.
    explained: [f64; 6],
}

impl Fit {
    /// The least squares of `flights` with `terms` (the [`rotor_terms`] of the accelerometer's
    /// delay, then of the gyro's); none when a problem is singular (its name).
    pub(crate) fn new(flights: &[Flight], terms: Terms<'_>) -> Result<Fit, &'static str> {
        let mut translation = Normal::new(2 + 2 * flights.len());
        let mut rotation = [Normal::new(3), Normal::new(3), Normal::new(3)];
        each_row(flights, terms, |eq, x, y| match eq {
            Equation::Force(_) => translation.add(x, y),
            Equation::Rate(a) => rotation[a].add(x, y),
        });
        if !translation.solve() {
            return Err("the thrust and the drag (too little change of throttle and speed)");
        }
        for (a, r) in rotation.iter_mut().enumerate() {
            if !r.solve() {
                return Err(["roll", "pitch", "yaw"][a]);
            }
        }
        Ok(Fit {
            translation,
            rotation,
            explained: [0.0; 6],
        })
    }

    /// The residual sums, each over its equation's variance `variances`: a chi-square.
    pub(crate) fn weighted(&self, variances: &[f64; 4]) -> f64 {
        self.translation.sse() / variances[0]
            + (0..3)
                .map(|a| self.rotation[a].sse() / variances[1 + a])
                .sum::<f64>()
    }

    /// Each equation's residual variance.
    pub(crate) fn variances(&self) -> [f64; 4] {
        [
            self.translation.variance(),
            self.rotation[0].variance(),
            self.rotation[1].variance(),
            self.rotation[2].variance(),
        ]
    }

    /// The largest inflation of the four problems' spreads (after [`Fit::residuals`]).
    pub(crate) fn inflation(&self) -> f64 {
        self.rotation
            .iter()
            .map(|r| r.inflation)
            .fold(self.translation.inflation, f64::max)
    }

    /// Share of each equation's variance explained (after [`Fit::residuals`]).
    pub(crate) fn explained(&self) -> [f64; 6] {
        self.explained
    }

    /// Goes over the rows again with the solution: each equation's share of variance
    /// explained, and the inflation of each problem's spread by its residuals' lag-1
    /// correlation, `(1 + rho) / (1 - rho)`.
    pub(crate) fn residuals(&mut self, flights: &[Flight], terms: Terms<'_>) {
        // per equation: sum y, sum y^2, sum e^2, sum e e_previous, the previous residual
        let mut sums = [[0.0f64; 5]; 6];
        let thetas: [DVector<f64>; 4] = [
            self.translation
                .solution
                .as_ref()
                .expect("solved")
                .0
                .clone(),
            self.rotation[0]
                .solution
                .as_ref()
                .expect("solved")
                .0
                .clone(),
            self.rotation[1]
                .solution
                .as_ref()
                .expect("solved")
                .0
                .clone(),
            self.rotation[2]
                .solution
                .as_ref()
                .expect("solved")
                .0
                .clone(),
        ];
        let mut counts = [0usize; 6];
        each_row(flights, terms, |eq, x, y| {
            let (k, theta) = match eq {
                Equation::Force(a) => (a, &thetas[0]),
                Equation::Rate(a) => (3 + a, &thetas[1 + a]),
            };
            let fitted: f64 = x.iter().map(|&(i, xi)| xi * theta[i]).sum();
            let e = y - fitted;
            let s = &mut sums[k];
            s[0] += y;
            s[1] += y * y;
            s[2] += e * e;
            s[3] += e * s[4];
            s[4] = e;
            counts[k] += 1;
        });
        for k in 0..6 {
            let n = counts[k].max(1) as f64;
            let s = sums[k];
            let total = s[1] - s[0] * s[0] / n;
            self.explained[k] = 1.0 - s[2] / total.max(f64::MIN_POSITIVE);
        }
        let inflation = |s: &[f64; 5]| {
            let rho = (s[3] / s[2].max(f64::MIN_POSITIVE)).clamp(0.0, 0.99);
            (1.0 + rho) / (1.0 - rho)
        };
        // the force's three rows share one problem: the worst row's correlation
        self.translation.inflation = (0..3).map(|k| inflation(&sums[k])).fold(1.0, f64::max);
        for a in 0..3 {
            self.rotation[a].inflation = inflation(&sums[3 + a]);
        }
    }
}

/// Which equation a row belongs to.
#[derive(Debug, Clone, Copy)]
enum Equation {
    /// The specific force along a body axis.
    Force(usize),
    /// A body rate axis.
    Rate(usize),
}

/// The rotors' terms per flight and window, at the accelerometer's delay and at the gyro's.
pub(crate) type Terms<'a> = [&'a [Vec<RotorTerms>]; 2];

/// Calls `row` with every window's rows: the force's x, y, z rows, then the rates' p, q, r.
fn each_row(
    flights: &[Flight],
    [force_terms, rate_terms]: Terms<'_>,
    mut row: impl FnMut(Equation, &[(usize, f64)], f64),
) {
    for (f, flight) in flights.iter().enumerate() {
        let wind = 2 + 2 * f;
        let windows = flight.windows.0.iter();
        for ((w, t), r) in windows.zip(&force_terms[f]).zip(&rate_terms[f]) {
            for a in 0..3 {
                let thrust = if a == 2 { t.thrust } else { 0.0 };
                let x = [
                    (0, thrust),
                    (1, w.velocity[a]),
                    (wind, w.to_body[(a, 0)]),
                    (wind + 1, w.to_body[(a, 1)]),
                ];
                row(Equation::Force(a), &x, w.force[a]);
            }
            for a in 0..3 {
                let x = [
                    (0, r.torque[a]),
                    (1, w.rates_integral[a]),
                    (2, w.cross_integral[a]),
                ];
                row(Equation::Rate(a), &x, w.rates_change[a]);
            }
        }
    }
}
