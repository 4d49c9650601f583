//! The detector on synthetic flights whose residuals and measurements are built here: a vehicle
//! on a steady climbing track, a 5 Hz GPS with lag, a barometer, and each sensor channel's
//! residual as correlated noise of its own level. Calibrated from fault-free flights with the
//! calibration's own two passes, it must stay quiet on other fault-free flights, raise each fault
//! within its window and name its class, and the calibration must refuse bad flights.

use observer::detection::calibration::{Calibration, CalibrationError};
use observer::detection::detector::{Decision, Detector, Sample};
use observer::detection::gate::Gate;
use observer::detection::settings::DetectionSettings;
use observer::detection::signal::Signal;
use observer::output::Sensor::{Accel, Ahrs, Baro, Gps, Gyro, Truth};
use observer::output::{N_OUTPUTS, Output};
use wire::Alarm;

const RATE: f64 = 1200.0;
const FIX_EVERY: u64 = 240;
const GPS_LAG_S: f64 = 0.2;

/// A deterministic normal stream (xorshift and Box-Muller).
struct Normal(u64);

impl Normal {
    fn new(seed: u64) -> Normal {
        Normal(seed.wrapping_add(1).wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1)
    }

    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    fn next(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// What is injected, from `onset` s.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Injected {
    None,
    GpsGlitch,
    BaroDrift,
    AccelBias,
    GyroNoise,
    Motor,
    AhrsOffset,
    /// The model itself wrong: the GPS, barometer and accelerometer residuals shift together.
    Broken,
    /// The barometer's residual shifted by an estimate a glitch pulled (no barometer fault: its
    /// measurement and the GPS height agree).
    PulledHeight,
    /// A bias of 0.2 m/s^2 on the accelerometer's z (along the thrust) that the observer's
    /// residuals do not show (it follows it): only the GPS velocity disagrees.
    ThrustBias,
}

/// The fault-free residual level of a sensor channel.
fn sigma(o: Output) -> f64 {
    match o.sensor() {
        Gps => 0.3,
        Baro => 0.15,
        Gyro => 0.002,
        Accel => 0.1,
        Ahrs => 0.004,
        Truth => unreachable!(),
    }
}

/// One synthetic flight of `seconds`, with `fault` over `window` s, frame by frame, its IMU read
/// every frame.
fn flight(
    seed: u64,
    seconds: f64,
    fault: Injected,
    window: (f64, f64),
    each: impl FnMut(u64, &[f64; N_OUTPUTS], &[f64; N_OUTPUTS]),
) {
    sampled_flight(seed, seconds, fault, window, 1, each)
}

/// [`flight`] with the IMU (gyro, accelerometer, attitude) read every `imu_every` frames, as
/// ArduPilot's loop reads it (SITL's physics at 1200 Hz, the loop at 300 Hz): between two reads
/// its measurements, their noise and its residuals hold.
fn sampled_flight(
    seed: u64,
    seconds: f64,
    fault: Injected,
    window: (f64, f64),
    imu_every: u64,
    each: impl FnMut(u64, &[f64; N_OUTPUTS], &[f64; N_OUTPUTS]),
) {
    faulty_flight(seed, seconds, &[(fault, window)], imu_every, each)
}

/// [`sampled_flight`] with each of `faults` over its window (s).
fn faulty_flight(
    seed: u64,
    seconds: f64,
    faults: &[(Injected, (f64, f64))],
    imu_every: u64,
    mut each: impl FnMut(u64, &[f64; N_OUTPUTS], &[f64; N_OUTPUTS]),
) {
    // the IMU's noise a stream of its own: how often it is read changes nothing else
    let (mut noise, mut imu_noise) = (Normal::new(seed), Normal::new(seed ^ 0x5eed_0000));
    let frames = (seconds * RATE) as u64;
    // a track that speeds up and slows down on each axis, climbing and sinking
    let (mean, swing, omega) = ([3.0, -2.0, -0.8], [4.0, 3.0, 2.5], [0.21, 0.13, 0.3]);
    let position = |t: f64| -> [f64; 3] {
        std::array::from_fn(|i| mean[i] * t + swing[i] * (omega[i] * t).sin())
    };
    let velocity = |t: f64| -> [f64; 3] {
        std::array::from_fn(|i| mean[i] + swing[i] * omega[i] * (omega[i] * t).cos())
    };
    // what the accelerometer reads (body axes level with the world's): the acceleration less
    // gravity
    let specific_force = |t: f64| -> [f64; 3] {
        let mut f: [f64; 3] =
            std::array::from_fn(|i| -swing[i] * omega[i] * omega[i] * (omega[i] * t).sin());
        f[2] -= 9.80665;
        f
    };
    let start = [10.0, -5.0, -30.0];
    let mut correlated = [0.0; 16];
    let (mut gps_p, mut gps_v) = ([f64::NAN; 3], [f64::NAN; 3]);
    let mut glitched = false;
    // the IMU's last read: its residuals and its measurements
    let (mut imu, mut imu_y) = ([0.0; N_OUTPUTS], [0.0; N_OUTPUTS]);
    for k in 0..frames {
        let read = k % imu_every == 0;
        let t = k as f64 / RATE;
        // the time since `fault`'s onset, while it acts
        let acting = |fault: Injected| {
            faults
                .iter()
                .find(|(f, (onset, end))| *f == fault && (*onset..*end).contains(&t))
                .map(|(_, (onset, _))| t - onset)
        };
        let mut y = [f64::NAN; N_OUTPUTS];
        let mut r = [f64::NAN; N_OUTPUTS];
        if k % FIX_EVERY == 0 {
            let (p, v) = (position(t - GPS_LAG_S), velocity(t - GPS_LAG_S));
            for i in 0..3 {
                gps_p[i] = start[i] + p[i] + 0.15 * noise.next();
                gps_v[i] = v[i] + 0.05 * noise.next();
            }
            glitched = acting(Injected::GpsGlitch).is_some();
            if glitched {
                gps_p[0] += 5.0;
            }
        }
        y[..3].copy_from_slice(&gps_p);
        y[3..6].copy_from_slice(&gps_v);
        let d = start[2] + position(t)[2];
        y[Output::BaroAlt.index()] =
            -d + 0.1 * noise.next() + acting(Injected::BaroDrift).map_or(0.0, |since| 0.5 * since);
        for (i, o) in Output::SENSORS.iter().enumerate() {
            let on_imu = !matches!(o.sensor(), Baro | Gps);
            if on_imu && !read {
                // the last read holds: its residual, and its measurement
                r[i] = imu[i];
                y[i] = imu_y[i];
                continue;
            }
            // lag-1 correlation 0.97, stationary level sigma(o)
            let stream = if on_imu { &mut imu_noise } else { &mut noise };
            correlated[i] = 0.97 * correlated[i] + (1.0f64 - 0.97 * 0.97).sqrt() * stream.next();
            r[i] = sigma(*o) * correlated[i];
            if on_imu {
                if acting(Injected::GyroNoise).is_some() && o.sensor() == Gyro {
                    r[i] += 0.05 * imu_noise.next();
                }
                // the accelerometer reads the specific force (and a bias), the others their
                // residual
                y[i] = r[i];
                if o.sensor() == Accel {
                    let axis = i - Output::AccelX.index();
                    y[i] += specific_force(t)[axis];
                    if axis == 0 && acting(Injected::AccelBias).is_some() {
                        y[i] += 1.0;
                    }
                    if axis == 2 && acting(Injected::ThrustBias).is_some() {
                        y[i] += 0.2;
                    }
                }
                (imu[i], imu_y[i]) = (r[i], y[i]);
            }
        }
        for (fault, _) in faults {
            let Some(since) = acting(*fault) else {
                continue;
            };
            match fault {
                // the observer's estimate follows the glitch half-way
                Injected::GpsGlitch if glitched => r[0] -= 2.5,
                Injected::BaroDrift => r[Output::BaroAlt.index()] -= 0.25 * since,
                Injected::AccelBias => r[Output::AccelX.index()] -= 1.0,
                Injected::Motor => {
                    r[Output::GyroX.index()] += 0.1 * (since / 0.05).min(1.0);
                    r[Output::AccelZ.index()] += 0.7;
                }
                Injected::AhrsOffset => r[Output::AhrsRoll.index()] += 0.05,
                Injected::PulledHeight => r[Output::BaroAlt.index()] += (since / 0.5).min(1.0),
                Injected::Broken => {
                    r[Output::GpsVn.index()] += 1.5;
                    r[Output::BaroAlt.index()] += 2.0;
                    r[Output::AccelX.index()] += 1.0;
                }
                _ => {}
            }
        }
        each(k * 1_000_000 / RATE as u64, &y, &r);
    }
}

/// A frame the observer took.
fn taken<'a>(
    t: u64,
    restarted: bool,
    y: &'a [f64; N_OUTPUTS],
    r: &'a [f64; N_OUTPUTS],
) -> Sample<'a> {
    Sample {
        time_us: t,
        tested: true,
        restarted,
        resumed: false,
        y,
        r,
    }
}

