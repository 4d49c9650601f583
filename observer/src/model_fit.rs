//! Whether the model fits the vehicle flown, judged at run time from its fault-free flight. A
//! model that does not fit (another airframe than `[vehicle]` describes) moves the residuals
//! in flight the way no sensor fault does, and the detector would name a sensor that is fine.
//!
//! Over blocks of [`BLOCK`] frames taken without an alarm, three least squares, each with an
//! intercept that takes what a sensor's bias or a constant torque adds:
//! - the accelerometer's z reading on the model's (`y + r`, the residual being the model less the reading): the slope is the measured thrust
//!   per unit mass against the model's (a steady accel_z offset at hover);
//! - per axis, the gyro's angular acceleration (the block's change of rate over its length)
//!   on the model's (torque per unit inertia, damping, gyroscopic term, from the inputs and the
//!   measured rates), and on that acceleration's rate of change, which takes a small lag (the
//!   gyro's delay, a motor a little slower or faster than the model's): the slope is the
//!   measured torque per unit inertia against the model's. A motor time constant far off the
//!   model's (twice it) shows in the slope too: the first-order lag term cannot take it.
//!
//! From [`FIRST_S`] of blocks, and every [`EVERY_S`] after, each ratio is judged (a torque's
//! only when the flight moved that axis: [`EXCITATION`], [`MIN_SPREAD`]): off by more than [`RATIO_LIMIT`] and
//! by more than [`SIGMAS`] standard errors, the model does not fit, once. On the lab drone observed with its own model the ratios are within 2 % of 1 from the
//! first judgement; a mass 10 % off, which the observer rides out without an alarm, is not said,
//! 20 % off is (a thrust ratio of 1.17).

use std::fmt;

use crate::model::InputVector;
use crate::params::Params;

/// Frames per block (10 ms at 1200 Hz).
pub const BLOCK: u32 = 12;
/// Seconds of blocks the first judgement waits for.
pub const FIRST_S: f64 = 15.0;
/// Seconds of blocks between judgements.
pub const EVERY_S: f64 = 5.0;
/// How many standard errors a ratio must be off by, beside its limit.
pub const SIGMAS: f64 = 6.0;
/// How far a thrust or torque ratio may be from 1 before the model does not fit.
pub const RATIO_LIMIT: f64 = 0.12;
/// How much the model's angular acceleration about an axis must spread over the blocks, in
/// the standard deviations of what it leaves unexplained, for that axis to be judged.
pub const EXCITATION: f64 = 0.5;
/// And at the least, rad/s^2 (a flight's manoeuvres spread it by tenths; a constant torque
/// leaves the fit singular, its unexplained part nothing).
pub const MIN_SPREAD: f64 = 0.02;

/// What the model gets wrong.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Misfit {
    /// The measured thrust per unit mass is `ratio` times the model's.
    Thrust {
        /// Measured over modelled.
        ratio: f64,
    },
    /// The measured torque per unit inertia about body axis `axis` (0 roll, 1 pitch, 2 yaw) is
    /// `ratio` times the model's.
    Torque {
        /// The body axis.
        axis: usize,
        /// Measured over modelled.
        ratio: f64,
    },
}

impl fmt::Display for Misfit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Misfit::Thrust { ratio } => write!(
                f,
                "the thrust per unit mass is {ratio:.2} times the model's ([vehicle] mass, thrust_coefficient, thrust_expo)"
            ),
            Misfit::Torque { axis, ratio } => {
                let (name, keys) = [
                    (
                        "roll",
                        "inertia[0], arm_length, thrust_coefficient, motor_time_constant",
                    ),
                    (
                        "pitch",
                        "inertia[1], arm_length, thrust_coefficient, motor_time_constant",
                    ),
                    ("yaw", "inertia[2], torque_coefficient, motor_time_constant"),
                ][axis];
                write!(
                    f,
                    "the {name} torque per unit inertia is {ratio:.2} times the model's ([vehicle] {keys})"
                )
            }
        }
    }
}

