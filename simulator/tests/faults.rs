//! Each of the report's faults changes its own sensor, exactly as specified, and nothing else:
//! two sensor suites with the same seed read the same flight, one with the fault.

use simulator::mission::Mission;
use simulator::scenario::{Fault, FaultKind, Scenario};
use simulator::sensors::{Readings, SensorSpec, Sensors};
use simulator::simulation::{SimSettings, Simulation};

const RATE: f64 = 1200.0;

/// Readings over 12 s of a real flight (take-off), with and without `fault`, and the times.
fn read_both(fault: Fault) -> Vec<(f64, Readings, Readings)> {
    let mut sim = Simulation::new(
        &SimSettings::default(),
        Mission::default(),
        Scenario::default(),
    );
    let spec = SensorSpec::default();
    let (mut clean, mut faulty) = (Sensors::new(&spec, 9), Sensors::new(&spec, 9));
    let scenario = Scenario { fault: vec![fault] };
    let none = Scenario::default();
    let mut out = Vec::new();
    for k in 0..(12.0 * RATE) as usize {
        let t = k as f64 / RATE;
        sim.step();
        let body = *sim.body();
        let throttle = 0.6;
        out.push((
            t,
            clean.read(t, &body, throttle, &none),
            faulty.read(t, &body, throttle, &scenario),
        ));
    }
    out
}

fn fault(kind: FaultKind, value: [f64; 3]) -> Fault {
    Fault {
        kind,
        value,
        start_s: 4.0,
        ramp_s: 1.0,
        end_s: Some(9.0),
    }
}

fn bits(v: &nalgebra::Vector3<f64>) -> [u64; 3] {
    [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()]
}

/// Everything but the named parts is bit for bit the same.
fn assert_same_except(a: &Readings, b: &Readings, gps: bool, accel: bool, gyro: bool, baro: bool) {
    if !gyro {
        assert_eq!(a.gyro.map(|g| bits(&g)), b.gyro.map(|g| bits(&g)));
    }
    if !accel {
        assert_eq!(a.accel.map(|g| bits(&g)), b.accel.map(|g| bits(&g)));
    }
    if !gps {
        assert_eq!(a.gps, b.gps);
    } else {
        assert_eq!(
            a.gps.map(|f| bits(&f.velocity)),
            b.gps.map(|f| bits(&f.velocity))
        );
    }
    if !baro {
        assert_eq!(a.baro_altitude.to_bits(), b.baro_altitude.to_bits());
    }
    assert_eq!(a.compass_yaw.to_bits(), b.compass_yaw.to_bits());
    assert_eq!(a.gps_fresh, b.gps_fresh);
}

#[test]
fn a_gps_glitch_offsets_the_gps_position_in_metres_and_nothing_else() {
    let f = fault(FaultKind::GpsGlitch, [15.0, -4.0, 2.0]);
    let mut fix_time = 0.0;
    for (t, a, b) in read_both(f.clone()) {
        assert_same_except(&a, &b, true, false, false, false);
        // the glitch enters with each 5 Hz fix
        if a.gps_fresh {
            fix_time = t;
        }
        let (pa, pb) = (a.gps.unwrap().position, b.gps.unwrap().position);
        let want = nalgebra::Vector3::from(f.value) * f.level(fix_time);
        assert!(
            (pb - pa - want).norm() < 1e-9,
            "t {t}: {:?} against {want:?}",
            pb - pa
        );
    }
}

#[test]
fn an_accelerometer_bias_adds_to_both_imus_and_nothing_else() {
    let f = fault(FaultKind::AccelBias, [1.5, -1.0, 0.25]);
    for (t, a, b) in read_both(f.clone()) {
        assert_same_except(&a, &b, false, true, false, false);
        let want = nalgebra::Vector3::from(f.value) * f.level(t);
        for imu in 0..2 {
            assert!(
                (b.accel[imu] - a.accel[imu] - want).norm() < 1e-12,
                "t {t} imu {imu}"
            );
        }
    }
}

#[test]
fn gyro_noise_is_uniform_in_deg_per_s_scaled_by_throttle_and_nothing_else() {
    let f = fault(FaultKind::GyroNoise, [30.0, 0.0, 0.0]);
    let bound = 30f64.to_radians() * 0.6;
    let (mut largest, mut sum, mut n) = (0.0f64, 0.0, 0.0);
    for (t, a, b) in read_both(f.clone()) {
        assert_same_except(&a, &b, false, false, true, false);
        for imu in 0..2 {
            let d = b.gyro[imu] - a.gyro[imu];
            if !f.active(t) {
                assert_eq!(d.norm(), 0.0, "t {t}");
            } else if f.level(t) == 1.0 {
                assert!(d.amax() <= bound + 1e-12, "t {t}: {d:?}");
                largest = largest.max(d.amax());
                sum += d.sum();
                n += 3.0;
            }
        }
    }
    // uniform over +-bound: it reaches near the bound, and averages out
    assert!(largest > 0.98 * bound, "{largest} of {bound}");
    assert!((sum / n).abs() < 0.02 * bound, "mean {}", sum / n);
}

#[test]
fn baro_drift_integrates_metres_per_second_and_nothing_else() {
    let f = fault(FaultKind::BaroDrift, [0.5, 0.0, 0.0]);
    let readings = read_both(f.clone());
    let drift = |t: f64| {
        let (_, a, b) = readings.iter().find(|(s, ..)| *s >= t).unwrap();
        b.baro_altitude - a.baro_altitude
    };
    for (_, a, b) in &readings {
        assert_same_except(a, b, false, false, false, true);
    }
    assert!(drift(3.9).abs() < 1e-12);
    // 0.5 m/s at full level from 5 s to 9 s: 2 m, integrated in 10 ms steps
    assert!(
        (drift(9.0) - drift(5.0) - 2.0).abs() < 0.006,
        "{}",
        drift(9.0) - drift(5.0)
    );
    // the ramp second adds half of that rate
    assert!(
        (drift(5.0) - drift(4.0) - 0.25).abs() < 0.006,
        "{}",
        drift(5.0) - drift(4.0)
    );
    // after the end the altitude error stays where it drifted to
    assert!((drift(11.0) - drift(9.0)).abs() < 1e-9);
}
