//! A detection campaign on the built-in simulator, in-process and on every core: flights drawn
//! from a seed (a random mission, wind and turbulence, a fault's onset, size and direction), each
//! flown through the service's pipeline with its detector, and beside it the autopilot-like gate
//! ([`observer::detection::gate`]); then, per fault and size, the detection rate within
//! [`DETECTION_WINDOW_S`] of onset, the delays, the classes named, and the false alarms per
//! flight hour in fault-free flight with their 95 % upper bound.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use observer::detection::FaultClass;
use observer::detection::gate::Gate;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::Serialize;
use simulator::mission::{Mission, Plan};
use simulator::scenario::{Fault, FaultKind, Scenario};
use simulator::simulation::{SimSettings, Simulation};
use simulator::wind::WindSpec;

use crate::pipeline::{Pipeline, PipelineError};
use crate::settings::Settings;

/// The calibration of the built-in simulator the repository ships (`calibration/simulator.toml`,
/// made by `sitl-observer calibrate --simulated 100`).
pub const SIMULATOR_CALIBRATION: &str = include_str!("../../calibration/simulator.toml");

/// An alarm raised later than this after onset counts as a missed detection, s.
pub const DETECTION_WINDOW_S: f64 = 5.0;
/// How long a fault lasts in a campaign flight, s; the flight ends 2 s after it.
pub const FAULT_S: f64 = 10.0;
/// Onsets are drawn in this interval of flight time, s (after take-off, in the mission's legs).
pub const ONSET_S: (f64, f64) = (25.0, 60.0);
/// Largest mean wind of a flight, m/s.
pub const MAX_WIND: f64 = 5.0;
/// Largest turbulence of a flight, m/s.
pub const MAX_TURBULENCE: f64 = 1.0;

/// One fault at one size, as the campaign injects it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Case {
    /// The class a correct alarm names.
    #[serde(serialize_with = "class_name")]
    pub class: FaultClass,
    /// The fault's kind, as SITL injects it.
    #[serde(serialize_with = "kind_name")]
    pub kind: FaultKind,
    /// Its size: GPS glitch m, baro drift m/s, accelerometer bias m/s^2, gyro noise deg/s, the
    /// share of one motor's thrust left.
    pub size: f64,
    /// The size's unit.
    pub unit: &'static str,
}

fn class_name<S: serde::Serializer>(c: &FaultClass, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(c.name())
}

fn kind_name<S: serde::Serializer>(k: &FaultKind, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(k.name())
}

/// The campaign's faults and sizes.
pub const CASES: [Case; 13] = {
    const fn case(class: FaultClass, kind: FaultKind, size: f64, unit: &'static str) -> Case {
        Case {
            class,
            kind,
            size,
            unit,
        }
    }
    use FaultClass as C;
    use FaultKind as K;
    [
        case(C::Gps, K::GpsGlitch, 2.0, "m"),
        case(C::Gps, K::GpsGlitch, 5.0, "m"),
        case(C::Gps, K::GpsGlitch, 15.0, "m"),
        case(C::Baro, K::BaroDrift, 0.1, "m/s"),
        case(C::Baro, K::BaroDrift, 0.5, "m/s"),
        case(C::Accel, K::AccelBias, 0.2, "m/s^2"),
        case(C::Accel, K::AccelBias, 0.5, "m/s^2"),
        case(C::Accel, K::AccelBias, 1.0, "m/s^2"),
        case(C::Gyro, K::GyroNoise, 5.0, "deg/s"),
        case(C::Gyro, K::GyroNoise, 15.0, "deg/s"),
        case(C::Gyro, K::GyroNoise, 30.0, "deg/s"),
        case(C::Actuator, K::Motor, 0.9, "thrust"),
        case(C::Actuator, K::Motor, 0.7, "thrust"),
    ]
};

/// One flight of a campaign, drawn from its seed.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightSpec {
    /// Seed of the mission, the wind and the sensors' noise.
    pub seed: u64,
    /// The mission.
    pub plan: Plan,
    /// The wind.
    pub wind: WindSpec,
    /// The fault and the case it stands for (none: a fault-free flight, flown to its landing).
    pub fault: Option<(usize, Fault)>,
}

impl FlightSpec {
    /// A fault-free flight: a random mission in random wind, flown to its landing.
    pub fn fault_free(seed: u64) -> FlightSpec {
        let mut rng = StdRng::seed_from_u64(seed ^ 0x00fa_u64.rotate_left(40));
        FlightSpec {
            seed,
            plan: Plan::random(seed),
            wind: draw_wind(&mut rng),
            fault: None,
        }
    }

