//! The per-frame Luenberger observer and its residual.
//!
//! `d/dt xhat = A xhat + B du + H (dy - C xhat - D du)`, `x = xe + xhat`, with `du = u - ue`,
//! `dy = y - h(xe, ue)` over the measured output channels ([`crate::output`]). Frame k's input and
//! measurement are held over `(t_{k-1}, t_k]` (the report's convention), and the update over that
//! interval is exact (see [`crate::discrete`]). The first frame fixes the equilibrium `xe` (level,
//! at rest, yaw psi0, at the position the channels give) and starts the estimate at the least-
//! squares fit of the measurement. The residual is `r = C xhat + D du - dy`: what the model
//! expected each channel to read minus what it read, angles wrapped to [-pi, pi); an angle
//! measurement is taken on the branch nearest its prediction, so a turn through +-pi is seen as
//! the small step it is.

use nalgebra::SMatrix;

use crate::design::Design;
use crate::discrete::{DiscretisationCache, DriveVector};
use crate::model::{InputVector, StateVector, hover_state};
use crate::output::{FeedthroughMatrix, N_OUTPUTS, Output, OutputMatrix, OutputVector, outputs};
use crate::params::Params;
use crate::state::{N_INPUTS, N_STATES, State, wrap_angle};

const YAW: usize = State::Yaw.index();

/// The least-squares fit of a state deviation to the measured channels (the pseudo-inverse of
/// the measured rows of C).
type Fit = SMatrix<f64, N_STATES, N_OUTPUTS>;

/// Width of `[xhat; du]`, what a channel's expected value is linear in.
const ROW: usize = N_STATES + N_INPUTS;

/// One measured channel's rows of C and D, as their non-zero entries over `[xhat; du]`: the output
/// model's rows are nearly all one or two entries, so a frame reads a few numbers per channel
/// rather than 16.
#[derive(Debug, Clone, Copy)]
struct SparseRow {
    channel: usize,
    angle: bool,
    len: usize,
    index: [usize; ROW],
    value: [f64; ROW],
}

impl SparseRow {
    fn new(channel: usize, c: &OutputMatrix, d: &FeedthroughMatrix) -> SparseRow {
        let mut row = SparseRow {
            channel,
            angle: Output::ALL[channel].is_angle(),
            len: 0,
            index: [0; ROW],
            value: [0.0; ROW],
        };
        for j in 0..ROW {
            let v = if j < N_STATES {
                c[(channel, j)]
            } else {
                d[(channel, j - N_STATES)]
            };
            if v != 0.0 {
                (row.index[row.len], row.value[row.len]) = (j, v);
                row.len += 1;
            }
        }
        row
    }

    /// `(C xhat + D du)` of this channel, from `z = [xhat; du]`.
    fn expected(&self, z: &[f64; ROW]) -> f64 {
        (0..self.len)
            .map(|k| self.value[k] * z[self.index[k]])
            .sum()
    }
}

/// The measured channels' sparse rows, in the design's order (H's columns).
#[derive(Debug, Clone)]
struct Rows {
    rows: [SparseRow; N_OUTPUTS],
    count: usize,
}

impl Rows {
    fn new(design: &Design) -> Rows {
        let empty = SparseRow::new(0, &OutputMatrix::zeros(), &FeedthroughMatrix::zeros());
        let mut rows = [empty; N_OUTPUTS];
        for (k, c) in design.measured.iter().enumerate() {
            rows[k] = SparseRow::new(c.index(), &design.c, &design.d);
        }
        Rows {
            rows,
            count: design.measured.len(),
        }
    }

    fn measured(&self) -> &[SparseRow] {
        &self.rows[..self.count]
    }
}

/// `[xhat; du]`.
fn stacked(xhat: &StateVector, du: &InputVector) -> [f64; ROW] {
    let mut z = [0.0; ROW];
    z[..N_STATES].copy_from_slice(xhat.as_slice());
    z[N_STATES..].copy_from_slice(du.as_slice());
    z
}