/// No fault.
const NEVER: (f64, f64) = (f64::INFINITY, f64::INFINITY);

/// The calibration of three fault-free flights of 60 s. Three minutes of flight show less of the
/// tails than the shipped calibration's five hours: their thresholds take a wider margin.
fn calibrated() -> DetectionSettings {
    calibrated_reading_imu_every(1)
}

/// [`calibrated`] on flights that read the IMU every `imu_every` frames.
fn calibrated_reading_imu_every(imu_every: u64) -> DetectionSettings {
    let shape = DetectionSettings {
        margin: 1.5,
        false_alarms_per_hour: 0.0,
        ..DetectionSettings::default()
    };
    let mut c = Calibration::new(&shape, RATE, Output::SENSORS).unwrap();
    for pass in 0..2 {
        if pass == 1 {
            c.second_pass().unwrap();
        }
        for seed in 0..3 {
            c.begin_flight(seed as usize);
            sampled_flight(seed, 60.0, Injected::None, NEVER, imu_every, |t, y, r| {
                c.add(taken(t, t == 0, y, r))
            });
            c.end_flight();
        }
    }
    c.finish().unwrap()
}

/// The alarms a detector raised in a flight: (time s, class).
fn raised(
    settings: &DetectionSettings,
    seed: u64,
    fault: Injected,
    onset: f64,
) -> Vec<(f64, Alarm)> {
    raised_reading_imu_every(settings, seed, fault, onset, 1)
}

