//! The per-frame Luenberger observer and its residual.
//!
//! `d/dt xhat = A xhat + B du + H (dy - C xhat)`, `x = xe + xhat`, with `du = u - ue`,
//! `dy = y - C xe`. Frame k's input and measurement are held over `(t_{k-1}, t_k]` (the report's
//! convention), and the update over that interval is exact (see [`crate::discrete`]). The first
//! frame fixes the equilibrium `xe` (its position, zero velocity and rates, level, yaw psi0) and
//! starts the estimate at the measurement. The residual is `r = C xhat - dy`, yaw wrapped to
//! [-pi, pi); the yaw measurement is taken on the branch nearest the estimate, so a turn through
//! +-pi is seen as the small step it is.

use crate::design::Design;
use crate::discrete::{DiscretisationCache, DriveVector};
use crate::model::{InputVector, StateVector, hover_state};
use crate::state::{Channel, N_INPUTS, N_STATES, wrap_angle};

const YAW: usize = Channel::Yaw.index();

/// Why a frame was not taken; the observer's state is unchanged.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum StepError {
    /// A measured channel is NaN or infinite.
    #[error("measured {channel} is not finite ({value})")]
    NonFiniteMeasurement {
        /// The channel.
        channel: Channel,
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
    /// The frame's time is not after the previous frame's.
    #[error("frame time {current_us} us is not after the previous frame's {previous_us} us")]
    TimeNotIncreasing {
        /// Previous frame time, us.
        previous_us: u64,
        /// This frame's time, us.
        current_us: u64,
    },
}

/// What the observer says about one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Estimated state `xe + xhat`, yaw wrapped.
    pub state: StateVector,
    /// The measurement y in state order (NaN where a channel is not measured).
    pub measurement: StateVector,
    /// Residual `C xhat - dy` in state order, yaw wrapped (NaN where not measured).
    pub residual: StateVector,
}

/// The running observer of one vehicle.
#[derive(Debug, Clone)]
pub struct Observer {
    mask: [bool; N_STATES],
    psi0: f64,
    ue: InputVector,
    cache: DiscretisationCache,
    xe: StateVector,
    xhat: StateVector,
    last_time_us: Option<u64>,
}

impl Observer {
    /// An observer of the design, waiting for its first frame.
    pub fn new(design: &Design) -> Self {
        let (f, g) = design.continuous();
        Observer {
            mask: design.measured_mask(),
            psi0: design.psi0,
            ue: design.hover_input(),
            cache: DiscretisationCache::new(f, g),
            xe: StateVector::zeros(),
            xhat: StateVector::zeros(),
            last_time_us: None,
        }
    }

    /// Forgets the estimate: the next frame re-initialises the observer.
    pub fn reset(&mut self) {
        self.last_time_us = None;
    }

    /// The current estimate `xe + xhat` (yaw wrapped), once a frame has been taken.
    pub fn estimate(&self) -> Option<StateVector> {
        self.last_time_us.map(|_| {
            let mut state = self.xe + self.xhat;
            state[YAW] = wrap_angle(state[YAW]);
            state
        })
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
        self.xe[YAW] = design.psi0;
        self.xhat[YAW] = wrap_angle(state_yaw - design.psi0);
    }

    /// Discretisations computed so far (one per distinct frame period and design).
    pub fn discretisations_computed(&self) -> u64 {
        self.cache.computed()
    }

    /// Takes one frame: virtual input `u` and measurement `y` (state order; unmeasured channels
    /// are ignored) at `time_us`. Never allocates.
    pub fn step(
        &mut self,
        time_us: u64,
        u: &InputVector,
        y: &StateVector,
    ) -> Result<Estimate, StepError> {
        for (i, &value) in y.iter().enumerate() {
            if self.mask[i] && !value.is_finite() {
                return Err(StepError::NonFiniteMeasurement {
                    channel: Channel::ALL[i],
                    value,
                });
            }
        }
        if let Some(index) = u.iter().position(|v| !v.is_finite()) {
            return Err(StepError::NonFiniteInput {
                index,
                value: u[index],
            });
        }
        let dy = match self.last_time_us {
            None => {
                let position = [0, 1, 2].map(|i| if self.mask[i] { y[i] } else { 0.0 });
                self.xe = hover_state(position, self.psi0);
                let dy = self.deviation(y);
                self.xhat = dy;
                dy
            }
            Some(previous_us) => {
                if time_us <= previous_us {
                    return Err(StepError::TimeNotIncreasing {
                        previous_us,
                        current_us: time_us,
                    });
                }
                let dy = self.deviation(y);
                let du = u - self.ue;
                let w = DriveVector::from_fn(|i, _| {
                    if i < N_INPUTS {
                        du[i]
                    } else {
                        dy[i - N_INPUTS]
                    }
                });
                let d = self.cache.get(time_us - previous_us);
                self.xhat = d.advance(&self.xhat, &w);
                // yaw enters nothing but itself and its innovation: a whole turn changes nothing
                self.xhat[YAW] = wrap_angle(self.xhat[YAW]);
                dy
            }
        };
        self.last_time_us = Some(time_us);

        let state = self.estimate().expect("a frame was just taken");
        let nan = StateVector::repeat(f64::NAN);
        let measurement = measured_or(&self.mask, y, &nan);
        let mut residual = measured_or(&self.mask, &(self.xhat - dy), &nan);
        residual[YAW] = wrap_angle(residual[YAW]);
        Ok(Estimate {
            state,
            measurement,
            residual,
        })
    }

    /// `dy = y - C xe` in state order (zero where not measured), with the yaw measurement taken on
    /// the branch nearest the current estimate.
    fn deviation(&self, y: &StateVector) -> StateVector {
        let mut dy = measured_or(&self.mask, &(y - self.xe), &StateVector::zeros());
        if self.mask[YAW] {
            let estimate = if self.last_time_us.is_some() {
                self.xhat[YAW]
            } else {
                0.0
            };
            dy[YAW] = estimate + wrap_angle(y[YAW] - self.psi0 - estimate);
        }
        dy
    }
}

/// The measured channels of `y`, and `fallback` elsewhere.
fn measured_or(mask: &[bool; N_STATES], y: &StateVector, fallback: &StateVector) -> StateVector {
    StateVector::from_fn(|i, _| if mask[i] { y[i] } else { fallback[i] })
}
