//! The model-fit check on flights of the built-in simulator: the lab drone observed with its own
//! model says nothing; another airframe observed with the lab drone's model, or the lab drone
//! with a model as the wrong datasheets of the issue had it, is said once, naming what is off,
//! and an `unexplained` alarm stands from then on instead of sensor alarms.

use campaign::flight::{Vehicle, fly_with};
use campaign::flights::FlightSpec;
use observer::model_fit::Misfit;
use observer::params::Params;
use service::settings::{SIMULATOR_CALIBRATION, Settings};
use simulator::airframe::Airframe;
use wire::Alarm;

/// What a fault-free flight of `seed` said: the misfits with their flight times, and the
/// alarms raised (class, s).
struct Flown {
    misfits: Vec<(f64, Misfit)>,
    raised: Vec<(Alarm, f64)>,
}

fn flown(seed: u64, airframe: &Airframe, model: &Params) -> Flown {
    let mut settings = Settings::from_toml_str(SIMULATOR_CALIBRATION).unwrap();
    settings.vehicle = model.clone();
    let mut f = Flown {
        misfits: Vec::new(),
        raised: Vec::new(),
    };
    let spec = FlightSpec::fault_free(seed);
    fly_with(&spec, Vehicle::Other(airframe), &settings, |answer| {
        let p = answer.processed;
        let t = p.residual.time_us as f64 * 1e-6;
        if let Some(m) = p.misfit {
            f.misfits.push((t, m));
        }
        if let Some(class) = p.decision.raised {
            f.raised.push((class, t));
        }
    })
    .unwrap();
    f
}

fn lab() -> Params {
    Airframe::default().observer_params()
}

fn vehicle(toml: &str) -> Airframe {
    Airframe::from_toml_str(toml).unwrap()
}

/// The ratio a misfit reports.
fn ratio(m: &Misfit) -> f64 {
    match *m {
        Misfit::Thrust { ratio } | Misfit::Torque { ratio, .. } => ratio,
    }
}

/// Said once, within `by_s` of flight, and after it no alarm but the `unexplained` one.
fn said_once(f: &Flown, by_s: f64, what: &str) -> Misfit {
    assert_eq!(f.misfits.len(), 1, "{what}: {:?}", f.misfits);
    let (at, misfit) = f.misfits[0];
    assert!(at < by_s, "{what}: said at {at} s");
    let after: Vec<&(Alarm, f64)> = f.raised.iter().filter(|(_, t)| *t >= at).collect();
    assert!(
        after.len() == 1 && after[0].0 == Alarm::Unexplained && after[0].1 - at < 0.01,
        "{what}: {:?}",
        f.raised
    );
    misfit
}

#[test]
fn the_lab_drone_with_its_own_model_or_one_three_percent_off_is_never_said_to_misfit() {
    for seed in 300..304 {
        let f = flown(seed, &Airframe::default(), &lab());
        assert!(
            f.misfits.is_empty() && f.raised.is_empty(),
            "seed {seed}: {:?} {:?}",
            f.misfits,
            f.raised
        );
    }
    // a vehicle 25 % off the lab drone, observed with its own model 3 % off (as identify
    // gives it back): nothing said
    let heavier = vehicle(include_str!("../../calibration/vehicles/heavier.toml"));
    let mut model = heavier.observer_params();
    model.inertia = model.inertia.map(|i| i * 1.03);
    model.mass *= 0.97;
    let f = flown(300, &heavier, &model);
    assert!(f.misfits.is_empty(), "{:?}", f.misfits);
}

#[test]
fn another_vehicle_or_a_wrong_datasheet_is_said_once_with_what_is_off() {
    // the shipped vehicles, 20-30 % off the lab drone, observed with the lab drone's model
    for (name, toml) in [
        (
            "heavier",
            include_str!("../../calibration/vehicles/heavier.toml"),
        ),
        (
            "lighter",
            include_str!("../../calibration/vehicles/lighter.toml"),
        ),
    ] {
        let f = flown(300, &vehicle(toml), &lab());
        let misfit = said_once(&f, 30.0, name);
        assert!((ratio(&misfit) - 1.0).abs() > 0.2, "{name}: {misfit}");
    }
    // the lab drone with the inertia 20 % high in its model: the torque per unit inertia reads
    // 1.2 times the model's
    let mut heavy_inertia = lab();
    heavy_inertia.inertia = heavy_inertia.inertia.map(|i| i * 1.2);
    let misfit = said_once(
        &flown(300, &Airframe::default(), &heavy_inertia),
        30.0,
        "inertia",
    );
    assert!(
        matches!(misfit, Misfit::Torque { .. }) && (ratio(&misfit) - 1.2).abs() < 0.05,
        "{misfit}"
    );
    // the motors twice as slow in the model
    let mut slow = lab();
    slow.motor_time_constant *= 2.0;
    said_once(&flown(300, &Airframe::default(), &slow), 30.0, "motor lag");
    // the mass 20 % high: the thrust per unit mass reads 1.2 times the model's; 10 % is ridden
    // out (no alarm, nothing said)
    for (factor, said) in [(1.2, true), (1.1, false)] {
        let mut heavy = lab();
        heavy.mass *= factor;
        let f = flown(300, &Airframe::default(), &heavy);
        if said {
            let misfit = said_once(&f, 30.0, "mass");
            assert!(
                matches!(misfit, Misfit::Thrust { .. }) && (ratio(&misfit) - factor).abs() < 0.05,
                "{misfit}"
            );
        } else {
            assert!(f.misfits.is_empty(), "{:?}", f.misfits);
        }
    }
}

#[test]
fn a_calibration_on_flights_the_model_does_not_fit_is_refused() {
    let heavier = vehicle(include_str!("../../calibration/vehicles/heavier.toml"));
    let mut settings = Settings::from_toml_str(SIMULATOR_CALIBRATION).unwrap();
    settings.vehicle = lab();
    let learnt = service::calibrate::calibrate(&settings, 1200.0, 2, 0, |i, settings, each| {
        fly_with(
            &FlightSpec::fault_free(900_000_000 + i as u64),
            Vehicle::Other(&heavier),
            settings,
            |answer| each(answer.processed),
        )
    });
    let error = learnt.unwrap_err().to_string();
    assert!(
        error.starts_with("flight 0: the model does not fit the vehicle flown: the ")
            && error.contains("sitl-observer identify"),
        "{error}"
    );
}
