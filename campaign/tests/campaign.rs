//! A small detection campaign on the built-in simulator with the shipped calibration: at the
//! goal sizes of the issue each fault is raised within its goal delay and named, fault-free
//! flights raise nothing, and the autopilot-like gate, flown beside, cannot name an actuator.
//! The simulation is deterministic, so the result is the same at every run.

use campaign::flight::fly;
use campaign::flights::{CASES, FlightSpec, PAIRS, SECOND_AFTER_S};
use campaign::run::fly_all;
use campaign::score::report;
use service::settings::{SIMULATOR_CALIBRATION, Settings};
use wire::Alarm;

/// The cases with a goal, and the goal's delay, s.
const GOALS: [(f64, f64); 5] = [
    (15.0, 0.2),
    (0.5, 3.0),
    (1.0, 0.5),
    (30.0, 0.25),
    (0.7, 0.3),
];

#[test]
fn the_goal_faults_are_raised_in_time_and_named_and_fault_free_flights_are_quiet() {
    let settings = Settings::from_toml_str(SIMULATOR_CALIBRATION).unwrap();
    assert!(
        settings.detection.enabled(),
        "the shipped calibration is calibrated"
    );
    let cases: Vec<usize> = GOALS
        .iter()
        .map(|(size, _)| CASES.iter().position(|c| c.size == *size).unwrap())
        .collect();
    let mut specs: Vec<FlightSpec> = (0..2).map(|i| FlightSpec::fault_free(70 + i)).collect();
    // a GPS glitch of 5 m, the least whose alarm must stand while it does
    let glitch_5m = CASES
        .iter()
        .position(|c| c.kind == simulator::scenario::FaultKind::GpsGlitch && c.size == 5.0)
        .unwrap();
    for &case in cases.iter().chain([&glitch_5m]) {
        specs.extend((0..2).map(|i| FlightSpec::faulty(7_000 + 10 * case as u64 + i, case)));
    }
    let outcomes = fly_all(
        &specs,
        0,
        |spec| fly(spec, campaign::flight::Vehicle::Lab, &settings),
        |_| {},
    )
    .unwrap();
    for o in &outcomes[..2] {
        assert!(
            o.detector.intervals().is_empty(),
            "fault-free seed {}: {:?}",
            o.spec.seed,
            o.detector
        );
        assert!(o.fault_free_s > 30.0);
    }
    let report = report(&outcomes, campaign::flights::SeedRange::Development, None);
    for (&case, (_, goal)) in cases.iter().zip(GOALS) {
        let s = &report.detector.cases[case];
        let name = format!("{} {}", s.case.kind.name(), s.case.size);
        assert_eq!(s.flights, 2, "{name}");
        assert_eq!(s.detected, 2, "{name}: {:?}", s.named);
        assert_eq!(s.named[s.case.class.name()], 2, "{name}: {:?}", s.named);
        let delays = s.delay_s.unwrap();
        assert!(
            delays.max <= goal,
            "{name}: {delays:?} over the goal {goal} s"
        );
    }
    // a GPS glitch's alarm stands while the glitch does (the observer follows the jumped fixes
    // within a second; the hold keeps the alarm, which in a hover would clear in between:
    // tests/tests/detection.rs)
    for case in [cases[0], glitch_5m] {
        let s = &report.detector.cases[case];
        assert_eq!(
            (s.flights, s.stood),
            (2, 2),
            "{} m: {:?}",
            s.case.size,
            s.named
        );
    }
    // the gate names the motor's sensor, never the actuator
    let motor = &report.gate.cases[cases[4]];
    assert_eq!(motor.named[Alarm::Actuator.name()], 0);
    assert_eq!(report.fault_free_flights, 2);
    assert!(report.fault_free_hours > 0.0);
    // the JSON report has the fields
    let json = serde_json::to_value(&report).unwrap();
    for key in ["detection_rate", "delay_s", "named", "isolation_rate"] {
        assert!(json["detector"]["cases"][0].get(key).is_some(), "{key}");
    }
    assert!(json["gate"]["false_alarms"]["interval_95"][1].is_number());
}

#[test]
fn a_second_fault_in_another_class_is_named_beside_the_first() {
    let settings = Settings::from_toml_str(SIMULATOR_CALIBRATION).unwrap();
    let pair = |first: usize, second: usize| {
        PAIRS
            .iter()
            .position(|p| (p.first, p.second) == (first, second))
            .unwrap()
    };
    // REPRESENTATIVES' order: gps, baro, accel, gyro, motor
    let named = [pair(0, 3), pair(1, 0), pair(2, 1), pair(4, 0), pair(3, 0)];
    let undecided = pair(3, 4);
    let specs: Vec<FlightSpec> = named
        .iter()
        .chain([&undecided])
        .map(|&p| FlightSpec::two_faults(8_000 + p as u64, p))
        .collect();
    for s in &specs {
        let (first, second) = (&s.fault.as_ref().unwrap().1, &s.second.as_ref().unwrap().1);
        let after = second.start_s - first.start_s;
        assert!(
            (SECOND_AFTER_S.0..SECOND_AFTER_S.1).contains(&after),
            "{after}"
        );
        assert_eq!(
            first.end_s, second.end_s,
            "the first acts until the second ends"
        );
    }
    let outcomes = fly_all(
        &specs,
        0,
        |spec| fly(spec, campaign::flight::Vehicle::Lab, &settings),
        |_| {},
    )
    .unwrap();
    let second_alarm = |o: &campaign::score::FlightOutcome| {
        let onset = o.spec.second.as_ref().unwrap().1.start_s;
        o.detector
            .intervals()
            .iter()
            .find(|a| a.raised_s >= onset)
            .map(|a| (a.class, a.raised_s - onset))
    };
    for (o, &p) in outcomes.iter().zip(&named) {
        let want = PAIRS[p].second_case().class;
        let (class, delay) = second_alarm(o).expect("a second alarm");
        assert_eq!(class, want, "pair {:?}: {:?}", PAIRS[p], o.detector);
        assert!(
            delay <= PAIRS[p].second_goal_s(),
            "pair {:?}: {delay} s",
            PAIRS[p]
        );
        // the first still stood when the second rose
        assert!(o.detector.intervals()[0].class == PAIRS[p].first_case().class);
    }
    // a motor beside gyro noise: the rates are the gyro's, so the accelerometer's step along the
    // thrust is a bias or a lost thrust
    let last = outcomes.last().unwrap();
    assert_eq!(
        second_alarm(last).map(|(c, _)| c),
        Some(Alarm::Unexplained),
        "{:?}",
        last.detector
    );
}