    /// A flight with case `case`'s fault, its onset, direction (and motor) drawn from the seed;
    /// the mission flies its waypoints twice, so that it is in the air when the fault ends.
    pub fn faulty(seed: u64, case: usize) -> FlightSpec {
        let mut rng = StdRng::seed_from_u64(seed ^ 0xfa17_u64.rotate_left(40));
        let wind = draw_wind(&mut rng);
        let c = CASES[case];
        let start_s = rng.random_range(ONSET_S.0..ONSET_S.1);
        let direction = unit_vector(&mut rng);
        let value = match c.kind {
            FaultKind::GpsGlitch | FaultKind::AccelBias => direction.map(|d| d * c.size),
            FaultKind::BaroDrift => [
                if rng.random_bool(0.5) {
                    c.size
                } else {
                    -c.size
                },
                0.0,
                0.0,
            ],
            FaultKind::GyroNoise => [c.size, 0.0, 0.0],
            FaultKind::Motor => [c.size, f64::from(1u8 << rng.random_range(0..4u8)), 0.0],
        };
        let mut plan = Plan::random(seed);
        let legs = plan.waypoint.clone();
        plan.waypoint
            .splice(0..0, legs[..legs.len() - 1].iter().cloned());
        FlightSpec {
            seed,
            plan,
            wind,
            fault: Some((
                case,
                Fault {
                    kind: c.kind,
                    value,
                    start_s,
                    ramp_s: 0.0,
                    end_s: Some(start_s + FAULT_S),
                },
            )),
        }
    }
}

fn draw_wind(rng: &mut StdRng) -> WindSpec {
    WindSpec {
        speed: rng.random_range(0.0..MAX_WIND),
        direction_deg: rng.random_range(0.0..360.0),
        turbulence: rng.random_range(0.0..MAX_TURBULENCE),
        ..WindSpec::default()
    }
}

/// A direction drawn uniformly on the sphere.
fn unit_vector(rng: &mut StdRng) -> [f64; 3] {
    let z: f64 = rng.random_range(-1.0..1.0);
    let angle: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let r = (1.0 - z * z).sqrt();
    [r * angle.cos(), r * angle.sin(), z]
}

/// An alarm raised in a flight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Raised {
    /// Flight time, s.
    pub time_s: f64,
    /// The class named.
    #[serde(serialize_with = "class_name")]
    pub class: FaultClass,
}

/// What became of one flight.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightOutcome {
    /// The flight.
    pub spec: FlightSpec,
    /// Seconds of flight without a fault during which the tests ran (airborne, warmed up).
    pub fault_free_s: f64,
    /// The detector's alarms.
    pub detector: Vec<Raised>,
    /// The autopilot-like gate's alarms.
    pub gate: Vec<Raised>,
    /// Whether the vehicle was still flying when the fault's detection window ended.
    pub flown_through: bool,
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
    mut each: impl FnMut(&Simulation, &crate::pipeline::Processed),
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

/// Flies `specs` on `threads` threads (0: every core), in any order; outcomes in `specs` order.
pub fn fly_all(
    specs: &[FlightSpec],
    service: &Settings,
    threads: usize,
    progress: impl Fn(usize) + Sync,
) -> Result<Vec<FlightOutcome>, PipelineError> {
    let threads = if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    };
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<FlightOutcome, PipelineError>>>> =
        Mutex::new(vec![None; specs.len()]);
    std::thread::scope(|scope| {
        for _ in 0..threads.min(specs.len()).max(1) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(spec) = specs.get(i) else { break };
                    let outcome = fly(spec, service);
                    results.lock().expect("no thread panics holding it")[i] = Some(outcome);
                    progress(done.fetch_add(1, Ordering::Relaxed) + 1);
                }
            });
        }
    });
    results
        .into_inner()
        .expect("no thread panics holding it")
        .into_iter()
        .map(|r| r.expect("every flight flown"))
        .collect()
}

/// Delays of the detected flights, s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Delays {
    /// Median.
    pub median: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Largest.
    pub max: f64,
}

/// One case's score.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseScore {
    /// The fault and size.
    pub case: Case,
    /// Flights flown through the detection window.
    pub flights: usize,
    /// Flights with an alarm raised within the window.
    pub detected: usize,
    /// `detected / flights`.
    pub detection_rate: f64,
    /// Delays from onset to the first alarm, over the detected flights (none: none detected).
    pub delay_s: Option<Delays>,
    /// The class the first alarm named, per class name, and `missed`: a confusion matrix row.
    pub named: std::collections::BTreeMap<&'static str, usize>,
    /// Share of the detected flights whose first alarm named the right class.
    pub isolation_rate: f64,
}

/// False alarms in fault-free flight, of one class or all.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FalseAlarms {
    /// Alarms raised.
    pub count: usize,
    /// Per flight hour.
    pub per_hour: f64,
    /// The one-sided 95 % upper bound of the rate per flight hour (Poisson).
    pub upper_95: f64,
}

/// One detector's scores over a campaign.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scores {
    /// Per case, in [`CASES`] order.
    pub cases: Vec<CaseScore>,
    /// False alarms of all classes.
    pub false_alarms: FalseAlarms,
    /// False alarms per class name.
    pub false_alarms_by_class: std::collections::BTreeMap<&'static str, FalseAlarms>,
}

