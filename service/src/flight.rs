//! Flights of the built-in simulator through the pipeline, in-process: a campaign's flights (with
//! the autopilot-like gate beside the detector), and what the demo's summary measures a fault by:
//! the residual statistics of a time window (RMS and largest residual per channel, with the fault
//! and without it), and the alarms against the fault's true window.

use campaign::flights::{FAULT_S, FlightSpec};
use campaign::score::{DETECTION_WINDOW_S, FlightOutcome, Raised};
use observer::detection::FaultClass;
use observer::detection::gate::Gate;
use observer::output::N_OUTPUTS;
use simulator::mission::Mission;
use simulator::scenario::{Fault, FaultKind, Scenario};
use simulator::simulation::{SimSettings, Simulation};
use wire::{Residual, Status};

use crate::pipeline::{Pipeline, PipelineError, Processed};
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
) -> Result<ResidualWindow, PipelineError> {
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

/// One alarm's interval in a flight, s of flight time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlarmInterval {
    /// The class.
    pub class: FaultClass,
    /// When it rose.
    pub raised_s: f64,
    /// When it cleared (none: it stood at the flight's end).
    pub cleared_s: Option<f64>,
}

/// The alarm intervals of a flight, from its residuals' `alarms`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AlarmLog {
    intervals: Vec<AlarmInterval>,
    standing: u64,
}

impl AlarmLog {
    /// Takes one residual's alarms at flight time `time_s`.
    pub fn add(&mut self, time_s: f64, alarms: u64) {
        if alarms == self.standing {
            return;
        }
        for class in FaultClass::in_bits(self.standing & !alarms) {
            if let Some(open) = self
                .intervals
                .iter_mut()
                .rev()
                .find(|i| i.class == class && i.cleared_s.is_none())
            {
                open.cleared_s = Some(time_s);
            }
        }
        for class in FaultClass::in_bits(alarms & !self.standing) {
            self.intervals.push(AlarmInterval {
                class,
                raised_s: time_s,
                cleared_s: None,
            });
        }
        self.standing = alarms;
    }

    /// The intervals, in the order they rose.
    pub fn intervals(&self) -> &[AlarmInterval] {
        &self.intervals
    }
}

/// The class a correct alarm names for a fault of `kind`.
pub fn expected_class(kind: FaultKind) -> FaultClass {
    match kind {
        FaultKind::GpsGlitch => FaultClass::Gps,
        FaultKind::BaroDrift => FaultClass::Baro,
        FaultKind::AccelBias => FaultClass::Accel,
        FaultKind::GyroNoise => FaultClass::Gyro,
        FaultKind::Motor => FaultClass::Actuator,
    }
}

/// How long after a fault's end an alarm is still its own (the end of a step is a step too), s.
pub const AFTER_END_S: f64 = 2.0;

/// The verdict of a flight of `flown_s` under `scenario`: each alarm against the faults' true
/// windows (its delay, whether it named the right class, or that it was false), and each fault
/// that no alarm answered.
pub fn verdict(log: &AlarmLog, scenario: &Scenario, flown_s: f64) -> String {
    let mut lines = Vec::new();
    let mut answered = vec![false; scenario.fault.len()];
    for a in log.intervals() {
        let cleared = a.cleared_s.map_or("stood to the end".to_owned(), |t| {
            format!("cleared {t:.3} s")
        });
        let during =
            |f: &Fault| (f.start_s..f.end_s.unwrap_or(f64::INFINITY)).contains(&a.raised_s);
        let after = |f: &Fault| {
            f.end_s
                .is_some_and(|end| (end..end + AFTER_END_S).contains(&a.raised_s))
        };
        let fault = scenario
            .fault
            .iter()
            .position(during)
            .map(|k| (k, true))
            .or_else(|| scenario.fault.iter().position(after).map(|k| (k, false)));
        let judged = match fault {
            Some((k, onset)) => {
                let f = &scenario.fault[k];
                let expected = expected_class(f.kind);
                answered[k] = true;
                let named = if a.class == expected {
                    "the right class".to_owned()
                } else {
                    format!("the wrong class: the fault is {expected}")
                };
                let end = f.end_s.unwrap_or(f64::INFINITY);
                if onset {
                    let clear = match a.cleared_s {
                        Some(t) if t < end => ", cleared while it acted".to_owned(),
                        Some(t) if end.is_finite() => {
                            format!(", cleared {:.3} s after it ended", t - end)
                        }
                        _ => String::new(),
                    };
                    format!(
                        "detected {:.3} s after the {} fault's onset at {:.1} s, {named}{clear}",
                        a.raised_s - f.start_s,
                        f.kind.name(),
                        f.start_s
                    )
                } else {
                    format!(
                        "raised {:.3} s after the {} fault ended at {end:.1} s (its end is a change too), {named}",
                        a.raised_s - end,
                        f.kind.name()
                    )
                }
            }
            None => "a false alarm: no fault acted then".to_owned(),
        };
        lines.push(format!(
            "  alarm {} raised {:.3} s, {cleared}: {judged}",
            a.class, a.raised_s
        ));
    }
    for (f, answered) in scenario.fault.iter().zip(answered) {
        if !answered && f.start_s < flown_s {
            lines.push(format!(
                "  the {} fault from {:.1} s raised no alarm: missed",
                f.kind.name(),
                f.start_s
            ));
        }
    }
    if log.intervals().is_empty() && scenario.fault.is_empty() {
        lines.push(format!(
            "  no alarm rose in {flown_s:.1} s of fault-free flight"
        ));
    }
    lines.join("\n")
}