/// Why a frame was not taken; the observer's state is unchanged.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum StepError {
    /// A measured channel is NaN or infinite.
    #[error("measured {channel} is not finite ({value})")]
    NonFiniteMeasurement {
        /// The channel.
        channel: Output,
        /// Its value.
        value: f64,
    },
    /// A virtual input is NaN or infinite.
    #[error("virtual input {index} is not finite ({value})")]
    NonFiniteInput {
        /// 0 thrust, 1..3 torques.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// The frame's time is not after the previous frame's: the interval between them is zero.
    #[error("the frame's time is not after the previous frame's (an interval of 0 us)")]
    ZeroInterval,
}

/// What the observer says about one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Estimated state `xe + xhat`, yaw wrapped.
    pub state: StateVector,
    /// Residual `C xhat + D du - dy` per output channel, angles wrapped (NaN where not measured).
    pub residual: OutputVector,
}

/// The running observer of one vehicle.
#[derive(Debug, Clone)]
pub struct Observer {
    mask: [bool; N_OUTPUTS],
    params: Params,
    psi0: f64,
    ue: InputVector,
    c: OutputMatrix,
    d: FeedthroughMatrix,
    rows: Rows,
    fit: Fit,
    cache: DiscretisationCache,
    xe: StateVector,
    /// `h(xe, ue)`: what the channels read at the equilibrium.
    ye: OutputVector,
    xhat: StateVector,
    /// Whether a frame has been taken since the start or the last reset.
    started: bool,
}

impl Observer {
    /// An observer of the design, waiting for its first frame.
    pub fn new(design: &Design) -> Self {
        let (f, g) = design.continuous();
        let mask = design.measured_mask();
        Observer {
            mask,
            params: design.params.clone(),
            psi0: design.psi0,
            ue: design.hover_input(),
            c: design.c,
            d: design.d,
            rows: Rows::new(design),
            fit: fit(&design.c, &mask),
            cache: DiscretisationCache::new(f, g),
            xe: StateVector::zeros(),
            ye: OutputVector::zeros(),
            xhat: StateVector::zeros(),
            started: false,
        }
    }

    /// Forgets the estimate: the next frame re-initialises the observer.
    pub fn reset(&mut self) {
        self.started = false;
    }

    /// The current estimate `xe + xhat` (yaw wrapped), once a frame has been taken.
    pub fn estimate(&self) -> Option<StateVector> {
        self.started.then(|| {
            let mut state = self.xe + self.xhat;
            state[YAW] = wrap_angle(state[YAW]);
            state
        })
    }

    /// Whether a frame has been taken since the start or the last reset: the next frame is
    /// stepped to, not started from.
    pub fn started(&self) -> bool {
        self.started
    }

    /// Yaw of the linearisation point in use, rad.
    pub fn psi0(&self) -> f64 {
        self.psi0
    }

    /// Switches to `design` (the same measured channels, linearised at another yaw) without
    /// losing the estimate: the state `xe + xhat` is kept, `xe` takes the new yaw, and the
    /// discretisations of the periods in use are recomputed now. Allocates nothing, but costs one
    /// matrix exponential per cached period.
    pub fn relinearise(&mut self, design: &Design) {
        assert_eq!(
            design.measured_mask(),
            self.mask,
            "a re-linearised design measures the same channels"
        );
        let (f, g) = design.continuous();
        self.cache.switch_to(f, g);
        let state_yaw = self.xe[YAW] + self.xhat[YAW];
        self.psi0 = design.psi0;
        self.c = design.c;
        self.d = design.d;
        self.rows = Rows::new(design);
        self.fit = fit(&self.c, &self.mask);
        self.xe[YAW] = design.psi0;
        self.ye = outputs(&self.params, &self.xe, &self.ue);
        self.xhat[YAW] = wrap_angle(state_yaw - design.psi0);
    }

    /// Discretisations computed so far (one per distinct frame period and design).
    pub fn discretisations_computed(&self) -> u64 {
        self.cache.computed()
    }

    /// Takes one frame: virtual input `u` and measurement `y` (every output channel; those not
    /// measured are ignored), `interval_us` of physics time after the frame taken before (the
    /// caller's validation knows it; ignored for the first frame after [`Observer::new`] or
    /// [`Observer::reset`], which starts the estimate). Never allocates.
    pub fn step(
        &mut self,
        interval_us: u64,
        u: &InputVector,
        y: &OutputVector,
    ) -> Result<Estimate, StepError> {
        self.step_reading(interval_us, u, u, y)
    }

