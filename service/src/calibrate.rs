//! Calibration of the detector from fault-free flights, recorded or simulated: every flight is
//! run through the pipeline twice (the two passes of
//! [`observer::detection::calibration::Calibration`]), and the result is the `[detection]` table.

use observer::detection::calibration::{Calibration, CalibrationError};
use observer::detection::settings::DetectionSettings;

use crate::pipeline::Processed;
use crate::settings::Settings;

/// Why a calibration failed: a flight could not be run, or the flights cannot be learnt from.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError<E> {
    /// Running a flight failed.
    #[error(transparent)]
    Flight(E),
    /// The flights cannot be learnt from.
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
}

/// Learns the `[detection]` table of `settings` (its shapes kept) from `flights` flights at
/// `rate_hz`. `fly(i, settings, each)` runs flight `i` through a pipeline of `settings` (its
/// detection off) and calls `each` with every frame's outcome.
pub fn calibrate<E>(
    settings: &Settings,
    rate_hz: f64,
    flights: usize,
    mut fly: impl FnMut(usize, &Settings, &mut dyn FnMut(&Processed)) -> Result<(), E>,
) -> Result<DetectionSettings, CalibrateError<E>> {
    let mut calibration =
        Calibration::new(&settings.detection, rate_hz, &settings.observer.measured)?;
    let mut quiet = settings.clone();
    quiet.detection.channel.clear();
    for pass in 0..2 {
        if pass == 1 {
            calibration.second_pass()?;
        }
        for i in 0..flights {
            fly(i, &quiet, &mut |p: &Processed| calibration.add(p.sample()))
                .map_err(CalibrateError::Flight)?;
            calibration.end_flight();
        }
    }
    Ok(calibration.finish()?)
}