/// [`raised`] in a flight that reads the IMU every `imu_every` frames.
fn raised_reading_imu_every(
    settings: &DetectionSettings,
    seed: u64,
    fault: Injected,
    onset: f64,
    imu_every: u64,
) -> Vec<(f64, Alarm)> {
    let mut detector = Detector::new(settings, Output::SENSORS).unwrap();
    let mut out = Vec::new();
    let window = (onset, f64::INFINITY);
    sampled_flight(seed, 40.0, fault, window, imu_every, |t, y, r| {
        if let Some(c) = detector.update(taken(t, t == 0, y, r)).raised {
            out.push((t as f64 * 1e-6, c));
        }
    });
    out
}

#[test]
fn calibration_learns_levels_and_the_gps_lag() {
    let s = calibrated();
    assert_eq!(s.rate_hz, RATE);
    assert_eq!(
        s.channel.len(),
        21,
        "16 sensor channels and 5 structured residuals"
    );
    let gyro = s.channel["gyro_x"];
    assert!((gyro.sigma / 0.002 - 1.0).abs() < 0.1, "{}", gyro.sigma);
    assert!(
        (s.gps_lag_s - GPS_LAG_S).abs() < 0.03,
        "lag {}",
        s.gps_lag_s
    );
    // thresholds are the fault-free maxima times the margin, above the floors
    assert!(s.channel.values().all(|c| c.jump >= 4.0 && c.cusum >= 10.0));
    s.validate().unwrap();
}

#[test]
fn fault_free_flights_raise_no_alarm() {
    let s = calibrated();
    for seed in 10..16 {
        let alarms = raised(&s, seed, Injected::None, f64::INFINITY);
        assert!(alarms.is_empty(), "seed {seed}: {alarms:?}");
    }
}

