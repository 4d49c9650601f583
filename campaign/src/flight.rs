//! Flights of the built-in simulator through the service's frame loop, in-process: the simulator
//! as a frame source ([`Flight`]), a campaign's flights (with the autopilot-like gate beside the
//! detector), and the residual statistics of a time window that the demo's summary measures a
//! fault by (RMS and largest residual per channel, with the fault and without it).

use std::convert::Infallible;

use observer::detection::gate::Gate;
use observer::output::N_OUTPUTS;
use service::answer::Answer;
use service::frame_loop::{FrameLoop, LoopError};
use service::pipeline::{Pipeline, PipelineError};
use service::settings::Settings;
use service::sources::{Arrival, Next, Source};
use simulator::airframe::Airframe;
use simulator::mission::Mission;
use simulator::scenario::Scenario;
use simulator::simulation::{ACCEL_DELAY_FRAMES, SimSettings, Simulation};
use wire::{Residual, Status};

use crate::flights::{FAULT_S, FlightSpec};
use crate::score::{DETECTION_WINDOW_S, FlightOutcome};
use crate::verdict::AlarmLog;

/// The built-in simulator as a frame source: a mission flown until it lands or until `until_s`
/// of simulated time.
pub struct Flight {
    simulation: Simulation,
    until_s: f64,
}

impl Flight {
    /// `simulation`, flown to its landing or to `until_s`.
    pub fn new(simulation: Simulation, until_s: f64) -> Flight {
        Flight {
            simulation,
            until_s,
        }
    }
}

impl Source for Flight {
    type Error = Infallible;

    fn next(&mut self) -> Result<Next, Infallible> {
        let sim = &mut self.simulation;
        if sim.finished() || sim.time_s() >= self.until_s {
            return Ok(Next::End);
        }
        Ok(Next::Frame(Arrival::offline(sim.step())))
    }
}

/// Flies `flight` through a loop of `pipeline`, handing every answer to `each`.
fn fly_through(
    pipeline: Pipeline,
    mut flight: Flight,
    mut each: impl FnMut(&Answer<'_>),
) -> Result<(), PipelineError> {
    let mut frame_loop = FrameLoop::offline(pipeline);
    match frame_loop.run(&mut flight, &mut [&mut each], &|_| false) {
        Ok(()) => Ok(()),
        Err(LoopError::Source(never)) => match never {},
        Err(LoopError::Sink(_)) => unreachable!("a closure never fails"),
    }
}

/// A frame's physics time, s (the simulation's own clock, to the bit).
fn time_s(answer: &Answer<'_>) -> f64 {
    answer.frame.time_us as f64 * 1e-6
}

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
) -> Result<ResidualWindow, PipelineError> {
    let flight = Flight::new(Simulation::new(sim, mission, scenario), window.1);
    let mut stats = ResidualWindow::default();
    fly_through(Pipeline::new(service)?, flight, |answer| {
        let residual = &answer.processed.residual;
        if residual.status() == Some(Status::Ok) && (window.0..window.1).contains(&time_s(answer)) {
            stats.add(residual);
        }
    })?;
    Ok(stats)
}

/// The vehicle a campaign's flights fly, and the model the observer has of it.
#[derive(Debug, Clone, Copy)]
pub enum Vehicle<'a> {
    /// The lab drone, which the observer's model describes (the service's `[vehicle]` is set
    /// to it).
    Lab,
    /// Another airframe; the observer keeps the service's `[vehicle]` (identified, or a
    /// datasheet's).
    Other(&'a Airframe),
}

impl Vehicle<'_> {
    /// The airframe flown.
    pub fn airframe(self) -> Airframe {
        match self {
            Vehicle::Lab => Airframe::default(),
            Vehicle::Other(a) => a.clone(),
        }
    }

    /// The service settings the flights are observed with: `base`, for the lab drone with its
    /// vehicle set to the simulator's and the accelerometer's delay to the simulator's.
    pub fn service_settings(self, base: &Settings) -> Settings {
        match self {
            Vehicle::Lab => {
                let mut settings = Settings {
                    vehicle: Airframe::default().observer_params(),
                    ..base.clone()
                };
                settings.observer.accel_delay_frames = ACCEL_DELAY_FRAMES;
                settings
            }
            Vehicle::Other(_) => base.clone(),
        }
    }
}

/// Flies one flight of `vehicle` through a pipeline of `service` (its vehicle as
/// [`Vehicle::service_settings`] says), and calls `each` with every frame's answer.
pub fn fly_with(
    spec: &FlightSpec,
    vehicle: Vehicle<'_>,
    service: &Settings,
    each: impl FnMut(&Answer<'_>),
) -> Result<(), PipelineError> {
    let sim = SimSettings {
        seed: spec.seed,
        wind: spec.wind.clone(),
        airframe: vehicle.airframe(),
        ..SimSettings::default()
    };
    let settings = vehicle.service_settings(service);
    let scenario = Scenario {
        fault: spec.faults().cloned().collect(),
    };
    // a faulty flight ends 2 s after its last fault
    let stop_s = spec
        .faults()
        .map(|f| f.end_s.unwrap_or(f.start_s + FAULT_S) + 2.0)
        .reduce(f64::max)
        .unwrap_or(f64::INFINITY);
    let simulation = Simulation::new(&sim, Mission::new(spec.plan.clone()), scenario);
    fly_through(
        Pipeline::new(&settings)?,
        Flight::new(simulation, stop_s),
        each,
    )
}

/// Flies one flight of `vehicle` and gathers its alarms.
pub fn fly(
    spec: &FlightSpec,
    vehicle: Vehicle<'_>,
    service: &Settings,
) -> Result<FlightOutcome, PipelineError> {
    let measured = service.observer.measured.clone();
    let mut gate = Gate::new(&service.detection, &measured)?;
    let onset = spec
        .fault
        .as_ref()
        .map_or(f64::INFINITY, |(_, f)| f.start_s);
    let frame_s = 1.0 / SimSettings::default().rate_hz as f64;
    let mut outcome = FlightOutcome {
        spec: spec.clone(),
        fault_free_s: 0.0,
        detector: AlarmLog::default(),
        gate: AlarmLog::default(),
        flown_through: false,
        misfit: None,
    };
    let mut last_time = 0.0;
    fly_with(spec, vehicle, service, |answer| {
        let (t, processed) = (time_s(answer), answer.processed);
        last_time = t;
        outcome.detector.add(t, processed.decision.alarms);
        outcome.misfit = outcome.misfit.or(processed.misfit);
        outcome.gate.add(t, gate.update(processed.sample()).alarms);
        if t < onset && processed.tested {
            outcome.fault_free_s += frame_s;
        }
    })?;
    let last_onset = spec.faults().map(|f| f.start_s).reduce(f64::max);
    outcome.flown_through = last_time >= last_onset.unwrap_or(onset) + DETECTION_WINDOW_S;
    Ok(outcome)
}
