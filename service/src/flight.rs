//! Flights of the built-in simulator through the pipeline, in-process, and the residual
//! statistics of a time window: what the demo's summary and the tests of the sensor residuals
//! measure a fault by (RMS and largest residual per channel, with the fault and without it).

use observer::design::DesignError;
use observer::output::N_OUTPUTS;
use simulator::mission::Mission;
use simulator::scenario::Scenario;
use simulator::simulation::{SimSettings, Simulation};
use wire::{Residual, Status};

use crate::pipeline::Pipeline;
use crate::settings::Settings;

/// Residual statistics of one time window, per output channel, over the frames taken.
#[derive(Debug, Clone, Copy)]
pub struct ResidualWindow {
    /// Frames counted.
    pub frames: u64,
    sum_sq: [f64; N_OUTPUTS],
    worst: [f64; N_OUTPUTS],
}

impl Default for ResidualWindow {
    fn default() -> Self {
        ResidualWindow {
            frames: 0,
            sum_sq: [0.0; N_OUTPUTS],
            worst: [0.0; N_OUTPUTS],
        }
    }
}

impl ResidualWindow {
    /// Counts one residual (its status must be ok; the caller chooses which to count).
    pub fn add(&mut self, r: &Residual) {
        self.frames += 1;
        for i in 0..N_OUTPUTS {
            if r.r[i].is_finite() {
                self.sum_sq[i] += r.r[i] * r.r[i];
                self.worst[i] = self.worst[i].max(r.r[i].abs());
            }
        }
    }

    /// RMS of channel `i`'s residual.
    pub fn rms(&self, i: usize) -> f64 {
        (self.sum_sq[i] / self.frames.max(1) as f64).sqrt()
    }

    /// Largest absolute residual of channel `i`.
    pub fn max(&self, i: usize) -> f64 {
        self.worst[i]
    }
}

/// The fault's window of a scenario, s: from its first start (at least 30 s into the flight, so
/// that 30 s before it can be compared) to its last end, or 30 s long.
pub fn fault_window(scenario: &Scenario) -> (f64, f64) {
    let start = scenario.first_start().unwrap_or(60.0).max(30.0);
    let end = scenario
        .fault
        .iter()
        .filter_map(|f| f.end_s)
        .reduce(f64::max)
        .unwrap_or(start + 30.0);
    (start, end)
}

/// Flies `mission` under `scenario` through a pipeline of `service` until the window's end (or
/// the landing), and returns the statistics of the residuals taken within `window` (s).
pub fn residuals_in_window(
    sim: &SimSettings,
    mission: Mission,
    scenario: Scenario,
    service: &Settings,
    window: (f64, f64),
) -> Result<ResidualWindow, DesignError> {
    let mut flight = Simulation::new(sim, mission, scenario);
    let mut pipeline = Pipeline::new(service)?;
    let mut stats = ResidualWindow::default();
    while !flight.finished() && flight.time_s() < window.1 {
        let processed = pipeline.process(&flight.step());
        pipeline.relinearise_if_due();
        if processed.residual.status() == Some(Status::Ok)
            && (window.0..window.1).contains(&flight.time_s())
        {
            stats.add(&processed.residual);
        }
    }
    Ok(stats)
}