#[test]
fn each_fault_is_raised_within_its_window_and_named() {
    let s = calibrated();
    let onset = 20.0;
    for (fault, class, within) in [
        (Injected::GpsGlitch, Alarm::Gps, 0.3),
        (Injected::BaroDrift, Alarm::Baro, 5.0),
        (Injected::AccelBias, Alarm::Accel, 0.5),
        (Injected::GyroNoise, Alarm::Gyro, 0.25),
        (Injected::Motor, Alarm::Actuator, 0.3),
        (Injected::AhrsOffset, Alarm::Attitude, 0.5),
        (Injected::Broken, Alarm::Unexplained, 0.5),
    ] {
        for seed in [21, 22] {
            let alarms = raised(&s, seed, fault, onset);
            let first = alarms.first().copied();
            let Some((t, named)) = first else {
                panic!("{fault:?} seed {seed}: no alarm");
            };
            assert!(
                (onset..onset + within).contains(&t),
                "{fault:?} seed {seed}: raised at {t} s"
            );
            assert_eq!(named, class, "{fault:?} seed {seed}");
        }
    }
}

#[test]
fn an_imu_read_at_the_autopilots_loop_rate_keeps_its_noise_test() {
    // SITL's physics at 1200 Hz, its loop (which reads the IMU) at 300 Hz: between two reads
    // the steps are zero, and the sensor's new samples carry the noise
    let s = calibrated_reading_imu_every(4);
    for seed in 10..13 {
        let alarms = raised_reading_imu_every(&s, seed, Injected::None, f64::INFINITY, 4);
        assert!(alarms.is_empty(), "seed {seed}: {alarms:?}");
    }
    let onset = 20.0;
    for seed in [21, 22] {
        let alarms = raised_reading_imu_every(&s, seed, Injected::GyroNoise, onset, 4);
        match alarms.first() {
            Some(&(t, named)) => {
                assert!((onset..onset + 0.25).contains(&t), "seed {seed}: at {t} s");
                assert_eq!(named, Alarm::Gyro, "seed {seed}: {alarms:?}");
            }
            None => panic!("seed {seed}: gyro noise raised no alarm"),
        }
    }
}

#[test]
fn the_transient_after_lost_frames_raises_no_alarm_when_the_tests_are_told() {
    // 50 frames lost at 20 s; the observer, stepped across them with inputs it did not see,
    // leaves a transient on the rates and the accelerations that decays with its poles
    let s = calibrated();
    let (lost_from, lost_to) = ((20.0 * RATE) as u64, (20.0 * RATE) as u64 + 50);
    let alarms = |told: bool| {
        let mut detector = Detector::new(&s, Output::SENSORS).unwrap();
        let mut raised = Vec::new();
        let mut k = 0;
        flight(40, 40.0, Injected::None, NEVER, |t, y, r| {
            k += 1;
            let frame = k - 1;
            if (lost_from..lost_to).contains(&frame) {
                return;
            }
            let mut r = *r;
            if frame >= lost_to {
                let since = (frame - lost_to) as f64 / RATE;
                for (o, size) in [(Output::GyroZ, 0.05), (Output::AccelX, 1.0)] {
                    r[o.index()] += size * (-12.0 * since).exp();
                }
            }
            let sample = Sample {
                resumed: told && frame == lost_to,
                ..taken(t, t == 0, y, &r)
            };
            if let Some(c) = detector.update(sample).raised {
                raised.push((t as f64 * 1e-6, c));
            }
        });
        raised
    };
    assert!(
        !alarms(false).is_empty(),
        "the transient is one the tests see"
    );
    assert_eq!(
        alarms(true),
        vec![],
        "told of the lost frames, they wait it out"
    );
}

#[test]
fn a_warm_up_whose_gps_steps_disagree_with_their_velocity_leaves_the_gps_step_test_unbiased() {
    // through the warm-up (a take-off's first acceleration), each fix's north velocity lags its
    // position by 10 m/s, so that its step disagrees by 2 m; then the fixes agree again: the GPS step's
    // baseline, the calibrated mean, is not learnt from those few fixes, so the agreeing fixes
    // after them raise nothing
    let s = calibrated();
    let lagging = (s.warmup_s * RATE) as u64 - FIX_EVERY;
    let mut detector = Detector::new(&s, Output::SENSORS).unwrap();
    let mut raised = Vec::new();
    let mut k = 0;
    flight(41, 30.0, Injected::None, NEVER, |t, y, r| {
        let mut y = *y;
        if k < lagging {
            y[Output::GpsVn.index()] -= 10.0;
        }
        k += 1;
        if let Some(c) = detector.update(taken(t, t == 0, &y, r)).raised {
            raised.push((t as f64 * 1e-6, c));
        }
    });
    assert_eq!(raised, vec![]);
}