/// A least squares of `y` on `N` regressors, by its normal equations.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Normal<const N: usize> {
    xx: [[f64; N]; N],
    xy: [f64; N],
    yy: f64,
    n: f64,
}

impl<const N: usize> Default for Normal<N> {
    fn default() -> Self {
        Normal {
            xx: [[0.0; N]; N],
            xy: [0.0; N],
            yy: 0.0,
            n: 0.0,
        }
    }
}

impl<const N: usize> Normal<N> {
    fn add(&mut self, x: [f64; N], y: f64) {
        for i in 0..N {
            for j in 0..N {
                self.xx[i][j] += x[i] * x[j];
            }
            self.xy[i] += x[i] * y;
        }
        self.yy += y * y;
        self.n += 1.0;
    }

    /// The coefficients, their standard errors and the residuals' standard deviation (none:
    /// singular, or too few rows).
    fn solve(&self) -> Option<([f64; N], [f64; N], f64)> {
        let xx = nalgebra::SMatrix::<f64, N, N>::from_fn(|i, j| self.xx[i][j]);
        let xy = nalgebra::SVector::<f64, N>::from_fn(|i, _| self.xy[i]);
        let inverse = xx.try_inverse()?;
        let beta = inverse * xy;
        let rss = (self.yy - 2.0 * beta.dot(&xy) + (beta.transpose() * xx * beta)[0]).max(0.0);
        let dof = self.n - N as f64;
        if dof < 1.0 {
            return None;
        }
        let variance = rss / dof;
        Some((
            std::array::from_fn(|i| beta[i]),
            std::array::from_fn(|i| (variance * inverse[(i, i)]).max(0.0).sqrt()),
            variance.sqrt(),
        ))
    }
}

/// One block's sums.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Block {
    frames: u32,
    seconds: f64,
    accel: f64,
    modelled_accel: f64,
    /// The model's angular acceleration summed, and the rates at the block's start.
    alpha: [f64; 3],
    start_rates: [f64; 3],
}

/// The check of one vehicle's model. Built once; [`ModelFit::take`] never allocates.
#[derive(Debug, Clone)]
pub struct ModelFit {
    inertia: [f64; 3],
    angular_drag: f64,
    block: Block,
    /// The last block's mean model angular acceleration, and its length (none: the block
    /// before was not taken whole).
    last_alpha: Option<([f64; 3], f64)>,
    /// The gyro's rates at the last frame taken (NaN: none), where a block's change starts.
    last_rates: [f64; 3],
    thrust: Normal<1>,
    rates: [Normal<3>; 3],
    seconds: f64,
    next_judgement_s: f64,
    /// Whether the check has said its misfit.
    said: bool,
}

/// One frame, as the check takes it.
#[derive(Debug, Clone, Copy)]
pub struct FitFrame<'a> {
    /// Seconds since the frame before.
    pub dt: f64,
    /// The model's input over the frame (thrust, body torques).
    pub u: &'a InputVector,
    /// The gyro's rates, rad/s.
    pub gyro: [f64; 3],
    /// The accelerometer's z reading and the model's, m/s^2.
    pub accel_z: (f64, f64),
}

impl ModelFit {
    /// The check of the model `params`.
    pub fn new(params: &Params) -> ModelFit {
        ModelFit {
            inertia: params.inertia,
            angular_drag: params.angular_drag,
            block: Block::default(),
            last_alpha: None,
            last_rates: [f64::NAN; 3],
            thrust: Normal::default(),
            rates: [Normal::default(); 3],
            seconds: 0.0,
            next_judgement_s: FIRST_S,
            said: false,
        }
    }

    /// Drops the block being filled: the frame is not one to judge the model by (an alarm
    /// stands, the vehicle is on the ground, frames were lost).
    pub fn skip(&mut self) {
        self.block = Block::default();
        self.last_alpha = None;
        self.last_rates = [f64::NAN; 3];
    }