/// The service settings of a campaign's flights: `base` for the simulated vehicle.
pub fn flight_settings(base: &Settings, sim: &SimSettings) -> Settings {
    Settings {
        vehicle: sim.airframe.observer_params(),
        ..base.clone()
    }
}

/// Flies one flight through a pipeline of `service` (its vehicle set to the simulator's), and
/// calls `each` with every frame's outcome.
pub fn fly_with(
    spec: &FlightSpec,
    service: &Settings,
    mut each: impl FnMut(&Simulation, &Processed),
) -> Result<(), PipelineError> {
    let sim = SimSettings {
        seed: spec.seed,
        wind: spec.wind.clone(),
        ..SimSettings::default()
    };
    let settings = flight_settings(service, &sim);
    let scenario = Scenario {
        fault: spec.fault.iter().map(|(_, f)| f.clone()).collect(),
    };
    let stop_s = spec
        .fault
        .as_ref()
        .map_or(f64::INFINITY, |(_, f)| f.start_s + FAULT_S + 2.0);
    let mut pipeline = Pipeline::new(&settings)?;
    let mut flight = Simulation::new(&sim, Mission::new(spec.plan.clone()), scenario);
    while !flight.finished() && flight.time_s() < stop_s {
        let frame = flight.step();
        let processed = pipeline.process(&frame);
        pipeline.relinearise_if_due();
        each(&flight, &processed);
    }
    Ok(())
}

/// Flies one flight and gathers its alarms.
pub fn fly(spec: &FlightSpec, service: &Settings) -> Result<FlightOutcome, PipelineError> {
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
        detector: Vec::new(),
        gate: Vec::new(),
        flown_through: false,
    };
    let mut last_time = 0.0;
    fly_with(spec, service, |flight, processed| {
        let t = flight.time_s();
        last_time = t;
        if let Some(class) = processed.decision.raised {
            outcome.detector.push(Raised { time_s: t, class });
        }
        if let Some(class) = gate.update(processed.sample()).raised {
            outcome.gate.push(Raised { time_s: t, class });
        }
        if t < onset && processed.tested {
            outcome.fault_free_s += frame_s;
        }
    })?;
    outcome.flown_through = last_time >= onset + DETECTION_WINDOW_S;
    Ok(outcome)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_verdict_judges_each_alarm_against_the_fault_window() {
        let fault = |kind| Fault {
            kind,
            value: [5.0, 0.0, 0.0],
            start_s: 60.0,
            ramp_s: 0.0,
            end_s: Some(90.0),
        };
        let mut log = AlarmLog::default();
        log.add(10.0, FaultClass::Attitude.bit());
        log.add(11.0, 0);
        log.add(60.25, FaultClass::Gps.bit());
        log.add(61.5, 0);
        log.add(90.1, FaultClass::Gps.bit());
        log.add(91.0, 0);
        let scenario = Scenario {
            fault: vec![fault(FaultKind::GpsGlitch)],
        };
        let v = verdict(&log, &scenario, 200.0);
        assert!(
            v.contains("alarm attitude raised 10.000 s, cleared 11.000 s: a false alarm"),
            "{v}"
        );
        assert!(
            v.contains("detected 0.250 s after the gps-glitch fault's onset at 60.0 s, the right class, cleared while it acted"),
            "{v}"
        );
        assert!(
            v.contains("raised 0.100 s after the gps-glitch fault ended at 90.0 s (its end is a change too), the right class"),
            "{v}"
        );
        let swapped = Scenario {
            fault: vec![fault(FaultKind::BaroDrift)],
        };
        assert!(verdict(&log, &swapped, 200.0).contains("the wrong class: the fault is baro"));
        let quiet = verdict(&AlarmLog::default(), &scenario, 200.0);
        assert!(
            quiet.contains("the gps-glitch fault from 60.0 s raised no alarm: missed"),
            "{quiet}"
        );
        let none = verdict(&AlarmLog::default(), &Scenario::default(), 200.0);
        assert!(none.contains("no alarm rose in 200.0 s"), "{none}");
    }
}