/// Each raise of a flight with `faults`: when, the class, its candidates, and the evidence.
fn raises(
    settings: &DetectionSettings,
    seed: u64,
    faults: &[(Injected, (f64, f64))],
) -> Vec<(f64, Alarm, u64, Decision)> {
    let mut detector = Detector::new(settings, Output::SENSORS).unwrap();
    let mut out = Vec::new();
    faulty_flight(seed, 40.0, faults, 1, |t, y, r| {
        let d = detector.update(taken(t, t == 0, y, r));
        if let Some(c) = d.raised {
            out.push((t as f64 * 1e-6, c, d.candidates, d));
        }
    });
    out
}

#[test]
fn a_second_fault_beside_a_standing_alarm_is_tested_and_named() {
    let s = calibrated();
    let (first_at, second_at) = (20.0, 26.0);
    for (first, second, class, within) in [
        (Injected::GpsGlitch, Injected::GyroNoise, Alarm::Gyro, 0.25),
        (Injected::GyroNoise, Injected::GpsGlitch, Alarm::Gps, 0.3),
        (Injected::BaroDrift, Injected::AccelBias, Alarm::Accel, 0.5),
        (Injected::AccelBias, Injected::BaroDrift, Alarm::Baro, 5.0),
        (Injected::Motor, Injected::GpsGlitch, Alarm::Gps, 0.3),
    ] {
        let faults = [(first, (first_at, 40.0)), (second, (second_at, 40.0))];
        let raised = raises(&s, 23, &faults);
        let (t, named, _, d) = raised
            .iter()
            .find(|(t, ..)| *t >= second_at)
            .unwrap_or_else(|| panic!("{first:?} then {second:?}: no second alarm: {raised:?}"));
        assert_eq!(*named, class, "{first:?} then {second:?}: {raised:?}");
        assert!(
            *t < second_at + within,
            "{first:?} then {second:?}: at {t} s"
        );
        assert_ne!(
            d.alarms & !class.bit(),
            0,
            "{first:?} then {second:?}: the first still stands"
        );
        let e = d.evidence.expect("a raise says what opened it");
        assert!(e.statistic >= e.threshold, "{e:?}");
        // the first fault's alarm came first, before the second's onset
        assert!(raised[0].0 < second_at, "{raised:?}");
    }
}

#[test]
fn a_standing_alarms_consequences_raise_no_second() {
    // a glitch whose pulled estimate shifts the barometer's residual: the shift is the
    // glitch's, not a barometer's fault (its measurement and the GPS height agree)
    let s = calibrated();
    let faults = [
        (Injected::GpsGlitch, (20.0, 40.0)),
        (Injected::PulledHeight, (20.5, 40.0)),
    ];
    let raised = raises(&s, 24, &faults);
    assert!(
        matches!(raised.as_slice(), [(_, Alarm::Gps, ..)]),
        "{raised:?}"
    );
}

#[test]
fn unexplained_names_both_candidates_when_a_standing_alarm_hides_what_tells_them_apart() {
    // a noisy gyro hides the rates' response to a lost thrust: the accelerometer's step along
    // the thrust alone may be the motor or the accelerometer
    let s = calibrated();
    let faults = [
        (Injected::GyroNoise, (20.0, 40.0)),
        (Injected::Motor, (26.0, 40.0)),
    ];
    let raised = raises(&s, 25, &faults);
    let second = raised.iter().find(|(t, ..)| *t >= 26.0);
    let Some((t, class, candidates, _)) = second else {
        panic!("no second alarm: {raised:?}");
    };
    assert_eq!(*class, Alarm::Unexplained, "{raised:?}");
    assert_eq!(*candidates, Alarm::Accel.bit() | Alarm::Actuator.bit());
    assert!(*t < 26.3, "at {t} s");
}