/// A campaign's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// Flights flown.
    pub flights: usize,
    /// Fault-free flights (flown to their landing).
    pub fault_free_flights: usize,
    /// Hours of fault-free flight the tests ran in (fault-free flights, and faulty ones before
    /// their onset).
    pub fault_free_hours: f64,
    /// Faulty flights that landed before their detection window ended (not scored).
    pub not_flown_through: usize,
    /// The detector.
    pub detector: Scores,
    /// The autopilot-like gate (5 sigma, 1 s).
    pub gate: Scores,
}

/// The one-sided 95 % upper bound of a Poisson mean after `count` events: the mean whose
/// probability of `count` events or fewer is 5 % (bisection on the Poisson distribution).
pub fn poisson_upper_95(count: usize) -> f64 {
    let below = |mean: f64| {
        let (mut term, mut sum) = ((-mean).exp(), 0.0);
        for k in 0..=count {
            if k > 0 {
                term *= mean / k as f64;
            }
            sum += term;
        }
        sum
    };
    let (mut lo, mut hi) = (0.0, 10.0 + 3.0 * count as f64);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if below(mid) > 0.05 {
            lo = mid
        } else {
            hi = mid
        }
    }
    0.5 * (lo + hi)
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// Scores one detector's alarms (`alarms` picks them from an outcome).
pub fn score(outcomes: &[FlightOutcome], alarms: impl Fn(&FlightOutcome) -> &[Raised]) -> Scores {
    let hours: f64 = outcomes.iter().map(|o| o.fault_free_s).sum::<f64>() / 3600.0;
    let rate = |count: usize| FalseAlarms {
        count,
        per_hour: count as f64 / hours.max(f64::MIN_POSITIVE),
        upper_95: poisson_upper_95(count) / hours.max(f64::MIN_POSITIVE),
    };
    let mut false_by_class = std::collections::BTreeMap::new();
    let mut false_total = 0;
    let mut cases: Vec<(Vec<f64>, CaseScore)> = CASES
        .iter()
        .map(|&case| {
            let named = FaultClass::ALL
                .iter()
                .map(|c| (c.name(), 0))
                .chain([("missed", 0)])
                .collect();
            let score = CaseScore {
                case,
                flights: 0,
                detected: 0,
                detection_rate: 0.0,
                delay_s: None,
                named,
                isolation_rate: 0.0,
            };
            (Vec::new(), score)
        })
        .collect();
    for o in outcomes {
        let onset = o
            .spec
            .fault
            .as_ref()
            .map_or(f64::INFINITY, |(_, f)| f.start_s);
        for a in alarms(o).iter().filter(|a| a.time_s < onset) {
            false_total += 1;
            *false_by_class.entry(a.class.name()).or_insert(0) += 1;
        }
        let Some((case, _)) = o.spec.fault else {
            continue;
        };
        if !o.flown_through {
            continue;
        }
        let (delays, s) = &mut cases[case];
        s.flights += 1;
        let first = alarms(o)
            .iter()
            .find(|a| (onset..=onset + DETECTION_WINDOW_S).contains(&a.time_s));
        match first {
            Some(a) => {
                s.detected += 1;
                delays.push(a.time_s - onset);
                *s.named.get_mut(a.class.name()).expect("every class") += 1;
            }
            None => *s.named.get_mut("missed").expect("listed") += 1,
        }
    }
    let cases = cases
        .into_iter()
        .map(|(mut delays, mut s)| {
            s.detection_rate = s.detected as f64 / s.flights.max(1) as f64;
            s.isolation_rate = s.named[s.case.class.name()] as f64 / s.detected.max(1) as f64;
            delays.sort_by(f64::total_cmp);
            s.delay_s = (!delays.is_empty()).then(|| Delays {
                median: quantile(&delays, 0.5),
                p95: quantile(&delays, 0.95),
                max: delays[delays.len() - 1],
            });
            s
        })
        .collect();
    Scores {
        cases,
        false_alarms: rate(false_total),
        false_alarms_by_class: FaultClass::ALL
            .iter()
            .map(|c| (c.name(), rate(*false_by_class.get(c.name()).unwrap_or(&0))))
            .collect(),
    }
}

/// The report of a campaign's outcomes.
pub fn report(outcomes: &[FlightOutcome]) -> Report {
    Report {
        flights: outcomes.len(),
        fault_free_flights: outcomes.iter().filter(|o| o.spec.fault.is_none()).count(),
        fault_free_hours: outcomes.iter().map(|o| o.fault_free_s).sum::<f64>() / 3600.0,
        not_flown_through: outcomes
            .iter()
            .filter(|o| o.spec.fault.is_some() && !o.flown_through)
            .count(),
        detector: score(outcomes, |o| &o.detector),
        gate: score(outcomes, |o| &o.gate),
    }
}