    /// Takes a frame of fault-free flight; the misfit, the first time one is found.
    pub fn take(&mut self, frame: FitFrame<'_>) -> Option<Misfit> {
        if self.said || !frame.dt.is_finite() || frame.dt <= 0.0 {
            return None;
        }
        let b = &mut self.block;
        if b.frames == 0 {
            // the block's first frame ends its first interval: its change starts a frame before
            b.start_rates = self.last_rates;
        }
        self.last_rates = frame.gyro;
        let [p, q, r] = frame.gyro;
        let [ix, iy, iz] = self.inertia;
        let kr = self.angular_drag;
        let alpha = [
            (frame.u[1] - kr * p + (iy - iz) * q * r) / ix,
            (frame.u[2] - kr * q + (iz - ix) * p * r) / iy,
            (frame.u[3] - kr * r + (ix - iy) * p * q) / iz,
        ];
        (0..3).for_each(|i| b.alpha[i] += alpha[i] * frame.dt);
        b.accel += frame.accel_z.0;
        b.modelled_accel += frame.accel_z.1;
        b.seconds += frame.dt;
        b.frames += 1;
        if b.frames < BLOCK {
            return None;
        }
        let block = std::mem::take(&mut self.block);
        self.end_block(&block, frame.gyro)
    }

    fn end_block(&mut self, b: &Block, end_rates: [f64; 3]) -> Option<Misfit> {
        let n = f64::from(b.frames);
        let (accel, modelled) = (b.accel / n, b.modelled_accel / n);
        if accel.is_finite() && modelled.is_finite() {
            self.thrust.add([modelled], accel);
        }
        let mean_alpha: [f64; 3] = std::array::from_fn(|i| b.alpha[i] / b.seconds);
        if let Some((last, last_s)) = self.last_alpha {
            let between = 0.5 * (b.seconds + last_s);
            for i in 0..3 {
                let measured = (end_rates[i] - b.start_rates[i]) / b.seconds;
                let change = (mean_alpha[i] - last[i]) / between;
                if measured.is_finite() && change.is_finite() {
                    self.rates[i].add([mean_alpha[i], change, 1.0], measured);
                }
            }
        }
        self.last_alpha = Some((mean_alpha, b.seconds));
        self.seconds += b.seconds;
        if self.seconds < self.next_judgement_s {
            return None;
        }
        self.next_judgement_s += EVERY_S;
        let misfit = self.judge();
        self.said = misfit.is_some();
        misfit
    }

