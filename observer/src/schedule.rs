//! Yaw scheduling: the hover linearisation depends on yaw, so when the vehicle turns away from the
//! linearisation point the observer is re-linearised at its current yaw, with H placed again.
//!
//! [`YawScheduled::step`] never allocates; it only notes that a re-linearisation is due.
//! [`YawScheduled::relinearise_if_due`] does the work (a placement and one matrix exponential per
//! frame period in use), to be called once the frame's answer is out. Both depend on the frames
//! alone, so a replay re-linearises at exactly the frames a live run did.

use crate::config::Config;
use crate::design::{Design, DesignError};
use crate::luenberger::{Estimate, Observer, StepError};
use crate::model::InputVector;
use crate::output::OutputVector;
use crate::state::{State, wrap_angle};

/// An observer that follows the yaw with its linearisation point.
#[derive(Debug, Clone)]
pub struct YawScheduled {
    config: Config,
    /// Re-linearise when the yaw is farther than this from psi0, rad (0: never).
    threshold: f64,
    observer: Observer,
    /// A re-linearisation is due at this yaw.
    due: Option<f64>,
    /// The yaw of the last placement that failed; the next attempt waits until the yaw has moved
    /// the threshold away from it.
    failed_at: Option<f64>,
}

/// What [`YawScheduled::relinearise_if_due`] did.
#[derive(Debug, Clone, PartialEq)]
pub enum Relinearisation {
    /// The observer is now linearised at this yaw, rad.
    Done(f64),
    /// The design at that yaw failed; the observer keeps its previous design.
    Failed {
        /// The yaw of the attempt, rad.
        yaw: f64,
        /// Why.
        error: DesignError,
    },
}

impl YawScheduled {
    /// The observer a configuration describes, linearised first at its `psi0`.
    pub fn new(config: &Config) -> Result<Self, DesignError> {
        let design = Design::new(config)?;
        Ok(YawScheduled {
            config: config.clone(),
            threshold: config.observer.relinearise_yaw_deg.to_radians(),
            observer: Observer::new(&design),
            due: None,
            failed_at: None,
        })
    }

    /// Yaw of the linearisation point in use, rad.
    pub fn psi0(&self) -> f64 {
        self.observer.psi0()
    }

    /// The underlying observer.
    pub fn observer(&self) -> &Observer {
        &self.observer
    }

    /// Forgets the estimate: the next frame re-initialises the observer (at the current psi0).
    pub fn reset(&mut self) {
        self.observer.reset();
        self.due = None;
    }

    /// Takes one frame `interval_us` after the one before, as [`Observer::step_reading`], and
    /// notes whether the estimate's yaw has left the linearisation point by more than the
    /// threshold. Never allocates.
    pub fn step(
        &mut self,
        interval_us: u64,
        u: &InputVector,
        read: &InputVector,
        y: &OutputVector,
    ) -> Result<Estimate, StepError> {
        let estimate = self.observer.step_reading(interval_us, u, read, y)?;
        let yaw = estimate.state[State::Yaw.index()];
        let away = |from: f64| wrap_angle(yaw - from).abs() > self.threshold;
        self.due =
            (self.threshold > 0.0 && away(self.observer.psi0()) && self.failed_at.is_none_or(away))
                .then_some(yaw);
        Ok(estimate)
    }

    /// Whether the last frame left the linearisation point far enough for a re-linearisation.
    pub fn relinearisation_due(&self) -> bool {
        self.due.is_some()
    }

    /// Re-linearises at the yaw the last frame left, if it is due: places H again and recomputes
    /// the discretisations in use. Allocates; call it after the frame's answer has been sent.
    pub fn relinearise_if_due(&mut self) -> Option<Relinearisation> {
        let yaw = self.due.take()?;
        match Design::at_yaw(&self.config, yaw) {
            Ok(design) => {
                self.observer.relinearise(&design);
                self.failed_at = None;
                Some(Relinearisation::Done(yaw))
            }
            Err(error) => {
                self.failed_at = Some(yaw);
                Some(Relinearisation::Failed { yaw, error })
            }
        }
    }
}