#[test]
fn an_alarm_clears_after_its_release_and_the_bits_say_the_class() {
    let s = calibrated();
    let mut detector = Detector::new(&s, Output::SENSORS).unwrap();
    let (mut rose, mut cleared) = (None, None);
    flight(30, 40.0, Injected::GyroNoise, (20.0, 25.0), |t, y, r| {
        let d = detector.update(taken(t, t == 0, y, r));
        if d.raised.is_some() {
            rose = Some((t, d.alarms));
        }
        if d.cleared != 0 {
            cleared = Some(t);
        }
    });
    let (t, alarms) = rose.expect("raised");
    assert_eq!(alarms, Alarm::Gyro.bit());
    let cleared = cleared.expect("cleared") as f64 * 1e-6;
    assert!(t as f64 * 1e-6 > 20.0);
    assert!((25.0..27.5).contains(&cleared), "cleared at {cleared} s");
}

#[test]
fn the_tests_wait_out_their_warm_up_and_start_again_at_a_restart() {
    let s = calibrated();
    let mut detector = Detector::new(&s, Output::SENSORS).unwrap();
    let mut raised_at = Vec::new();
    // the bias is there from the first frame and restarts come every 2 s: never warmed up
    flight(
        40,
        30.0,
        Injected::AccelBias,
        (0.0, f64::INFINITY),
        |t, y, r| {
            let restart = t % 2_000_000 < 1_000;
            if detector.update(taken(t, restart, y, r)).raised.is_some() {
                raised_at.push(t);
            }
        },
    );
    assert!(raised_at.is_empty(), "{raised_at:?}");
    // frames the observer did not take change nothing
    let mut detector = Detector::new(&s, Output::SENSORS).unwrap();
    let nan = [f64::NAN; N_OUTPUTS];
    for k in 0..100_000 {
        let d = detector.update(Sample {
            tested: false,
            ..taken(k * 833, false, &nan, &nan)
        });
        assert_eq!(d.alarms, 0);
    }
}

#[test]
fn an_uncalibrated_detector_never_alarms() {
    let mut detector = Detector::new(&DetectionSettings::default(), Output::SENSORS).unwrap();
    assert_eq!(detector.signals().count(), 0);
    flight(
        50,
        30.0,
        Injected::GyroNoise,
        (5.0, f64::INFINITY),
        |t, y, r| {
            assert_eq!(detector.update(taken(t, t == 0, y, r)).alarms, 0);
        },
    );
}

#[test]
fn the_autopilot_gate_needs_a_second_outside_five_sigma() {
    let s = calibrated();
    let mut gate = Gate::new(&s, Output::SENSORS).unwrap();
    let mut first = None;
    let onset = 10.0;
    flight(
        60,
        20.0,
        Injected::AccelBias,
        (onset, f64::INFINITY),
        |t, y, r| {
            if let Some(c) = gate.update(taken(t, t == 0, y, r)).raised {
                first.get_or_insert((t as f64 * 1e-6, c));
            }
        },
    );
    let (t, class) = first.expect("the 10-sigma bias fails the gate");
    assert_eq!(class, Alarm::Accel);
    assert!((onset + 0.99..onset + 1.05).contains(&t), "{t}");
}

#[test]
fn a_small_bias_along_the_thrust_is_named_by_the_gps_velocity_it_disagrees_with() {
    let s = calibrated();
    let onset = 20.0;
    let raised = raises(&s, 31, &[(Injected::ThrustBias, (onset, 40.0))]);
    let (t, class, _, d) = raised.first().expect("the bias is found");
    assert_eq!(*class, Alarm::Accel, "{raised:?}");
    assert!((onset..onset + 5.0).contains(t), "at {t} s");
    let evidence = d.evidence.expect("a raise has its evidence");
    assert_eq!(evidence.signal, Signal::AccelGps, "{evidence:?}");
    // nothing else is raised, before it or while the bias stands
    assert_eq!(raised.len(), 1, "{raised:?}");
}

#[test]
fn the_cusum_of_a_level_carried_from_fix_to_fix_raises_nothing() {
    // the same bias, the jump and onset tests of accel_gps out of reach: its CUSUM climbs past
    // its threshold, and no alarm rises
    let mut s = calibrated();
    let c = s.channel.get_mut("accel_gps").expect("calibrated");
    (c.jump, c.onset) = (1e9, 1e9);
    let threshold = c.cusum;
    let mut detector = Detector::new(&s, Output::SENSORS).unwrap();
    let mut largest = 0.0f64;
    faulty_flight(
        31,
        40.0,
        &[(Injected::ThrustBias, (20.0, 40.0))],
        1,
        |t, y, r| {
            let d = detector.update(taken(t, t == 0, y, r));
            assert_eq!(d.raised, None, "at {t} us: {d:?}");
            let (_, stats) = detector
                .signals()
                .zip(detector.statistics())
                .find(|(signal, _)| *signal == Signal::AccelGps)
                .expect("accel_gps is tested");
            largest = largest.max(stats.cusum);
        },
    );
    assert!(largest > 2.0 * threshold, "{largest} against {threshold}");
}