    /// The worst misfit of the blocks so far, if any: the ratio furthest beyond its limit.
    fn judge(&self) -> Option<Misfit> {
        let mut worst: Option<(f64, Misfit)> = None;
        let mut weigh = |ratio: f64, sigma: f64, misfit: Misfit| {
            let off = (ratio - 1.0).abs();
            if off > RATIO_LIMIT && off > SIGMAS * sigma && worst.is_none_or(|(w, _)| off > w) {
                worst = Some((off, misfit));
            }
        };
        if let Some(([ratio], [sigma], _)) = self.thrust.solve() {
            weigh(ratio, sigma, Misfit::Thrust { ratio });
        }
        for (axis, normal) in self.rates.iter().enumerate() {
            let Some(([ratio, _, _], [sigma, _, _], noise)) = normal.solve() else {
                continue;
            };
            // an axis the flight hardly moved (no yaw manoeuvre) tells no ratio: the model's
            // acceleration must stand out of what it leaves unexplained
            let (n, [squares, _, sum]) = (normal.n, normal.xx[0]);
            let spread = (squares / n - (sum / n).powi(2)).max(0.0).sqrt();
            if spread >= MIN_SPREAD && spread >= EXCITATION * noise {
                weigh(ratio, sigma, Misfit::Torque { axis, ratio });
            }
        }
        worst.map(|(_, m)| m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Frames at 1200 Hz of a vehicle whose roll torque is a sum of sines, its rates integrated
    /// exactly with `torque_gain` times the model's angular acceleration, its accelerometer
    /// reading `thrust_gain` times the model's; the check's verdict and when, s.
    fn judged(torque_gain: f64, thrust_gain: f64, seconds: f64) -> Option<(f64, Misfit)> {
        let params = Params::default();
        let mut fit = ModelFit::new(&params);
        let dt = 1.0 / 1200.0;
        // the torque 0.02 sin 3t + 0.01 cos 11t, by its integral over each frame, so that the
        // rates are exact
        let integral = |t: f64| -0.02 / 3.0 * (3.0 * t).cos() + 0.01 / 11.0 * (11.0 * t).sin();
        let mut p = 0.0;
        for k in 1..(seconds / dt) as usize {
            let (t0, t1) = ((k - 1) as f64 * dt, k as f64 * dt);
            let mean_torque = (integral(t1) - integral(t0)) / dt;
            p += torque_gain * mean_torque / params.inertia[0] * dt;
            let u = InputVector::new(12.0 + (2.0 * t1).sin(), mean_torque, 0.0, 0.0);
            let modelled = -u[0] / params.mass;
            let frame = FitFrame {
                dt,
                u: &u,
                gyro: [p, 0.0, 0.0],
                accel_z: (thrust_gain * modelled, modelled),
            };
            if let Some(m) = fit.take(frame) {
                return Some((t1, m));
            }
        }
        None
    }

    #[test]
    fn a_model_that_fits_is_not_said_and_one_that_does_not_is_named_once() {
        assert_eq!(judged(1.0, 1.0, 60.0), None);
        assert_eq!(judged(1.1, 0.9, 60.0), None, "within the limits");
        let Some((at, Misfit::Torque { axis: 0, ratio })) = judged(1.3, 1.0, 60.0) else {
            panic!("{:?}", judged(1.3, 1.0, 60.0));
        };
        assert!((ratio - 1.3).abs() < 1e-6, "{ratio}");
        assert!((at - FIRST_S).abs() < 0.02, "{at}");
        let Some((_, Misfit::Thrust { ratio })) = judged(1.0, 0.8, 60.0) else {
            panic!("{:?}", judged(1.0, 0.8, 60.0));
        };
        assert!((ratio - 0.8).abs() < 1e-9, "{ratio}");
        // the worst of two is named
        assert!(matches!(
            judged(1.3, 0.8, 60.0),
            Some((_, Misfit::Torque { .. }))
        ));
        // a torque that hardly changes (a yaw torque a millionth of a newton metre about its
        // mean, the rates still) tells no ratio, though the rates answer none of it
        let mut fit = ModelFit::new(&Params::default());
        let still = (0..(60.0 * 1200.0) as usize).find_map(|k| {
            let u = InputVector::new(12.0, 0.01, 0.0, 1e-6 * (k % 20) as f64);
            fit.take(FitFrame {
                dt: 1.0 / 1200.0,
                u: &u,
                gyro: [0.01, -0.02, 0.005],
                accel_z: (-u[0] / 1.22, -u[0] / 1.22),
            })
        });
        assert_eq!(still, None);
    }

    #[test]
    fn a_block_broken_by_a_skipped_frame_is_not_taken() {
        let params = Params::default();
        let mut fit = ModelFit::new(&params);
        let u = InputVector::new(12.0, 0.01, 0.0, 0.0);
        let frame = |p: f64| FitFrame {
            dt: 1.0 / 1200.0,
            u: &u,
            gyro: [p, 0.0, 0.0],
            accel_z: (-9.8, -9.8),
        };
        for _ in 0..BLOCK - 1 {
            assert_eq!(fit.take(frame(0.0)), None);
        }
        fit.skip();
        assert_eq!(fit.block, Block::default());
        assert!(fit.last_rates.iter().all(|r| r.is_nan()));
        // a non-finite frame is taken as nothing
        let mut bad = frame(0.0);
        bad.dt = f64::NAN;
        assert_eq!(fit.take(bad), None);
        assert_eq!(fit.block.frames, 0);
    }
}
