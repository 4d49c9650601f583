//! The search for the nonlinear parameters (the motors' lag, the thrust expo, the sensors'
//! delay): each point is the linear fit's weighted residual sum ([`Fit::weighted`]); a grid
//! finds the basin, golden sections its bottom, and the curvature there its spread.

use observer::params::Params;

use crate::equations::{Fit, accel_delay_residuals, rotor_terms};
use crate::{Flight, IdentifyError, MAX_DELAY};

/// The search's result.
pub(crate) struct Best {
    /// The linear fit at the best point, its residuals gone over.
    pub(crate) fit: Fit,
    /// The motors' time constant, s, and its standard deviation.
    pub(crate) tau: (f64, f64),
    /// The thrust expo and its standard deviation.
    pub(crate) expo: (f64, f64),
    /// The accelerometer's and the gyro's delays, frames.
    pub(crate) delay: [usize; 2],
}

/// Time constants searched, s.
const TAU_RANGE: (f64, f64) = (0.002, 0.3);
/// Points of the grid per parameter.
const GRID: (usize, usize) = (24, 11);
/// Golden-section steps per parameter and round, and rounds.
const GOLDEN_STEPS: usize = 24;
const ROUNDS: usize = 3;

/// The searcher: the flights, their geometry, the sensors' delays, and the equations'
/// variances that weight the residual sums.
struct Searcher<'a> {
    flights: &'a [Flight],
    geometry: &'a [[f64; 3]; 4],
    delay: [usize; 2],
    variances: [f64; 4],
}

impl Searcher<'_> {
    fn fit(&self, point: (f64, f64)) -> Result<Fit, IdentifyError> {
        let terms = rotor_terms(self.flights, self.geometry, point, &self.delay);
        Fit::new(self.flights, [&terms[0], &terms[1]]).map_err(IdentifyError::Unexcited)
    }

    fn cost(&self, point: (f64, f64)) -> f64 {
        self.fit(point)
            .map_or(f64::INFINITY, |f| f.weighted(&self.variances))
    }

    /// The accelerometer's and the gyro's delays that leave the least residual at `point`, and
    /// the equations' variances with them.
    fn best_delay(&self, point: (f64, f64)) -> Result<([usize; 2], [f64; 4]), IdentifyError> {
        let delays: Vec<usize> = (0..=MAX_DELAY).collect();
        let terms = rotor_terms(self.flights, self.geometry, point, &delays);
        let fits: Vec<Fit> = terms
            .iter()
            .map(|t| Fit::new(self.flights, [t, t]).map_err(IdentifyError::Unexcited))
            .collect::<Result<_, _>>()?;
        let least: [f64; 4] = std::array::from_fn(|k| {
            fits.iter()
                .map(|f| f.variances()[k])
                .fold(f64::INFINITY, f64::min)
        });
        let cost = |d: usize, k: std::ops::Range<usize>| -> f64 {
            k.map(|k| fits[d].variances()[k] / least[k]).sum()
        };
        let best = |k: std::ops::Range<usize>| {
            (0..fits.len())
                .min_by(|&a, &b| cost(a, k.clone()).total_cmp(&cost(b, k.clone())))
                .expect("delays to choose from")
        };
        // the accelerometer's by the frame-to-frame changes of its z reading, the gyro's by
        // the windows' fit
        let thrust = fits[self.delay[0]].translation.coefficient(0).0;
        let changes = accel_delay_residuals(self.flights, self.geometry, point, thrust);
        let accel = (0..changes.len())
            .min_by(|&a, &b| changes[a].total_cmp(&changes[b]))
            .expect("delays to choose from");
        let delay = [accel, best(1..4)];
        let variances = std::array::from_fn(|k| fits[delay[usize::from(k > 0)]].variances()[k]);
        Ok((delay, variances))
    }

    /// The grid's best point, then golden sections on ln(tau) and the expo in turn.
    fn minimise(&self, start: (f64, f64)) -> (f64, f64) {
        let (ln_lo, ln_hi) = (TAU_RANGE.0.ln(), TAU_RANGE.1.ln());
        let mut best = (start, self.cost(start));
        for i in 0..GRID.0 {
            let tau = (ln_lo + (ln_hi - ln_lo) * i as f64 / (GRID.0 - 1) as f64).exp();
            for j in 0..GRID.1 {
                let expo = j as f64 / (GRID.1 - 1) as f64;
                let c = self.cost((tau, expo));
                if c < best.1 {
                    best = ((tau, expo), c);
                }
            }
        }
        let (ln_step, expo_step) = (
            (ln_hi - ln_lo) / (GRID.0 - 1) as f64,
            1.0 / (GRID.1 - 1) as f64,
        );
        let (mut tau, mut expo) = best.0;
        for _ in 0..ROUNDS {
            let ln_tau = golden(
                |x| self.cost((x.exp(), expo)),
                (tau.ln() - ln_step).max(ln_lo),
                (tau.ln() + ln_step).min(ln_hi),
            );
            tau = ln_tau.exp();
            expo = golden(
                |e| self.cost((tau, e)),
                (expo - expo_step).max(0.0),
                (expo + expo_step).min(1.0),
            );
        }
        (tau, expo)
    }

    /// The standard deviation of each of `point`'s coordinates from the cost's curvature (a
    /// chi-square: one sigma where it has risen by 1), widened by `inflation`.
    fn spread(&self, (tau, expo): (f64, f64), inflation: f64) -> (f64, f64) {
        let second = |f: &dyn Fn(f64) -> f64, x: f64, h: f64| {
            let (a, b, c) = (f(x - h), f(x), f(x + h));
            (a - 2.0 * b + c) / (h * h)
        };
        let sigma = |curvature: f64| (2.0 * inflation / curvature.max(f64::MIN_POSITIVE)).sqrt();
        let h_tau = 0.05 * tau;
        let tau_sigma = sigma(second(&|t| self.cost((t, expo)), tau, h_tau));
        // at a bound of [0, 1], the curvature one step inside
        let h_expo = 0.02;
        let at = expo.clamp(h_expo, 1.0 - h_expo);
        let expo_sigma = sigma(second(&|e| self.cost((tau, e)), at, h_expo));
        (tau_sigma, expo_sigma)
    }
}