#[test]
fn the_gps_lag_is_learnt_before_the_sigmas_of_the_height_disagreement() {
    let shape = DetectionSettings {
        margin: 1.5,
        false_alarms_per_hour: 0.0,
        ..DetectionSettings::default()
    };
    let seeds = 0..3u64;
    let feed = |c: &mut Calibration| {
        for seed in seeds.clone() {
            c.begin_flight(seed as usize);
            flight(seed, 60.0, Injected::None, NEVER, |t, y, r| {
                c.add(taken(t, t == 0, y, r))
            });
            c.end_flight();
        }
    };
    let learn = |lag_pass: bool| {
        let mut c = Calibration::new(&shape, RATE, Output::SENSORS).unwrap();
        if lag_pass {
            feed(&mut c);
            c.learn_lag();
        }
        feed(&mut c);
        c.second_pass().unwrap();
        feed(&mut c);
        c.finish().unwrap()
    };
    let (with, without) = (learn(true), learn(false));
    for learnt in [&with, &without] {
        assert!(
            (learnt.gps_lag_s - GPS_LAG_S).abs() < 0.01,
            "{}",
            learnt.gps_lag_s
        );
    }
    // the departures the detector takes with the table learnt, on the same flights
    let mut seen = (0u64, 0.0, 0.0);
    for seed in seeds {
        let mut detector = Detector::new(&with, Output::SENSORS).unwrap();
        let mut count = 0;
        flight(seed, 60.0, Injected::None, NEVER, |t, y, r| {
            let decision = detector.update(taken(t, t == 0, y, r));
            assert_eq!(decision.alarms, 0, "fault-free at {t} us");
            let (_, s) = detector
                .signals()
                .zip(detector.statistics())
                .find(|(signal, _)| *signal == Signal::BaroGps)
                .expect("the height disagreement is tested");
            if s.count != count {
                count = s.count;
                seen = (
                    seen.0 + 1,
                    seen.1 + s.departure,
                    seen.2 + s.departure.powi(2),
                );
            }
        });
    }
    let n = seen.0 as f64;
    let sigma = (seen.2 / n - (seen.1 / n).powi(2)).sqrt();
    let sigma_of = |s: &DetectionSettings| s.channel["baro_gps"].sigma_departure;
    assert!(
        (sigma_of(&with) / sigma - 1.0).abs() < 0.02,
        "learnt {} against {sigma} seen",
        sigma_of(&with)
    );
    // without it, the first pass's disagreement lacks the lag's term
    assert!(
        sigma_of(&without) > 1.5 * sigma,
        "learnt {} against {sigma} seen",
        sigma_of(&without)
    );
}

