//! The service's per-frame pipeline in-process: every validation case, and yaw scheduling through
//! a whole turn. (Frames of random bytes are fuzzed in the system tests' `bad_input.rs`.)

use observer::output::Output;
use service::pipeline::{Pipeline, Processed};
use service::settings::Settings;
use simulator::model_flight::turning_hover;
use wire::frame::{VALID_AHRS, VALID_GPS};
use wire::{Frame, RejectReason, Residual, Status};

/// A residual's values as bits, to compare runs exactly.
fn bits(r: &Residual) -> Vec<u64> {
    [&r.xhat[..], &r.y, &r.r]
        .concat()
        .iter()
        .map(|v| v.to_bits())
        .collect()
}

fn pipeline() -> Pipeline {
    Pipeline::new(&Settings::default()).unwrap()
}

fn verdict(p: &Processed) -> (Status, RejectReason) {
    (p.residual.status().unwrap(), p.residual.reason().unwrap())
}

/// Frames of a steady flight at 1200 Hz.
fn frames() -> Vec<Frame> {
    turning_hover(0.2, 833, 0.2, 0.02)
}

/// Feeds `frames` and returns what each gave.
fn run(p: &mut Pipeline, frames: &[Frame]) -> Vec<Processed> {
    frames
        .iter()
        .map(|f| {
            let out = p.process(f);
            p.relinearise_if_due();
            out
        })
        .collect()
}

#[test]
fn first_frame_initialises_and_the_rest_are_taken() {
    let out = run(&mut pipeline(), &frames());
    assert_eq!(verdict(&out[0]), (Status::Initialising, RejectReason::None));
    // the estimate starts at the measurement (these sensors agree: they read the model)
    assert!(
        starts_at_the_measurement(&out[0].residual),
        "{:?}",
        out[0].residual.r
    );
    for p in &out[1..] {
        assert_eq!(verdict(p), (Status::Ok, RejectReason::None));
        assert_eq!(p.lost, 0);
        assert!(p.residual.r[..16].iter().all(|r| r.is_finite()));
        assert!(
            p.residual.r[16..].iter().all(|r| r.is_nan()),
            "no truth measured"
        );
    }
}

/// Every sensor channel's residual is zero (to rounding) and every truth channel's NaN.
fn starts_at_the_measurement(r: &Residual) -> bool {
    r.r[..16].iter().all(|r| r.abs() < 1e-9) && r.r[16..].iter().all(|r| r.is_nan())
}

/// A refused frame changes nothing: what follows is bit for bit what follows without it.
fn assert_refused_without_effect(bad: Frame, at: usize, reason: RejectReason) {
    let good = frames();
    let mut with_bad = good.clone();
    with_bad.insert(at, bad);
    let out = run(&mut pipeline(), &with_bad);
    assert_eq!(verdict(&out[at]), (Status::Rejected, reason));
    assert!(out[at].residual.r.iter().all(|r| r.is_nan()));
    assert!(
        out.iter().all(|p| p.lost == 0),
        "a refused frame is not a lost one"
    );
    // a refused frame reports the last estimate
    assert_eq!(out[at].residual.xhat, out[at - 1].residual.xhat);
    let reference = run(&mut pipeline(), &good);
    for (a, b) in out[at + 1..].iter().zip(&reference[at..]) {
        assert_eq!(bits(&a.residual), bits(&b.residual));
        assert_eq!(a.residual.status, b.residual.status);
    }
}

#[test]
fn non_finite_or_invalid_state_is_refused_and_changes_nothing() {
    let f = frames();
    // a frame between frames 50 and 51 that repeats 51's count would be "repeated": use 51 itself
    for corrupt in [
        |g: &mut Frame| g.gps_velocity_ned[1] = f64::NAN,
        |g: &mut Frame| g.ahrs_attitude[2] = f64::INFINITY,
        |g: &mut Frame| g.imu_gyro[0][0] = f64::NEG_INFINITY,
        |g: &mut Frame| g.baro_altitude = f64::NAN,
    ] {
        let mut bad = f[50];
        corrupt(&mut bad);
        assert_refused_without_effect(bad, 50, RejectReason::NonFinite);
    }
    // a measured group the frame does not mark valid (no GPS fix, no attitude estimate)
    for missing in [VALID_GPS, VALID_AHRS] {
        let mut bad = f[50];
        bad.valid &= !missing;
        assert_refused_without_effect(bad, 50, RejectReason::SensorMissing);
    }
    // the true state is not measured: NaN there changes nothing at all
    let mut nan_truth = f.clone();
    nan_truth[50].velocity_ned = [f64::NAN; 3];
    let (a, b) = (run(&mut pipeline(), &nan_truth), run(&mut pipeline(), &f));
    assert_eq!(bits(&a[60].residual), bits(&b[60].residual));
}

