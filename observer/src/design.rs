//! The observer's design: linearise the dynamics and the output model at hover, check that the
//! measured channels can see every state, and place H.
//!
//! Measured channels may be redundant (GPS and baro both see the height) or see nothing of the
//! state at all in this linearisation (the horizontal accelerometer without drag): their residual
//! is still computed, which is what shows a sensor that disagrees with the others. The placement
//! works on the row space of the measured part of C: with `C_m = U S V^T` of rank r, it places
//! `eig(A - H_r C_r)` for the r independent rows `C_r = S_r V_r^T`, and `H = H_r U_r^T`, the gain of
//! least norm with `H C_m = H_r C_r` (so two sensors of one quantity share its correction equally).

use faer::Mat;
use nalgebra::DMatrix;

use crate::config::{Config, ConfigError};
use crate::discrete::DriveMatrix;
use crate::model::{InputMatrix, InputVector, StateMatrix, hover_input, linearise_at_hover};
use crate::observability::unseen_states;
use crate::output::{
    FeedthroughMatrix, N_OUTPUTS, Output, OutputMatrix, linearise_outputs_at_hover,
};
use crate::params::Params;
use crate::place::{PlaceError, PlaceOptions, Placement, place_with};
use crate::state::{N_INPUTS, N_STATES, State};

/// The gain H padded to every output channel (zero columns for the channels not measured).
pub type OutputGain = nalgebra::SMatrix<f64, N_STATES, N_OUTPUTS>;

/// Why an observer could not be designed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DesignError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Some states leave no trace in the measured channels.
    #[error("{}", not_observable(measured, unseen))]
    NotObservable {
        /// The measured channels.
        measured: Vec<Output>,
        /// The states they cannot see.
        unseen: Vec<State>,
    },
    /// The poles cannot be placed.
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

fn names<T: std::fmt::Display>(items: &[T]) -> String {
    items
        .iter()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The message of [`DesignError::NotObservable`]: what cannot be seen, and which channels would
/// see each of those states directly.
fn not_observable(measured: &[Output], unseen: &[State]) -> String {
    let (c, _) = linearise_outputs_at_hover(&Params::default(), 0.0);
    let hints: Vec<String> = unseen
        .iter()
        .map(|s| {
            let seeing: Vec<&str> = Output::ALL
                .iter()
                .filter(|o| o.sensor() != crate::output::Sensor::Truth)
                .filter(|o| c[(o.index(), s.index())] != 0.0)
                .map(|o| o.name())
                .collect();
            match seeing[..] {
                [] => format!("{s} (no sensor channel sees it directly)"),
                _ => format!("{s} ({})", seeing.join(" or ")),
            }
        })
        .collect();
    format!(
        "the observer is not observable with observer.measured = [{}]: no channel sees {}; their error would never decay. Measure what sees them: {}",
        names(measured),
        names(unseen),
        hints.join(", ")
    )
}

/// A designed observer: the linearisation, the output model and the gain H with diagnostics.
#[derive(Debug, Clone)]
pub struct Design {
    /// The vehicle.
    pub params: Params,
    /// Yaw of the linearisation point, rad.
    pub psi0: f64,
    /// The measured channels, in the order of H's columns.
    pub measured: Vec<Output>,
    /// State matrix at hover.
    pub a: StateMatrix,
    /// Input matrix at hover.
    pub b: InputMatrix,
    /// Output matrix at hover, every channel (the measured rows are the observer's C).
    pub c: OutputMatrix,
    /// Feedthrough at hover, every channel.
    pub d: FeedthroughMatrix,
    /// Observer gain H (12 x measured).
    pub h: Mat<f64>,
    /// Independent directions the measured channels give (the rank of their C).
    pub rank: usize,
    /// The placement of eig(A - H C) (its gain is H_r^T, over the `rank` independent rows).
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
        let (c, d) = linearise_outputs_at_hover(&params, psi0);
        let p = measured.len();
        let cm = DMatrix::from_fn(p, N_STATES, |i, j| c[(measured[i].index(), j)]);
        let svd = cm.clone().svd(true, true);
        let (u, v_t) = (svd.u.expect("asked for U"), svd.v_t.expect("asked for V^T"));
        let sigma = &svd.singular_values;
        let tol = sigma.max().max(f64::MIN_POSITIVE) * 1e-10 * p.max(N_STATES) as f64;
        let rank = sigma.iter().filter(|&&s| s > tol).count();
        let unseen = if rank == 0 {
            State::ALL.to_vec()
        } else {
            unseen_states(&a, &cm)
        };
        if !unseen.is_empty() {
            return Err(DesignError::NotObservable { measured, unseen });
        }
        // nalgebra's SVD leaves its singular values unsorted: take the indices of the rank kept
        let kept: Vec<usize> = (0..sigma.len()).filter(|&k| sigma[k] > tol).collect();
        let a_t = Mat::from_fn(N_STATES, N_STATES, |i, j| a[(j, i)]);
        // C_r^T = V_r S_r, one column per independent direction
        let c_r_t = Mat::from_fn(N_STATES, rank, |i, k| v_t[(kept[k], i)] * sigma[kept[k]]);
        let options = PlaceOptions {
            method: config.observer.method,
            ..PlaceOptions::default()
        };
        let placement = place_with(a_t.as_ref(), c_r_t.as_ref(), &config.poles(), &options)?;
        // H = H_r U_r^T, H_r = K^T
        let h = Mat::from_fn(N_STATES, p, |i, j| {
            (0..rank)
                .map(|k| placement.gain[(k, i)] * u[(j, kept[k])])
                .sum()
        });
        Ok(Design {
            params,
            psi0,
            measured,
            a,
            b,
            c,
            d,
            h,
            rank,
            placement,
        })
    }

    /// Whether each output channel is measured, in [`Output::ALL`] order.
    pub fn measured_mask(&self) -> [bool; N_OUTPUTS] {
        let mut mask = [false; N_OUTPUTS];
        self.measured.iter().for_each(|c| mask[c.index()] = true);
        mask
    }

    /// H padded to every output channel (zero for the channels not measured), so that `H y`
    /// takes a whole output vector.
    pub fn h_padded(&self) -> OutputGain {
        let mut h = OutputGain::zeros();
        for (col, c) in self.measured.iter().enumerate() {
            for row in 0..N_STATES {
                h[(row, c.index())] = self.h[(row, col)];
            }
        }
        h
    }

    /// The continuous observer `d/dt xhat = F xhat + G [du; dy]`: F = A - H C, G = [B - H D, H],
    /// over the measured rows of C and D; dy holds the measured channels in their order (H's
    /// columns), then zeros.
    pub fn continuous(&self) -> (StateMatrix, DriveMatrix) {
        let h = self.h_padded();
        let f = self.a - h * self.c;
        let mut g = DriveMatrix::zeros();
        g.fixed_view_mut::<N_STATES, N_INPUTS>(0, 0)
            .copy_from(&(self.b - h * self.d));
        for (k, c) in self.measured.iter().enumerate() {
            g.set_column(N_INPUTS + k, &h.column(c.index()));
        }
        (f, g)
    }

    /// The hover input ue.
    pub fn hover_input(&self) -> InputVector {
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