/// The minimum of `f` on `[lo, hi]` by golden section.
fn golden(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> f64 {
    let ratio = (5f64.sqrt() - 1.0) / 2.0;
    let (mut a, mut b) = (hi - ratio * (hi - lo), lo + ratio * (hi - lo));
    let (mut fa, mut fb) = (f(a), f(b));
    for _ in 0..GOLDEN_STEPS {
        if fa < fb {
            hi = b;
            (b, fb) = (a, fa);
            a = hi - ratio * (hi - lo);
            fa = f(a);
        } else {
            lo = a;
            (a, fa) = (b, fb);
            b = lo + ratio * (hi - lo);
            fb = f(b);
        }
    }
    0.5 * (lo + hi)
}

/// The best lag, expo and delay for `flights`, starting from `prior`'s.
pub(crate) fn best(
    flights: &[Flight],
    geometry: &[[f64; 3]; 4],
    prior: &Params,
) -> Result<Best, IdentifyError> {
    let start = (
        prior.motor_time_constant.clamp(TAU_RANGE.0, TAU_RANGE.1),
        prior.thrust_expo,
    );
    let mut searcher = Searcher {
        flights,
        geometry,
        delay: [0; 2],
        variances: [1.0; 4],
    };
    let mut point = start;
    // the delay and the weights at the start, then at the point found, until the delay holds
    for _ in 0..=MAX_DELAY {
        let (delay, variances) = searcher.best_delay(point)?;
        let settled = delay == searcher.delay && point != start;
        (searcher.delay, searcher.variances) = (delay, variances);
        if settled {
            break;
        }
        point = searcher.minimise(point);
    }
    let mut fit = searcher.fit(point)?;
    searcher.variances = fit.variances();
    let terms = rotor_terms(flights, geometry, point, &searcher.delay);
    fit.residuals(flights, [&terms[0], &terms[1]]);
    let inflation = fit.inflation();
    let (tau_sigma, expo_sigma) = searcher.spread(point, inflation);
    Ok(Best {
        fit,
        tau: (point.0, tau_sigma),
        expo: (point.1, expo_sigma),
        delay: searcher.delay,
    })
}
