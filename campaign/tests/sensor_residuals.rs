//! What the sensor residuals show: each of the simulator's faults, at the demo's magnitudes,
//! raises a residual channel of its own sensor at least 3x over the same flight without it (RMS
//! or largest value in the fault's window), and the fault-free flight's residuals stay small.

use campaign::flight::{ResidualWindow, residuals_in_window};
use observer::output::Output;
use service::settings::Settings;
use simulator::mission::Mission;
use simulator::scenario::{FaultKind, Scenario};
use simulator::simulation::SimSettings;

/// The fault's window here: from 35 s (on the first leg of the square) for 15 s.
const WINDOW: (f64, f64) = (35.0, 50.0);

fn flown(sim: &SimSettings, settings: &Settings, scenario: Scenario) -> ResidualWindow {
    residuals_in_window(sim, Mission::default(), scenario, settings, WINDOW).unwrap()
}

/// A built-in fault, moved into [`WINDOW`].
fn fault(name: &str) -> Scenario {
    let mut s = Scenario::builtin(name).unwrap();
    s.fault[0].start_s = WINDOW.0;
    s.fault[0].end_s = Some(WINDOW.1);
    s
}

#[test]
fn every_fault_raises_a_residual_of_its_own_sensor_three_times() {
    let sim = SimSettings::default();
    let settings = Settings {
        vehicle: sim.airframe.observer_params(),
        ..Settings::default()
    };
    let clean = flown(&sim, &settings, Scenario::default());
    assert!(
        clean.frames > 17_000,
        "{} frames in the window",
        clean.frames
    );
    // fault-free, the residuals sit at the sensors' noise and the model's error
    for (channel, bound) in [
        (Output::GpsN, 0.5),
        (Output::BaroAlt, 0.5),
        (Output::GyroX, 0.05),
        (Output::AccelZ, 0.5),
        (Output::AhrsYaw, 0.01),
    ] {
        let rms = clean.rms(channel.index());
        assert!(rms < bound, "{channel}: fault-free RMS {rms}");
    }
    let own: [(&str, &[Output]); 5] = [
        ("gps-glitch", &[Output::GpsN, Output::GpsE]),
        ("accel-bias", &[Output::AccelX, Output::AccelY]),
        ("gyro-noise", &[Output::GyroX, Output::GyroY, Output::GyroZ]),
        ("baro-drift", &[Output::BaroAlt]),
        // no sensor of its own: the PWM-driven model sees the torque it does not get
        ("motor", &[Output::GyroX, Output::GyroY, Output::AccelZ]),
    ];
    for (name, channels) in own {
        let scenario = fault(name);
        assert_eq!(scenario.fault[0].kind == FaultKind::Motor, name == "motor");
        let faulty = flown(&sim, &settings, scenario);
        let rise = channels
            .iter()
            .map(|c| {
                let i = c.index();
                (faulty.rms(i) / clean.rms(i)).max(faulty.max(i) / clean.max(i))
            })
            .fold(0.0, f64::max);
        assert!(rise >= 3.0, "{name}: its own channels rise {rise:.2}x");
    }
}
