//! The observer's design: linearise at hover, build C from the measured channels, and place H.

use faer::Mat;

use crate::config::{Config, ConfigError};
use crate::discrete::DriveMatrix;
use crate::model::{InputMatrix, StateMatrix, hover_input, linearise_at_hover};
use crate::params::Params;
use crate::place::{PlaceError, PlaceOptions, Placement, place_with};
use crate::state::{Channel, N_INPUTS, N_STATES};

/// Why an observer could not be designed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DesignError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The poles cannot be placed for (A^T, C^T).
    #[error("observer poles cannot be placed: {0}")]
    Place(PlaceError),
}

// by hand, not `#[from]`: that would also make the placement error a source, and a report of the
// error chain would then say its message twice
impl From<PlaceError> for DesignError {
    fn from(e: PlaceError) -> Self {
        DesignError::Place(e)
    }
}

/// A designed observer: the linearisation, the selection C and the gain H with diagnostics.
#[derive(Debug, Clone)]
pub struct Design {
    /// The vehicle.
    pub params: Params,
    /// Yaw of the linearisation point, rad.
    pub psi0: f64,
    /// The measured channels, in the order of C's rows and H's columns.
    pub measured: Vec<Channel>,
    /// State matrix at hover.
    pub a: StateMatrix,
    /// Input matrix at hover.
    pub b: InputMatrix,
    /// Observer gain H (12 x p).
    pub h: Mat<f64>,
    /// The placement of eig(A - H C) (its gain is H^T).
    pub placement: Placement,
}

impl Design {
    /// Designs the observer a configuration describes.
    pub fn new(config: &Config) -> Result<Design, DesignError> {
        config.validate()?;
        Self::at_yaw(config, config.observer.psi0)
    }

    /// Designs the observer linearised at yaw `psi0` (for re-linearising during a flight).
    pub fn at_yaw(config: &Config, psi0: f64) -> Result<Design, DesignError> {
        let params = config.vehicle.clone();
        let measured = config.observer.measured.clone();
        let (a, b) = linearise_at_hover(&params, psi0);
        let p = measured.len();
        let a_t = Mat::from_fn(N_STATES, N_STATES, |i, j| a[(j, i)]);
        let c_t = Mat::from_fn(N_STATES, p, |i, j| {
            f64::from(u8::from(measured[j].index() == i))
        });
        let options = PlaceOptions {
            method: config.observer.method,
            ..PlaceOptions::default()
        };
        let placement = place_with(a_t.as_ref(), c_t.as_ref(), &config.poles(), &options)?;
        let h = placement.gain.transpose().to_owned();
        Ok(Design {
            params,
            psi0,
            measured,
            a,
            b,
            h,
            placement,
        })
    }

    /// Whether each state is measured, in state order.
    pub fn measured_mask(&self) -> [bool; N_STATES] {
        let mut mask = [false; N_STATES];
        self.measured.iter().for_each(|c| mask[c.index()] = true);
        mask
    }

    /// H padded to 12 columns in state order (zero for unmeasured states), so that `H y` takes a
    /// full state-ordered measurement vector.
    pub fn h_padded(&self) -> StateMatrix {
        let mut h = StateMatrix::zeros();
        for (col, c) in self.measured.iter().enumerate() {
            for row in 0..N_STATES {
                h[(row, c.index())] = self.h[(row, col)];
            }
        }
        h
    }

    /// The continuous observer `d/dt xhat = F xhat + G [du; dy]`: F = A - H C, G = [B, H padded].
    pub fn continuous(&self) -> (StateMatrix, DriveMatrix) {
        // C selects the measured states, so H C in state order is H padded with zero columns
        let h = self.h_padded();
        let f = self.a - h;
        let mut g = DriveMatrix::zeros();
        g.fixed_view_mut::<N_STATES, N_INPUTS>(0, 0)
            .copy_from(&self.b);
        g.fixed_view_mut::<N_STATES, N_STATES>(0, N_INPUTS)
            .copy_from(&h);
        (f, g)
    }

    /// The hover input ue.
    pub fn hover_input(&self) -> crate::model::InputVector {
        hover_input(&self.params)
    }

    /// Eigenvalues of the designed A - H C, recomputed from the matrices.
    pub fn observer_eigenvalues(&self) -> Result<Vec<faer::c64>, PlaceError> {
        let (f, _) = self.continuous();
        let fm = Mat::from_fn(N_STATES, N_STATES, |i, j| f[(i, j)]);
        fm.eigenvalues()
            .map_err(|_| PlaceError::Numerical("eigenvalues of A - H C"))
    }
}