    /// [`Observer::step`] with the input the sensors read (`read`: what the feedthrough `D`
    /// takes, the thrust at the moment the accelerometer samples) apart from the input the state
    /// integrates over the interval (`u`).
    pub fn step_reading(
        &mut self,
        interval_us: u64,
        u: &InputVector,
        read: &InputVector,
        y: &OutputVector,
    ) -> Result<Estimate, StepError> {
        for (i, &value) in y.iter().enumerate() {
            if self.mask[i] && !value.is_finite() {
                return Err(StepError::NonFiniteMeasurement {
                    channel: Output::ALL[i],
                    value,
                });
            }
        }
        for input in [u, read] {
            if let Some(index) = input.iter().position(|v| !v.is_finite()) {
                return Err(StepError::NonFiniteInput {
                    index,
                    value: input[index],
                });
            }
        }
        let du = u - self.ue;
        let du_read = read - self.ue;
        // dy of the measured channels, in their order (the drive's order)
        let mut dy = [0.0; N_OUTPUTS];
        if !self.started {
            self.start(y, &(self.d * du_read));
            self.deviation(y, &stacked(&self.xhat, &du_read), &mut dy);
        } else if interval_us == 0 {
            return Err(StepError::ZeroInterval);
        } else {
            self.deviation(y, &stacked(&self.xhat, &du_read), &mut dy);
            let w = DriveVector::from_fn(|i, _| {
                if i < N_INPUTS {
                    du[i]
                } else {
                    dy[i - N_INPUTS]
                }
            });
            let d = self.cache.get(interval_us);
            self.xhat = d.advance(&self.xhat, &w);
            // yaw enters nothing but itself and its innovation: a whole turn changes nothing
            self.xhat[YAW] = wrap_angle(self.xhat[YAW]);
        }
        self.started = true;

        let state = self.estimate().expect("a frame was just taken");
        let z = stacked(&self.xhat, &du_read);
        let mut residual = OutputVector::repeat(f64::NAN);
        for (row, dy) in self.rows.measured().iter().zip(dy) {
            let r = row.expected(&z) - dy;
            residual[row.channel] = if row.angle { wrap_angle(r) } else { r };
        }
        Ok(Estimate { state, residual })
    }

    /// The first frame: the equilibrium at the position the channels give, and the estimate at
    /// the least-squares fit of what they read.
    fn start(&mut self, y: &OutputVector, feedthrough: &OutputVector) {
        self.xe = hover_state([0.0; 3], self.psi0);
        self.ye = outputs(&self.params, &self.xe, &self.ue);
        let target = OutputVector::from_fn(|i, _| {
            if !self.mask[i] {
                return 0.0;
            }
            let v = y[i] - self.ye[i] - feedthrough[i];
            if Output::ALL[i].is_angle() {
                wrap_angle(v)
            } else {
                v
            }
        });
        let mut z = self.fit * target;
        self.xe = hover_state([z[0], z[1], z[2]], self.psi0);
        self.ye = outputs(&self.params, &self.xe, &self.ue);
        z.fixed_rows_mut::<3>(0).fill(0.0);
        self.xhat = z;
    }

    /// `dy = y - h(xe, ue)` of the measured channels into `dy`, in their order, each angle taken
    /// on the branch nearest its prediction from `z = [xhat; du]`.
    fn deviation(&self, y: &OutputVector, z: &[f64; ROW], dy: &mut [f64; N_OUTPUTS]) {
        for (row, dy) in self.rows.measured().iter().zip(dy.iter_mut()) {
            let i = row.channel;
            *dy = if row.angle {
                let predicted = row.expected(z);
                predicted + wrap_angle(y[i] - self.ye[i] - predicted)
            } else {
                y[i] - self.ye[i]
            };
        }
    }
}

/// The pseudo-inverse of the measured rows of C (the others zero), computed on the stack.
fn fit(c: &OutputMatrix, mask: &[bool; N_OUTPUTS]) -> Fit {
    let mut measured = *c;
    for (i, &m) in mask.iter().enumerate() {
        if !m {
            measured.row_mut(i).fill(0.0);
        }
    }
    measured
        .pseudo_inverse(1e-9)
        .expect("the tolerance is not negative")
}