#[test]
fn an_unmeasured_channel_may_be_nan() {
    let settings = Settings::from_toml_str(
        "[observer]\nmeasured = [\"n\", \"e\", \"d\", \"p\", \"q\", \"r\", \"roll\", \"pitch\", \"yaw\"]\n",
    )
    .unwrap();
    let mut p = Pipeline::new(&settings).unwrap();
    let mut f = frames();
    for g in &mut f {
        g.velocity_ned = [f64::NAN; 3];
    }
    let out = run(&mut p, &f);
    assert!(
        out[1..]
            .iter()
            .all(|p| verdict(p) == (Status::Ok, RejectReason::None))
    );
    let last = &out.last().unwrap().residual;
    let vn = Output::Vn.index();
    assert!(
        last.r[vn].is_nan() && last.y[vn].is_nan(),
        "unmeasured: no residual"
    );
    assert!(last.xhat[3].is_finite(), "the velocity is estimated");
}

#[test]
fn bad_pwm_is_refused_and_changes_nothing() {
    let f = frames();
    type Corruption = fn(&mut Frame);
    let cases: [(Corruption, RejectReason); 5] = [
        (|g| g.pwm[2] = 0, RejectReason::UndrivenMotor),
        (|g| g.pwm_count = 3, RejectReason::UndrivenMotor),
        (|g| g.pwm[0] = 2101, RejectReason::PwmOutOfRange),
        (|g| g.pwm[3] = 899, RejectReason::PwmOutOfRange),
        (|g| g.pwm[1] = 65535, RejectReason::PwmOutOfRange),
    ];
    for (corrupt, reason) in cases {
        let mut bad = f[30];
        corrupt(&mut bad);
        assert_refused_without_effect(bad, 30, reason);
    }
    // within the margin is taken (and clamped by the mixer)
    let mut edge = f.clone();
    edge[30].pwm[0] = 2100;
    edge[31].pwm[1] = 900;
    let out = run(&mut pipeline(), &edge);
    assert_eq!(verdict(&out[30]).0, Status::Ok);
    assert_eq!(verdict(&out[31]).0, Status::Ok);
}

#[test]
fn repeated_frames_and_standing_time_are_refused() {
    let f = frames();
    assert_refused_without_effect(f[39], 40, RejectReason::Repeated);
    let mut standing = f[40];
    standing.time_us = f[39].time_us;
    assert_refused_without_effect(standing, 40, RejectReason::TimeBackwards);
}

/// After a re-initialisation the observer starts from that frame, as a fresh pipeline would.
fn assert_restarts(frames: &[Frame], at: usize, reason: RejectReason) {
    let out = run(&mut pipeline(), frames);
    assert_eq!(verdict(&out[at]), (Status::Reinitialised, reason));
    assert!(starts_at_the_measurement(&out[at].residual));
    let fresh = run(&mut pipeline(), &frames[at..]);
    for (a, b) in out[at + 1..].iter().zip(&fresh[1..]) {
        assert_eq!(bits(&a.residual), bits(&b.residual));
    }
}

#[test]
fn restarts_resets_and_long_gaps_reinitialise() {
    let f = frames();
    // SITL restarted: frame_count starts again from 1, time from the start
    let mut restart = f[..100].to_vec();
    restart.extend_from_slice(&f[..60]);
    assert_restarts(&restart, 100, RejectReason::FrameCountDecreased);
    // physics reset: time goes back, frame_count goes on
    let mut reset = f.clone();
    for g in &mut reset[80..] {
        g.time_us -= 40_000;
    }
    assert_restarts(&reset, 80, RejectReason::TimeBackwards);
    // a pause longer than frames.max_period_us (50 ms)
    let mut pause = f.clone();
    for g in &mut pause[70..] {
        g.time_us += 60_000;
    }
    assert_restarts(&pause, 70, RejectReason::FrameGap);
}

#[test]
fn missed_frames_are_stepped_across_and_counted() {
    let f = frames();
    let mut gappy = f.clone();
    gappy.drain(60..63);
    let out = run(&mut pipeline(), &gappy);
    assert_eq!(verdict(&out[60]), (Status::Ok, RejectReason::FrameGap));
    assert_eq!(out[60].lost, 3);
    assert_eq!(out.iter().map(|p| p.lost).sum::<u32>(), 3);
    // stepping 4 periods at once with the held input stays close to the frame-by-frame estimate
    let full = run(&mut pipeline(), &f);
    let (a, b) = (&out[70].residual, &full[73].residual);
    for i in 0..12 {
        assert!(
            (a.xhat[i] - b.xhat[i]).abs() < 1e-2,
            "state {i}: {} {}",
            a.xhat[i],
            b.xhat[i]
        );
    }
}