#[test]
fn calibration_refuses_short_faulty_and_foreign_flights() {
    let learn_in_wind = |flights: &[(u64, f64, Injected, f64)], wind: f64| {
        let mut c = Calibration::new(&DetectionSettings::default(), RATE, Output::SENSORS).unwrap();
        for (i, &(seed, seconds, fault, bias)) in flights.iter().enumerate() {
            c.begin_flight(i);
            flight(seed, seconds, fault, (0.0, f64::INFINITY), |t, y, r| {
                let mut r = *r;
                // a bias on z, and beside it the offset a steady wind leaves on x
                r[Output::AccelZ.index()] += bias;
                r[Output::AccelX.index()] += wind;
                c.add(taken(t, t == 0, y, &r))
            });
            c.end_flight();
        }
        c.second_pass()
    };
    let learn = |flights: &[(u64, f64, Injected, f64)]| learn_in_wind(flights, 0.0);
    let ok = (1, 40.0, Injected::None, 0.0);
    assert!(learn(&[ok, ok, ok]).is_ok());
    // the drag of a high-drag vehicle in an 8 m/s wind offsets x by 1.6 m/s^2: no other vehicle
    assert!(learn_in_wind(&[ok, ok, ok], 1.6).is_ok());
    match learn(&[ok, (2, 10.0, Injected::None, 0.0)]) {
        Err(CalibrationError::TooShort { flight: 2, seconds }) => {
            assert!(
                (6.0..8.0).contains(&seconds),
                "{seconds} (10 s less the warm-up)"
            )
        }
        other => panic!("{other:?}"),
    }
    match learn(&[ok, (3, 40.0, Injected::GyroNoise, 0.0), ok]) {
        Err(e @ CalibrationError::Faulty { flight: 2, .. }) => {
            let text = e.to_string();
            assert!(text.contains("flight 2: the gyro_"), "{text}");
            assert!(text.contains("contains a fault"), "{text}");
        }
        other => panic!("{other:?}"),
    }
    match learn(&[(4, 40.0, Injected::None, 3.0)]) {
        Err(e @ CalibrationError::AnotherVehicle { flight: 1, .. }) => {
            assert!(
                e.to_string().contains("accel_z residual averages 3.0"),
                "{e}"
            );
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_calibration_for_a_false_alarm_rate_promises_it_only_on_enough_hours() {
    // flights of 60 s, fed to two workers as `calibrate` does on two cores
    let learn = |target: f64, flights: u64| {
        let shape = DetectionSettings {
            false_alarms_per_hour: target,
            ..DetectionSettings::default()
        };
        let mut c = Calibration::new(&shape, RATE, Output::SENSORS).unwrap();
        for pass in 0..2 {
            if pass == 1 {
                c.second_pass().unwrap();
            }
            let mut workers = [c.worker(), c.worker()];
            for seed in 0..flights {
                let w = &mut workers[(seed % 2) as usize];
                w.begin_flight(seed as usize);
                flight(seed, 60.0, Injected::None, NEVER, |t, y, r| {
                    w.add(taken(t, t == 0, y, r))
                });
                w.end_flight();
            }
            workers.into_iter().for_each(|w| c.merge(w));
        }
        c.finish()
    };
    // 3 minutes cannot promise anything: the refusal says how much would do
    match learn(0.04, 3) {
        Err(e @ CalibrationError::TooFewBlocks { .. }) => {
            let text = e.to_string();
            assert!(
                text.contains("cannot promise 0.04 false alarms per hour"),
                "{text}"
            );
            assert!(text.contains("60 blocks of 30 s or more, 0.5 h"), "{text}");
            assert!(!text.contains('\n'), "{text}");
        }
        other => panic!("{other:?}"),
    }
    // 40 flights of 57 s tested: 40 whole blocks, too few for a tail; 80 flights are enough
    // for a rate of 5 per hour per class
    assert!(matches!(
        learn(5.0, 40),
        Err(CalibrationError::TooFewBlocks { .. })
    ));
    // but not for a rate far beyond what 40 minutes show: the interval is too wide, and the
    // refusal names the hours that would narrow it
    match learn(0.001, 80) {
        Err(e @ CalibrationError::TooFewHours { hours, needed, .. }) => {
            assert!(needed > hours, "{e}");
            assert!(e.to_string().contains("that needs about"), "{e}");
        }
        other => panic!("{other:?}"),
    }
    let learnt = learn(5.0, 80).unwrap();
    let promise = learnt.promise.as_ref().expect("a promise");
    assert_eq!(promise.hours, 80.0 * 30.0 / 3600.0);
    for (class, [low, fit, high]) in &promise.per_hour {
        // each class's tests share its rate; floors only lower it
        let limit = if class == "all" { 5.0 * 6.0 } else { 5.0 };
        assert!(*fit <= limit * (1.0 + 1e-9), "{class}: {fit}");
        assert!(low <= fit && fit <= high, "{class}: {low} {fit} {high}");
    }
    // a lower rate sets every threshold at least as high
    let stricter = learn(2.5, 80).unwrap();
    for (name, c) in &learnt.channel {
        let s = &stricter.channel[name];
        assert!(
            s.jump >= c.jump && s.cusum >= c.cusum && s.onset >= c.onset,
            "{name}"
        );
    }
}
