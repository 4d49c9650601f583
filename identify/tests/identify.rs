//! Identification against the built-in simulator, whose airframe is not the observer's model:
//! vehicles 20-30 % away from the lab drone on every parameter, flown 5 minutes, are found
//! within 3 % on each ratio a flight can tell apart.

use identify::{Flight, RATIOS, identify, ratios};
use simulator::airframe::Airframe;
use simulator::mission::{Mission, Plan};
use simulator::scenario::Scenario;
use simulator::simulation::{SimSettings, Simulation};
use simulator::wind::WindSpec;

/// The shipped vehicles 20-30 % away from the lab drone on every parameter, both ways.
const VEHICLES: [(&str, &str); 2] = [
    (
        "heavier",
        include_str!("../../calibration/vehicles/heavier.toml"),
    ),
    (
        "lighter",
        include_str!("../../calibration/vehicles/lighter.toml"),
    ),
];

/// Frames of random missions of `airframe` in wind, until `seconds` of flight.
fn flights(airframe: &Airframe, seconds: f64) -> Vec<Vec<wire::Frame>> {
    let mut out = Vec::new();
    let mut flown = 0.0;
    for seed in 31.. {
        let sim = SimSettings {
            airframe: airframe.clone(),
            seed,
            wind: WindSpec {
                speed: 3.0,
                direction_deg: 40.0 * seed as f64,
                turbulence: 0.5,
                ..WindSpec::default()
            },
            ..SimSettings::default()
        };
        let mut simulation =
            Simulation::new(&sim, Mission::new(Plan::random(seed)), Scenario::default());
        let mut frames = Vec::new();
        while !simulation.finished() && flown < seconds {
            frames.push(simulation.step());
            flown += 1.0 / f64::from(sim.rate_hz);
        }
        out.push(frames);
        if flown >= seconds {
            break;
        }
    }
    out
}

#[test]
fn vehicles_thirty_percent_off_are_identified_within_three_percent_from_five_minutes() {
    let prior = Airframe::default().observer_params();
    for (name, text) in VEHICLES {
        let airframe = Airframe::from_toml_str(text).unwrap();
        let truth = ratios(&airframe.observer_params());
        // every parameter the observer models is 20-30 % off the lab drone's
        let lab = Airframe::default();
        let [ix, iy, iz] = airframe.inertia;
        for (value, lab) in [
            (airframe.mass, lab.mass),
            (ix, lab.inertia[0]),
            (iy, lab.inertia[1]),
            (iz, lab.inertia[2]),
            (airframe.thrust_coefficient, lab.thrust_coefficient),
            (airframe.power_coefficient, lab.power_coefficient),
            (airframe.motor_time_constant, lab.motor_time_constant),
            (airframe.linear_drag, lab.linear_drag),
            (airframe.angular_drag, lab.angular_drag),
        ] {
            let off = (value / lab - 1.0).abs();
            assert!(
                (0.195..=0.305).contains(&off),
                "{name}: {value} against {lab}"
            );
        }
        let flights: Vec<Flight> = flights(&airframe, 300.0)
            .into_iter()
            .map(|f| Flight::new(f, &prior))
            .collect();
        let found = identify(&flights, &prior).unwrap();
        let mut report = format!("{name}:\n");
        for (e, t) in found.estimates.iter().zip(truth) {
            report += &format!(
                "{}: {:.5} +- {:.5} (truth {t:.5}, prior {:.5})\n",
                e.name, e.value, e.sigma, e.prior
            );
        }
        eprintln!(
            "{report}delays {:?} frames, explained {:?}, {:.0} s airborne",
            found.delay_frames, found.explained, found.airborne_s
        );
        // the simulator's sensors read the rotors 2 frames late (accelerometer), 1 (gyro)
        assert_eq!(found.delay_frames, [2, 1], "{report}");
        // the ratios the issue names (the rate dampings are tiny and not among them)
        for (k, (ratio, _)) in RATIOS.iter().enumerate().take(7) {
            let e = found.estimates[k];
            assert!(
                (e.value / truth[k] - 1.0).abs() < 0.03,
                "{name}, {ratio}: {} against {}\n{report}",
                e.value,
                truth[k]
            );
        }
    }
}