#[test]
fn frame_count_wraps_without_a_restart() {
    let mut f = frames();
    for (k, g) in f.iter_mut().enumerate() {
        g.frame_count = (u32::MAX - 20).wrapping_add(k as u32);
    }
    let out = run(&mut pipeline(), &f);
    assert!(
        out[1..]
            .iter()
            .all(|p| verdict(p) == (Status::Ok, RejectReason::None))
    );
}

/// The largest horizontal-velocity residual over the frames.
fn worst_velocity_residual(out: &[Processed]) -> f64 {
    out.iter()
        .filter(|p| p.residual.status() == Some(Status::Ok))
        .flat_map(|p| [p.residual.r[3], p.residual.r[4]])
        .fold(0.0, |m: f64, r| m.max(r.abs()))
}

#[test]
fn yaw_scheduling_keeps_the_residual_small_through_a_whole_turn() {
    // one full turn in 24 s at 400 Hz with +-3 degree tilts
    let frames = turning_hover(24.5, 2500, std::f64::consts::TAU / 24.0, 0.05);
    let fixed_settings = Settings::from_toml_str("[observer]\nrelinearise_yaw_deg = 0\n").unwrap();
    let mut fixed = Pipeline::new(&fixed_settings).unwrap();
    let fixed_out = run(&mut fixed, &frames);
    let mut scheduled = pipeline();
    let mut relinearised = 0;
    let scheduled_out: Vec<Processed> = frames
        .iter()
        .map(|f| {
            let out = scheduled.process(f);
            relinearised += usize::from(scheduled.relinearise_if_due().is_some());
            out
        })
        .collect();
    // 360 degrees in steps of a little over 10
    assert!(
        (30..=36).contains(&relinearised),
        "{relinearised} re-linearisations"
    );
    assert_eq!(fixed.psi0(), 0.0);
    // the fixed observer is right near psi0 = 0 and wrong once the vehicle has turned
    let first = frames.len() / 60; // the first 6 degrees
    let half = frames.len() / 2;
    let fixed_early = worst_velocity_residual(&fixed_out[1..first]);
    let fixed_turned = worst_velocity_residual(&fixed_out[half - first..half + first]);
    let sched = worst_velocity_residual(&scheduled_out);
    assert!(
        fixed_turned > 5.0 * fixed_early,
        "fixed: {fixed_early:e} then {fixed_turned:e}"
    );
    // re-linearised every 10 degrees, its worst over the whole turn is far below the fixed one's
    assert!(
        sched < fixed_turned / 5.0,
        "scheduled {sched:e} against fixed {fixed_turned:e}"
    );
}

/// The frame-to-frame steps of the accelerometer's z residual over five minutes of a simulated
/// mission, with the accelerometer read `delay` frames late: the largest.
fn accel_z_steps(delay: u32) -> f64 {
    use simulator::mission::{Mission, Plan};
    use simulator::scenario::Scenario;
    use simulator::simulation::{SimSettings, Simulation};
    let sim = SimSettings::default();
    let mut settings = Settings {
        vehicle: sim.airframe.observer_params(),
        ..Settings::default()
    };
    settings.observer.accel_delay_frames = delay;
    let mut pipeline = Pipeline::new(&settings).unwrap();
    let mut flight = Simulation::new(&sim, Mission::new(Plan::random(5)), Scenario::default());
    let (mut largest, mut previous) = (0.0f64, f64::NAN);
    for k in 0..360_000 {
        let frame = flight.step();
        let r = pipeline.process(&frame).residual.r[Output::AccelZ.index()];
        // from the take-off's end, in the air (the model knows no ground)
        let airborne = frame.position_ned[2] < -2.0;
        if k > 12_000 && airborne && (r - previous).is_finite() {
            largest = largest.max((r - previous).abs());
        }
        previous = r;
    }
    largest
}

#[test]
fn the_accelerometer_is_modelled_with_the_thrust_it_reads() {
    // the simulator's accelerometer reads the rotors two frames late: fed the thrust of then,
    // the residual's largest frame-to-frame step (where the motor commands change) shrinks to
    // the sensor's noise
    let (now, late) = (
        accel_z_steps(0),
        accel_z_steps(simulator::simulation::ACCEL_DELAY_FRAMES),
    );
    eprintln!("largest accel_z step: {late:.3} m/s^2 read late, {now:.3} m/s^2 read now");
    assert!(
        late < 0.6 * now,
        "largest step {late} read late against {now}"
    );
}
