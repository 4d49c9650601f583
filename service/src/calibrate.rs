//! Calibration of the detector from fault-free flights, recorded or simulated: the first
//! [`LAG_FLIGHTS`] flights are run through the pipeline for the GPS lag, then every flight twice
//! (the two passes of [`observer::detection::calibration::Calibration`]), on every core, and the
//! result is the `[detection]` table.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use observer::detection::calibration::{Calibration, CalibrationError};
use observer::detection::settings::DetectionSettings;
use observer::model_fit::Misfit;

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
    /// The model does not fit the vehicle flown: its residuals would teach thresholds for a
    /// model error, not for the sensors' noise.
    #[error(
        "flight {flight}: the model does not fit the vehicle flown: {misfit}. Learn its [vehicle] from these flights with `sitl-observer identify`, fly them again with it, and calibrate on those"
    )]
    Misfit {
        /// The flight, by number.
        flight: usize,
        /// What the model gets wrong.
        misfit: Misfit,
    },
}

/// Flights the GPS lag is learnt from before the first pass (it is one number, known to a
/// millisecond from a few minutes of climbs and descents).
pub const LAG_FLIGHTS: usize = 20;

/// Learns the `[detection]` table of `settings` (its shapes kept) from `flights` flights at
/// `rate_hz`, on `threads` threads (0: every core). `fly(i, settings, each)` runs flight `i`
/// through a pipeline of `settings` (its detection off) and calls `each` with every frame's
/// outcome; a failed flight fails the calibration (the first by number), and so does one whose
/// model the pipeline's check finds not to fit the vehicle.
pub fn calibrate<E: Send>(
    settings: &Settings,
    rate_hz: f64,
    flights: usize,
    threads: usize,
    fly: impl Fn(usize, &Settings, &mut dyn FnMut(&Processed)) -> Result<(), E> + Sync,
) -> Result<DetectionSettings, CalibrateError<E>> {
    let mut calibration =
        Calibration::new(&settings.detection, rate_hz, &settings.observer.measured)?;
    let mut quiet = settings.clone();
    quiet.detection.channel.clear();
    let threads = match threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    }
    .clamp(1, flights.max(1));
    for pass in 0..3 {
        match pass {
            1 => calibration.learn_lag(),
            2 => calibration.second_pass()?,
            _ => {}
        }
        let flights = if pass == 0 {
            flights.min(LAG_FLIGHTS)
        } else {
            flights
        };
        let next = AtomicUsize::new(0);
        let failed: Mutex<Option<(usize, E)>> = Mutex::new(None);
        let misfit: Mutex<Option<(usize, Misfit)>> = Mutex::new(None);
        let workers: Vec<Calibration> = std::thread::scope(|scope| {
            let handles: Vec<_> = (0..threads)
                .map(|_| {
                    let mut worker = calibration.worker();
                    let (next, failed, misfit, quiet, fly) =
                        (&next, &failed, &misfit, &quiet, &fly);
                    scope.spawn(move || {
                        loop {
                            let i = next.fetch_add(1, Ordering::Relaxed);
                            if i >= flights {
                                break;
                            }
                            worker.begin_flight(i);
                            let mut said = None;
                            let flown = fly(i, quiet, &mut |p: &Processed| {
                                said = said.or(p.misfit);
                                worker.add(p.sample());
                            });
                            worker.end_flight();
                            if let Some(m) = said {
                                first_by_number(misfit, i, m);
                            }
                            if let Err(e) = flown {
                                first_by_number(failed, i, e);
                            }
                        }
                        worker
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("a calibration worker does not panic"))
                .collect()
        });
        if let Some((_, e)) = failed.into_inner().expect("no thread panics holding it") {
            return Err(CalibrateError::Flight(e));
        }
        if let Some((flight, misfit)) = misfit.into_inner().expect("no thread panics holding it") {
            return Err(CalibrateError::Misfit { flight, misfit });
        }
        workers.into_iter().for_each(|w| calibration.merge(w));
    }
    Ok(calibration.finish()?)
}

/// Keeps in `first` the outcome of the lowest-numbered flight, `flight`'s if it is lower.
fn first_by_number<T>(first: &Mutex<Option<(usize, T)>>, flight: usize, outcome: T) {
    let mut first = first.lock().expect("no thread panics holding it");
    if first.as_ref().is_none_or(|(j, _)| flight < *j) {
        *first = Some((flight, outcome));
    }
}
